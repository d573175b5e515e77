"""[analyze_mb_per_s, analyze_peak_rss_mb] ``rig analyze`` on a large generated session.

A session of 2 GB (``--quick``: 80 MB) and smaller ones, each 4x smaller than the next
(full: 125 MB, 500 MB, 2 GB; quick: 20 MB, 80 MB), are generated
(:mod:`bench.gen_session`, valid schema, completed), then ``python -m rig analyze FILE
--out DIR`` runs in a subprocess on each: throughput = file size / wall time (start-up and
figures included), peak resident memory = the child's ``ru_maxrss``.

Baseline, same sizes, same way: a subprocess that reads the whole ``/ai`` dataset into
memory and calls ``scipy.signal.welch`` on every channel (the same segment length as
``rig analyze``'s default, 8192). "Memory independent of file size" is judged by the
ratio of the analyzer's peak RSS at the two largest sizes measured (file-size ratio 4).

A size is skipped (and said so) if the smaller run projects a peak RSS beyond half of the
memory available, so the benchmark cannot push a shared machine into swapping.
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


def _measure(path: Path, out_dir: Path) -> tuple[dict, dict]:
    env = child_env()
    analyzer = run_measured([sys.executable, "-m", "rig", "analyze", str(path), "--out", str(out_dir)], env=env,
                            timeout_s=3600)
    if analyzer["returncode"] != 0:
        raise RuntimeError(f"rig analyze {path.name} exited {analyzer['returncode']}: "
                           f"{analyzer['stderr'].strip().splitlines()[-1:] or ''}")
    baseline = run_measured([sys.executable, "-c", BASELINE_SCRIPT, str(path)], env=env, timeout_s=3600)
    if baseline["returncode"] != 0:
        raise RuntimeError(f"baseline on {path.name} exited {baseline['returncode']}: {baseline['stderr'][-300:]}")
    return analyzer, baseline


def _available_mb() -> float:
    import psutil

    return psutil.virtual_memory().available / MB


def run(quick: bool = False) -> list[dict]:
    large_mb = 80.0 if quick else 2000.0
    sizes = [large_mb / SIZE_RATIO**k for k in ((1, 0) if quick else (2, 1, 0))]
    gen = generator()
    runs = []
    skipped = ""
    with tempfile.TemporaryDirectory(prefix="bench-analyze-") as tmp:
        for size in sizes:
            if runs:
                prev = runs[-1]
                per_mb = max(prev["analyzer"]["peak_rss_mb"], prev["baseline"]["peak_rss_mb"]) / prev["file_mb"]
                projected = per_mb * size
                if projected > 0.5 * _available_mb() and projected > 2 * prev["analyzer"]["peak_rss_mb"]:
                    skipped = (f"{size:g} MB skipped: projected peak RSS {projected:.0f} MB > half of the "
                               f"{_available_mb():.0f} MB available")
                    break
            path = Path(tmp) / f"session-{int(size)}mb.h5"
            facts = gen(path, size)
            analyzer, baseline = _measure(path, Path(tmp) / f"analysis-{int(size)}mb")
            runs.append({"file_mb": path.stat().st_size / MB, "n_samples": facts["n_samples"],
                         "duration_h": facts["duration_s"] / 3600, "generate_s": facts["wall_s"],
                         "analyzer": analyzer, "baseline": baseline})
            path.unlink()
    big = runs[-1]
    a, b = big["analyzer"], big["baseline"]
    mbps, base_mbps = big["file_mb"] / a["wall_s"], big["file_mb"] / b["wall_s"]
    per_size = [{"file_mb": r["file_mb"], "n_samples": r["n_samples"], "duration_h": r["duration_h"],
                 "generate_s": r["generate_s"], "analyzer_wall_s": r["analyzer"]["wall_s"],
                 "analyzer_peak_rss_mb": r["analyzer"]["peak_rss_mb"], "baseline_wall_s": r["baseline"]["wall_s"],
                 "baseline_peak_rss_mb": r["baseline"]["peak_rss_mb"]} for r in runs]
    label = f"{big['file_mb']:.0f} MB session ({big['duration_h']:.2f} h at 2 kHz, generated)"
    if quick:
        label += "; --quick: 80 MB instead of 2 GB"
    if skipped:
        label += "; " + skipped
    notes_speed = f"{label}; start-up and figures included; analyzer {a['wall_s']:.1f} s, baseline {b['wall_s']:.1f} s"
    if len(runs) >= 2:
        small, large = runs[-2], runs[-1]
        growth = large["analyzer"]["peak_rss_mb"] / small["analyzer"]["peak_rss_mb"]
        file_ratio = large["file_mb"] / small["file_mb"]
        rss_met = growth <= RSS_GROWTH_LIMIT
        notes_rss = (f"{label}; peak RSS " + ", ".join(f"{r['analyzer']['peak_rss_mb']:.0f} MB at {r['file_mb']:.0f} MB"
                                                       for r in runs)
                     + f": x{growth:.2f} for a x{file_ratio:.1f} larger file")
    else:
        growth, file_ratio, rss_met = None, None, None
        notes_rss = f"{label}; only one size measured"
    return [
        record(KEYS[0], "rig analyze throughput", mbps, "MB/s", "whole-dataset read + scipy.signal.welch (subprocess)",
               base_mbps, "MB/s", mbps / base_mbps, "analyzer / baseline", f">= {TARGET_MB_PER_S:g} MB/s",
               met(mbps, ">=", TARGET_MB_PER_S), notes_speed, quick, sizes=per_size),
        record(KEYS[1], "rig analyze peak resident memory", a["peak_rss_mb"], "MB",
               "whole-dataset read + scipy.signal.welch (subprocess)", b["peak_rss_mb"], "MB",
               a["peak_rss_mb"] / b["peak_rss_mb"], "analyzer / baseline at the same size",
               f"independent of file size: peak RSS x{SIZE_RATIO} file <= x{RSS_GROWTH_LIMIT:g}", rss_met, notes_rss,
               quick, rss_growth_ratio=growth, file_size_ratio=file_ratio, sizes=per_size),
    ]
