"""Frequency-domain response of the full-scale vehicle with equivalent linearisation of the rods.

The traction rods are condensed out exactly (a Woodbury-type closure): the open-loop model
(rods at zero stiffness) is solved once per frequency grid, batched over all frequencies,
for the eight rail inputs and for a unit tension in each rod (generalised force ``-a_i``)::

    x = X_u u + X_r f,   delta = A^T x,   f = K delta,   K = diag(k_f, k_r)
    =>  delta = (I - D_r K)^{-1} D_u u,   y = Y_u u + Y_r K delta

so a change of rod stiffness costs a 2x2 solve per frequency (with the paper-error variants the
rod's generalised force uses ``g`` instead of ``a``: ``-g_i`` per unit tension; hysteretic
primary damping adds ``i H`` to the dynamic stiffness). The open loop does not depend
on the speed (delays act on the inputs), so one solve serves a whole speed x stiffness sweep.
Equivalent linearisation (eq 42 for a Gaussian deflection) iterates each rod's ``k_eq``
on its own ``sigma_delta`` until ``|dk|/k < tol``, under-relaxing when it oscillates.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from analysis.comfort import weighted_rms_from_psd, weighting_power
from analysis.fullscale_model import STATIONS, FullScaleModel, FullScaleOptions, cached_model
from analysis.traction_rod import SIGMA_LIMIT_M, RodLaw
from signals.fra import cross_level_psd, temporal_psd, vertical_temporal_psd


#: frequencies per block of the open-loop solve (a (256, 25, 25) complex block is 2.6 MB)
FREQUENCY_BLOCK = 256


@dataclass(frozen=True)
class OpenLoop:
    """Open-loop receptances on a frequency grid (displacements, m per m or per N).

    ``out_u`` (n_f, n_out, 8), ``out_r`` (n_f, n_out, 2), ``rod_u`` (n_f, 2, 8), ``rod_r`` (n_f, 2, 2).
    """

    frequency_hz: np.ndarray
    out_u: np.ndarray
    out_r: np.ndarray
    rod_u: np.ndarray
    rod_r: np.ndarray
    stations: tuple[str, ...]
    #: what :func:`evaluate` derives from the grid alone, kept for the next call (the speed's
    #: excitation, per model; the weighting's |W|^2): a sweep evaluates one grid hundreds of times
    memo: dict = field(default_factory=dict, repr=False, compare=False)

    def remembered(self, key, model, compute):
        """``compute()`` once per ``key`` and model (the model is held and compared by identity)."""
        hit = self.memo.get(key)
        if hit is None or hit[0] is not model:
            hit = self.memo[key] = (model, compute())
        return hit[1]


def open_loop(model: FullScaleModel, frequency_hz: np.ndarray | None = None, stations=STATIONS,
              method: str = "batched") -> OpenLoop:
    """Solve the rod-free model for rail inputs and rod tensions. ``method``: "batched" (one
    stacked ``numpy.linalg.solve``) or "loop" (one solve per frequency; the reference for benchmarks)."""
    f = model.options.frequency_grid_hz() if frequency_hz is None else np.asarray(frequency_hz, dtype=float)
    if method not in ("batched", "loop"):
        raise ValueError(f"method must be 'batched' or 'loop', not {method!r}")
    rows = np.concatenate([model.station_rows(stations), model.rod_rows])
    # in blocks of frequencies: the same per-frequency arithmetic (bit-identical results) with
    # the (n_f, n_dof, n_dof) temporaries kept small enough to stay in cache on long grids
    Y = np.empty((len(f), len(rows), len(model.inputs) + 2), dtype=complex)
    for start in range(0, len(f), FREQUENCY_BLOCK):
        block = slice(start, start + FREQUENCY_BLOCK)
        Y[block] = _open_loop_block(model, f[block], rows, method)
    n_out, n_in = len(stations), len(model.inputs)
    return OpenLoop(f, Y[:, :n_out, :n_in], Y[:, :n_out, n_in:], Y[:, n_out:, :n_in], Y[:, n_out:, n_in:],
                    tuple(stations))


def _open_loop_block(model: FullScaleModel, f: np.ndarray, rows: np.ndarray, method: str) -> np.ndarray:
    """Output rows ``rows`` (n_out, n_dof) per rail input and per rod tension, (n_f, n_out, 8 + 2)."""
    am = model.open_loop
    g = model.rod_force_rows
    rhs = np.concatenate([am.input_stiffness(f), np.broadcast_to(-g.T[None], (len(f),) + g.T.shape)], axis=2)
    Z = am.dynamic_stiffness(f)
    if np.any(model.hysteretic):
        Z = Z + 1j * model.hysteretic[None]
    if method == "batched":
        X = np.linalg.solve(Z, rhs)
    else:
        X = np.empty(rhs.shape, dtype=complex)
        for i in range(len(f)):
            X[i] = np.linalg.solve(Z[i], rhs[i])
    return np.einsum("od,fdk->fok", rows, X)


def close_rods(ol: OpenLoop, e: np.ndarray, k_rod: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop displacement per unit excitation ``e`` (n_f, 8): stations (n_f, n_out), rods (n_f, 2)."""
    K = np.asarray(k_rod, dtype=float)
    d_u = np.einsum("fik,fk->fi", ol.rod_u, e)
    system = np.eye(2)[None] - ol.rod_r * K[None, None, :]
    delta = np.linalg.solve(system, d_u[..., None])[..., 0]
    y = np.einsum("fok,fk->fo", ol.out_u, e) + np.einsum("fok,fk->fo", ol.out_r, K[None] * delta)
    return y, delta


