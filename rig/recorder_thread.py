"""The recorder side of :class:`rig.session.SessionRunner`: its thread, its bounded queue's
producer end and the bounded drain after an abort.

A mixin: it works on the runner's own state (``_rec_q``, ``recorder``, ``queue_wait_s``,
``_record_data``, ``_pending_events``, ``_drain_deadline``, ``dropped_blocks``, ``abort_drain_s``)
and ends the session through ``request_abort``. The output and input threads hand it
``("out", start, volts, z0)`` and ``("in", start, volts)`` items; ``None`` ends it.
"""
from __future__ import annotations

import queue
import threading
import time

from rig.recorder import DiskFullError, RecorderError


class RecorderThread:
    """The recorder thread's half of a session runner (see the module docstring)."""

    def _put(self, item) -> None:
        if not self._record_data:
            return
        try:
            self._rec_q.put(item, timeout=self.queue_wait_s)
        except queue.Full:
            self._record_data = False  # no hole in the file: it ends where it is contiguous
            self.request_abort(f"{self.recorder.path}: recorder cannot keep up (queue full for "
                               f"{self.queue_wait_s:g} s: disk too slow)", "write-error")

    def _flush_events(self, failed: bool) -> bool:
        with self._events_lock:
            pending, self._pending_events = self._pending_events, []
        for ev in pending:
            if failed:
                break
            try:
                self.recorder.event(*ev)
            except RecorderError as exc:
                failed = True
                self.request_abort(str(exc), "write-error")
        return failed

    def _record_loop(self) -> None:
        failed = False
        while True:
            try:
                item = self._rec_q.get(timeout=0.2)
            except queue.Empty:
                failed = self._flush_events(failed)
                continue
            if item is None:
                self._flush_events(failed)
                return
            if not failed and self._drain_deadline is not None and time.monotonic() > self._drain_deadline:
                self.dropped_blocks += 1  # aborting and past the drain deadline: leave the rest unwritten
                continue  # (the file ends where it is contiguous: n_samples_recorded)
            if not failed:
                try:
                    if item[0] == "in":
                        self.recorder.write_input(item[1], item[2])
                    else:
                        self.recorder.write_output(item[1], item[2], item[3])
                except DiskFullError as exc:  # the recorder keeps the ramp-down within its reserve
                    self.request_abort(str(exc), "disk-full")
                except RecorderError as exc:
                    failed = True
                    self.request_abort(str(exc), "write-error")
                except Exception as exc:  # noqa: BLE001
                    failed = True
                    self.request_abort(f"recorder failed: {type(exc).__name__}: {exc}", "write-error")
            failed = self._flush_events(failed)

    def _finish_recorder(self, thread: threading.Thread) -> None:
        """Hand the end marker to the recorder and wait for it. After an abort the recorder gets
        ``abort_drain_s`` more for its backlog, then drops it (bounded drain); a completed
        session is written to its end."""
        if self.aborting:
            self._drain_deadline = time.monotonic() + self.abort_drain_s
        while thread.is_alive():
            try:
                self._rec_q.put(None, timeout=0.05)
                break
            except queue.Full:  # past the deadline the recorder empties the queue quickly
                pass
        thread.join(120.0)  # at most one write still in the file system: never close under it
