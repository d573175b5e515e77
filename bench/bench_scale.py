"""[session_16ch_10khz_lost_samples] The session path at scale: 16 inputs at 10 kHz, real time,
the live view open and the closed-loop controller running.

``examples/control-16ch-10khz.toml`` on ``examples/sim-rig-16ch.toml`` (all 16 inputs of the
USB-AD16f, MIMO random force control), prepared with ``realtime=True`` (``rig run --realtime``:
the simulated rig plays by the wall clock, an output buffer that runs dry is an underrun, as on
hardware) and run under the live view (:func:`rig.gui_run.run_with_gui`, a real Qt window,
``QT_QPA_PLATFORM=offscreen``) with its control panel; Start is pressed 1.5 s after the window
opened (once it has been drawn, as an operator would) and the window closes when the session
has ended. Full run: 600 s; ``--quick``: 60 s (the control plan's
shortest fit).

Value: samples lost = samples expected (``duration_s x sample_rate_hz``) minus the samples the
file holds contiguously and finite (``n_samples_recorded``, /ai rows without a NaN fill), and for
a session that did not complete, minus everything from the sample at which its abort was
requested (an underrun leaves a gap in the drive even where the file goes on):
an underrun or overrun ends a real-time session (the rest is lost), a recorder queue full for
``queue_wait_s`` ends it ("cannot keep up"), blocks left unwritten by the bounded drain or
writes dropped by the disk guard shorten the file. Those counts are reported too, with the
/events of those kinds and the live bus's dropped display blocks (the view, not the data).
Baseline: the samples expected (target: 0 lost).

Details: per-block CPU and wall time of each stage (:mod:`bench.stage_timing`), the recorder
queue's and live bus's largest depth (sampled every 20 ms), the flushes, how far the input fell
behind the device at most (``max_input_lag_s``: the output's lead counts from the device's play
position, :mod:`rig.play_clock`, so a late input thread no longer starves it), the process's CPU
share (of one core) over the session and the load average.
"""
from __future__ import annotations

import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from bench.common import ROOT, met, record

KEY = "session_16ch_10khz_lost_samples"
FIGURE = "16 inputs at 10 kHz, --realtime, live view and random control: samples lost"
RIG = ROOT / "examples" / "sim-rig-16ch.toml"
SESSION = ROOT / "examples" / "control-16ch-10khz.toml"
START_AFTER_MS = 1500  # the operator presses Start once the window has been drawn
LOSS_KINDS = ("underrun", "overrun", "input-lag", "write-error", "disk-full", "device-lost", "timeout")


def _count_finite_rows(path: Path, n: int) -> int:
    """Leading rows of /ai (up to ``n``) without a non-finite value (NaN = the fill of an unwritten row)."""
    import h5py

    with h5py.File(path, "r") as f:
        ai = f["ai"]
        step = max(ai.chunks[0] if ai.chunks else 1, 1 << 16)
        for start in range(0, min(n, ai.shape[0]), step):
            block = ai[start:min(start + step, n)]
            bad = ~np.all(np.isfinite(block), axis=1)
            if bad.any():
                return start + int(np.argmax(bad))
        return min(n, ai.shape[0])


