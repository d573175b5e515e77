"""analysis.identify with a hardening rod: the bush law against the simulated rig's own copy, and
the fit of the small-amplitude rod stiffness and the bush's hardening scale on noise-free data of
a nonlinear 12-DOF model.

The data are the periodic steady state of the 12-DOF scale model with the rod force
``k_t d + s h(d)`` on both rods, driven by two independent periodic random forces (1-30 Hz),
solved by harmonic balance: the linear part exactly in continuous time by the model's dynamic
stiffness (``numpy.linalg.solve`` per FFT bin, rods loaded by a force pair along their link
vectors), the rod deflections by fixed-point iteration to 1e-10. The solution is checked in the
time domain: scipy's ``solve_ivp`` integrates the nonlinear equations of motion from the
harmonic-balance state and must follow it. Nothing of the fit (distortion inputs, the bush's
linear part, Welch kernel) is used to make the data.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from analysis.identify import fit as F
from analysis.identify import parameters as P
from analysis.identify.estimate import identify
from analysis.identify.rod_law import BushRodLaw, DeflectionMoments, hardening_force
from analysis.identify.spectra import segment_spectra
from analysis.scale_model import ScaleModelOptions
from analysis.traction_rod import equivalent_stiffness
from sim_backend.independent_twin import rod_hardening_force

PHI = 24.5
OPTIONS = ScaleModelOptions(n_bending_modes=3)
K_T, S_BUSH = 450.0, 0.3
OUTS = ["carbody_centre_z", "bogie_front_x", "bogie_front_z", "rod_front_deflection", "rod_rear_deflection"]
FS_HZ, DURATION_S, FORCE_RMS_N = 800.0, 120.0, 0.7


def test_bush_law_is_table_1_above_its_linear_term_at_model_scale():
    """The fit's ``h`` equals the simulated rig's (written apart, in sim_backend) inside and beyond
    the fit's range, and the Gaussian equivalent of the full-scale law is ``E[h(d) d] / E[d^2]``."""
    d = np.linspace(-0.4e-3, 0.4e-3, 2001)  # beyond 4.5 mm / 24.5 = 0.184 mm: the tangent continuation
    assert np.max(np.abs(hardening_force(d, PHI) - rod_hardening_force(d))) <= 1e-12 * np.max(np.abs(rod_hardening_force(d)))
    rng = np.random.default_rng(2)
    sigma = 0.5e-3  # full scale
    D = sigma * rng.standard_normal(2_000_000)
    m = DeflectionMoments.of(D / PHI, PHI)
    law = BushRodLaw(stiffness=5.77e6, hardening_scale=1.0)
    # Stein: E[h(d) d] / E[d^2] = E[h'(d)] for Gaussian d; model-scale h is full-scale / phi^4, d / phi: x phi^3
    assert m.hardening_per_scale_n_per_m * PHI**3 == pytest.approx(law.k_eq(sigma) - 5.77e6, rel=0.01)
    assert law.k_eq(sigma) - 5.77e6 == pytest.approx(equivalent_stiffness(sigma) - 2.77e4)


def _truth() -> dict:
    return {**P.nominal_values(OPTIONS), "traction_rod_k_n_per_m": K_T, "bending_1_damping": 0.03,
            "bending_2_damping": 0.03}


