"""The fit: scale-model parameters from measured FRFs, with uncertainty and identifiability.

Data (:class:`FrfData`, one per session): the FFTs of the Welch segments of the responses and
the two measured shaker forces in the band. For each reference force ``j`` the measured FRF is
``T_j = S_yx_j / S_x_jx_j`` and its coherence ``g2 = |S_yx_j|^2 / (S_yy S_x_jx_j)``. The model
predicts the same ratio from the measured force cross-spectra, ``T_j = (H S_xx)_j / S_x_jx_j``
(``H``: model FRF per newton), so the comparison
holds for independent, partially or fully coherent forces (the FRA drive: rear = delayed front).

With the rod deflections ``d`` measured (``rod_inputs``) the bush is modelled through its
hardening ``h(d)`` (:mod:`analysis.identify.rod_law`): the rod force ``k_t d + s h(d)`` is
written ``(k_t + s c) d + s r`` with ``c = E[h(d) d] / E[d^2]`` per rod, measured, and the
distortion ``r = h(d) - c d`` (an identity, for any ``c``). The linear model with the rod
stiffness ``k_t + s c`` per rod (``k_t``: the small-amplitude stiffness) is then exact for the
inputs ``x = [F_f, F_r, r_f, r_r]`` with ``H_ext = [H_F, s H_bush]`` (``H_bush``: the response to
a unit force pair shortening each rod), and ``r_f``, ``r_r`` are references too. With this ``c``
(the statistical linearisation) the distortion is nearly uncorrelated with the forces and its
spectra are smooth (no resonance inside the Welch kernel): the ``r``-referenced FRFs see
``s H_bush`` alone, the force-referenced ones ``k_t + s c``; together they tell ``s`` from ``k_t``.

The prediction is what Welch sees: ``E[S_yx] = kernel * (H S_xx)`` and ``E[S_xx] = kernel * S_xx``
with the window's spectral kernel, the force spectra interpolated between the bins (the rear
force's delay turns their cross-spectrum's phase inside the kernel), ``H`` including the D/A hold.

Residuals: ``w * log(T_model / T_meas)`` split into real part (log magnitude, nepers) and
imaginary part (phase difference, wrapped to +-pi), with ``w = sqrt(2 n_seg g2 / (1 - g2))``,
the inverse standard deviation of the log of an H1 estimate (``g2`` capped at
:data:`MAX_COHERENCE`). Parameters are fitted as ``log(p / p_nominal)`` inside bounds with
``scipy.optimize.least_squares`` ("trf"). Several sessions are fitted jointly (their
residuals concatenated, each with its own rod flag); the rod attachment is fitted as two
alternatives and the lower cost wins.

Uncertainty: ``cov = s^2 (J^T J)^-1`` at the optimum (``s^2`` = reduced chi-square), on the
columns the data move (a column of the Jacobian below :data:`MIN_COLUMN_NORM` times the
largest is not seen at all); a bootstrap over Welch segments (segments resampled with
replacement per session, spectra re-estimated with the full data's residual weights,
Gauss-Newton steps from the optimum with the optimum's Jacobian). A parameter is *determined* when its column is seen, its relative
standard error (Jacobian and bootstrap) is below :data:`MAX_RELATIVE_STDERR` and it is not
stuck at a bound.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from analysis.identify import parameters as P
from analysis.identify.spectra import cross_spectra, window_kernel
from analysis.scale_model import ScaleModelOptions

MAX_COHERENCE = 0.99
MIN_COLUMN_NORM = 1e-6
MAX_RELATIVE_STDERR = 0.3
ERROR_BAND_HZ = (3.0, 20.0)
MIN_ERROR_COHERENCE = 0.5
#: the Welch window's spectral kernel: sub-bin sampling and half-width (bins)
KERNEL_OVERSAMPLE = 2
KERNEL_HALF_WIDTH_BINS = 1


@dataclass
class FrfData:
    """One session in the band: ``f`` (n_f,) Hz; ``X`` (n_seg, n_f, n_out + n_in) segment FFTs of the
    responses (model-output units) then the inputs: front and rear forces (N) and, with
    ``rod_inputs``, the front and rear rods' distortion signals ``h(d) - c d`` (N); ``outputs``: the model
    output name of each response; ``references``: input columns used as FRF references;
    ``model_options``: the options of the fitted model; ``recorded_options``: those the session
    was recorded with (the "before" model); ``sample_rate_hz``: for the D/A hold (0: none);
    ``rod_moments``: the measured deflections' :class:`analysis.identify.rod_law.DeflectionMoments`
    (front, rear) with ``rod_inputs``; ``rod_note``: why there are no rod inputs (empty: there are)."""

    name: str
    f: np.ndarray
    X: np.ndarray
    outputs: list[str]
    traction_rod: bool
    nperseg: int
    references: tuple[int, ...] = (0, 1)
    model_options: ScaleModelOptions = field(default_factory=ScaleModelOptions)
    sample_rate_hz: float = 0.0
    recorded_options: ScaleModelOptions | None = None
    rod_inputs: bool = False
    rod_moments: tuple = ()
    rod_note: str = ""

    @property
    def n_out(self) -> int:
        return len(self.outputs)

    @property
    def n_in(self) -> int:
        return 4 if self.rod_inputs else 2

    @property
    def force_references(self) -> list[int]:
        """Positions in ``references`` of the force references (the rest are the rods' ``h(d)``)."""
        return [n for n, r in enumerate(self.references) if r < 2]

    def measured(self, segments: np.ndarray | None = None):
        """``T`` (n_f, n_out, n_ref), coherence (same), ``Sxx`` (n_f, n_in, n_in) from the segments."""
        S = cross_spectra(self.X, segments)
        no = self.n_out
        Sxx = S[:, no:, no:]
        Syx = S[:, :no, no:]
        syy = S[:, np.arange(no), np.arange(no)].real
        refs = list(self.references)
        sjj = Sxx[:, refs, refs].real
        with np.errstate(divide="ignore", invalid="ignore"):
            T = Syx[:, :, refs] / sjj[:, None, :]
            coh = np.abs(Syx[:, :, refs]) ** 2 / (syy[:, :, None] * sjj[:, None, :])
        return T, np.nan_to_num(coh), Sxx


def without_rod_inputs(d: FrfData, note: str) -> FrfData:
    """``d`` as the linear fit sees it: the rods' distortion inputs and references dropped (``note``: why)."""
    if not d.rod_inputs:
        return d
    return replace(d, X=d.X[:, :, :d.n_out + 2], references=tuple(r for r in d.references if r < 2),
                   rod_inputs=False, rod_moments=(), rod_note=note)


class Problem:
    """The residual function of a joint fit over ``datasets`` for ``names`` and one attachment."""

    def __init__(self, datasets: list[FrfData], names: tuple[str, ...], attachment: str,
                 fixed: dict | None = None, segments: list | None = None):
        self.datasets = datasets
        self.names = tuple(names)
        self.attachment = attachment
        base = datasets[0].model_options
        self.nominal = {**P.nominal_values(base), **P.SHAKER_START}
        self.fixed = dict(fixed or {})
        self.p0 = np.array([self.fixed.get(n, self.nominal[n]) for n in self.names], dtype=float)
        lo = np.array([P.BOUND_FACTORS[n][0] * self.nominal[n] for n in self.names])
        hi = np.array([P.BOUND_FACTORS[n][1] * self.nominal[n] for n in self.names])
        self.bounds = (np.log(lo / self.p0), np.log(hi / self.p0))
        self.n_eval = 0
        self._kernels = {}
        self._visible = [self._visible_outputs(d) for d in datasets]
        self.set_segments(segments)

    def set_segments(self, segments: list | None, keep_weights: bool = False) -> None:
        """Measured spectra from the given segment indices per dataset (None: all); ``keep_weights``:
        the residual weights stay those of the current spectra (the bootstrap of the weighted fit)."""
        old = getattr(self, "meas", None)
        self.meas = []
        for k, d in enumerate(self.datasets):
            seg = None if segments is None else segments[k]
            T, coh, Sxx = d.measured(seg)
            if keep_weights and old is not None:
                w = old[k][3]
            else:
                n_seg = d.X.shape[0] if seg is None else len(seg)
                g2 = np.clip(coh, 0.0, MAX_COHERENCE)
                w = np.sqrt(2 * n_seg * g2 / (1 - g2))
                w[:, ~self._visible[k], :] = 0.0
            T = np.where(w > 0, T, 1.0)
            self.meas.append((T, coh, Sxx, w))

    def _visible_outputs(self, d: FrfData) -> np.ndarray:
        """Outputs the model can reach from the forces (bogie x without the rod cannot)."""
        model = P.build({"rod_attachment": self.attachment}, d.traction_rod, d.model_options)
        H = model.frf(d.f[[0, len(d.f) // 2, -1]], d.outputs)
        return np.abs(H).max(axis=(0, 2)) > 0

    def values(self, theta: np.ndarray) -> dict:
        out = {**self.fixed, **{n: float(v) for n, v in zip(self.names, self.p0 * np.exp(theta))}}
        out["rod_attachment"] = self.attachment
        return out

    def kernel(self, d: FrfData):
        if d.nperseg not in self._kernels:
            self._kernels[d.nperseg] = window_kernel(d.nperseg, KERNEL_OVERSAMPLE, KERNEL_HALF_WIDTH_BINS)
        return self._kernels[d.nperseg]

    def model_T(self, k: int, values: dict, options: ScaleModelOptions | None = None) -> np.ndarray:
        """Model ``T`` (n_f, n_out, n_ref) of dataset ``k`` for parameter ``values`` (``options``:
        other model options than the dataset's)."""
        d = self.datasets[k]
        ni = d.n_in
        s = float(values.get("rod_bush_hardening", 0.0)) if d.rod_inputs else 0.0
        bush = tuple(s * m.hardening_per_scale_n_per_m for m in d.rod_moments) if d.rod_inputs else (0.0, 0.0)
        model = P.build(values, d.traction_rod, options or d.model_options, rod_inputs=d.rod_inputs,
                        bush_stiffness_n_per_m=bush)
        offsets, weights = self.kernel(d)
        df = d.f[1] - d.f[0] if d.f.size > 1 else 1.0
        fine = (d.f[:, None] + offsets[None, :] * df).ravel()
        H = model.frf(np.abs(fine), d.outputs).reshape(d.f.size, offsets.size, d.n_out, ni)
        if d.sample_rate_hz:  # the D/A holds each drive sample: the plant sees the loopback delayed by dt / 2
            hold = np.exp(-1j * np.pi * fine / d.sample_rate_hz) * np.sinc(fine / d.sample_rate_hz)
            H[:, :, :, :2] *= hold.reshape(d.f.size, offsets.size)[:, :, None, None]
        if d.rod_inputs:  # the bush's distortion force s r on each rod (the rod's own continuous force: no hold)
            H[:, :, :, 2:] *= s
        refs = list(d.references)
        # E[S_yx] = kernel * (H S_xx): the force spectra vary inside the kernel (the rear force's
        # delay turns the cross-spectrum's phase by 2 pi tau per Hz), so both are convolved
        Sf = self._fine_sxx(k, fine).reshape(d.f.size, offsets.size, ni, ni)[:, :, :, refs]
        num = np.einsum("fkoi,fkij,k->foj", H, Sf, weights)
        auto = np.stack([Sf[:, :, r, n].real for n, r in enumerate(refs)], axis=-1)  # S_xjxj, (n_f, n_k, n_ref)
        den = np.einsum("fkj,k->fj", auto, weights)
        return num / den[:, None, :]

    def _fine_sxx(self, k: int, fine: np.ndarray) -> np.ndarray:
        """Input cross-spectra between the bins, (n, n_in, n_in): the measured ones interpolated linearly."""
        d, Sxx = self.datasets[k], self.meas[k][2]
        ni = Sxx.shape[1]
        out = np.empty((fine.size, ni, ni), dtype=complex)
        for i in range(ni):
            for j in range(ni):
                out[:, i, j] = np.interp(fine, d.f, Sxx[:, i, j].real) + 1j * np.interp(fine, d.f, Sxx[:, i, j].imag)
        return out

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        self.n_eval += 1
        values = self.values(theta)
        parts = []
        for k in range(len(self.datasets)):
            T, _, _, w = self.meas[k]
            Tm = self.model_T(k, values)
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.log(np.where(w > 0, Tm, 1.0) / T)
            z = np.nan_to_num(z, nan=0.0, posinf=0.0, neginf=0.0) * w
            parts += [z.real.ravel(), z.imag.ravel()]
        return np.concatenate(parts)


def error_db(problem: Problem, values: dict, band_hz=ERROR_BAND_HZ, recorded: bool = False) -> dict:
    """Mean ``|20 log10 |T_model / T_meas||`` over the bins in ``band_hz`` with coherence >= 0.5:
    overall and per dataset/output (keys ``name:output``), of the FRFs from the forces (the rods'
    ``h(d)`` references are left out: the error is that of the prediction from the drives).
    ``recorded``: with the model options each session was recorded with (the model before updating)."""
    per, allv = {}, []
    for k, d in enumerate(problem.datasets):
        T, coh, _, w = problem.meas[k]
        Tm = problem.model_T(k, values, d.recorded_options if recorded else None)
        sel = (d.f >= band_hz[0]) & (d.f <= band_hz[1])
        fr = d.force_references
        for o, out in enumerate(d.outputs):
            ok = sel[:, None] & (coh[:, o, fr] >= MIN_ERROR_COHERENCE) & (w[:, o, fr] > 0)
            if not ok.any():
                continue
            e = np.abs(20 * np.log10(np.abs(Tm[:, o, fr][ok]) / np.abs(T[:, o, fr][ok])))
            per[f"{d.name}:{out}"] = float(np.mean(e))
            allv.append(e)
    mean = float(np.mean(np.concatenate(allv))) if allv else None
    return {"mean": mean, "per_channel": per}


@dataclass
class FitResult:
    attachment: str
    names: tuple[str, ...]
    theta: np.ndarray
    values: dict
    cost: float
    n_residuals: int
    jacobian: np.ndarray
    at_bound: np.ndarray
    problem: Problem
    n_eval: int


def fit_one(datasets: list[FrfData], names: tuple[str, ...], attachment: str, fixed: dict | None = None,
            max_nfev: int = 200) -> FitResult:
    """Bounded least squares for one rod attachment, from the nominal values."""
    prob = Problem(datasets, names, attachment, fixed)
    x0 = np.zeros(len(names))
    res = least_squares(prob.residuals, x0, bounds=prob.bounds, method="trf", x_scale=1.0,
                        diff_step=1e-5, max_nfev=max_nfev, xtol=1e-10, ftol=1e-10)
    lo, hi = prob.bounds
    at_bound = (res.x - lo < 1e-3) | (hi - res.x < 1e-3)
    return FitResult(attachment, tuple(names), res.x, prob.values(res.x), float(2 * res.cost), res.fun.size,
                     res.jac, at_bound, prob, prob.n_eval)


def covariance(fr: FitResult) -> tuple[np.ndarray, np.ndarray, float]:
    """``cov`` of log-parameters (n, n; NaN rows for unseen columns), ``seen`` (n,) bool, ``s2``."""
    J = fr.jacobian
    norms = np.linalg.norm(J, axis=0)
    seen = norms > MIN_COLUMN_NORM * max(norms.max(), 1e-300)
    dof = max(fr.n_residuals - int(seen.sum()), 1)
    s2 = fr.cost / dof
    n = J.shape[1]
    cov = np.full((n, n), np.nan)
    if seen.any():
        Js = J[:, seen]
        cov[np.ix_(seen, seen)] = s2 * np.linalg.pinv(Js.T @ Js)
    return cov, seen, float(s2)


def bootstrap(fr: FitResult, n_replicates: int, seed: int = 0, steps: int = 2, progress=None) -> np.ndarray:
    """Log-parameter replicates (n_replicates, n): segments resampled with replacement per session,
    ``steps`` Gauss-Newton steps from the optimum with its Jacobian (unseen columns held)."""
    rng = np.random.default_rng(seed)
    prob = fr.problem
    J = fr.jacobian
    norms = np.linalg.norm(J, axis=0)
    seen = norms > MIN_COLUMN_NORM * max(norms.max(), 1e-300)
    Jp = np.linalg.pinv(J[:, seen]) if seen.any() else None
    lo, hi = prob.bounds
    out = np.tile(fr.theta, (n_replicates, 1))
    full = prob.meas
    for b in range(n_replicates):
        segs = [rng.integers(0, d.X.shape[0], d.X.shape[0]) for d in prob.datasets]
        prob.meas = full
        prob.set_segments(segs, keep_weights=True)
        theta = fr.theta.copy()
        for _ in range(steps if Jp is not None else 0):
            theta[seen] -= Jp @ prob.residuals(theta)
            theta = np.clip(theta, lo, hi)
        out[b] = theta
        if progress:
            progress(b + 1, n_replicates)
    prob.set_segments(None)
    return out


def correlation(cov: np.ndarray) -> np.ndarray:
    sd = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        return cov / np.outer(sd, sd)