@dataclass
class Excitation:
    """Speed-dependent excitation on the open loop's grid: input vectors and one-sided PSDs (m^2/Hz)."""

    speed_kmh: float
    e_vertical: np.ndarray
    e_cross: np.ndarray
    psd_vertical: np.ndarray
    psd_cross: np.ndarray | None


def excitation(model: FullScaleModel, frequency_hz: np.ndarray, speed_kmh: float) -> Excitation:
    o = model.options
    v = speed_kmh / 3.6
    e_v, e_c = model.input_combinations(frequency_hz, v)
    s_v = vertical_temporal_psd(frequency_hz, v, o.track_class, o.fra_k)
    s_c = temporal_psd(cross_level_psd, frequency_hz, v, track_class=o.track_class, k=o.fra_k) if o.cross_level else None
    return Excitation(speed_kmh, e_v, e_c, s_v, s_c)


@dataclass
class Evaluation:
    """One converged (rod law, speed) evaluation."""

    speed_kmh: float
    law: dict
    stations: tuple[str, ...]
    frequency_hz: np.ndarray
    accel_psd: np.ndarray  # (n_f, n_out) m^2/s^4/Hz
    a_w: dict[str, float]
    k_eq_n_per_m: list[float]
    sigma_delta_m: list[float]
    iterations: int
    converged: bool
    rod_out_of_range: list[bool] = field(default_factory=list)
    history: list[list[float]] = field(default_factory=list)
    rod_deflection_psd: np.ndarray | None = None  # (n_f, 2) m^2/Hz, dynamic part about the mean

    def rod_force_psd(self) -> np.ndarray:
        """EL prediction of the dynamic rod-force PSD, ``k_eq^2 G_delta`` (N^2/Hz), shape (n_f, 2)."""
        return self.rod_deflection_psd * np.asarray(self.k_eq_n_per_m)[None, :] ** 2

    def summary(self) -> dict:
        return {"speed_kmh": self.speed_kmh, "rod_law": self.law, "a_w_m_per_s2": self.a_w,
                "rods": {s: {"k_eq_n_per_m": k, "sigma_delta_m": sd, "out_of_range": oor}
                         for s, k, sd, oor in zip(("front", "rear"), self.k_eq_n_per_m, self.sigma_delta_m,
                                                  self.rod_out_of_range)},
                "iterations": self.iterations, "converged": self.converged}


