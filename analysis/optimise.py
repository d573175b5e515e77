"""Traction-rod optimisation: the speed x stiffness sweep and a seeded differential evolution.

The design variable is explicit (``FullScaleOptions.design_variable``): "linear_kt" (a linear
rod of stiffness k_t in N/m, as the paper optimises) or "curve_scale" (the Table 1 law times a
factor). The optimiser works on ``log10`` of it within ``bounds_log10``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution

from analysis.equivalent_linearisation import OpenLoop, evaluate, open_loop, rod_law
from analysis.fullscale_model import STATIONS, FullScaleModel, FullScaleOptions, cached_model

#: default search bounds of log10(design variable)
DEFAULT_BOUNDS_LOG10 = {"linear_kt": (5.0, 9.5), "curve_scale": (-1.0, 2.0)}
BASELINE_VALUE = {"linear_kt": 5.77e6, "curve_scale": 1.0}


@dataclass
class Study:
    """A model and its open loop, shared by sweeps and optimisations of one option set."""

    options: FullScaleOptions
    model: FullScaleModel
    ol: OpenLoop

    @classmethod
    def build(cls, options: FullScaleOptions = FullScaleOptions(), stations=STATIONS) -> "Study":
        model = cached_model(options)
        return cls(options, model, open_loop(model, stations=stations))

    def a_w(self, value: float, speed_kmh: float) -> dict[str, float]:
        return evaluate(self.ol, self.model, speed_kmh, rod_law(self.options, value)).a_w

    def evaluation(self, value: float, speed_kmh: float):
        return evaluate(self.ol, self.model, speed_kmh, rod_law(self.options, value))


def value_grid(options: FullScaleOptions, n: int, bounds_log10: tuple[float, float] | None = None) -> np.ndarray:
    """Log-spaced design-variable grid with the baseline value inserted (sorted), shape (n + 1,)."""
    lo, hi = bounds_log10 or DEFAULT_BOUNDS_LOG10[options.design_variable]
    grid = np.logspace(lo, hi, n)
    return np.unique(np.append(grid, BASELINE_VALUE[options.design_variable]))


def sweep(study: Study, speeds_kmh, values, progress=None) -> np.ndarray:
    """a_w (m/s^2) over speeds x values x stations, shape (n_speed, n_value, n_station)."""
    speeds, values = list(speeds_kmh), list(values)
    out = np.empty((len(speeds), len(values), len(study.ol.stations)))
    for i, v in enumerate(speeds):
        for j, x in enumerate(values):
            a = study.a_w(x, v)
            out[i, j] = [a[s] for s in study.ol.stations]
        if progress:
            progress(f"sweep {v:.0f} km/h done ({i + 1}/{len(speeds)})")
    return out


def optimise(study: Study, speed_kmh: float, station: str = "centre", bounds_log10=None, seed: int = 0,
             maxiter: int = 40, popsize: int = 12, tol: float = 1e-6) -> dict:
    """Minimise a_w at ``station`` over log10(design variable) with seeded differential evolution."""
    bounds = bounds_log10 or DEFAULT_BOUNDS_LOG10[study.options.design_variable]
    calls = []

    def objective(x):
        a = study.a_w(10.0 ** x[0], speed_kmh)[station]
        calls.append(a)
        return a

    t0 = time.perf_counter()
    res = differential_evolution(objective, [tuple(bounds)], seed=seed, maxiter=maxiter, popsize=popsize,
                                 tol=tol, polish=True)
    return {"value_optimal": float(10.0 ** res.x[0]), "a_w_optimal": float(res.fun), "nfev": int(res.nfev),
            "message": str(res.message), "seed": seed, "bounds_log10": list(bounds), "station": station,
            "speed_kmh": speed_kmh, "elapsed_s": time.perf_counter() - t0}


def headline(study: Study, speed_kmh: float, values: np.ndarray, grid_a_w: np.ndarray, station_index: int,
             de: dict) -> dict:
    """Baseline from the grid at the baseline value; optimum = the lowest of the grid and the DE result.

    ``grid_a_w``: (n_value,) a_w at ``speed_kmh`` and the station; the improvement is computed
    from the two reported numbers.
    """
    baseline_value = BASELINE_VALUE[study.options.design_variable]
    j_base = int(np.flatnonzero(np.isclose(values, baseline_value))[0])
    a_base = float(grid_a_w[j_base])
    j_min = int(np.argmin(grid_a_w))
    if de["a_w_optimal"] <= grid_a_w[j_min]:
        value_opt, a_opt, source = de["value_optimal"], de["a_w_optimal"], "differential_evolution"
    else:
        value_opt, a_opt, source = float(values[j_min]), float(grid_a_w[j_min]), "grid"
    return {"kt_baseline": float(values[j_base]), "a_w_baseline": a_base, "kt_optimal": value_opt,
            "a_w_optimal": a_opt, "improvement_pct": 100.0 * (a_base - a_opt) / a_base,
            "optimum_source": source, "design_variable": study.options.design_variable}
