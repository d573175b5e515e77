"""The faithful twin: limits that reduce it to the overlay model, electrodynamics, modes, backend use."""
import numpy as np
import pytest

from analysis.eigen import damped_modes
from analysis.scale_model import ScaleModel, ScaleModelOptions
from drivers.interfaces import BackendSpec, ChannelSpec
from sim_backend.backend import create, model_state_space
from sim_backend.twin_model import TwinParameters, frequency_response, twin_state_space

LOCS = ["carbody_centre_z", "carbody_front_z", "bogie_front_x", "bogie_front_z", "rod_front_deflection"]
GAIN, BL = 0.1, 13.0
IDEAL = dict(n_bending_modes=3, armature_mass_kg=1e-6, flexure_stiffness_n_per_m=1e-6,
             flexure_damping_n_s_per_m=1e-9, stinger_stiffness_n_per_m=1e6, stinger_damping_n_s_per_m=1e-9,
             current_loop_bandwidth_hz=1e6, current_loop_integral_hz=1e5)


def _db(a, b):
    return 20 * np.log10(np.abs(a) / np.abs(b))


def test_ideal_limit_equals_overlay_model():
    """No armature, no flexure, rigid stinger, perfect current loop: the twin is the 12-DOF model."""
    f = np.linspace(0.5, 100, 400)
    A, B, C, D, info = twin_state_space(ScaleModelOptions(), LOCS, GAIN, BL, TwinParameters(**IDEAL))
    Ht = frequency_response(A, B, C, D, f)
    Hm = ScaleModel().frf(f, LOCS) * GAIN * BL
    assert np.max(np.abs(_db(Ht, Hm))) < 0.05
    assert np.max(np.abs(np.angle(Ht / Hm))) < 0.01


def test_default_twin_close_below_20_hz_and_apart_above_50_hz():
    f = np.linspace(1, 100, 991)
    A, B, C, D, _ = twin_state_space(ScaleModelOptions(), LOCS[:4], GAIN, BL)
    Ht = frequency_response(A, B, C, D, f)[:, :, 0]
    Hm = ScaleModel().frf(f, LOCS[:4])[:, :, 0] * GAIN * BL
    db = np.abs(_db(Ht, Hm))
    low, high = (f >= 3) & (f <= 20), f >= 50
    assert np.all(db[low].mean(axis=0) < 2.0)  # about the paper's 20 % in 3-20 Hz
    above_bogie = LOCS.index("carbody_front_z")
    assert db[high, above_bogie].mean() > 3.0  # modes 4, 5, ... the overlay model lacks
    # the 4th bending mode (uniform-beam ratio: 87.9 Hz) shows above the bogie in the twin only
    band = (f > 80) & (f < 95)
    peak = f[band][np.argmax(np.abs(Ht[band, above_bogie]))]
    assert peak == pytest.approx(9.84 * (14.137165491 / 4.730040745) ** 2, abs=1.5)


def test_fifteen_bending_modes_and_stable():
    A, B, C, D, info = twin_state_space(ScaleModelOptions(), LOCS, GAIN, BL)
    veh = info["vehicle"]
    assert [d for d in veh.model.dofs if d.startswith("q")] == [f"q{n}" for n in range(1, 16)]
    assert np.max(np.linalg.eigvals(A).real) < 0
    bending = [m for m in damped_modes(veh.model) if m.dominant[0][0].startswith("q")]
    assert len(bending) == 15


def test_current_loop_dc_and_voltage_mode_back_emf():
    """Static checks: PI current loop gives i = g u at DC; in voltage mode too (blocked coil at DC)."""
    for mode in ("current", "voltage"):
        A, B, C, D, _ = twin_state_space(ScaleModelOptions(), ["shaker_front_current", "bogie_front_z"], GAIN, BL,
                                         TwinParameters(amplifier_mode=mode))
        s = np.linalg.solve(A, -B @ np.array([1.0, 0.0]))
        i_dc, z_dc = C @ s
        assert i_dc == pytest.approx(GAIN, rel=1e-9)
    # at 10 Hz the voltage-mode back-EMF damps the bogie far more than the current loop does
    f = np.array([14.8])
    peaks = {}
    for mode in ("current", "voltage"):
        A, B, C, D, _ = twin_state_space(ScaleModelOptions(), ["bogie_front_z"], GAIN, BL,
                                         TwinParameters(amplifier_mode=mode))
        peaks[mode] = np.abs(frequency_response(A, B, C, D, f))[0, 0, 0]
    assert peaks["voltage"] < 0.5 * peaks["current"]


