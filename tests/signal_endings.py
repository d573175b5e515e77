"""Helpers for the signal-ending tests: `rig run` under a pseudo-terminal (its controlling
terminal, so closing the master side is a real hang-up), a reader that waits for the first
samples, and the checks every aborted ending must pass."""
from __future__ import annotations

import os
import pty
import select
import signal
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: the session every signal-ending run uses: 30 s at 2 kHz, so that a signal finds it running
SESSION = """
[session]
duration_s = 30.0
sample_rate_hz = 2000.0
block_size = 200
seed = 4
ramp_s = 0.5
"""


def child_env(extra: dict | None = None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra or {})
    return env


class PtyProcess:
    """``python -m rig ARGS`` with a new pseudo-terminal as stdin/stdout/stderr and controlling
    terminal (pty.fork: the child is a session leader). ``hang_up()`` closes the master side,
    as a closed terminal window or a dropped SSH connection does."""

    def __init__(self, args, env: dict):
        self.output = bytearray()
        argv = [sys.executable, "-m", "rig", *map(str, args)]
        self.pid, self.master = pty.fork()
        if self.pid == 0:  # the child: never returns
            try:
                os.chdir(ROOT)
                os.execve(sys.executable, argv, env)
            finally:
                os._exit(127)
        self._open = True
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()
        self.status: int | None = None

    def _drain(self) -> None:
        while self._open:
            if not select.select([self.master], [], [], 0.02)[0]:
                continue
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            if not chunk:
                return
            self.output += chunk

    def hang_up(self) -> None:
        """Close the master side. The reader thread stops first: a ``read`` in progress would
        hold the terminal open, and the kernel hangs up only when the last reference goes."""
        self._open = False
        self._reader.join(1.0)
        os.close(self.master)

    def send(self, sig) -> None:
        os.kill(self.pid, sig)

    def wait(self, timeout_s: float) -> int | None:
        """Exit status (or -signal), None if still running after ``timeout_s`` (0: just look)."""
        if self.status is not None:
            return self.status
        t_end = time.monotonic() + timeout_s
        while True:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.status = os.waitstatus_to_exitcode(status)
                return self.status
            if time.monotonic() >= t_end:
                return None
            time.sleep(0.005)

    def kill(self) -> None:
        if self.status is None:
            try:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
        if self._open:
            self.hang_up()


def wait_for_samples(out: Path, n_min: int, timeout_s: float = 120.0, proc: "PtyProcess | None" = None) -> int:
    """Follow the file (SWMR) until it holds at least ``n_min`` input samples; returns the count
    (fails at once, with the child's output, if ``proc`` has ended)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if proc is not None and proc.wait(0.0) is not None:
            raise AssertionError(f"rig run ended early ({proc.status}): {bytes(proc.output)[-3000:]!r}")
        try:
            with h5py.File(out, "r", libver="latest", swmr=True) as f:
                n = f["ai"].shape[0]
            if n >= n_min:
                return n
        except (OSError, KeyError):
            pass
        time.sleep(0.1)
    said = bytes(proc.output)[-3000:] if proc is not None else b""
    raise AssertionError(f"{out}: fewer than {n_min} samples after {timeout_s} s; rig run said {said!r}")


def read_ending(out: Path) -> dict:
    with h5py.File(out, "r") as f:
        return {"status": str(f.attrs["status"]), "reason": str(f.attrs["abort_reason"]), "ao": f["ao"][:],
                "events": [(float(t), k.decode(), d.decode()) for t, k, d in f["events"][:]]}


def assert_ramped_to_zero(ao: np.ndarray, abort_t: float, fs: float, ramp_max_s: float) -> None:
    """The drive after the abort request falls smoothly to exact zeros within ``ramp_max_s``."""
    a = int(round(abort_t * fs))
    assert len(ao) > a, "the drive ended before the abort request"
    assert np.all(ao[-20:] == 0.0), ao[-20:]                      # the D/A is left at exactly 0 V
    assert len(ao) <= a + int(ramp_max_s * fs) + 1                # zero within ramp_down_max_s
    before = np.abs(ao[max(0, a - int(0.5 * fs)):a]).max()
    assert before > 0.01, "there was a drive to ramp down"
    tail = np.abs(ao[a:])
    # no step: between neighbouring samples the drive changes by a small part of its level
    steps = np.abs(np.diff(ao[a - 1:], axis=0)).max()
    assert steps < 0.25 * before, (steps, before)
    # a falling envelope: the last tenth of the ramp is far below the level at the request
    n = len(tail)
    assert tail[int(0.9 * n):].max() < 0.1 * before


def start_realtime_session(folder: Path, *extra) -> tuple["PtyProcess", Path]:
    """Write :data:`SESSION` into ``folder`` and start ``rig run --realtime`` on it under a
    pseudo-terminal, HOME and XDG_STATE_HOME inside ``folder``; returns (process, output file)."""
    folder = Path(folder)
    (folder / "session.toml").write_text(SESSION)
    out = folder / "s.h5"
    env = child_env({"HOME": str(folder), "XDG_STATE_HOME": str(folder / "state")})
    proc = PtyProcess(["run", folder / "session.toml", "--out", out, "--no-plot", "--realtime", *extra], env)
    return proc, out
