"""The faster paths of the reproduction give the same bits as the plain expressions they replace:
the rod force on Python floats (the time integration's step), the dynamic and input stiffness
written part by part, the open loop solved in blocks of frequencies, and evaluate's remembered
excitation and weighting. Compared as raw 64-bit patterns, so even the sign of a zero counts."""
from __future__ import annotations

import numpy as np
import pytest

import analysis.equivalent_linearisation as el
from analysis.elements import AssembledModel
from analysis.fullscale_model import FullScaleModel, FullScaleOptions
from analysis.traction_rod import OPERATING_POINTS, RodLaw


def _bits(a) -> np.ndarray:
    a = np.ascontiguousarray(np.asarray(a, dtype=float) if not np.iscomplexobj(a) else np.asarray(a))
    return a.view(np.uint64)


def _same(a, b) -> bool:
    return np.array_equal(_bits(a), _bits(b))


@pytest.mark.parametrize("law", [RodLaw("linear", stiffness=5.77e6), RodLaw("nonlinear"),
                                 RodLaw("nonlinear", reading="B", scale=3.96),
                                 RodLaw("nonlinear", preload_n=OPERATING_POINTS["braking"])],
                         ids=["linear", "table1", "reading_B_scaled", "braking_preload"])
def test_pair_force_is_the_array_force_bit_for_bit(law):
    rng = np.random.default_rng(7)
    d = np.concatenate([rng.normal(0, 1.5e-3, 600), rng.uniform(-9e-3, 9e-3, 600),
                        [0.0, -0.0, 4.5e-3, -4.5e-3, 4.5e-3 + 1e-12]])
    if law.preload_n:  # about the preload: the total deflection must stay inside the fit's +-4.5 mm mostly
        d = d / 3
    pair = law.pair_force()
    # pairs as the step loop sees them: both inside, one beyond the fit's range, both beyond
    pairs = np.stack([d, np.roll(d, 1)], axis=1)
    expected = np.array([law.force(p) for p in pairs])
    got = np.array([pair(float(a), float(b)) for a, b in pairs])
    assert _same(got, expected)


def _reference_stiffness(am, f):
    w = 2 * np.pi * np.asarray(f, dtype=float)[:, None, None]
    return am.K[None] - w**2 * am.M[None] + 1j * w * am.C[None], am.Ku[None] + 1j * w * am.Cu[None]


def test_dynamic_and_input_stiffness_equal_the_complex_expressions_signed_zeros_included():
    rng = np.random.default_rng(1)
    n = 6
    K, C, M = rng.normal(size=(n, n)), rng.normal(size=(n, n)), np.diag(rng.uniform(1, 2, n))
    K[0, 1], K[2, 3], C[0, 1], C[1, 2], C[2, 3], C[3, 3] = -0.0, 0.0, 0.0, -0.0, -1.0, 0.0
    Ku, Cu = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    Ku[0, 0], Ku[1, 1], Cu[0, 0], Cu[1, 1], Cu[2, 2] = -0.0, -0.0, -1.0, 0.0, -0.0
    synthetic = AssembledModel([str(i) for i in range(n)], ["a", "b", "c"], [], M, C, K, Ku, Cu, np.zeros((n, 0)), ())
    f = np.concatenate([[0.0], rng.uniform(0, 200, 300)])
    for am in (synthetic, FullScaleModel(FullScaleOptions()).open_loop):
        z_ref, u_ref = _reference_stiffness(am, f)
        assert _same(am.dynamic_stiffness(f), z_ref)
        assert _same(am.input_stiffness(f), u_ref)


def test_open_loop_in_blocks_equals_one_block_and_remembered_excitation_changes_nothing(monkeypatch):
    model = FullScaleModel(FullScaleOptions(primary_x_damping="hysteretic", primary_x_loss_factor=0.1))
    f = np.linspace(0.05, 40.0, 700)
    blocked = el.open_loop(model, f)
    monkeypatch.setattr(el, "FREQUENCY_BLOCK", 10**6)
    whole = el.open_loop(model, f)
    for part in ("out_u", "out_r", "rod_u", "rod_r"):
        assert _same(getattr(blocked, part), getattr(whole, part))
    law = RodLaw("nonlinear")
    assert not blocked.memo
    first = el.evaluate(blocked, model, 300.0, law)  # fills the memo
    assert set(blocked.memo) == {("excitation", 300.0), ("weighting", "iso2631")}
    again = el.evaluate(blocked, model, 300.0, law)  # uses it
    fresh = el.evaluate(whole, model, 300.0, law)  # another open loop: computed anew
    for ev in (again, fresh):
        assert _same(ev.accel_psd, first.accel_psd) and ev.a_w == first.a_w and ev.k_eq_n_per_m == first.k_eq_n_per_m
    # a different model on the same open loop is not served the first model's excitation
    other = FullScaleModel(FullScaleOptions(fra_k=1.0))
    assert el.evaluate(blocked, other, 300.0, law).a_w["centre"] != first.a_w["centre"]
