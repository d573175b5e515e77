"""[long_run_rss_growth_pct] Memory growth over a 2-hour virtual session.

A child process (fresh interpreter, so earlier benchmarks leave nothing behind) runs the
default session with ``duration_s = 7200`` (``--quick``: 180 s) in process, as ``rig run``
does (``prepare`` + ``run_prepared``, virtual clock, recording to a temporary file), while
a sampler thread records (samples acquired, RSS) every 0.1 s.

Value: growth of RSS from the warm-up reference (median over 10-15 % of the session) to
the end (median over 95-100 %), in percent of the reference. Baseline: that reference
RSS itself; ratio end / reference. Target < 10 %.

Run the child alone: ``python bench/bench_longrun.py --child --duration-s 300``.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import child_env, met, record, rss_mb, run_measured  # noqa: E402

KEY = "long_run_rss_growth_pct"
FIGURE = "RSS growth over a 2-hour virtual session (rig run in process)"
TARGET_PCT = 10.0
SAMPLE_PERIOD_S = 0.1


def _median(values: list[float]) -> float:
    v = sorted(values)
    return v[len(v) // 2] if v else float("nan")


def session_rss_trace(duration_s: float, out: Path) -> dict:
    """Run one session in this process; returns its status and the (progress, rss_mb) trace."""
    from rig.config import load_config
    from rig.runner import prepare, run_prepared

    cfg = load_config(None, None, {"session.duration_s": float(duration_s)})
    prepared = prepare(cfg, out)
    holder: dict = {}
    trace: list[tuple[float, float, float]] = []
    stop = threading.Event()

    def sampler() -> None:
        t0 = time.perf_counter()
        while not stop.wait(SAMPLE_PERIOD_S):
            runner = holder.get("runner")
            if runner is not None:
                trace.append((time.perf_counter() - t0, runner.acquired / cfg.n_samples, rss_mb()))

    thread = threading.Thread(target=sampler, daemon=True)
    rss_before = rss_mb()
    thread.start()
    t0 = time.perf_counter()
    try:
        result = run_prepared(prepared, runner_hook=lambda r: holder.__setitem__("runner", r))
    finally:
        wall = time.perf_counter() - t0
        stop.set()
        thread.join(1.0)
    return {"status": result.status, "abort_reason": result.abort_reason, "n_samples": result.n_samples,
            "wall_s": wall, "rss_before_mb": rss_before, "rss_after_mb": rss_mb(), "file_mb": out.stat().st_size / 1e6,
            "trace": trace}


def growth_from_trace(trace: list[tuple[float, float, float]]) -> dict:
    """Reference (10-15 % progress) and end (95-100 %) RSS medians, growth in percent."""
    ref = [r for _, p, r in trace if 0.10 <= p < 0.15]
    end = [r for _, p, r in trace if 0.95 <= p < 1.0] or [r for _, p, r in trace if p >= 0.9]
    ref_mb, end_mb = _median(ref), _median(end)
    return {"reference_rss_mb": ref_mb, "end_rss_mb": end_mb, "growth_pct": (end_mb - ref_mb) / ref_mb * 100.0,
            "max_rss_mb": max(r for _, _, r in trace), "n_reference_samples": len(ref), "n_end_samples": len(end)}


def _child(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--child", action="store_true")
    p.add_argument("--duration-s", type=float, required=True)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-longrun-") as tmp:
        res = session_rss_trace(args.duration_s, Path(tmp) / "long.h5")
    res.update(growth_from_trace(res["trace"]))
    trace = res.pop("trace")
    step = max(1, len(trace) // 50)
    res["trace_progress_rss_mb"] = [(round(p, 3), round(r, 1)) for _, p, r in trace[::step]]
    print(json.dumps(res))
    return 0


def run(quick: bool = False) -> list[dict]:
    duration_s = 180.0 if quick else 7200.0
    proc = run_measured([sys.executable, str(Path(__file__).resolve()), "--child", "--duration-s", str(duration_s)],
                        env=child_env(), timeout_s=3600)
    if proc["returncode"] != 0:
        raise RuntimeError(f"long-run child exited {proc['returncode']}: {proc['stderr'].strip()[-300:]}")
    res = json.loads(proc["stdout"].strip().splitlines()[-1])
    if res["status"] != "completed":
        raise RuntimeError(f"long session aborted: {res['abort_reason']}")
    growth = res["growth_pct"]
    notes = (f"{duration_s:g} s virtual session ({duration_s / 3600:g} h) in {res['wall_s']:.0f} s wall "
             f"({duration_s / res['wall_s']:.0f}x), {res['file_mb']:.0f} MB recorded; RSS {res['reference_rss_mb']:.0f} MB "
             f"at 10-15 %, {res['end_rss_mb']:.0f} MB at 95-100 %, max {res['max_rss_mb']:.0f} MB; child peak "
             f"{proc['peak_rss_mb']:.0f} MB")
    if quick:
        notes += "; --quick: 3-minute virtual session instead of 2 hours, so warm-up is not over (the excitation segment cache and HDF5 caches fill for ~5-10 virtual minutes): overstates growth"
    return [record(KEY, FIGURE, growth, "%", "RSS after warm-up (10-15 % into the session)", res["reference_rss_mb"],
                   "MB", res["end_rss_mb"] / res["reference_rss_mb"], "end RSS / warm-up RSS", f"< {TARGET_PCT:g} %",
                   met(growth, "<", TARGET_PCT), notes, quick, duration_s=duration_s, wall_s=res["wall_s"],
                   file_mb=res["file_mb"], child_peak_rss_mb=proc["peak_rss_mb"], max_rss_mb=res["max_rss_mb"],
                   trace_progress_rss_mb=res["trace_progress_rss_mb"])]


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
