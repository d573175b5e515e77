"""[analyze_fft_limit_ratio] The streaming analyzer against the FFT work alone, same data, same run.

A session is generated (:mod:`bench.gen_session`; 2 GB, ``--quick``: 120 MB) and three
things are timed on it, interleaved (FFT, analyzer, FFT, analyzer, ...: 3 of each, ``--quick``
4; best of each), in this process, on one thread each:

- **the limit**: the FFT work the analyzer does, alone, on data already in memory: a block
  of the file's ``/ai`` (engineering units, float64, channel-major; 2^22 samples, the whole
  file if shorter) cut into the analyzer's segments (``WelchParams`` defaults: 8192 samples,
  50 % overlap, Hann), each windowed, transformed (``numpy.fft.rfft`` over a 2-D stack of
  segments) and multiplied into the cross-spectral sum of every channel pair (one batched
  real Gram product per batch). No I/O, no detrending, no carry-over, no moments; batches of
  16 and of 32 segments, the faster counts. The block is cycled until as many samples as the
  file holds are done (the same work as the analyzer's, timed over a similar span). Its rate
  in samples/s is expressed as file MB/s (times the file's bytes per sample).
- **the analyzer**: :func:`rig.analyze_session.stream` on the opened file, the streaming pass
  ``rig analyze`` makes (reading, Welch CSD, moments, W_b series); opening/validating the file
  (its probe child), interpreter start-up, the results (FRFs, coherences, model comparison:
  :func:`rig.analyze_session.compute` is timed too, once, after the last analyzer run, in the
  notes), figures and writing outputs
  are *not* included (they are in the end-to-end figure below).
- **end to end**: ``python -m rig analyze FILE --no-figures`` in a subprocess (start-up,
  probe, analysis, summary and exports; no figures: ``analyze_mb_per_s`` times it with figures).

value = analyzer MB/s / limit MB/s; target >= 0.5. The notes carry the 1-minute load average
before and after (the machine is shared: the ratio is the figure, the MB/s are context).
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import MB, child_env, met, record, run_measured

KEY = "analyze_fft_limit_ratio"
TARGET_RATIO = 0.5
LIMIT_BLOCK_SAMPLES = 1 << 22


def fft_work_s(x: np.ndarray, nperseg: int, noverlap: int, window: np.ndarray, batch: int) -> tuple[float, np.ndarray]:
    """Wall time (s) of the segment FFTs and cross-spectral sums of ``x`` (m, n) float64, and
    the sum ``G`` (n_f, 2m, 2m) of ``[Re X; Im X][Re X; Im X]^T`` (so the work is not dead code)."""
    m = x.shape[0]
    step = nperseg - noverlap
    n_f = nperseg // 2 + 1
    view = np.lib.stride_tricks.sliding_window_view(x, nperseg, axis=1)[:, ::step]
    n_seg = view.shape[1]
    w = np.empty((m, batch, nperseg))
    X = np.empty((m, batch, n_f), dtype=complex)
    Z = np.empty((n_f, 2 * m, batch))
    G = np.zeros((n_f, 2 * m, 2 * m))
    tmp = np.empty_like(G)
    t0 = time.perf_counter()
    for s0 in range(0, n_seg, batch):
        b = min(batch, n_seg - s0)
        wb, Xb, Zb = w[:, :b], X[:, :b], Z[:, :, :b]
        np.multiply(view[:, s0:s0 + b], window, out=wb)
        Xb = np.fft.rfft(wb, axis=-1, out=Xb)
        Zb[:, :m] = Xb.real.transpose(2, 0, 1)
        Zb[:, m:] = Xb.imag.transpose(2, 0, 1)
        G += np.matmul(Zb, Zb.transpose(0, 2, 1), out=tmp)
    return time.perf_counter() - t0, G


def _limit_block(path: Path) -> tuple[np.ndarray, dict]:
    from analysis.spectra import WelchParams
    from rig.session_blocks import iter_channel_blocks
    from rig.session_file import open_session

    with open_session(path) as sf:
        n = min(sf.n_samples, LIMIT_BLOCK_SAMPLES)
        x = np.empty((len(sf.names), n))
        for start, block in iter_channel_blocks(sf):
            if start >= n:
                break
            take = min(block.shape[1], n - start)
            x[:, start:start + take] = block[:, :take]
        p = WelchParams().resolved(sf.n_samples)
        facts = {"n_samples": sf.n_samples, "n_channels": len(sf.names), "fs_hz": sf.sample_rate_hz,
                 "nperseg": p.nperseg, "noverlap": p.noverlap, "window": p.window}
    return x, facts


def _time_limit(x: np.ndarray, facts: dict, batch: int) -> dict:
    """The FFT work over as many samples as the file holds (the in-memory block cycled), so the
    limit is timed over about the same span as the analyzer (a short best-of on a shared
    machine would pick a lucky moment)."""
    import scipy.signal

    window = scipy.signal.get_window(facts["window"], facts["nperseg"])
    passes = max(1, round(facts["n_samples"] / x.shape[1]))
    seconds = sum(fft_work_s(x, facts["nperseg"], facts["noverlap"], window, batch)[0] for _ in range(passes))
    return {"seconds": seconds, "batch": batch, "samples": passes * x.shape[1]}


def _time_analyzer(path: Path, with_compute: bool = True) -> dict:
    from rig.analyze_session import COMFORT_CHANNEL_LOCATION, AnalysisOptions, check_inputs, compute, stream
    from rig.session_file import open_session

    options = AnalysisOptions()
    t0 = time.perf_counter()
    with open_session(path) as sf:
        t1 = time.perf_counter()
        cols = check_inputs(sf, options)
        comfort = next((k for k, i in enumerate(cols) if sf.locations[i] == COMFORT_CHANNEL_LOCATION), None)
        acc, _, _ = stream(sf, cols, options, comfort)
        t2 = time.perf_counter()
        if with_compute:
            compute(sf, options)
        t3 = time.perf_counter()
    return {"seconds": t2 - t1, "compute_s": t3 - t2 if with_compute else None, "open_s": t1 - t0,
            "n_segments": acc.n_segments}


def measure(path: Path, repeats: int = 2, cli: bool = True) -> dict:
    """The three timings on ``path`` (see the module docstring); rates in file MB/s."""
    file_mb = path.stat().st_size / MB
    load_before = os.getloadavg()[0]
    x, facts = _limit_block(path)
    mb_per_sample = file_mb / facts["n_samples"]
    limits, analyzers = [], []
    n_runs = max(2, repeats)
    for k in range(n_runs):  # interleaved; the batch size of the limit alternates 16, 32
        limits.append(_time_limit(x, facts, (16, 32)[k % 2]))
        analyzers.append(_time_analyzer(path, with_compute=k == n_runs - 1))  # compute (a second pass): once
    block_samples = x.shape[1]
    del x
    lim = min(limits, key=lambda r: r["seconds"] / r["samples"])
    ana = min(analyzers, key=lambda r: r["seconds"])
    out = {"file_mb": file_mb, **facts, "load_average_1min_before": round(load_before, 2),
           "limit_mb_per_s": lim["samples"] / lim["seconds"] * mb_per_sample, "limit_batch": lim["batch"],
           "limit_block_samples": block_samples, "limit_samples_processed": lim["samples"],
           "limit_runs_s": [round(r["seconds"], 3) for r in limits],
           "analyzer_mb_per_s": file_mb / ana["seconds"], "analyzer_s": ana["seconds"], "open_s": ana["open_s"],
           "compute_mb_per_s": file_mb / analyzers[-1]["compute_s"], "compute_s": analyzers[-1]["compute_s"],
           "analyzer_runs_s": [round(r["seconds"], 3) for r in analyzers], "n_segments": ana["n_segments"]}
    if cli:
        with tempfile.TemporaryDirectory(prefix="bench-limit-out-") as out_dir:
            proc = run_measured([sys.executable, "-m", "rig", "analyze", str(path), "--out", str(Path(out_dir) / "a"),
                                 "--no-figures", "-q"], env=child_env(), timeout_s=3600)
        if proc["returncode"] != 0:
            tail = proc["stderr"].strip().splitlines()[-1:] or [""]
            raise RuntimeError(f"rig analyze {path.name} exited {proc['returncode']}: {tail[0][:200]}")
        out.update({"cli_s": proc["wall_s"], "cli_mb_per_s": file_mb / proc["wall_s"],
                    "cli_peak_rss_mb": proc["peak_rss_mb"]})
    out["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    out["ratio"] = out["analyzer_mb_per_s"] / out["limit_mb_per_s"]
    return out


def run(quick: bool = False) -> list[dict]:
    from bench.gen_session import generate

    size_mb = 120.0 if quick else 2000.0
    with tempfile.TemporaryDirectory(prefix="bench-analyze-limit-") as tmp:
        path = Path(tmp) / f"session-{int(size_mb)}mb.h5"
        facts = generate(path, size_mb)
        d = measure(path, repeats=4 if quick else 3)
        path.unlink()
    d["generate_s"] = facts["wall_s"]
    notes = (f"{d['file_mb']:.0f} MB session ({d['n_samples'] / d['fs_hz'] / 3600:.2f} h, {d['n_channels']} channels "
             f"at {d['fs_hz']:g} Hz, generated){'; --quick: 120 MB instead of 2 GB' if quick else ''}; "
             f"analyzer (rig.analyze_session.stream: the streaming pass, reading, CSD, moments, W_b series; no "
             f"start-up, no file probe, no figures) {d['analyzer_mb_per_s']:.0f} MB/s ({d['analyzer_s']:.2f} s); "
             f"with the results (compute: FRFs, coherences, model comparison, summary) "
             f"{d['compute_mb_per_s']:.0f} MB/s ({d['compute_s']:.2f} s); FFT work alone "
             f"(window, rfft, all cross-spectra; a block of {d['limit_block_samples']} samples in memory, cycled "
             f"to the file's {d['n_samples']}, batches of {d['limit_batch']}) {d['limit_mb_per_s']:.0f} MB/s; end to end `rig analyze --no-figures` "
             f"{d['cli_mb_per_s']:.0f} MB/s ({d['cli_s']:.1f} s, peak RSS {d['cli_peak_rss_mb']:.0f} MB); "
             f"1-min load average {d['load_average_1min_before']:g} before, {d['load_average_1min_after']:g} after")
    return [record(KEY, "rig analyze throughput / FFT-only throughput (same data, same run)", d["ratio"],
                   "of the FFT-only rate", "the segment FFTs and cross-spectra alone, data in memory",
                   d["limit_mb_per_s"], "MB/s", d["ratio"], "analyzer / FFT work alone",
                   f">= {TARGET_RATIO:g}", met(d["ratio"], ">=", TARGET_RATIO), notes, quick,
                   **{k: v for k, v in d.items() if k != "ratio"})]


if __name__ == "__main__":  # python -m bench.bench_analyze_limit FILE: measure an existing session file
    import json

    print(json.dumps(measure(Path(sys.argv[1]), cli="--no-cli" not in sys.argv), indent=2))
