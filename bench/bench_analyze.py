"""[analyze_mb_per_s, analyze_peak_rss_mb] ``rig analyze`` on a large generated session.

A session of 2 GB (``--quick``: 40 MB) and smaller ones, each 4x smaller than the next
(full: 125 MB, 500 MB, 2 GB; quick: 10 MB, 40 MB), are generated
(:mod:`bench.gen_session`, valid schema, completed), then ``python -m rig analyze FILE
--out DIR`` runs in a subprocess on each: throughput = file size / wall time (start-up and
figures included), peak resident memory = the child's ``ru_maxrss``.

Baseline, same sizes, same way: a subprocess that reads the whole ``/ai`` dataset into
memory and calls ``scipy.signal.welch`` on every channel (the same segment length as
``rig analyze``'s default, 8192). "Memory independent of file size" is judged by the
ratio of the analyzer's peak RSS at the two largest sizes measured (file-size ratio 4).

A run (analyzer or baseline) at a size is skipped, and said so, if the previous size
projects (linearly) a peak RSS beyond half of the free memory, so the benchmark cannot push
a shared machine into swapping; the baseline then reports its figures at the largest size
it ran at (its throughput hardly depends on size).
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from bench.common import MB, child_env, met, record, run_measured

KEYS = ("analyze_mb_per_s", "analyze_peak_rss_mb")
TARGET_MB_PER_S = 100.0
RSS_GROWTH_LIMIT = 1.25  # peak RSS(large) / RSS(small) for a 4x larger file counts as "independent"
SIZE_RATIO = 4

BASELINE_SCRIPT = r"""
import sys, time, h5py, numpy as np, scipy.signal
path = sys.argv[1]
with h5py.File(path, "r") as f:
    ai = f["ai"][...]
    sens = np.asarray(f["ai"].attrs["sensitivity_v_per_unit"], dtype=float)
    fs = float(f.attrs["sample_rate_hz"])