def _response(ol: OpenLoop, ex: Excitation, k: np.ndarray):
    y_v, d_v = close_rods(ol, ex.e_vertical, k)
    disp_psd = np.abs(y_v) ** 2 * ex.psd_vertical[:, None]
    rod_psd = np.abs(d_v) ** 2 * ex.psd_vertical[:, None]
    if ex.psd_cross is not None:
        y_c, d_c = close_rods(ol, ex.e_cross, k)
        disp_psd = disp_psd + np.abs(y_c) ** 2 * ex.psd_cross[:, None]
        rod_psd = rod_psd + np.abs(d_c) ** 2 * ex.psd_cross[:, None]
    w4 = (2 * np.pi * ol.frequency_hz) ** 4
    sigma = np.sqrt(np.trapezoid(rod_psd, ol.frequency_hz, axis=0))
    return disp_psd * w4[:, None], sigma, rod_psd


def evaluate(ol: OpenLoop, model: FullScaleModel, speed_kmh: float, law: RodLaw, tol: float = 1e-4,
             max_iterations: int = 200) -> Evaluation:
    """Converged response at ``speed_kmh`` with the rod law ``law`` on both rods."""
    ex = ol.remembered(("excitation", float(speed_kmh)), model, lambda: excitation(model, ol.frequency_hz, speed_kmh))
    if not law.nonlinear:
        k = np.array([law.stiffness, law.stiffness])
        psd, sigma, rod_psd = _response(ol, ex, k)
        iterations, converged, history = 1, True, [k.tolist()]
    else:
        k = np.full(2, law.k_eq(1e-3))
        relax = np.ones(2)
        last_step = np.zeros(2)
        converged, history = False, [k.tolist()]
        for iterations in range(1, max_iterations + 1):
            psd, sigma, rod_psd = _response(ol, ex, k)
            target = np.array([law.k_eq(s) for s in sigma])
            step = target - k
            if np.all(np.abs(step) <= tol * np.abs(k)):
                converged = True
                break
            relax = np.where(step * last_step < 0, relax * 0.5, np.minimum(relax * 1.2, 1.0))
            k = k + relax * step
            last_step = step
            history.append(k.tolist())
    o = model.options
    power = ol.remembered(("weighting", o.weighting_variant), None,
                          lambda: weighting_power(ol.frequency_hz, "b", o.weighting_variant))
    a_w = {s: weighted_rms_from_psd(ol.frequency_hz, psd[:, i], "b", o.weighting_variant, power)
           for i, s in enumerate(ol.stations)}
    return Evaluation(speed_kmh, law.describe(), ol.stations, ol.frequency_hz, psd, a_w, k.tolist(),
                      sigma.tolist(), iterations, converged,
                      [law.out_of_range(s) if law.preload_n else bool(law.nonlinear and s > SIGMA_LIMIT_M)
                       for s in sigma], history, rod_psd)


def rod_law(options: FullScaleOptions, value: float) -> RodLaw:
    """The rod law for a design-variable ``value``: linear k_t (N/m) or a scale on the Table 1 curve."""
    f = options.rod_stiffness_factor
    if options.design_variable == "linear_kt":
        return RodLaw("linear", stiffness=float(value) * f)
    return RodLaw("nonlinear", reading=options.rod_reading, scale=float(value) * f, preload_n=options.rod_preload_n)


def nonlinear_law(options: FullScaleOptions, scale: float = 1.0) -> RodLaw:
    """The Table 1 law of ``options`` (reading, stiffness factor, preload) times ``scale``."""
    return RodLaw("nonlinear", reading=options.rod_reading, scale=scale * options.rod_stiffness_factor,
                  preload_n=options.rod_preload_n)


def comfort_point(k_t_n_per_m: float, speed_kmh: float, options: FullScaleOptions = FullScaleOptions(),
                  station: str = "centre", law: RodLaw | None = None, method: str = "batched") -> float:
    """a_w (m/s^2) at one (k_t, speed) from scratch: open-loop solve over the whole grid
    (``method`` "batched" or "loop") plus the equivalent-linearisation iteration. Benchmark entry.

    ``law`` overrides the linear rod of stiffness ``k_t_n_per_m`` (e.g. the nonlinear Table 1 law).
    """
    model = cached_model(options)
    ol = open_loop(model, stations=(station,), method=method)
    law = law if law is not None else RodLaw("linear", stiffness=k_t_n_per_m)
    return evaluate(ol, model, speed_kmh, law).a_w[station]
