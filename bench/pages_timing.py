"""Wall and CPU time of writing the pages of the default session (7 PNGs + report.pdf).

    python bench/pages_timing.py [--session FILE] [--rounds 5] [--base SRC_DIR]

Each measurement is a fresh interpreter that analyses the session (``compute``, not timed),
then, for ``warm``, calls :func:`rig.report_pages.warm` (timed apart), then times
``write_pages`` (the forked path: PDF child beside the PNGs). ``cold`` skips the warm-up.
``--base DIR`` also runs ``cold`` with another source tree first on ``PYTHONPATH`` (e.g. a
checkout of main: the "before"). The variants alternate round by round (back to back on a
shared machine); the 1-minute load average is printed with every line. Without
``--session`` a default session is recorded first (``rig run --no-figures``, ~5 s).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, os, sys, time
from pathlib import Path
from rig.analyze_session import AnalysisOptions, compute
from rig.session_file import open_session

with open_session(sys.argv[1], probe=False) as sf:
    r = compute(sf, AnalysisOptions())
warm_s = warm_cpu_s = 0.0
if sys.argv[3] == "warm":
    from rig.report_pages import warm
    t, c = time.perf_counter(), time.process_time()
    warm()
    warm_s, warm_cpu_s = time.perf_counter() - t, time.process_time() - c
from rig.report import session_pages, session_title
from rig.report_pages import write_pages
out = Path(sys.argv[2])
t, c = time.perf_counter(), time.process_time()
write_pages(session_pages(r), out, r.summary, session_title(r.summary), pdf=out / "report.pdf")
wall, cpu = time.perf_counter() - t, time.process_time() - c
ch = os.times()
print(json.dumps({"warm_s": warm_s, "warm_cpu_s": warm_cpu_s, "write_s": wall, "cpu_parent_s": cpu,
                  "cpu_child_s": ch.children_user + ch.children_system, "pngs": len(list(out.glob("*.png")))}))
"""


def _run(session: Path, out: Path, mode: str, src: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": str(src), "HOME": str(out), "MPLCONFIGDIR": str(out / "mpl")}
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(session), str(out), mode], env=env, capture_output=True,
                          text=True, timeout=300, cwd=out)
    if proc.returncode != 0:
        raise SystemExit(f"pages_timing: {mode} with {src} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", type=Path, help="a recorded session file (default: record one)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--base", type=Path, help="source tree of the 'before' (run first on PYTHONPATH)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="pages-timing-") as tmp:
        tmp = Path(tmp)
        session = args.session
        if session is None:
            session = tmp / "session.h5"
            subprocess.run([sys.executable, "-m", "rig", "run", "--out", str(session), "--no-figures", "--quiet"],
                           check=True, timeout=300, env={**os.environ, "HOME": str(tmp)}, cwd=tmp)
        variants = ([("before-cold", args.base, "cold")] if args.base else []) + [("cold", ROOT, "cold"),
                                                                                 ("warm", ROOT, "warm")]
        results: dict[str, list[dict]] = {name: [] for name, _, _ in variants}
        for k in range(args.rounds):
            for name, src, mode in variants:
                load = os.getloadavg()[0]
                r = _run(session, tmp / f"{name}-{k}", mode, src)
                r["load"] = load
                results[name].append(r)
                print(f"round {k} {name:12s} load {load:4.2f}  write_pages {r['write_s']:.2f} s wall, CPU parent "
                      f"{r['cpu_parent_s']:.2f} s + child {r['cpu_child_s']:.2f} s"
                      + (f"; warm() {r['warm_s']:.2f} s wall, {r['warm_cpu_s']:.2f} s CPU" if mode == "warm" else ""),
                      flush=True)
        for name, rs in results.items():
            walls = [r["write_s"] for r in rs]
            cpu = [r["cpu_parent_s"] + r["cpu_child_s"] for r in rs]
            print(f"{name:12s} write_pages wall min {min(walls):.2f} median {statistics.median(walls):.2f} s; "
                  f"CPU both processes min {min(cpu):.2f} s; load {min(r['load'] for r in rs):.2f}-"
                  f"{max(r['load'] for r in rs):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
