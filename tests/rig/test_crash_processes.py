"""Real processes, real signals, real files: `rig run --realtime` killed, interrupted,
terminated, starved of disk; a reader opening the file while it is written."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from signal_endings import SESSION

ROOT = Path(__file__).resolve().parents[2]


def rig_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def run_rig(*args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rig", *map(str, args)], cwd=ROOT, env=rig_env(),
                          capture_output=True, text=True, timeout=timeout)

resource = pytest.importorskip("resource")

FS = 2000.0
SHORT_SESSION = SESSION  # 30 s at 2 kHz (tests/signal_endings.py): a signal finds it running


def start_rig(tmp_path, *extra, preexec_fn=None):
    session = tmp_path / "session.toml"
    session.write_text(SHORT_SESSION)
    out = tmp_path / "s.h5"
    proc = subprocess.Popen([sys.executable, "-m", "rig", "run", session, "--out", out, "--no-plot", *extra],
                            cwd=ROOT, env=rig_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=preexec_fn)
    return proc, out


def watch(out, seconds, startup_s=90.0):
    """Read the file with SWMR while it is written, for ``seconds`` after the first samples
    appear (start-up may be slow on a loaded machine); returns [(wall time, samples)] seen."""
    seen, t_end = [], time.monotonic() + startup_s
    f = None
    while time.monotonic() < t_end:
        try:
            if f is None:
                f = h5py.File(out, "r", libver="latest", swmr=True)
            ds = f["ai"]
            ds.refresh()
            seen.append((time.monotonic(), ds.shape[0]))
            if ds.shape[0] > 0 and seen[0][1] == 0 or len(seen) == 1 and ds.shape[0] > 0:
                if t_end > time.monotonic() + seconds:
                    t_end = time.monotonic() + seconds
        except (OSError, KeyError):  # not created yet, or not yet in SWMR mode: open again
            if f is not None:
                f.close()
                f = None
        time.sleep(0.05)
    if f is not None:
        f.close()
    return seen


def planned_drive(out, n, duration_s=None):
    """The planned drive regenerated independently from the session's config files."""
    from rig.config import load_config
    from rig.setup import excitation_spec
    from signals.drive import Excitation

    overrides = {"session.duration_s": duration_s} if duration_s else {}
    cfg = load_config(None, out.parent / "session.toml", overrides)
    return Excitation(excitation_spec(cfg)).block(0, n)[1]


def test_sigkill_leaves_a_readable_file_missing_at_most_the_last_second(tmp_path):
    proc, out = start_rig(tmp_path, "--realtime")
    try:
        seen = watch(out, 3.0)
        t_kill = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL
    seen = [(t, n) for t, n in seen if n > 0]
    assert len(seen) > 10, "a reader could follow the file while it was written"
    assert all(b[1] >= a[1] for a, b in zip(seen, seen[1:]))
    # the device started no later than any t - n/fs seen: so it had played at least this much
    t0_latest = min(t - n / FS for t, n in seen)
    played = (t_kill - t0_latest) * FS
    with h5py.File(out, "r", libver="latest", swmr=True) as f:
        assert f.attrs["status"] == "recording"
        n = f["ai"].shape[0]
        ao, ai = f["ao"][:n], f["ai"][:]
        names = [str(x) for x in f["ai"].attrs["names"]]
    assert n >= seen[-1][1]  # nothing flushed was lost
    assert n >= played - FS, (n, played)
    planned = planned_drive(out, n)
    np.testing.assert_allclose(ao, planned, rtol=1e-6, atol=1e-7)  # every sample is intact
    assert np.max(np.abs(ai[:, names.index("drive_front_loopback")] - planned[:, 0])) < 1e-3
    # rig analyze recovers the crashed file (one line), then reads the cut-short file and says so
    res = run_rig("analyze", out, "--out", tmp_path / "a", timeout=120)
    assert res.returncode == 0, res.stderr
    (line,) = [x for x in res.stderr.splitlines() if "recovered (the writer was gone" in x]
    assert str(out) in line and "'recording'" in line and f"{n} samples kept" in line
    assert "cut short" in res.stderr and "'recovered'" in res.stderr
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["cut_short"] is True and summary["n_samples"] == n
    with h5py.File(out, "r") as f:  # a plain reader opens it now
        assert f.attrs["status"] == "recovered" and f["ai"].shape[0] == n


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_ramps_down_and_exits_1_within_a_second(tmp_path, sig):
    proc, out = start_rig(tmp_path, "--realtime")
    try:
        seen = watch(out, 2.0)
        assert seen and seen[-1][1] > 0
        t_sig = time.monotonic()
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=10)
        dt = time.monotonic() - t_sig
    finally:
        proc.kill()
    assert proc.returncode == 1, stderr
    assert dt < 1.0, dt
    name = signal.Signals(sig).name
    assert f"interrupted by {name}" in stderr and "Traceback" not in stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "aborted" and f.attrs["abort_reason"] == f"interrupted by {name}"
        ao = f["ao"][:]
        events = [(float(t), k.decode(), d.decode()) for t, k, d in f["events"][:]]
    assert np.all(ao[-20:] == 0.0)  # the last commanded samples are zero
    (abort_t,) = [t for t, k, d in events if k == "abort" and name in d]
    a = int(round(abort_t * FS))
    assert len(ao) <= a + int(0.5 * FS)  # zero within ramp_down_max_s of the request
    planned = planned_drive(out, len(ao))
    np.testing.assert_allclose(ao[:a], planned[:a], rtol=1e-6, atol=1e-7)
    ok = np.abs(planned[a:, 0]) > 0.02 * np.abs(planned[:, 0]).max()
    gain = ao[a:, 0][ok] / planned[a:, 0][ok]
    idx = np.flatnonzero(ok)
    assert gain[0] > 0.9 and gain[-1] < 0.2  # it went down ...
    per_sample = -np.diff(gain) / np.diff(idx)
    assert np.all(per_sample >= -1e-4) and per_sample.max() < 0.02  # ... along a ramp, not a step
    assert any(k == "amplifier" and "disabled" in d for _, k, d in events)


