"""Time-domain integration of the full-scale vehicle with the nonlinear traction rods.

First-order form. Massless DOFs (the internal node of the Maxwell yaw damper) carry no
inertia: their equation ``C_zm v + C_zz x_z' + K_zm x_m + K_zz x_z = G_z w`` is solved for
``x_z'`` and the state is ``s = [x_m, v_m, x_z]`` -- no artificial small mass, no stiff pole.

The linear part (with the rods at a reference stiffness ``k_ref``) is discretised exactly
for inputs that are linear between samples (first-order hold via one matrix exponential);
the rod nonlinearity enters as the residual tension ``r = f(delta) - k_ref delta`` on each rod,
evaluated implicitly at the end of every step (predictor plus one corrector; the one-step
coupling ``dr/d delta * d delta/dr`` is ~1e-3, so the iteration is a contraction).

The track is a periodic random-phase multisine with the FRA spectrum (seeded): the period is
the simulated record, so the record's mean square carries no amplitude randomness and
its statistical error is far below the 5 % validation tolerance.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from analysis.comfort import n_mv_vertical, weight_time_series
from analysis.fullscale_model import STATIONS, FullScaleModel
from analysis.traction_rod import RodLaw
from signals.fra import cross_level_psd, temporal_psd, vertical_temporal_psd


@dataclass(frozen=True)
class StateSpace:
    """``s' = A s + B w`` with ``w = [u (8 rail inputs), r (2 rod tensions)]``; acceleration of
    the rows ``out``: ``a = Ca s + Da w``; rod deflections ``delta = Cd s``."""

    A: np.ndarray
    B: np.ndarray
    Ca: np.ndarray
    Da: np.ndarray
    Cd: np.ndarray


def state_space(model: FullScaleModel, k_ref: tuple[float, float], out_rows: np.ndarray) -> StateSpace:
    am = model.assemble(*k_ref)
    if np.any(model.hysteretic):
        raise ValueError("hysteretic damping has no causal time-domain form; use primary_x_damping='viscous'")
    if np.any(am.Cu):
        raise ValueError("rate-dependent track inputs are not supported by the time integration")
    massive = np.diag(am.M) > 0
    m, z = np.flatnonzero(massive), np.flatnonzero(~massive)
    nm, nz = len(m), len(z)
    G = np.concatenate([am.Ku, -model.rod_force_rows.T], axis=1)  # generalised forces per unit w
    Minv = 1.0 / np.diag(am.M)[m]
    K, C = am.K, am.C
    n_s = 2 * nm + nz
    A = np.zeros((n_s, n_s))
    B = np.zeros((n_s, G.shape[1]))
    A[:nm, nm:2 * nm] = np.eye(nm)
    # massless rows: x_z' = Czz^-1 (G_z w - K_zm x_m - C_zm v - K_zz x_z)
    Xz = np.zeros((nz, n_s))
    Wz = np.zeros((nz, G.shape[1]))
    if nz:
        Czz_inv = np.linalg.inv(C[np.ix_(z, z)])
        Xz[:, :nm] = -Czz_inv @ K[np.ix_(z, m)]
        Xz[:, nm:2 * nm] = -Czz_inv @ C[np.ix_(z, m)]
        Xz[:, 2 * nm:] = -Czz_inv @ K[np.ix_(z, z)]
        Wz = Czz_inv @ G[z]
        A[2 * nm:] = Xz
        B[2 * nm:] = Wz
    # massive rows: v' = M^-1 (G_m w - K_mm x_m - C_mm v - K_mz x_z - C_mz x_z')
    acc = np.zeros((nm, n_s))
    acc[:, :nm] = -K[np.ix_(m, m)]
    acc[:, nm:2 * nm] = -C[np.ix_(m, m)]
    acc[:, 2 * nm:] = -K[np.ix_(m, z)]
    Cmz = C[np.ix_(m, z)]
    A[nm:2 * nm] = Minv[:, None] * (acc - Cmz @ Xz)
    B[nm:2 * nm] = Minv[:, None] * (G[m] - Cmz @ Wz)
    rows_m = out_rows[:, m]
    if np.any(out_rows[:, z]) or np.any(model.rod_rows[:, z]):
        raise ValueError("outputs and rods must not involve massless nodes")
    Cd = np.zeros((2, n_s))
    Cd[:, :nm] = model.rod_rows[:, m]
    return StateSpace(A, B, rows_m @ A[nm:2 * nm], rows_m @ B[nm:2 * nm], Cd)


def discretise_foh(A: np.ndarray, B: np.ndarray, dt_s: float):
    """Exact step for inputs linear over the step: ``s1 = Phi s0 + G1 w0 + G2 (w1 - w0)``."""
    n, k = B.shape
    Mx = np.zeros((n + 2 * k, n + 2 * k))
    Mx[:n, :n] = A * dt_s
    Mx[:n, n:n + k] = B * dt_s
    Mx[n:n + k, n + k:] = np.eye(k)
    E = expm(Mx)
    return E[:n, :n], E[:n, n:n + k], E[:n, n + k:]


def multisine_track(model: FullScaleModel, speed_kmh: float, n_samples: int, sample_rate_hz: float,
                    seed: int) -> np.ndarray:
    """Periodic rail inputs (n_samples, 8) in m: random-phase FRA multisine, exact delays per wheelset."""
    o = model.options
    v = speed_kmh / 3.6
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n_samples, 1.0 / sample_rate_hz)
    df = f[1]

    def spectrum(psd):
        amp = np.sqrt(2 * psd * df)
        amp[0] = 0.0
        if n_samples % 2 == 0:
            amp[-1] = 0.0
        return amp * np.exp(2j * np.pi * rng.random(len(f))) * n_samples / 2

    z_spec = spectrum(vertical_temporal_psd(f, v, o.track_class, o.fra_k))
    c_spec = spectrum(temporal_psd(cross_level_psd, f, v, track_class=o.track_class, k=o.fra_k)) \
        if o.cross_level else np.zeros_like(z_spec)
    u = np.empty((n_samples, 8))
    for j, tau in enumerate(model.delays_s(v)):
        shift = np.exp(-2j * np.pi * f * tau)
        zt = np.fft.irfft(z_spec * shift, n=n_samples)
        ct = np.fft.irfft(c_spec * shift, n=n_samples)
        u[:, 2 * j], u[:, 2 * j + 1] = zt + ct / 2, zt - ct / 2
    return u


@dataclass
class TimeResult:
    sample_rate_hz: float
    acceleration: np.ndarray  # (n_samples, n_station) m/s^2, the last full period
    rod_deflection: np.ndarray  # (n_samples, 2) m
    stations: tuple[str, ...]
    excursions: int  # samples with |delta| beyond the fit's range
    rod_force: np.ndarray | None = None  # (n_samples, 2) N, dynamic rod force about the preload

    def a_w(self, variant: str = "iso2631") -> dict[str, float]:
        weighted = weight_time_series(self.acceleration, self.sample_rate_hz, "b", variant)
        return {s: float(np.sqrt(np.mean(weighted[:, i] ** 2))) for i, s in enumerate(self.stations)}

    def n_mvz(self, variant: str = "iso2631") -> dict[str, float]:
        return {s: n_mv_vertical(self.acceleration[:, i], self.sample_rate_hz, variant)["N_MVz"]
                for i, s in enumerate(self.stations)}

    def sigma_delta(self) -> list[float]:
        return np.sqrt(np.mean(self.rod_deflection**2, axis=0)).tolist()


def simulate(model: FullScaleModel, law: RodLaw, speed_kmh: float, duration_s: float = 32.768,
             sample_rate_hz: float = 1000.0, warmup_s: float = 10.0, seed: int = 0,
             k_ref: tuple[float, float] | None = None, stations=STATIONS) -> TimeResult:
    """Integrate the nonlinear vehicle over ``warmup_s`` + one period of ``duration_s`` (s).

    ``k_ref``: rod stiffness kept in the linear part (default: the law's k_eq at 0.3 mm);
    the result must not depend on it beyond discretisation error.
    """
    n = int(round(duration_s * sample_rate_hz))
    n_warm = int(round(warmup_s * sample_rate_hz))
    dt = 1.0 / sample_rate_hz
    if k_ref is None:
        k0 = law.k_eq(3e-4)
        k_ref = (k0, k0)
    kr = np.asarray(k_ref, dtype=float)
    out_rows = model.station_rows(stations)
    ss = state_space(model, tuple(kr), out_rows)
    Phi, G1, G2 = discretise_foh(ss.A, ss.B, dt)
    u_period = multisine_track(model, speed_kmh, n, sample_rate_hz, seed)
    idx = np.arange(-n_warm, n + 1) % n
    u = u_period[idx]  # (n_warm + n + 1, 8)
    base = u[:-1] @ (G1[:, :8] - G2[:, :8]).T + u[1:] @ G2[:, :8].T  # (n_steps, n_s)
    G1r, G2r = G1[:, 8:] - G2[:, 8:], G2[:, 8:]
    Cd = ss.Cd

    pair_force = law.pair_force()  # on Python floats: bit-identical to law.force, far cheaper per step
    k0, k1 = float(kr[0]), float(kr[1])

    def residual(delta):  # f(delta) - k_ref delta on the two rods, (2,) -> (2,)
        d0, d1 = delta.tolist()
        f0, f1 = pair_force(d0, d1)
        return np.array((f0 - k0 * d0, f1 - k1 * d1))

    n_steps = len(base)
    states = np.zeros((n_steps + 1, ss.A.shape[0]))
    r_hist = np.zeros((n_steps + 1, 2))
    s = states[0]
    r = np.zeros(2)
    for i in range(n_steps):
        pred = Phi @ s + base[i] + G1r @ r
        s_new = pred + G2r @ r
        r_new = residual(Cd @ s_new)
        s_new = pred + G2r @ r_new
        r_new = residual(Cd @ s_new)
        s, r = s_new, r_new
        states[i + 1] = s
        r_hist[i + 1] = r
    keep = slice(n_warm, n_warm + n)
    w = np.concatenate([u[keep], r_hist[keep]], axis=1)
    acc = states[keep] @ ss.Ca.T + w @ ss.Da.T
    delta = states[keep] @ Cd.T
    excursions = int(np.sum(np.abs(law.mean_deflection_m + delta) > 4.5e-3)) if law.nonlinear else 0
    return TimeResult(sample_rate_hz, acc, delta, tuple(stations), excursions, law.force(delta))


def gaussian_record(model: FullScaleModel, k_rod: tuple[float, float], speed_kmh: float, duration_s: float = 300.0,
                    sample_rate_hz: float = 100.0, f_max_hz: float = 40.0, seed: int = 0,
                    station: str = "centre") -> np.ndarray:
    """Floor acceleration (n_samples,) m/s^2 of the linear(ised) vehicle with rods ``k_rod`` (N/m),
    synthesised exactly in the frequency domain: random-phase FRA profile on the record's FFT
    grid (up to ``f_max_hz``) times the closed-loop response at every line, inverse FFT.
    The Gaussian record the equivalent linearisation stands for; used for N_MVz over 5 minutes.
    """
    from analysis.equivalent_linearisation import close_rods, open_loop

    n = int(round(duration_s * sample_rate_hz))
    f = np.fft.rfftfreq(n, 1.0 / sample_rate_hz)
    keep = (f > 0) & (f <= f_max_hz)
    ol = open_loop(model, f[keep], stations=(station,))
    v = speed_kmh / 3.6
    e_v, _ = model.input_combinations(f[keep], v)
    y, _ = close_rods(ol, e_v, np.asarray(k_rod, dtype=float))
    rng = np.random.default_rng(seed)
    amp = np.sqrt(2 * vertical_temporal_psd(f[keep], v, model.options.track_class, model.options.fra_k) * f[1])
    spectrum = np.zeros(len(f), dtype=complex)
    spectrum[keep] = -(2 * np.pi * f[keep]) ** 2 * y[:, 0] * amp * np.exp(2j * np.pi * rng.random(int(keep.sum())))
    return np.fft.irfft(spectrum * n / 2, n=n)
