"""Where the live view's blocks come from (no Qt).

- :class:`BusSource`: a running session in this process; drains the bounded
  :class:`rig.session_types.LiveBus` (the input thread never waits for the viewer: the bus drops
  its oldest block when full and counts it).
- :class:`FileSource`: a session file, checked like ``rig analyze`` checks it (libhdf5 walks
  it in a child process first, then :func:`rig.session_file._validate`), opened read-only
  *without* HDF5 file locking (a locking reader would stop the recorder from re-opening the
  file to write its final status), with SWMR while it is being written. While the file says
  ``status = "recording"`` it follows the writer (``Dataset.refresh()``), skipping ahead if
  it falls more than ``max_lag_s`` behind, and gives up after ``stale_s`` without a new
  sample (a writer that crashed); a finished file is replayed at ``speed`` times real time
  (0: all at once). A read error (a corrupt chunk) ends the source: ``error`` holds one
  line naming the file, ``finished`` is true.

Every source has ``poll() -> list[(start, volts)]``, ``status()`` (state text),
``finished`` and ``dropped_blocks`` (display frames lost) and ``events()``.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import h5py
import numpy as np

from rig.outpath import dead_writer
from rig.recorder import read_status


class BusSource:
    """Blocks of a running :class:`rig.session.SessionRunner` (``runner_ref()`` may be None before start)."""

    def __init__(self, live_bus, runner_ref, out_path: Path | None = None, finished_ref=None):
        self.bus = live_bus
        self.runner_ref = runner_ref
        self.out_path = Path(out_path) if out_path else None
        self.finished_ref = finished_ref or (lambda: False)

    def poll(self) -> list:
        return self.bus.drain()

    @property
    def dropped_blocks(self) -> int:
        return self.bus.dropped

    @property
    def finished(self) -> bool:
        return bool(self.finished_ref())

    def status(self) -> str:
        runner = self.runner_ref()
        return runner.state.value if runner is not None else "idle"

    def acquired(self) -> int | None:
        runner = self.runner_ref()
        return runner.acquired if runner is not None else None

    def health(self) -> dict[str, str]:
        """Channels the runner's health monitor flags ("dead", "stuck"); empty while all are well."""
        runner = self.runner_ref()
        status = getattr(runner, "health", None) or {}
        return {name: v for name, v in status.items() if v in ("dead", "stuck")}

    def events(self) -> list:
        runner = self.runner_ref()
        return list(runner.events) if runner is not None else []

    def file_size(self) -> int | None:
        try:
            return os.path.getsize(self.out_path) if self.out_path else None
        except OSError:
            return None


def open_swmr(path: Path) -> h5py.File:
    """Read-only, no file lock, SWMR while a writer holds the file (:func:`rig.session_file.open_h5`)."""
    from rig.session_file import open_h5

    return open_h5(Path(path))


MAX_POLL_ROWS = 1 << 19  # rows read per poll at most (a replay "all at once" of a long file takes a few)
READ_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError, IndexError)