x = ai.astype(float) / sens
f_hz, p = scipy.signal.welch(x, fs, nperseg=8192, axis=0)
print(p.shape)
"""


def generator():
    """The large-file generator (helper #9 may ship one; wire it here)."""
    from bench.gen_session import generate

    return generate


def _analyzer_cmd(path: Path, out_dir: Path) -> list[str]:
    return [sys.executable, "-m", "rig", "analyze", str(path), "--out", str(out_dir)]


def _baseline_cmd(path: Path) -> list[str]:
    return [sys.executable, "-c", BASELINE_SCRIPT, str(path)]


def _available_mb() -> float:
    import psutil

    return psutil.virtual_memory().available / MB


def _fits(history: list[dict], size_mb: float) -> tuple[bool, float]:
    """Whether a run at ``size_mb`` projects (linearly from the last one) within half the free memory."""
    if not history:
        return True, 0.0
    last = history[-1]
    projected = last["peak_rss_mb"] * size_mb / last["file_mb"]
    return projected <= 0.5 * _available_mb() or projected <= 1.5 * last["peak_rss_mb"], projected


def _checked(proc: dict, what: str) -> dict:
    if proc["returncode"] != 0:
        tail = proc["stderr"].strip().splitlines()[-1:] or [""]
        raise RuntimeError(f"{what} exited {proc['returncode']}: {tail[0][:200]}")
    return proc


def _marginal_mb_per_s(runs: list[dict]) -> float | None:
    """(size difference) / (time difference) of the two largest runs: the throughput without fixed costs."""
    if len(runs) < 2:
        return None
    (s0, t0), (s1, t1) = [(r["file_mb"], r["wall_s"]) for r in runs[-2:]]
    return (s1 - s0) / (t1 - t0) if t1 > t0 else None


def run(quick: bool = False) -> list[dict]:
    large_mb = 40.0 if quick else 2000.0
    sizes = [large_mb / SIZE_RATIO**k for k in ((1, 0) if quick else (2, 1, 0))]
    gen = generator()
    env = child_env()
    analyzer_runs: list[dict] = []
    baseline_runs: list[dict] = []
    skipped: list[str] = []
    with tempfile.TemporaryDirectory(prefix="bench-analyze-") as tmp:
        for size in sizes:
            run_analyzer, proj_a = _fits(analyzer_runs, size)
            run_baseline, proj_b = _fits(baseline_runs, size)
            if not run_analyzer:
                skipped.append(f"analyzer at {size:g} MB skipped (projected peak RSS {proj_a:.0f} MB > half of the "
                               f"{_available_mb():.0f} MB free)")
                break
            path = Path(tmp) / f"session-{int(size)}mb.h5"
            facts = gen(path, size)
            file_mb = path.stat().st_size / MB
            common = {"file_mb": file_mb, "n_samples": facts["n_samples"], "duration_h": facts["duration_s"] / 3600,
                      "generate_s": facts["wall_s"]}
            a = _checked(run_measured(_analyzer_cmd(path, Path(tmp) / f"an-{int(size)}"), env=env, timeout_s=3600),
                         f"rig analyze {path.name}")
            analyzer_runs.append({**common, "wall_s": a["wall_s"], "peak_rss_mb": a["peak_rss_mb"]})
            if run_baseline:
                b = _checked(run_measured(_baseline_cmd(path), env=env, timeout_s=3600), f"baseline on {path.name}")
                baseline_runs.append({**common, "wall_s": b["wall_s"], "peak_rss_mb": b["peak_rss_mb"]})
            else:
                skipped.append(f"baseline at {size:g} MB skipped (projected peak RSS {proj_b:.0f} MB > half of the "
                               f"{_available_mb():.0f} MB free): baseline figures from {baseline_runs[-1]['file_mb']:.0f} MB")
            path.unlink()
    a, b = analyzer_runs[-1], baseline_runs[-1]
    mbps, base_mbps = a["file_mb"] / a["wall_s"], b["file_mb"] / b["wall_s"]
    label = f"{a['file_mb']:.0f} MB session ({a['duration_h']:.2f} h at 2 kHz, generated)"
    if quick:
        label += "; --quick: 40 MB instead of 2 GB"
    if skipped:
        label += "; " + "; ".join(skipped)
    notes_speed = f"{label}; start-up and figures included; analyzer {a['wall_s']:.1f} s, baseline {b['wall_s']:.1f} s"
    marginal = _marginal_mb_per_s(analyzer_runs)
    marginal_base = _marginal_mb_per_s(baseline_runs)
    if marginal is not None:
        notes_speed += (f"; marginal throughput between the two largest sizes (fixed start-up and figure costs "
                        f"removed): analyzer {marginal:.0f} MB/s"
                        + (f", baseline {marginal_base:.0f} MB/s" if marginal_base is not None else ""))
    # RSS against the baseline at the largest size both ran at
    both = [x for x in analyzer_runs if any(abs(x["file_mb"] - y["file_mb"]) < 1e-6 for y in baseline_runs)]
    same_a = both[-1]
    same_b = [y for y in baseline_runs if abs(y["file_mb"] - same_a["file_mb"]) < 1e-6][0]
    if len(analyzer_runs) >= 2:
        small, large = analyzer_runs[-2], analyzer_runs[-1]
        growth = large["peak_rss_mb"] / small["peak_rss_mb"]
        file_ratio = large["file_mb"] / small["file_mb"]
        rss_met = growth <= RSS_GROWTH_LIMIT
        notes_rss = (f"{label}; analyzer peak RSS "
                     + ", ".join(f"{r['peak_rss_mb']:.0f} MB at {r['file_mb']:.0f} MB" for r in analyzer_runs)
                     + f": x{growth:.2f} for a x{file_ratio:.1f} larger file")
    else:
        growth, file_ratio, rss_met = None, None, None
        notes_rss = f"{label}; only one size measured"
    if same_a is not a:
        notes_rss += f"; ratio against the baseline at {same_a['file_mb']:.0f} MB (both measured there)"
    details = {"analyzer_runs": analyzer_runs, "baseline_runs": baseline_runs, "skipped": skipped,
               "analyzer_marginal_mb_per_s": marginal, "baseline_marginal_mb_per_s": marginal_base}
    return [
        record(KEYS[0], "rig analyze throughput", mbps, "MB/s", "whole-dataset read + scipy.signal.welch (subprocess)",
               base_mbps, "MB/s", mbps / base_mbps, "analyzer / baseline", f">= {TARGET_MB_PER_S:g} MB/s",
               met(mbps, ">=", TARGET_MB_PER_S), notes_speed, quick, file_mb=a["file_mb"], **details),
        record(KEYS[1], "rig analyze peak resident memory", a["peak_rss_mb"], "MB",
               "whole-dataset read + scipy.signal.welch (subprocess)", same_b["peak_rss_mb"], "MB",
               same_a["peak_rss_mb"] / same_b["peak_rss_mb"], "analyzer / baseline at the same size",
               f"independent of file size: peak RSS x{SIZE_RATIO} file <= x{RSS_GROWTH_LIMIT:g}", rss_met, notes_rss,
               quick, file_mb=a["file_mb"], rss_growth_ratio=growth, file_size_ratio=file_ratio, **details),
    ]