def test_static_bogie_deflection_from_coil_force():
    """DC volt -> coil force g Bl on the armature. Without the rod nothing loads the carbody
    statically, so the secondary carries no force and the hand calculation is
    armature: F = k_f z_a + k_s (z_a - z_b); bogie: k_s (z_a - z_b) = k_p z_b."""
    tw = TwinParameters()
    A, B, C, D, info = twin_state_space(ScaleModelOptions(traction_rod=False), ["stinger_front_deflection", "shaker_front_stroke", "bogie_front_z"], GAIN, BL, tw)
    stinger, z_a, accel = C @ np.linalg.solve(A, -B @ np.array([1.0, 0.0]))
    z_b = z_a - stinger
    assert accel == pytest.approx(0.0, abs=1e-9)
    F = GAIN * BL
    k_f, k_s, k_p = tw.flexure_stiffness_n_per_m, tw.stinger_stiffness_n_per_m, 19.7e6 / 24.5**3
    expected_b = F * k_s / (k_f * (k_p + k_s) + k_p * k_s)
    assert z_b == pytest.approx(expected_b, rel=1e-9)
    assert z_a == pytest.approx(expected_b * (k_p + k_s) / k_s, rel=1e-9)


def test_parameters_validation():
    with pytest.raises(ValueError, match="unknown key 'coil_mass'"):
        TwinParameters.from_options({"coil_mass": 1.0})
    with pytest.raises(ValueError, match="armature_mass_kg"):
        TwinParameters.from_options({"armature_mass_kg": "heavy"})
    with pytest.raises(ValueError, match="amplifier_mode"):
        TwinParameters.from_options({"amplifier_mode": "magic"})
    with pytest.raises(ValueError, match="n_bending_modes"):
        TwinParameters.from_options({"n_bending_modes": 2})
    assert TwinParameters.from_options({"armature_mass_kg": 1, "n_bending_modes": 10}).armature_mass_kg == 1.0
    with pytest.raises(ValueError, match="location"):
        twin_state_space(ScaleModelOptions(), ["roof_z"], GAIN, BL)


def _spec(fidelity, rod=True):
    ai = (ChannelSpec("c", 1, 1.024, "carbody_centre_z", "m/s^2", 1.0),
          ChannelSpec("bx", 2, 1.024, "bogie_front_x", "m/s^2", 1.0),
          ChannelSpec("loop", 15, 10.24, "loopback:shaker_front", "V", 1.0))
    ao = (ChannelSpec("shaker_front", 1, 10.24), ChannelSpec("shaker_rear", 2, 10.24))
    return BackendSpec("sim", 1000.0, ao, ai, GAIN, BL, options={"fidelity": fidelity, "noise_v_rms": 0.0,
                                                                 "resolution_bits": 0},
                       model=ScaleModelOptions(traction_rod=rod))


@pytest.mark.parametrize("rod", [True, False])
def test_simulated_rig_runs_the_faithful_twin(rod):
    """The lead's backend builds its ZOH plant from this module and it responds sensibly."""
    f0 = 9.9
    t = np.arange(4000) / 1000.0
    u = np.stack([0.5 * np.sin(2 * np.pi * f0 * t), np.zeros_like(t)], axis=1)
    out = {}
    for fidelity in ("model", "faithful"):
        backend = create(_spec(fidelity, rod))
        try:
            backend.ao.start()
            backend.ai.start()
            ys = []
            for i in range(0, len(u), 500):
                backend.ao.write(u[i:i + 500])
                ys.append(backend.ai.read(500))
            out[fidelity] = np.vstack(ys)
        finally:
            backend.close()
    y_m, y_f = out["model"], out["faithful"]
    assert np.allclose(y_f[:, 2], u[:, 0])  # loopback is the command
    rms = lambda y: np.sqrt(np.mean(y[2000:] ** 2))  # noqa: E731 - steady state
    assert rms(y_f[:, 0]) == pytest.approx(rms(y_m[:, 0]), rel=0.25)
    assert not np.allclose(y_f[:, 0], y_m[:, 0], rtol=1e-3)
    if not rod:
        assert np.max(np.abs(y_f[:, 1])) == 0.0  # bogie x unreachable without the rod
