"""Equivalent linearisation of the Table 1 rods against time-domain integration of the same system."""
import numpy as np
import pytest

from analysis.comfort import weighted_rms_from_psd
from analysis.equivalent_linearisation import comfort_point, evaluate, open_loop
from analysis.fullscale_model import FullScaleModel, FullScaleOptions
from analysis.time_domain import discretise_foh, simulate
from analysis.traction_rod import RodLaw, equivalent_stiffness


@pytest.fixture(scope="module")
def model():
    return FullScaleModel()


@pytest.fixture(scope="module")
def ol(model):
    return open_loop(model)


def test_el_converges_per_rod_to_a_self_consistent_k_eq(model, ol):
    ev = evaluate(ol, model, 300.0, RodLaw("nonlinear"))
    assert ev.converged and 2 <= ev.iterations < 50
    for k, s in zip(ev.k_eq_n_per_m, ev.sigma_delta_m):
        assert k == pytest.approx(equivalent_stiffness(s), rel=2e-4)
    assert ev.k_eq_n_per_m[0] != ev.k_eq_n_per_m[1]  # front and rear rods differ
    assert ev.rod_out_of_range == [False, False]
    # sigma_delta is the integral of the closed-loop rod PSD: check against a linear model with the final k_eq
    lin = FullScaleModel().assemble(*ev.k_eq_n_per_m)
    f = ol.frequency_hz
    X = lin.input_receptance(f)
    e_v, _ = model.input_combinations(f, 300 / 3.6)
    d = np.einsum("od,fdk,fk->fo", model.rod_rows, X, e_v)
    from signals.fra import vertical_temporal_psd
    s_ref = np.sqrt(np.trapezoid(np.abs(d) ** 2 * vertical_temporal_psd(f, 300 / 3.6, 6)[:, None], f, axis=0))
    np.testing.assert_allclose(ev.sigma_delta_m, s_ref, rtol=1e-6)


def test_reading_b_is_stiffer(model, ol):
    a = evaluate(ol, model, 300.0, RodLaw("nonlinear", reading="A"))
    b = evaluate(ol, model, 300.0, RodLaw("nonlinear", reading="B"))
    assert b.k_eq_n_per_m[0] > a.k_eq_n_per_m[0] and b.sigma_delta_m[0] < a.sigma_delta_m[0]


def test_soft_curve_leaves_the_fit_and_is_flagged():
    # without yaw dampers a soft rod puts the carbody's longitudinal mode into the track band
    m = FullScaleModel(FullScaleOptions(yaw_damper="none"))
    ev = evaluate(open_loop(m), m, 300.0, RodLaw("nonlinear", scale=0.05))
    assert all(ev.rod_out_of_range) and min(ev.sigma_delta_m) > 1.5e-3


def test_foh_discretisation_is_exact_for_a_ramp():
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    B = np.array([[0.0], [1.0]])
    Phi, G1, G2 = discretise_foh(A, B, 0.01)
    from scipy.signal import lsim
    t = np.linspace(0, 1, 101)
    u = 3 * t
    _, _, x = lsim((A, B, np.eye(2), np.zeros((2, 1))), u, t)
    s = np.zeros(2)
    for n in range(100):
        s = Phi @ s + G1[:, 0] * u[n] + G2[:, 0] * (u[n + 1] - u[n])
    np.testing.assert_allclose(s, x[-1], rtol=1e-6, atol=1e-10)


def test_time_domain_linear_rod_matches_frequency_domain(model, ol):
    law = RodLaw("linear", stiffness=5.77e6)
    td = simulate(model, law, 300.0, duration_s=8.192, warmup_s=4.0, seed=2)
    ev = evaluate(ol, model, 300.0, law)
    for s in ("centre", "front_bogie"):
        assert td.a_w()[s] == pytest.approx(ev.a_w[s], rel=0.02)


def test_time_domain_nonlinear_a_w_within_5_percent_of_el(model, ol):
    law = RodLaw("nonlinear")
    # 16.4 s periodic multisine: the record's mean square has no amplitude randomness, its
    # discretisation (0.06 Hz lines) costs < 0.5 %; what remains is the Gaussian-closure error
    td = simulate(model, law, 300.0, duration_s=16.384, warmup_s=5.0, seed=7)
    ev = evaluate(ol, model, 300.0, law)
    for s in ("centre", "front_bogie"):
        assert td.a_w()[s] == pytest.approx(ev.a_w[s], rel=0.05)
    np.testing.assert_allclose(td.sigma_delta(), ev.sigma_delta_m, rtol=0.10)
    assert td.excursions == 0
    n_mvz = td.n_mvz()["centre"]
    assert 6 * 0.9 * ev.a_w["centre"] < n_mvz < 6 * 1.3 * ev.a_w["centre"]
    # the linear reference stiffness is a numerical device: the result must not depend on it
    td2 = simulate(model, law, 300.0, duration_s=16.384, warmup_s=5.0, seed=7, k_ref=(3e6, 3e6))
    assert td2.a_w()["centre"] == pytest.approx(td.a_w()["centre"], rel=1e-3)


def test_comfort_point_batched_equals_loop_and_psd_integral():
    a = comfort_point(5.77e6, 300.0)
    b = comfort_point(5.77e6, 300.0, method="loop")
    assert a == pytest.approx(b, rel=1e-10)
    m = FullScaleModel(FullScaleOptions(df_hz=0.01))
    ev = evaluate(open_loop(m), m, 300.0, RodLaw("linear", stiffness=5.77e6))
    assert weighted_rms_from_psd(ev.frequency_hz, ev.accel_psd[:, 0]) == pytest.approx(a, rel=1e-3)
