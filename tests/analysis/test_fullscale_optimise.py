"""Sweep, differential evolution and the headline numbers; the baseline against the paper."""
import numpy as np
import pytest

from analysis.fullscale_model import FullScaleOptions
from analysis.optimise import Study, headline, optimise, sweep, value_grid


@pytest.fixture(scope="module")
def study():
    return Study.build()


def test_baseline_within_15_percent_of_paper(study):
    a = study.a_w(5.77e6, 300.0)["centre"]
    assert abs(a - 0.7166) / 0.7166 < 0.15


def test_de_finds_the_grid_minimum_and_headline_is_consistent():
    study = Study.build(FullScaleOptions(yaw_damper="none"), stations=("centre",))
    values = value_grid(study.options, 60)
    assert np.any(np.isclose(values, 5.77e6))
    grid = sweep(study, [300.0], values)[0, :, 0]
    de = optimise(study, 300.0, seed=3, maxiter=30, popsize=10)
    assert de["a_w_optimal"] <= grid.min() * (1 + 1e-3)
    h = headline(study, 300.0, values, grid, 0, de)
    assert h["a_w_baseline"] == pytest.approx(study.a_w(5.77e6, 300.0)["centre"], rel=1e-12)
    assert h["a_w_optimal"] <= grid.min()
    assert h["improvement_pct"] == pytest.approx(100 * (h["a_w_baseline"] - h["a_w_optimal"]) / h["a_w_baseline"])
    assert study.a_w(h["kt_optimal"], 300.0)["centre"] == pytest.approx(h["a_w_optimal"], rel=1e-9)
    # seeded: the same seed gives the same optimum
    assert optimise(study, 300.0, seed=3, maxiter=30, popsize=10)["value_optimal"] == de["value_optimal"]


def test_curve_scale_design_variable(study):
    s = Study.build(FullScaleOptions(design_variable="curve_scale"), stations=("centre",))
    assert value_grid(s.options, 10).min() == pytest.approx(0.1)
    ev = s.evaluation(1.0, 300.0)
    assert ev.law["kind"] == "nonlinear" and ev.iterations > 1
