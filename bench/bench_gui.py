"""[gui_refresh_ms] Live-view refresh time and rate under load (helper #8's live view).

Reported as "missing" until the live view exists. To wire it, fill :data:`MEASURE_FUNCTION`
with ``"module:function"``: called as ``fn(quick=bool)`` it runs the live view offscreen
(``QT_QPA_PLATFORM=offscreen``) against a simulated session and returns a dict with

- ``refresh_ms``: the median time of one refresh (drain the live bus, update traces and
  the running PSD, model overlay),
- ``rate_hz``: refreshes achieved per second while the session runs,
- ``baseline_ms``: the same refresh with nothing to draw (an empty bus: the timer and
  widget overhead alone), measured in the same run,
- optionally ``notes``.

Target: refresh <= 33 ms (a 30 Hz display; provisional, issue #10 sets none).
"""
from __future__ import annotations

from bench.common import met, missing, module_available, record, resolve

KEY = "gui_refresh_ms"
FIGURE = "live view refresh time under load"
MEASURE_FUNCTION = ""  # e.g. "rig.live_view_bench:measure" once helper #8 names it
BASELINE = "refresh with an empty live bus (timer and widget overhead)"
TARGET_MS = 33.0


def run(quick: bool = False) -> list[dict]:
    target = f"<= {TARGET_MS:g} ms (provisional)"
    fn = resolve(MEASURE_FUNCTION)
    if fn is None:
        present = [m for m in ("rig.gui_run", "rig.live_view", "rig.gui") if module_available(m)]
        why = (f"live view module(s) {', '.join(present)} present but bench/bench_gui.py MEASURE_FUNCTION is not "
               "wired") if present else "live view (helper #8) not on this branch"
        return [missing(KEY, FIGURE, "ms", BASELINE, target, why, quick)]
    res = fn(quick=quick)
    refresh, base = float(res["refresh_ms"]), float(res["baseline_ms"])
    notes = f"{res.get('rate_hz', float('nan')):.1f} refreshes/s under load; " + str(res.get("notes", ""))
    return [record(KEY, FIGURE, refresh, "ms", BASELINE, base, "ms", refresh / base if base else None,
                   "refresh / empty refresh", target, met(refresh, "<=", TARGET_MS), notes, quick,
                   rate_hz=res.get("rate_hz"), function=MEASURE_FUNCTION)]