def _limit_file_size(limit):
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    return apply


def test_full_disk_still_ramps_down_and_closes_the_file(tmp_path):
    """A real OS limit (RLIMIT_FSIZE, EFBIG like ENOSPC for the writer) on a virtual-clock run."""
    proc, out = start_rig(tmp_path, "--duration", "120", preexec_fn=_limit_file_size(7_000_000))
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    assert "disk full" in stderr and "Traceback" not in stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "aborted" and "disk full" in f.attrs["abort_reason"]
        ao = f["ao"][:]
        n_ai = f["ai"].shape[0]
        kinds = [k.decode() for k in f["events"]["kind"]]
    assert "abort" in kinds and kinds[-1] == "stop"
    assert np.all(ao[-1] == 0.0) and n_ai == len(ao)  # the ramp-down itself is in the reserve
    planned = planned_drive(out, len(ao), 120.0)
    a = len(ao) - int(0.5 * FS)
    np.testing.assert_allclose(ao[:a], planned[:a], rtol=1e-6, atol=1e-7)
    assert os.path.getsize(out) < 7_000_000


WRITE_FAIL_SCRIPT = """
import json, os, resource, sys
import numpy as np
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), resource.RLIM_INFINITY))
from rig.config import load_config
from rig.runner import prepare, run_prepared
cfg = load_config(None, None, {"session.duration_s": 120.0})
box = {}
r = run_prepared(prepare(cfg, sys.argv[2]), runner_hook=lambda run: box.update(runner=run),
                 recorder_options={"reserve_bytes": 0})
sim = box["runner"].backend.extras["rig"]
tail = np.concatenate(list(sim.played_tail))
print(json.dumps({"status": r.status, "kind": r.abort_kind, "reason": r.abort_reason,
                  "poisoned": r.recorder.poisoned, "amplifier": sim.amplifier_enabled,
                  "last": tail[-1].tolist(), "gain_steps": np.abs(np.diff(tail[-600:, 0])).max()}))
sys.stdout.flush()
os._exit(1)
"""


def test_write_failure_without_reserve_still_ramps_and_leaves_the_reason(tmp_path):
    """The guard switched off: libhdf5's own write fails (EFBIG). The drive still ramps down,
    the amplifier goes off, the reason goes to the side file, the flushed part stays readable."""
    out = tmp_path / "wf.h5"
    script = tmp_path / "wf.py"
    script.write_text(WRITE_FAIL_SCRIPT)
    res = subprocess.run([sys.executable, script, "3000000", out], cwd=ROOT, env=rig_env(), capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 1, res.stderr
    info = json.loads(res.stdout.strip().splitlines()[-1])
    assert info["status"] == "aborted" and info["kind"] == "write-error" and info["poisoned"]
    assert "File too large" in info["reason"]
    assert info["last"] == [0.0, 0.0] and info["amplifier"] is False
    side = (tmp_path / "wf.h5.status.txt").read_text()
    assert "status = aborted" in side and "File too large" in side
    # rig recover: a plain readable file with the true status and reason and the flushed extent
    with h5py.File(out, "r", libver="latest", swmr=True) as f:
        flushed = f["ai"].shape[0]
    rec = run_rig("recover", out, timeout=120)
    assert rec.returncode == 0 and "'aborted'" in rec.stdout, rec.stdout + rec.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "recovered" and f.attrs["status_before_recovery"] == "aborted"
        assert "File too large" in f.attrs["abort_reason"]
        assert f["ai"].shape[0] == flushed > 0 and int(f.attrs["recovered_n_samples"]) <= flushed
    ana = run_rig("analyze", out, "--out", tmp_path / "a", timeout=120)
    assert ana.returncode == 0, ana.stderr
    assert "Traceback" not in ana.stderr and "cut short" in ana.stderr
