"""The session path at scale (issue 20): all 16 inputs at 10 kHz through the live view, every
sample in the file; and the recorder's wall-clock flush policy still leaves a recoverable file
with all but the last flush interval after SIGKILL. Real Qt window (offscreen), real HDF5 files,
a real child process killed by a real signal."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "examples" / "sim-rig-16ch.toml"
SESSION = ROOT / "examples" / "control-16ch-10khz.toml"


def test_16_inputs_at_10khz_through_the_live_view_lose_no_sample(qtbot, tmp_path):
    pytest.importorskip("pytestqt")
    from PySide6 import QtCore

    from rig.config import load_config
    from rig.gui_run import run_with_gui
    from rig.runner import prepare
    from rig.setup import excitation_spec
    from signals.drive import Excitation

    cfg = load_config(RIG, SESSION, {"session.duration_s": 10.0, "controller.mode": "off"})
    assert len(cfg.channels) == 16 and cfg.session.sample_rate_hz == 10000.0
    out = tmp_path / "s16.h5"
    prepared = prepare(cfg, out)  # virtual clock: the machinery (queue, recorder, live bus) at full speed
    seen = {}

    def on_window(window, controller):
        seen["window"] = window
        controller.start()
        timer = QtCore.QTimer(window)
        timer.timeout.connect(lambda: window.close() if controller.finished else None)
        timer.start(100)

    result = run_with_gui(prepared, on_window=on_window)
    assert result.status == "completed", result.abort_reason
    n = cfg.n_samples
    assert n == 100_000
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "completed" and int(f.attrs["n_samples_recorded"]) == n
        ai, ao, t = f["ai"][:], f["ao"][:], f["time"][:]
        names = [str(x) for x in f["ai"].attrs["names"]]
        kinds = {k.decode() for k in f["events"]["kind"]}
    assert ai.shape == (n, 16) and ao.shape == (n, 2) and np.all(np.isfinite(ai))
    np.testing.assert_allclose(np.diff(t), 1e-4, rtol=1e-9)  # no gap, no repeat
    assert not kinds & {"underrun", "overrun", "write-error", "disk-full"}
    planned = Excitation(excitation_spec(cfg)).block(0, n)[1]  # the drive regenerated independently
    np.testing.assert_allclose(ao, planned, rtol=1e-6, atol=1e-7)
    for name, col in (("drive_front_loopback", 0), ("drive_rear_loopback", 1)):
        assert np.max(np.abs(ai[:, names.index(name)] - planned[:, col])) < 1e-3  # ADC step 0.3 mV
    assert prepared.live_bus.dropped + len(prepared.live_bus.drain()) < n // cfg.session.block_size
    # the flush policy: on time / per chunk of rows, not per block
    assert result.recorder.n_flushes < n // cfg.session.block_size


KILLED_WRITER = r"""
import sys, time
import numpy as np
from rig.recorder import SessionRecorder
fs, block, n_ai = 10000.0, 1000, 16
rec = SessionRecorder(sys.argv[1], {"sample_rate_hz": fs}, {"names": [f"c{i}" for i in range(n_ai)],
                      "units": ["V"] * n_ai, "sensitivity_v_per_unit": [1.0] * n_ai, "locations": ["x"] * n_ai},
                      ["a", "b"], chunk_samples=5000, reserve_bytes=0)
t0 = time.monotonic()
for k in range(10_000):
    start = k * block
    rows = np.arange(start, start + block)[:, None]
    rec.write_input(start, (rows + np.arange(n_ai)[None, :] / 100.0).astype("f4"))
    rec.write_output(start, np.hstack([rows, -rows]).astype(float) / 1e6, np.hstack([rows, rows]) / 1e9)
    print(start + block, flush=True)
    time.sleep(max(0.0, t0 + (k + 1) * block / fs - time.monotonic()))  # the pace of a real-time session
"""


def test_sigkill_loses_at_most_the_last_flush_interval(tmp_path):
    from rig.recorder import FLUSH_INTERVAL_S
    from rig.recover import recover

    script = tmp_path / "writer.py"
    script.write_text(KILLED_WRITER)
    out = tmp_path / "k.h5"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "HOME": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, str(script), str(out)], stdout=subprocess.PIPE, text=True, env=env)
    written = 0
    try:
        deadline = time.monotonic() + 120
        while written < 30_000 and time.monotonic() < deadline:  # 3 s of a 10 kHz session
            line = proc.stdout.readline()
            if not line:
                break
            written = int(line)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL and written >= 30_000
    got = recover(out)
    assert got is not None
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "recovered"
        n = int(f.attrs["recovered_n_samples"])
        ai, ao, t = f["ai"][:n], f["ao"][:n], f["time"][:n]
    # flushed every FLUSH_INTERVAL_S (0.5 s = 5000 samples here) or per chunk (5000 rows): no more is lost
    assert n >= written - FLUSH_INTERVAL_S * 10000.0, (n, written)
    rows = np.arange(n)
    np.testing.assert_array_equal(ai, (rows[:, None] + np.arange(16)[None, :] / 100.0).astype("f4"))
    np.testing.assert_allclose(ao[:, 0], rows / 1e6, rtol=1e-6)
    np.testing.assert_allclose(t, rows / 1e4, rtol=1e-12)