def session_at_scale(duration_s: float, out: Path, gui: bool = True, control: bool = True,
                     realtime: bool = True) -> dict:
    """One real-time session as described in the module docstring; returns its figures."""
    import psutil

    from bench.stage_timing import StageTimes, instrument
    from rig.config import load_config
    from rig.runner import prepare

    overrides = {"session.duration_s": float(duration_s)}
    if not control:
        overrides["controller.mode"] = "off"
    cfg = load_config(RIG, SESSION, overrides)
    prepared = prepare(cfg, out, realtime=realtime)
    times = StageTimes()
    state = {"runner": None, "max_queue": 0, "max_bus": 0, "stop": threading.Event()}

    def monitor():
        while not state["stop"].wait(0.02):
            r = state["runner"]
            if r is not None:
                state["max_queue"] = max(state["max_queue"], r._rec_q.qsize())
                state["max_bus"] = max(state["max_bus"], len(prepared.live_bus._q))

    def hook(runner):
        state["runner"] = runner
        instrument(runner, times)

    proc = psutil.Process()
    mon = threading.Thread(target=monitor, daemon=True)
    mon.start()
    main_tid = threading.main_thread().native_id
    threads0 = {t.id: t.user_time + t.system_time for t in proc.threads()}
    cpu0, t0 = proc.cpu_times(), time.perf_counter()
    if gui:
        result = _run_with_gui(prepared, hook)
    else:
        from rig.runner import run_prepared

        result = run_prepared(prepared, runner_hook=hook)
    wall = time.perf_counter() - t0
    cpu1 = proc.cpu_times()
    main_cpu_s = next((t.user_time + t.system_time - threads0.get(t.id, 0.0) for t in proc.threads()
                       if t.id == main_tid), float("nan"))  # the Qt main thread: the live view
    state["stop"].set()
    mon.join(1.0)
    runner = state["runner"]
    cpu_s = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    import h5py

    with h5py.File(out, "r") as f:
        n_recorded = int(f.attrs.get("n_samples_recorded", 0))
        status = str(f.attrs["status"])
        kinds = [k.decode() if isinstance(k, bytes) else str(k) for k in f["events"]["kind"]]
        time_ok = bool(f["time"].shape[0] >= n_recorded)
        if n_recorded:
            t = f["time"][:n_recorded]
            time_ok = time_ok and bool(np.allclose(np.diff(t), 1.0 / cfg.session.sample_rate_hz, rtol=1e-6))
    finite = _count_finite_rows(out, n_recorded)
    expected = cfg.n_samples
    # a real-time session that did not complete lost everything from its abort on (an underrun is a
    # gap in the drive even where the file goes on: the rig was not driven as planned)
    abort_at = expected if result.status == "completed" else int(getattr(runner, "_abort_sample", 0) or 0)
    n_blocks = -(-expected // cfg.session.block_size)
    return {"cfg": cfg, "status": status, "abort_reason": result.abort_reason, "expected": expected,
            "n_recorded": n_recorded, "n_finite": finite, "lost": expected - min(n_recorded, finite, abort_at), "abort_sample": abort_at, "abort_kind": result.abort_kind,
            "time_contiguous": time_ok, "loss_events": {k: kinds.count(k) for k in LOSS_KINDS if k in kinds},
            "dropped_blocks": runner.dropped_blocks if runner else None,
            "recorder_dropped_writes": result.recorder.dropped_writes if result.recorder else None,
            "bus_dropped": prepared.live_bus.dropped, "max_queue": state["max_queue"],
            "queue_capacity": runner._rec_q.maxsize if runner else None, "max_bus": state["max_bus"],
            "flushes": getattr(result.recorder, "n_flushes", None), "wall_s": wall, "cpu_s": cpu_s, "main_cpu_s": main_cpu_s,
            "stages": times.per_block_ms(n_blocks), "machinery_cpu_s": times.machinery_cpu_s(),
            "n_blocks": n_blocks, "file_mb": out.stat().st_size / 1e6,
            "max_input_lag_s": (runner.max_input_lag_seen / cfg.session.sample_rate_hz) if runner else None, "controlled": hasattr(prepared.excitation, "plan")}


def _run_with_gui(prepared, hook):
    """:func:`rig.gui_run.run_with_gui` with the session started at once and the window closed
    when it has ended (the way an operator would: Start, wait, close)."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6 import QtCore

    import rig.gui_run as gui_run

    def on_window(window, controller):
        original = controller._hook

        def chained(runner):
            hook(runner)
            original(runner)

        controller._hook = chained
        QtCore.QTimer.singleShot(START_AFTER_MS, controller.start)  # Start pressed once the window is up
        timer = QtCore.QTimer(window)
        timer.setInterval(200)
        timer.timeout.connect(lambda: window.close() if controller.finished else None)
        timer.start()

    return gui_run.run_with_gui(prepared, on_window=on_window)


def run(quick: bool = False) -> list[dict]:
    duration_s = 60.0 if quick else 600.0
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-scale-") as tmp:
        res = session_at_scale(duration_s, Path(tmp) / "scale.h5")
    load1 = os.getloadavg()[0]
    cfg = res["cfg"]
    fs = cfg.session.sample_rate_hz
    stages = res["stages"]
    machinery_ms = 1e3 * res["machinery_cpu_s"] / res["n_blocks"]
    notes = (f"{duration_s:g} s at {fs:g} Hz, {len(cfg.channels)} inputs, block {cfg.session.block_size}, "
             f"{'random control' if res['controlled'] else 'open loop'}, live view (Qt offscreen); status "
             f"{res['status']}{': ' + res['abort_reason'] if res['abort_reason'] else ''}; {res['n_recorded']} of "
             f"{res['expected']} samples recorded; recorder queue max {res['max_queue']}/{res['queue_capacity']}, "
             f"live bus max {res['max_bus']} (dropped {res['bus_dropped']} display blocks); the input at most "
             f"{res['max_input_lag_s']:.2f} s behind the device; session machinery "
             f"{machinery_ms:.2f} ms CPU per {1e3 * cfg.session.block_size / fs:g} ms block; process CPU "
             f"{100 * res['cpu_s'] / res['wall_s']:.0f} % of one core (the live view's main thread "
             f"{100 * res['main_cpu_s'] / res['wall_s']:.0f} %); load {load0:.1f} -> {load1:.1f}")
    if quick:
        notes += "; --quick: 60 s instead of 600 s"
    lost = int(res["lost"])
    return [record(KEY, FIGURE, lost, "samples", "samples expected (duration x rate)", res["expected"], "samples",
                   lost / res["expected"], "share of the samples lost", "0", met(lost, "<=", 0), notes, quick,
                   duration_s=duration_s, sample_rate_hz=fs, n_inputs=len(cfg.channels),
                   block_size=cfg.session.block_size, status=res["status"], abort_reason=res["abort_reason"],
                   n_samples_recorded=res["n_recorded"], abort_sample=res["abort_sample"],
                   abort_kind=res["abort_kind"], n_finite_rows=res["n_finite"],
                   time_contiguous=res["time_contiguous"], loss_events=res["loss_events"],
                   runner_dropped_blocks=res["dropped_blocks"], recorder_dropped_writes=res["recorder_dropped_writes"],
                   live_bus_dropped_blocks=res["bus_dropped"], max_queue_depth=res["max_queue"],
                   queue_capacity=res["queue_capacity"], max_live_bus_depth=res["max_bus"],
                   recorder_flushes=res["flushes"], max_input_lag_s=res["max_input_lag_s"], wall_s=res["wall_s"], process_cpu_s=res["cpu_s"],
                   cpu_share_of_one_core=res["cpu_s"] / res["wall_s"],
                   main_thread_cpu_share=res["main_cpu_s"] / res["wall_s"], machinery_cpu_ms_per_block=machinery_ms,
                   stages_per_block=stages, file_mb=res["file_mb"], controlled=res["controlled"],
                   load_average_start=load0, load_average_end=load1)]
