"""[full_scale_point_ms, reproduce_quick_s] The full-scale study (helper #5's components).

``full_scale_point_ms``: one full-scale (k_t, speed) comfort evaluation with equivalent
linearisation, from scratch (open-loop solve over the model's frequency grid + the
iteration), at the paper's baseline point (k_t = 5.77e6 N/m, 300 km/h):
:data:`POINT_FUNCTION` (``"module:function"``, called as ``fn(k_t_n_per_m=..., speed_kmh=...)``).
Baseline, same run: the same call with :data:`POINT_BASELINE_KWARGS` (the per-frequency
``numpy.linalg.solve`` loop); if the function takes no such option, the 12-DOF scale-model
PSD prediction over 4,096 frequencies serves as a fixed reference workload. Both a_w
values are compared.

``reproduce_quick_s``: ``python -m rig reproduce --quick --out DIR`` in a subprocess,
available as soon as ``rig/cmd_reproduce.py`` exists (the benchmark's own ``--quick`` adds
``--no-figures``: the PNGs cost about as much as the study and would not fit its minute). Baseline, same way: the start-up of
the CLI (``python -m rig --help``), so the ratio says how many start-ups the study costs.

Issue #10 set no targets for these two (``full_scale_point_ms``'s is provisional); issue #20
sets ``reproduce_quick_s`` < 10 s with the figures (the full run; ``--quick`` still skips them).
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from bench.common import best_of, child_env, met, missing, module_available, record, resolve, run_measured

POINT_KEY, REPRO_KEY = "full_scale_point_ms", "reproduce_quick_s"
POINT_FIGURE = "one full-scale (k_t, speed) comfort evaluation with equivalent linearisation"
REPRO_FIGURE = "rig reproduce --quick (the paper's study, quick grid)"
POINT_FUNCTION = "analysis.equivalent_linearisation:comfort_point"
POINT_BASELINE_KWARGS = {"method": "loop"}
POINT_BASELINE = "the same evaluation with a per-frequency numpy.linalg.solve loop (method='loop')"
REFERENCE_BASELINE = "12-DOF scale-model PSD prediction, 4,096 frequencies (reference workload)"
POINT_TARGET_MS = 250.0  # provisional: a 600-point study grid within ~2.5 minutes
REPRO_BASELINE = "CLI start-up (python -m rig --help, subprocess)"
REPRO_TARGET_S = 10.0  # issue #20: rig reproduce --quick under 10 s, with its figures
K_T_BASELINE_N_PER_M = 5.77e6
SPEED_KMH = 300.0


def _reference_ms(quick: bool) -> float:
    import numpy as np

    from analysis.scale_model import ScaleModel
    from signals.drive import ExcitationSpec

    model = ScaleModel()
    spec = ExcitationSpec(force_per_metre_n_per_m=model.force_per_metre)
    f = np.linspace(0.1, 200.0, 4096)
    z0 = spec.z0_psd_model(f)
    return best_of(lambda: model.psd_nominal(f, z0, spec.delay_s), 3 if quick else 10) * 1e3


def full_scale_point(quick: bool = False) -> dict:
    fn = resolve(POINT_FUNCTION)
    target = f"<= {POINT_TARGET_MS:g} ms (provisional)"
    if fn is None:
        why = "not wired: set bench/bench_fullscale.py POINT_FUNCTION" if not POINT_FUNCTION else \
            f"{POINT_FUNCTION} not importable on this branch"
        return missing(POINT_KEY, POINT_FIGURE, "ms", POINT_BASELINE, target,
                       f"full-scale model (helper #5) not on this branch: {why}", quick)
    call = lambda **kw: fn(k_t_n_per_m=K_T_BASELINE_N_PER_M, speed_kmh=SPEED_KMH, **kw)  # noqa: E731
    value = call()  # warm-up (imports, cached model)
    repeats = 3 if quick else 10
    ms = best_of(call, repeats) * 1e3
    baseline, base_ms, agree = POINT_BASELINE, None, ""
    try:
        base_value = call(**POINT_BASELINE_KWARGS)
        base_ms = best_of(lambda: call(**POINT_BASELINE_KWARGS), 2 if quick else 5) * 1e3
        if isinstance(value, float) and isinstance(base_value, float):
            agree = f"; a_w {value:.6g} m/s^2, baseline {base_value:.6g} (relative difference " \
                    f"{abs(value - base_value) / abs(base_value):.1e})"
    except TypeError:
        baseline, base_ms = REFERENCE_BASELINE, _reference_ms(quick)
    notes = f"{POINT_FUNCTION}(k_t={K_T_BASELINE_N_PER_M:g} N/m, {SPEED_KMH:g} km/h) from scratch, best of {repeats}" \
        + agree
    return record(POINT_KEY, POINT_FIGURE, ms, "ms", baseline, base_ms, "ms", base_ms / ms,
                  "speed-up over the baseline" if baseline == POINT_BASELINE else "reference / point", target,
                  met(ms, "<=", POINT_TARGET_MS), notes, quick, function=POINT_FUNCTION,
                  a_w=value if isinstance(value, float) else None)


def reproduce_quick(quick: bool = False) -> dict:
    target = f"< {REPRO_TARGET_S:g} s (with figures)"
    if not module_available("rig.cmd_reproduce"):
        return missing(REPRO_KEY, REPRO_FIGURE, "s", REPRO_BASELINE, target,
                       "rig reproduce (helper #5) not on this branch: no rig/cmd_reproduce.py", quick)
    env = child_env()
    import os

    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        cmd = [sys.executable, "-m", "rig", "reproduce", "--quick", "--out", str(Path(tmp) / "r")]
        proc = run_measured(cmd + (["--no-figures"] if quick else []), env=env, timeout_s=1800)
        if proc["returncode"] != 0:
            raise RuntimeError(f"rig reproduce --quick exited {proc['returncode']}: {proc['stderr'].strip()[-300:]}")
        wrote = (Path(tmp) / "r" / "reproduction.json").exists()
    startup = min(run_measured([sys.executable, "-m", "rig", "--help"], env=env, timeout_s=120)["wall_s"]
                  for _ in range(2))
    notes = (f"subprocess wall time, start-up included; peak RSS {proc['peak_rss_mb']:.0f} MB; "
             f"reproduction.json {'written' if wrote else 'NOT written'}; load {load:.2f} before, "
             f"{os.getloadavg()[0]:.2f} after, {os.cpu_count()} cores")
    notes += "; --quick: --no-figures (JSON only)" if quick else "; with its five figures"
    return record(REPRO_KEY, REPRO_FIGURE, proc["wall_s"], "s", REPRO_BASELINE, startup, "s", proc["wall_s"] / startup,
                  "study / CLI start-up", target, met(proc["wall_s"], "<", REPRO_TARGET_S), notes, quick,
                  peak_rss_mb=proc["peak_rss_mb"], reproduction_json_written=wrote)


def run_point(quick: bool = False) -> list[dict]:
    return [full_scale_point(quick)]


def run_reproduce(quick: bool = False) -> list[dict]:
    return [reproduce_quick(quick)]


def run(quick: bool = False) -> list[dict]:
    return run_point(quick) + run_reproduce(quick)
