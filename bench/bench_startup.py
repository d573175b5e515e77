"""[run_default_wall_s] The README's main command, ``rig run`` with no arguments, end to end.

``run_default_wall_s``: ``python -m rig run --out DIR/session.h5`` in a subprocess (the
default 60 s session on the simulated rig as fast as it runs, then the quick-look analysis:
summary.json, the exports, seven PNG figures and report.pdf), wall time from the start of
the interpreter to its exit. Run with ``--verbose``: its lines give the session's wall time
and, for the quick-look worker (:mod:`rig.quicklook`), when it was warm and when it answered. The benchmark's ``--quick`` runs it once, the full run takes
the best of three. Baseline, same run: the CLI start-up (``python -m rig --help``, best of
two), so the ratio says how many start-ups the whole command costs. The machine's load
average at the start of each measurement goes into the notes: a busy machine stretches the
wall time (the command uses two cores: the report is written in a child process).

``reproduce_quick_s`` (``rig reproduce --quick``) lives in :mod:`bench.bench_fullscale`.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from bench.common import child_env, met, record, run_measured

KEY = "run_default_wall_s"
FIGURE = "rig run (default 60 s session, quick-look analysis, figures, report.pdf), subprocess wall"
BASELINE = "CLI start-up (python -m rig --help, subprocess)"
TARGET_S = 5.0
OUTPUTS = ("summary.json", "report.pdf", "psd.csv", "psd.uff", "frf.uff")


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def startup_s(env: dict, repeats: int = 2) -> float:
    """Best wall time of ``python -m rig --help`` (interpreter start, CLI import, parser)."""
    return min(run_measured([sys.executable, "-m", "rig", "--help"], env=env, timeout_s=120)["wall_s"]
               for _ in range(repeats))


def default_run(env: dict) -> dict:
    """One ``rig run`` into a fresh folder; wall time, peak RSS, what it wrote, load before."""
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        out = Path(tmp) / "session.h5"
        load = _load()
        proc = run_measured([sys.executable, "-m", "rig", "run", "--out", str(out), "--verbose"], env=env,
                            timeout_s=600, cwd=tmp)
        if proc["returncode"] != 0:
            raise RuntimeError(f"rig run exited {proc['returncode']}: {proc['stderr'].strip()[-300:]}")
        folder = Path(tmp) / "session-analysis"
        written = sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []
    return {"wall_s": proc["wall_s"], "peak_rss_mb": proc["peak_rss_mb"], "load_1min": load, "written": written,
            **phases(proc["stdout"])}


def phases(stdout: str) -> dict:
    """What ``rig run --verbose`` says of its parts: the session's wall time and, with the
    quick-look worker (rig/quicklook.py), when it was warm and how long after the session it
    answered."""
    import re

    out: dict = {"quick_look": "in this process" if "quick look: analysed in this process" in stdout else
                 ("worker" if "quick look: analysed by the process" in stdout else "unknown")}
    m = re.search(r"samples, ([0-9.]+) s wall\)", stdout)
    if m:
        out["session_wall_s"] = float(m.group(1))
    m = re.search(r"warm after ([0-9.]+) s, answered ([0-9.]+) s after the session", stdout)
    if m:
        out["worker_warm_s"], out["analysis_after_session_s"] = float(m.group(1)), float(m.group(2))
    return out


def run_default(quick: bool = False) -> dict:
    env = child_env()
    runs = [default_run(env) for _ in range(1 if quick else 3)]
    best = min(runs, key=lambda r: r["wall_s"])
    startup = startup_s(env)
    pngs = [n for n in best["written"] if n.endswith(".png")]
    lacking = [n for n in OUTPUTS if n not in best["written"]]
    nan = float("nan")
    part = (f"session {best.get('session_wall_s', nan):.2f} s, quick look ({best['quick_look']}) answered "
            f"{best.get('analysis_after_session_s', nan):.2f} s after it, worker warm after {best.get('worker_warm_s', nan):.2f} s")
    notes = (f"best of {len(runs)}: " + ", ".join(f"{r['wall_s']:.2f} s (load {r['load_1min']:.2f})" for r in runs)
             + f"; best run: {part}"
             + f"; load now {_load():.2f} on {os.cpu_count()} cores; peak RSS {best['peak_rss_mb']:.0f} MB; "
             f"wrote {len(pngs)} PNG figures" + (f", MISSING {', '.join(lacking)}" if lacking else
                                                  ", report.pdf, summary.json and the exports"))
    return record(KEY, FIGURE, best["wall_s"], "s", BASELINE, startup, "s", best["wall_s"] / startup,
                  "command / CLI start-up", f"< {TARGET_S:g} s", met(best["wall_s"], "<", TARGET_S), notes, quick,
                  runs=runs, png_figures=len(pngs), missing_outputs=lacking)


def run(quick: bool = False) -> list[dict]:
    return [run_default(quick)]