class FileSource:
    """Blocks of a session file (follow while recording, else replay); see module docstring."""

    def __init__(self, path: str | Path, speed: float = 1.0, block_samples: int = 200, max_lag_s: float = 5.0,
                 clock=time.monotonic, stale_s: float = 20.0):
        from rig.session_file import SessionFileError, probe_file, validate_open_file as _validate

        self.path = Path(path)
        if not self.path.exists():
            raise SessionFileError(f"{self.path}: file not found")
        if self.path.is_dir():
            raise SessionFileError(f"{self.path}: is a directory, not a session file")
        if not self.path.is_file():
            raise SessionFileError(f"{self.path}: not a regular file (a device or a pipe is not a session file)")
        probe_file(self.path)
        h5 = open_swmr(self.path)
        try:
            self.sf = _validate(self.path, h5)
        except SessionFileError:
            h5.close()
            raise
        except Exception as exc:  # noqa: BLE001 - corrupt internals surface as many exception types
            h5.close()
            raise SessionFileError(f"{self.path}: corrupt session file ({type(exc).__name__})") from None
        self.error: str | None = None
        self.stale_s = float(stale_s)
        self._grew_at: float | None = None
        self._last_avail = -1
        self.following = self.sf.status == "recording"
        self.final_status = None if self.following else self.sf.status
        gone = dead_writer(self.path) if self.following else None
        if gone is not None:  # killed or crashed: show what it recorded, do not wait for more
            self.following = False
            self.final_status = (f"writer gone (pid {gone} not running): "
                                 f"rig recover {self.path.name}")
        self.speed = float(speed)
        self.block = int(block_samples)
        self.fs = self.sf.sample_rate_hz
        self.max_lag = int(max_lag_s * self.fs)
        self.clock = clock
        self.t0: float | None = None
        self.pos = 0
        self.dropped_blocks = 0
        self._stop_seen_at: float | None = None
        self._events: list = []
        self._reopen_pending = False
        self._closed = False

    # -- reading -------------------------------------------------------------------------------
    def _reopen(self) -> bool:
        """Open the file afresh into ``self.sf``; False (and retried on the next poll) while
        the writer is in the middle of closing it."""
        from rig.session_file import validate_open_file as _validate

        h5 = None
        try:
            h5 = open_swmr(self.path)
            self.sf = _validate(self.path, h5)
        except Exception:  # noqa: BLE001 - h5py raises OSError, KeyError, ValueError... mid-close
            if h5 is not None:
                h5.close()
            self._reopen_pending = True
            return False
        self._reopen_pending = False
        return True

    def _available(self) -> int:
        if self._reopen_pending and not self._reopen():
            return self.pos
        h5 = self.sf.h5
        if self.following:
            for name in ("ai", "events"):
                if name in h5:
                    h5[name].refresh()
        return int(h5["ai"].shape[0])

    def _fail(self, what: str, exc: Exception) -> list:
        """End the source on a read error: one line naming the file."""
        first = (str(exc).splitlines() or [""])[0][:100]
        self.error = f"{self.path}: cannot read {what} ({type(exc).__name__}: {first})"
        self.following = False
        self.final_status = "unreadable"
        return []

    def _check_stale(self, avail: int) -> None:
        """Stop following a file that has had samples but no new ones for ``stale_s`` (its writer crashed)."""
        now = self.clock()
        if avail != self._last_avail or self._grew_at is None:
            self._last_avail, self._grew_at = avail, now
        elif avail > 0 and now - self._grew_at > self.stale_s:
            self.final_status = f"recording (writer gone: no new samples for {self.stale_s:g} s)"
            self.following = False

    def poll(self) -> list:
        if self._closed or self.error:
            return []
        try:
            return self._poll()
        except READ_ERRORS as exc:  # h5py raises OSError/RuntimeError/KeyError... on a damaged file
            return self._fail("/ai", exc)

    def _poll(self) -> list:
        avail = self._available()
        if self.t0 is None:
            self.t0 = self.clock()
        if self.following:
            target = avail
            if target - self.pos > self.max_lag:  # fell behind the writer: skip, count the frames
                skip_to = target - self.max_lag // 2
                self.dropped_blocks += max(1, (skip_to - self.pos) // self.block)
                self.pos = skip_to
        elif self.speed <= 0:
            target = avail
        else:
            target = min(avail, int((self.clock() - self.t0) * self.speed * self.fs))
        target = min(target, self.pos + MAX_POLL_ROWS)
        out = []
        if target > self.pos:
            data = np.asarray(self.sf.h5["ai"][self.pos:target], dtype=float)
            for k in range(0, len(data), self.block):
                out.append((self.pos + k, data[k:k + self.block]))
            self.pos = target
        if self.following:
            self._check_end(avail)
        if self.following:
            self._check_stale(avail)
        return out

    def _check_end(self, avail: int) -> None:
        """The writer has written its ``stop`` event: re-open until the final status shows.

        HDF5 shares one open file per process, so the final attributes only appear after
        our own handle is closed and the file opened afresh."""
        ev = [] if self._reopen_pending else self.events()
        if not ev or ev[-1][1] != "stop" or self.pos < avail:
            return
        now = self.clock()
        if self._stop_seen_at is None:
            self._stop_seen_at = now
        if now - getattr(self, "_last_reopen", -1e9) < 0.3:
            return
        self._last_reopen = now
        self.sf.h5.close()
        if not self._reopen():
            return
        if self.sf.status != "recording":
            self.final_status = self.sf.status
            self.following = False
        elif now - self._stop_seen_at > 10.0:
            self.final_status = "recording (writer gone)"
            self.following = False

    # -- status ----------------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        if self._closed or self.error:
            return True
        if self.following:
            return False
        return self.pos >= self.sf.n_samples if self._reopen_pending else self.pos >= int(self.sf.h5["ai"].shape[0])

    def events(self) -> list:
        if self._reopen_pending or self._closed or self.error or "events" not in self.sf.h5:
            return self._events
        try:
            ds = self.sf.h5["events"]
            n = ds.shape[0]
            if n != len(self._events):
                rec = ds[:n]
                self._events = [(float(r["time_s"]), r["kind"].decode("utf-8", "replace"),
                                 r["detail"].decode("utf-8", "replace")) for r in rec]
        except READ_ERRORS as exc:
            self._fail("/events", exc)
        return self._events

    def status(self) -> str:
        if self.error:
            return "unreadable"
        if self.following:
            state = "recording"
            for _, kind, detail in self.events():
                if kind in ("ramp", "run"):
                    state = detail or kind
                elif kind == "abort":
                    state = "ramp-down (abort)"
            return f"following: {state}"
        if self.finished:
            return self.final_status or "done"
        return f"replay ({self.final_status})"

    def acquired(self) -> int:
        return self.pos

    def file_size(self) -> int | None:
        try:
            return os.path.getsize(self.path)
        except OSError:
            return None

    def close(self) -> None:
        self._closed = True
        try:
            self.sf.h5.close()
        except Exception:  # noqa: BLE001
            pass