@pytest.fixture(scope="module")
def nonlinear_session():
    """Signals (n, 5 outputs + 2 forces) of the nonlinear model and its rod deflections (n, 2)."""
    truth = _truth()
    model = P.build(truth, True, OPTIONS)
    am = model.model
    rods = np.array([am.element(f"traction rod {s}").a for s in "fr"])
    n = int(FS_HZ * DURATION_S)
    f = np.fft.rfftfreq(n, 1 / FS_HZ)
    rng = np.random.default_rng(5)
    band = (f >= 1.0) & (f <= 30.0)
    Fw = np.zeros((f.size, 2), complex)
    Fw[band] = rng.standard_normal((band.sum(), 2)) + 1j * rng.standard_normal((band.sum(), 2))
    Fw *= FORCE_RMS_N / np.sqrt(np.mean(np.fft.irfft(Fw, n, axis=0) ** 2, axis=0))
    R = am.receptance(f, np.column_stack([am.Bf, -rods.T]))  # DOFs per shaker force, per bush force (shortening)
    G = np.einsum("rd,fdk->frk", rods, R)
    d_forced = np.einsum("frk,fk->fr", G[:, :, :2], Fw)
    Gb = S_BUSH * G[:, :, 2:]
    d = np.fft.irfft(d_forced, n, axis=0)
    for _ in range(80):  # d = G_F F + s G_b h(d), iterated about its statistical linearisation
        c = np.mean(hardening_force(d, PHI) * d, axis=0) / np.mean(d * d, axis=0)
        rw = np.fft.rfft(hardening_force(d, PHI) - c * d, axis=0)
        closed = np.eye(2)[None] - Gb * c[None, None, :]
        new = np.fft.irfft(np.linalg.solve(closed, (d_forced + np.einsum("frk,fk->fr", Gb, rw))[..., None])[..., 0],
                           n, axis=0)
        change = np.max(np.abs(new - d)) / np.max(np.abs(d))
        d = new
        if change < 1e-10:
            break
    assert change < 1e-10
    Xw = np.einsum("fdk,fk->fd", R, np.concatenate([Fw, S_BUSH * np.fft.rfft(hardening_force(d, PHI), axis=0)], axis=1))
    x = np.fft.irfft(Xw, n, axis=0)
    v = np.fft.irfft(2j * np.pi * f[:, None] * Xw, n, axis=0)
    rows = np.array([model.outputs[o].row for o in OUTS])
    acc = np.array([model.outputs[o].quantity == "acceleration" for o in OUTS])
    Yw = np.einsum("od,fd->fo", rows, Xw)
    Yw[:, acc] *= -(2 * np.pi * f[:, None]) ** 2
    forces = np.fft.irfft(Fw, n, axis=0)
    return {"y": np.fft.irfft(Yw, n, axis=0), "forces": forces, "d": d, "x": x, "v": v, "am": am, "rods": rods,
            "Fw": Fw, "n": n}


def test_harmonic_balance_solves_the_nonlinear_equations_of_motion(nonlinear_session):
    """solve_ivp on M x'' + C x' + K x = B F(t) - a s h(a.x) from the harmonic-balance state at
    t0 follows the harmonic-balance solution (the force evaluated exactly from its Fourier series)."""
    ses = nonlinear_session
    am, rods, Fw, n = ses["am"], ses["rods"], ses["Fw"], ses["n"]
    nd = am.M.shape[0]
    Minv = np.linalg.inv(am.M)
    k = np.nonzero(np.abs(Fw).sum(axis=1))[0]
    freqs = np.fft.rfftfreq(n, 1 / FS_HZ)[k]
    coef = 2 * Fw[k] / n  # irfft: x(t) = sum_k Re(2 X_k / n e^{i w_k t}) for 0 < k < n / 2

    def force(t):
        return (coef * np.exp(2j * np.pi * freqs * t)[:, None]).sum(axis=0).real

    def rhs(t, z, s):
        x, v = z[:nd], z[nd:]
        f = am.Bf @ force(t) - am.C @ v - am.K @ x - rods.T @ (s * hardening_force(rods @ x, PHI))
        return np.concatenate([v, Minv @ f])

    i0, m = 24_000, 240  # 0.3 s from t = 30 s
    t = np.arange(i0, i0 + m) / FS_HZ
    assert np.allclose([force(ti) for ti in t[:5]], ses["forces"][i0:i0 + 5], rtol=1e-9, atol=1e-12)
    hb = ses["d"][i0:i0 + m]
    err = {}
    for s in (S_BUSH, 0.0):  # the bush, and (to show it matters here) without it
        sol = solve_ivp(rhs, (t[0], t[-1]), np.concatenate([ses["x"][i0], ses["v"][i0]]), t_eval=t, args=(s,),
                        method="DOP853", rtol=1e-10, atol=1e-14)
        err[s] = np.max(np.abs(sol.y[:nd].T @ rods.T - hb)) / np.max(np.abs(hb))
    assert err[S_BUSH] < 1e-5 and err[0.0] > 1e-2, err


