"""The paper's traction-rod study, reproduced: returns the content of ``reproduction.json``.

Sections: ``assumptions`` (every option), ``grid`` (speed x design variable x station a_w),
``at_300kmh`` and ``at_250kmh`` (baseline = the grid's value at 5.77e6 N/m, optimum = the
lowest a_w found by the grid or the seeded differential evolution, improvement from the two),
``paper`` (the published values, for comparison only), ``nonlinear_rod`` (equivalent
linearisation of the Table 1 rod: iterations, k_eq and sigma_delta per rod),
``time_domain_validation``, ``wall_comparison`` (cross-level on), ``sensitivity`` (every open
choice and paper-error variant, :mod:`analysis.sensitivity`), ``argument``, ``operating_points``,
``no_yaw_damper_validation``, ``n_mvz_5min`` and ``fingerprint`` (:mod:`analysis.reproduce_checks`),
``doc_pointer`` and ``curves`` (PSDs for the figures). Nothing here is tuned toward the paper.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from scipy.signal import welch

from analysis.equivalent_linearisation import evaluate, nonlinear_law
from analysis.fullscale_model import STATIONS, FullScaleOptions
from analysis.optimise import BASELINE_VALUE, Study, headline, optimise, sweep, value_grid
from analysis.parameters import FULL_SCALE
from analysis import reproduce_checks, sensitivity
from analysis.sensitivity import QUICK_VARIANTS, VARIANTS
from analysis.time_domain import simulate

PAPER = {"speed_kmh": 300, "station": "centre", "kt_baseline": 5.77e6, "a_w_baseline": 0.7166,
         "kt_optimal": 3.65e7, "a_w_optimal": 0.4207, "improvement_pct": 41.0,
         "at_250kmh": "ride index worsens with the optimised rod",
         "quantity": "ride quality index, read as a_w in m/s^2 (not 6 a_w)"}

@dataclass(frozen=True)
class Plan:
    speeds_kmh: tuple[float, ...]
    n_values: int
    de_maxiter: int
    de_popsize: int
    td_duration_s: float
    td_warmup_s: float
    sensitivity: tuple[str, ...]
    no_yaw_td_duration_s: float
    no_yaw_td_warmup_s: float
    combinations: bool
    fingerprint_no_yaw: bool


FULL_PLAN = Plan(tuple(float(v) for v in range(200, 361, 10)), 46, 40, 12, 32.768, 10.0, tuple(VARIANTS),
                 32.768, 8.0, True, True)
QUICK_PLAN = Plan((200.0, 250.0, 300.0, 360.0), 19, 8, 6, 8.192, 4.0, QUICK_VARIANTS, 2.048, 2.0, False, False)
#: the doc section that explains the difference from the paper (printed by ``rig reproduce``)
DOC_POINTER = "docs/reproduction.md, section 'Why the paper's 41 % does not reproduce'"


def _at_speed(study: Study, speeds, values, grid, speed, station, seed, plan, progress):
    i = list(speeds).index(speed)
    k = study.ol.stations.index(station)
    de = optimise(study, speed, station, seed=seed, maxiter=plan.de_maxiter, popsize=plan.de_popsize)
    if progress:
        progress(f"differential evolution at {speed:.0f} km/h, {station}: {de['nfev']} evaluations")
    out = headline(study, speed, values, grid[i, :, k], k, de)
    out["differential_evolution"] = de
    out["station"] = station
    return out


def _psd_curves(ev, f_max_hz=40.0) -> dict:
    keep = ev.frequency_hz <= f_max_hz
    return {"frequency_hz": ev.frequency_hz[keep][::2].tolist(),
            **{s: ev.accel_psd[keep][::2, i].tolist() for i, s in enumerate(ev.stations)}}


@dataclass
class FirstStage:
    """What :func:`first_stage` computed: ``sections`` holds its JSON-ready sections; the rest
    is what :func:`second_stage` needs."""

    quick: bool
    options: FullScaleOptions
    seed: int
    plan: Plan
    study: Study
    say: object
    t0: float
    sections: dict


def first_stage(quick: bool = False, options: FullScaleOptions = FullScaleOptions(), seed: int = 0,
                progress=None) -> FirstStage:
    """The study's grid, optima, the Table 1 rod (EL and time domain), the wall comparison
    and the PSD curves (everything :func:`second_sections` does not compute)."""
    plan = QUICK_PLAN if quick else FULL_PLAN
    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    study = Study.build(options)
    say(f"open loop solved: {len(study.ol.frequency_hz)} frequencies, {len(study.model.dofs)} DOFs")
    values = value_grid(options, plan.n_values)
    grid = sweep(study, plan.speeds_kmh, values, progress=say)
    speeds = list(plan.speeds_kmh)
    at_300 = _at_speed(study, speeds, values, grid, 300.0, "centre", seed, plan, say)
    at_300["a_w_at_paper_optimum"] = study.a_w(PAPER["kt_optimal"], 300.0)["centre"]
    at_300_bogie = _at_speed(study, speeds, values, grid, 300.0, "front_bogie", seed, plan, say)
    at_250 = {"kt_baseline": at_300["kt_baseline"], "kt_optimal_at_300kmh": at_300["kt_optimal"]}
    for key, value in (("a_w_baseline", at_300["kt_baseline"]), ("a_w_with_300kmh_optimum", at_300["kt_optimal"])):
        at_250[key] = study.a_w(value, 250.0)["centre"]
    at_250["change_pct"] = 100.0 * (at_250["a_w_with_300kmh_optimum"] - at_250["a_w_baseline"]) / at_250["a_w_baseline"]
    base_value = BASELINE_VALUE[options.design_variable]
    a_w_vs_speed = {label: {s: [study.a_w(v, sp)[s] for sp in speeds] for s in STATIONS}
                    for label, v in (("baseline", base_value), ("optimum_300kmh", at_300["kt_optimal"]))}

    # the Table 1 rod, equivalent-linearised, and its time-domain check
    law = nonlinear_law(options)
    nl = evaluate(study.ol, study.model, 300.0, law)
    say(f"equivalent linearisation of the Table 1 rod: {nl.iterations} iterations, "
        f"k_eq = {nl.k_eq_n_per_m[0]:.3e} / {nl.k_eq_n_per_m[1]:.3e} N/m")
    td = simulate(study.model, law, 300.0, duration_s=plan.td_duration_s, warmup_s=plan.td_warmup_s, seed=seed)
    td_aw = td.a_w(options.weighting_variant)
    say(f"time-domain integration: {plan.td_duration_s + plan.td_warmup_s:.1f} s simulated")
    f_td, p_td = welch(td.acceleration, fs=td.sample_rate_hz, nperseg=2048, axis=0)
    td_keep = f_td <= 40.0
    validation = {
        "speed_kmh": 300.0, "duration_s": plan.td_duration_s, "warmup_s": plan.td_warmup_s, "seed": seed,
        "sample_rate_hz": td.sample_rate_hz, "track": "periodic random-phase FRA multisine",
        "a_w_equivalent_linearisation": nl.a_w, "a_w_time_domain": td_aw,
        "a_w_difference_pct": {s: 100.0 * (td_aw[s] - nl.a_w[s]) / nl.a_w[s] for s in STATIONS},
        "sigma_delta_m_equivalent_linearisation": nl.sigma_delta_m, "sigma_delta_m_time_domain": td.sigma_delta(),
        "excursions_beyond_fit": td.excursions,
    }

    # centreline against the wall needs different rail inputs: cross-level on
    wall_opts = options.with_(cross_level=True)
    wall_study = Study.build(wall_opts, stations=("front_bogie", "wall_front_bogie"))
    wall_grid = sweep(wall_study, [300.0], values)[0]
    say("wall comparison (cross-level on) done")

    sections = {
        "grid": {"speeds_kmh": speeds, "design_variable": options.design_variable, "values": values.tolist(),
                 "stations": list(STATIONS), "a_w": grid.tolist(),
                 "a_w_layout": "a_w[speed][value][station] in m/s^2"},
        "at_300kmh": at_300, "at_300kmh_front_bogie": at_300_bogie, "at_250kmh": at_250,
        "a_w_vs_speed": {"speeds_kmh": speeds, **a_w_vs_speed},
        "nonlinear_rod": nl.summary(),
        "time_domain_validation": validation,
        "wall_comparison": {"speed_kmh": 300.0, "options_changed": {"cross_level": True},
                            "stations": ["front_bogie", "wall_front_bogie"], "values": values.tolist(),
                            "a_w": wall_grid.tolist()},
        "curves": {"baseline_300": _psd_curves(study.evaluation(base_value, 300.0)),
                   "optimum_300": _psd_curves(study.evaluation(at_300["kt_optimal"], 300.0)),
                   "baseline_250": _psd_curves(study.evaluation(base_value, 250.0)),
                   "optimum_250": _psd_curves(study.evaluation(at_300["kt_optimal"], 250.0)),
                   "nonlinear_el_300": _psd_curves(nl),
                   "nonlinear_td_300": {"frequency_hz": f_td[td_keep].tolist(),
                                        **{s: p_td[td_keep, i].tolist() for i, s in enumerate(STATIONS)}}},
    }
    return FirstStage(quick, options, seed, plan, study, say, t0, sections)


def second_sections(quick: bool = False, options: FullScaleOptions = FullScaleOptions(), seed: int = 0,
                    progress=None, study: Study | None = None) -> dict:
    """The sections that need nothing of :func:`first_stage` (sensitivity, argument, operating
    points, no-yaw-damper validation, N_MVz, fingerprint), so that they can be computed beside
    it; ``study``: the :class:`Study` of ``options`` if already built."""
    plan = QUICK_PLAN if quick else FULL_PLAN
    say = progress or (lambda msg: None)
    study = study if study is not None else Study.build(options)
    base_value = BASELINE_VALUE[options.design_variable]
    sens = sensitivity.run(plan.sensitivity, options, progress=say, combine=plan.combinations)
    arg = reproduce_checks.argument(options, study.ol, study.model)
    say(f"8-12 Hz share of the baseline mean square {100 * arg['bending_band']['share']:.1f} %")
    op_points = reproduce_checks.operating_points(options, study.ol, study.model)
    no_yaw = reproduce_checks.no_yaw_validation(options, plan.no_yaw_td_duration_s, plan.no_yaw_td_warmup_s, seed)
    say("no-yaw-damper time-domain validation done")
    n_mvz = reproduce_checks.n_mvz_five_minutes(options, (base_value, base_value), seed) \
        if options.design_variable == "linear_kt" else None
    fingerprint = reproduce_checks.fingerprint(options, plan.fingerprint_no_yaw)
    say(f"fingerprint: rod factor {fingerprint['defaults']['factor']:.2f} puts the rod peak at 19.5 Hz")
    return {"sensitivity": sens, "argument": arg, "operating_points": op_points,
            "no_yaw_damper_validation": no_yaw, "n_mvz_5min": n_mvz, "fingerprint": fingerprint}


def second_stage(first: FirstStage, second: dict | None = None) -> dict:
    """The whole JSON-ready dict of ``reproduction.json``: ``first``'s sections and ``second``
    (:func:`second_sections`, computed here when not given)."""
    options, plan, study = first.options, first.plan, first.study
    if second is None:
        second = second_sections(first.quick, options, first.seed, first.say, study)
    sens, arg, op_points, no_yaw, n_mvz, fingerprint = (second[k] for k in (
        "sensitivity", "argument", "operating_points", "no_yaw_damper_validation", "n_mvz_5min", "fingerprint"))
    model, sec = study.model, first.sections
    return {
        "format": "rig-reproduction", "format_version": 2, "quick": first.quick,
        "assumptions": {"options": options.as_dict(), "parameters": FULL_SCALE.as_dict(),
                        "dofs": list(model.dofs), "stations_m": model.describe()["stations_m"],
                        "bending_mode_frequencies_hz": list(model.mode_frequencies_hz),
                        "quantity": "a_w, W_b-weighted rms vertical floor acceleration (m/s^2) from the PSD",
                        "track": f"FRA class {options.track_class}, k = {options.fra_k}, both rails "
                                 + ("with independent cross-level" if options.cross_level else "identical"),
                        "plan": {k: list(v) if isinstance(v, tuple) else v for k, v in plan.__dict__.items()}},
        "grid": sec["grid"],
        "at_300kmh": sec["at_300kmh"], "at_300kmh_front_bogie": sec["at_300kmh_front_bogie"],
        "at_250kmh": sec["at_250kmh"],
        "a_w_vs_speed": sec["a_w_vs_speed"],
        "paper": PAPER,
        "nonlinear_rod": sec["nonlinear_rod"],
        "time_domain_validation": sec["time_domain_validation"],
        "wall_comparison": sec["wall_comparison"],
        "sensitivity": sens,
        "argument": arg,
        "operating_points": op_points,
        "no_yaw_damper_validation": no_yaw,
        "n_mvz_5min": n_mvz,
        "fingerprint": fingerprint,
        "doc_pointer": DOC_POINTER,
        "curves": sec["curves"],
        "elapsed_s": time.perf_counter() - first.t0,
    }


def run_study(quick: bool = False, options: FullScaleOptions = FullScaleOptions(), seed: int = 0,
              progress=None) -> dict:
    """Run the study; ``progress(str)`` receives one line per stage. Returns a JSON-ready dict.

    The two stages (:func:`first_stage`, then :func:`second_stage` with :func:`second_sections`)
    one after the other; ``rig reproduce`` computes the second's sections in a forked child
    meanwhile."""
    return second_stage(first_stage(quick, options, seed, progress))


def quick_study() -> dict:
    """The whole ``--quick`` study with default assumptions (benchmark entry)."""
    return run_study(quick=True)

