"""Eigen-analysis: two solvers against each other and against hand-derived sub-systems."""
import numpy as np
import pytest

from analysis.eigen import damped_modes, mode_table, natural_frequencies_hz, undamped_mode_list, undamped_modes
from analysis.scale_model import ScaleModel, ScaleModelOptions

K_PRIMARY = 19.7e6 / 24.5**3  # N/m per bogie (Table 2, scaled)


def _quadratic_roots_hz(m1, m2, k11, k12, k22):
    """Natural frequencies of a 2-DOF system [m1, m2], [[k11, k12], [k12, k22]] in closed form."""
    a = m1 * m2
    b = -(k11 * m2 + k22 * m1)
    c = k11 * k22 - k12**2
    disc = np.sqrt(b * b - 4 * a * c)
    return np.sqrt(np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])) / (2 * np.pi)


def test_state_space_eig_equals_eigh_for_undamped_model():
    sm = ScaleModel(ScaleModelOptions(suspension_damping=False, mode_damping=(0.0, 0.0, 0.0)))
    f_eigh = natural_frequencies_hz(sm.model)
    f_eig = sorted(m.frequency_hz for m in damped_modes(sm.model))
    assert np.allclose(f_eig, f_eigh, rtol=1e-9)
    assert all(m.damping_ratio == pytest.approx(0.0, abs=1e-9) for m in damped_modes(sm.model))


def test_damping_ratio_of_an_exact_single_dof_subsystem():
    """Without the rod each bogie's x is a damped SDOF on its two primary longitudinal elements."""
    sm = ScaleModel(ScaleModelOptions(traction_rod=False))
    p = sm.p
    k, c = 2 * p.k_xp, 2 * p.c_xp
    xi = c / (2 * np.sqrt(k * p.m_b))
    modes = [m for m in damped_modes(sm.model) if m.dominant[0][0] in ("x_bf", "x_br")]
    assert len(modes) == 2
    for m in modes:
        assert m.frequency_hz == pytest.approx(np.sqrt(k / p.m_b) / (2 * np.pi), rel=1e-9)
        assert m.damping_ratio == pytest.approx(xi, rel=1e-9)


def test_light_damping_barely_moves_the_frequencies():
    sm = ScaleModel(ScaleModelOptions(suspension_damping=False))
    modes = damped_modes(sm.model)
    undamped = {m.dominant[0][0]: f for f, m in zip(natural_frequencies_hz(sm.model), undamped_mode_list(sm.model))}
    for m in modes:
        assert m.frequency_hz == pytest.approx(undamped[m.dominant[0][0]], rel=2e-3)
        assert m.damping_ratio < 0.02
    for m in modes:
        assert m.damped_frequency_hz == pytest.approx(m.frequency_hz * np.sqrt(1 - m.damping_ratio**2), rel=1e-9)


def test_vertical_subsystems_against_closed_form():
    """Rigid carbody, no rod: symmetric bounce and antisymmetric pitch are 2-DOF systems."""
    sm = ScaleModel(ScaleModelOptions(n_bending_modes=0, traction_rod=False, suspension_damping=False))
    p = sm.p
    ks = 2 * p.k_zs  # per bogie
    bounce = _quadratic_roots_hz(p.m_c, 2 * p.m_b, 2 * ks, -2 * ks, 2 * (ks + K_PRIMARY))
    # pitch: theta_c and the antisymmetric bogie bounce z_a (z_bf = -z_br = z_a), generalised
    # mass 2 m_b, springs at lever l_b = l_f - l_c
    lb = p.l_f - p.l_c
    pitch = _quadratic_roots_hz(p.J_cy, 2 * p.m_b, 2 * ks * lb**2, -2 * ks * lb, 2 * (ks + K_PRIMARY))
    bogie_pitch = np.sqrt(2 * (K_PRIMARY / 2) * p.l_w**2 / p.J_by) / (2 * np.pi)
    bogie_x = np.sqrt(2 * p.k_xp / p.m_b) / (2 * np.pi)
    expected = np.sort(np.r_[0.0, bounce, pitch, bogie_pitch, bogie_pitch, bogie_x, bogie_x])
    assert np.allclose(natural_frequencies_hz(sm.model), expected, rtol=1e-9, atol=1e-9)


def test_removing_the_rod_leaves_one_rigid_longitudinal_mode():
    with_rod = ScaleModel()
    assert natural_frequencies_hz(with_rod.model)[0] > 1.0
    assert not [m for m in damped_modes(with_rod.model) if m.kind == "rigid"]
    sm = ScaleModel(ScaleModelOptions(traction_rod=False))
    f, phi = undamped_modes(sm.model)
    assert np.sum(f == 0) == 1
    assert f[1] > 1.0
    rigid = phi[:, 0] / np.abs(phi[:, 0]).max()
    assert abs(rigid[sm.model.dofs.index("x_c")]) == pytest.approx(1.0)
    assert np.abs(np.delete(rigid, sm.model.dofs.index("x_c"))).max() < 1e-9
    damped_rigid = [m for m in damped_modes(sm.model) if m.kind == "rigid"]
    assert len(damped_rigid) == 1
    assert damped_rigid[0].dominant[0] == ("x_c", pytest.approx(1.0))


def test_default_model_frequencies_and_dominant_dofs():
    sm = ScaleModel()
    modes = damped_modes(sm.model)
    assert len(modes) == 12
    by_dof = {m.dominant[0][0]: m for m in modes}
    # bending modes close to the given modal frequencies (coupled through the suspension)
    assert by_dof["q1"].frequency_hz == pytest.approx(9.84, abs=0.2)
    assert by_dof["q3"].frequency_hz == pytest.approx(53.2, abs=0.2)
    # the bogies' longitudinal mode on rod + primary: sqrt((k_t + 2 k_xp) / m_b)
    rod_mode = np.sqrt((sm.k_t_n_per_m + 2 * sm.p.k_xp) / sm.p.m_b) / (2 * np.pi)
    x_modes = [m for m in modes if m.dominant[0][0] in ("x_bf", "x_br")]
    assert min(abs(m.frequency_hz - rod_mode) for m in x_modes) < 0.2
    for m in modes:
        assert sum(s for _, s in m.dominant) == pytest.approx(1.0)
        assert 0 <= m.damping_ratio < 1
    table = mode_table(modes)
    assert set(table[0]) == {"frequency_hz", "damped_frequency_hz", "damping_ratio", "kind", "dominant_dofs"}
    assert np.allclose(sm.natural_frequencies_hz(), natural_frequencies_hz(sm.model))


def test_mode_shape_is_an_eigenvector():
    sm = ScaleModel()
    K, C, M = sm.model.K, sm.model.C, sm.model.M
    for m in damped_modes(sm.model):
        lam = -m.damping_ratio * 2 * np.pi * m.frequency_hz + 2j * np.pi * m.damped_frequency_hz
        resid = (K + lam * C + lam**2 * M) @ m.shape
        assert np.linalg.norm(resid) < 1e-8 * np.linalg.norm(K) * np.linalg.norm(m.shape)