def _data(ses, with_probes: bool) -> F.FrfData:
    d = ses["d"]
    moments = tuple(DeflectionMoments.of(d[:, i], PHI) for i in range(2))
    c = np.array([m.hardening_per_scale_n_per_m for m in moments])
    cols = [ses["y"], ses["forces"]] + ([hardening_force(d, PHI) - c * d] if with_probes else [])
    nper = int(4.096 * FS_HZ)
    f, X = segment_spectra(np.column_stack(cols), FS_HZ, nper, (2.0, 25.0))
    return F.FrfData("nonlinear", f, X, OUTS, True, nper, (0, 1, 2, 3) if with_probes else (0, 1), OPTIONS, 0.0,
                     OPTIONS, rod_inputs=with_probes, rod_moments=moments if with_probes else (),
                     rod_note="" if with_probes else "no rod-deflection channels")


def test_fit_recovers_the_small_amplitude_stiffness_and_the_hardening(nonlinear_session):
    ses = nonlinear_session
    d = ses["d"]
    moments = [DeflectionMoments.of(d[:, i], PHI) for i in range(2)]
    k_eq_true = K_T + S_BUSH * sum(m.e_hd for m in moments) / sum(m.e_dd for m in moments)
    assert 1.15 < k_eq_true / K_T < 1.3 and 0.05e-3 < d.std() < 0.08e-3  # a strong bush, inside Table 1's range
    names = ("traction_rod_k_n_per_m", "rod_bush_hardening")
    est = identify([_data(ses, True)], names, ("above",), n_bootstrap=0)["json"]["estimates"]
    rod, bush, k_eq = est["traction_rod_k_n_per_m"], est["rod_bush_hardening"], est["traction_rod_k_eq_n_per_m"]
    assert rod["determined"] and bush["determined"] and k_eq["determined"]
    # statistical, not exact: the bush's distortion is a random signal estimated from 57 Welch segments
    assert rod["value"] == pytest.approx(K_T, rel=0.03)
    assert bush["value"] == pytest.approx(S_BUSH, rel=0.08)
    assert k_eq["value"] == pytest.approx(k_eq_true, rel=0.02)
    assert rod["meaning"].startswith("small-amplitude")
    # without the rod deflections the same data give the equivalent stiffness, named as such
    est = identify([_data(ses, False)], names, ("above",), n_bootstrap=0)["json"]["estimates"]
    assert est["traction_rod_k_n_per_m"]["value"] == pytest.approx(k_eq_true, rel=0.02)
    assert est["traction_rod_k_n_per_m"]["meaning"].startswith("equivalent linear stiffness")
    assert est["rod_bush_hardening"]["determined"] is False and est["rod_bush_hardening"]["value"] is None
    assert "traction_rod_k_eq_n_per_m" not in est


def test_probes_without_the_bush_parameter_give_the_linear_fit(nonlinear_session):
    """Rod deflections recorded but ``rod_bush_hardening`` neither fitted nor fixed: the linear fit
    (the distortion inputs dropped, not modelled with s = 0), the rod named the equivalent stiffness."""
    ses = nonlinear_session
    est = identify([_data(ses, True)], ("traction_rod_k_n_per_m",), ("above",), n_bootstrap=0)["json"]["estimates"]
    linear = identify([_data(ses, False)], ("traction_rod_k_n_per_m",), ("above",), n_bootstrap=0)["json"]["estimates"]
    rod = est["traction_rod_k_n_per_m"]
    assert rod["meaning"].startswith("equivalent") and "neither fitted nor fixed" in rod["meaning"]
    assert rod["value"] == pytest.approx(linear["traction_rod_k_n_per_m"]["value"], rel=1e-9)
    assert "traction_rod_k_eq_n_per_m" not in est
