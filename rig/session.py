"""The session runner: output, input and recording threads around one backend.

States (DESIGN.md)::

    idle -> pretest -> ramp-up -> run -> ramp-down -> done
                 \\________ any fault, limit or interrupt ______/-> aborted

The output thread streams drive blocks to ``backend.ao`` (the excitation already
carries the fade-in/out); the input thread reads ``backend.ai`` block by block, runs the
safety monitors and feeds the live bus; the recorder thread writes both to HDF5 through
a bounded queue. On any abort the output is ramped from its present level to zero within
``ramp_down_max_s``, the amplifier disabled, the reason written to ``/events`` and
``abort_reason`` and the file closed with ``status = "aborted"``. Shutdown always runs in
``finally``.
"""
from __future__ import annotations

import enum
import queue
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from drivers.interfaces import Backend, DaqError
from rig.recorder import RecorderError, SessionRecorder
from rig.safety import ChannelLimit, check_block, ramp_down_factor


class State(str, enum.Enum):
    IDLE = "idle"
    PRETEST = "pretest"
    RAMP_UP = "ramp-up"
    RUN = "run"
    RAMP_DOWN = "ramp-down"
    DONE = "done"
    ABORTED = "aborted"


@dataclass
class SessionResult:
    status: str  # "completed" | "aborted"
    abort_reason: str
    n_samples: int
    wall_s: float
    events: list = field(default_factory=list)


class LiveBus:
    """Bounded ring buffer from the input thread to a viewer; never blocks the producer.

    ``push`` appends ``(start_sample, block)``; when full the oldest entry is dropped and
    counted in ``dropped``. ``drain`` returns and removes everything queued."""

    def __init__(self, max_blocks: int = 256):
        self._q: deque = deque(maxlen=max_blocks)
        self._lock = threading.Lock()
        self.dropped = 0

    def push(self, start: int, block: np.ndarray) -> None:
        with self._lock:
            if len(self._q) == self._q.maxlen:
                self.dropped += 1
            self._q.append((start, block))

    def drain(self) -> list:
        with self._lock:
            items = list(self._q)
            self._q.clear()
        return items


class SessionRunner:
    """Runs one session; see the module docstring. ``excitation.block(start, n)`` returns
    ``(z0 (n, 2), volts (n, 2))``; ``limits``: one :class:`ChannelLimit` per input channel."""

    def __init__(self, backend: Backend, recorder: SessionRecorder, excitation, n_samples: int,
                 sample_rate_hz: float, block_size: int, ramp_s: float, ramp_down_max_s: float,
                 limits: list[ChannelLimit], live_bus: LiveBus | None = None, queue_blocks: int = 64):
        self.backend, self.recorder, self.excitation = backend, recorder, excitation
        self.n_samples, self.fs, self.block = int(n_samples), float(sample_rate_hz), int(block_size)
        self.ramp_samples = int(round(ramp_s * self.fs))
        self.ramp_down_samples = max(1, int(round(ramp_down_max_s * self.fs)))
        self.limits = limits
        self.live_bus = live_bus
        self.state = State.IDLE
        self.written = 0  # drive samples handed to the output
        self.acquired = 0  # input samples read
        self.n_final: int | None = None
        self._abort_reason: str | None = None
        self._abort_kind = ""
        self._abort_lock = threading.Lock()
        self._progress = threading.Condition()
        self._rec_q: queue.Queue = queue.Queue(maxsize=queue_blocks)
        self.events: list[tuple[float, str, str]] = []

    # -- control ------------------------------------------------------------------------
    def request_abort(self, reason: str, kind: str = "abort") -> None:
        """Ask for a ramp-down to zero and an aborted session (thread- and signal-safe)."""
        with self._abort_lock:
            if self._abort_reason is None:
                self._abort_reason, self._abort_kind = reason, kind
        with self._progress:
            self._progress.notify_all()

    @property
    def aborting(self) -> bool:
        return self._abort_reason is not None

    def _event(self, sample: int, kind: str, detail: str = "") -> None:
        self.events.append((sample / self.fs, kind, detail))
        try:
            self._rec_q.put(("event", sample / self.fs, kind, detail), timeout=1.0)
        except queue.Full:
            pass

    def _set_state(self, state: State, sample: int) -> None:
        if state != self.state:
            self.state = state
            if state in (State.RAMP_UP, State.RAMP_DOWN, State.RUN):
                self._event(sample, "ramp" if state != State.RUN else "run", state.value)

    # -- threads --------------------------------------------------------------------------
    def _output_loop(self) -> None:
        start, abort_at = 0, None
        try:
            while start < self.n_samples:
                n = min(self.block, self.n_samples - start)
                z0, volts = self.excitation.block(start, n)
                if self.aborting:
                    if abort_at is None:
                        abort_at = start
                        self._set_state(State.RAMP_DOWN, start)
                        self._event(start, "abort", self._abort_reason or "")
                    volts = volts * ramp_down_factor(np.arange(start, start + n) - abort_at,
                                                     self.ramp_down_samples)[:, None]
                elif start >= self.n_samples - self.ramp_samples:
                    self._set_state(State.RAMP_DOWN, start)
                elif start >= self.ramp_samples:
                    self._set_state(State.RUN, start)
                self.backend.ao.write(volts)
                self._put(("out", start, volts, z0))
                start += n
                with self._progress:
                    self.written = start
                    self._progress.notify_all()
                if abort_at is not None and start - abort_at >= self.ramp_down_samples:
                    break
        except DaqError as exc:
            self.request_abort(f"output: {exc}", exc.kind)
        except RecorderError as exc:
            self.request_abort(str(exc), "write-error")
        except Exception as exc:  # noqa: BLE001 - any failure must still end the session cleanly
            self.request_abort(f"output thread failed: {type(exc).__name__}: {exc}", "abort")
        finally:
            with self._progress:
                self.n_final = start
                self._progress.notify_all()

    def _input_loop(self) -> None:
        pos = 0
        try:
            while True:
                with self._progress:
                    while self.written <= pos and self.n_final is None:
                        self._progress.wait(0.5)
                    limit = self.n_final if self.n_final is not None else self.written
                if pos >= limit:
                    break
                n = min(self.block, limit - pos)
                volts = self.backend.ai.read(n)
                self._put(("in", pos, volts))
                if self.live_bus is not None:
                    self.live_bus.push(pos, volts)
                for kind, detail in check_block(self.limits, volts):
                    self._event(pos, kind, detail)
                    self.request_abort(detail, kind)
                    break
                pos += n
                self.acquired = pos
        except DaqError as exc:
            self.request_abort(f"input: {exc}", exc.kind)
        except RecorderError as exc:
            self.request_abort(str(exc), "write-error")
        except Exception as exc:  # noqa: BLE001
            self.request_abort(f"input thread failed: {type(exc).__name__}: {exc}", "abort")

    def _put(self, item) -> None:
        try:
            self._rec_q.put(item, timeout=5.0)
        except queue.Full:
            raise RecorderError(f"{self.recorder.path}: recorder cannot keep up (queue full for 5 s)") from None

    def _record_loop(self) -> None:
        failed = False
        while True:
            item = self._rec_q.get()
            if item is None:
                return
            if failed:
                continue
            try:
                if item[0] == "in":
                    self.recorder.write_input(item[1], item[2])
                elif item[0] == "out":
                    self.recorder.write_output(item[1], item[2], item[3])
                else:
                    self.recorder.event(item[1], item[2], item[3])
            except RecorderError as exc:
                failed = True
                self.request_abort(str(exc), "write-error")

    # -- main ----------------------------------------------------------------------------------
    def run(self, install_signal_handlers: bool = True) -> SessionResult:
        t_wall = time.monotonic()
        previous = {}
        if install_signal_handlers and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, self._on_signal)
        recorder_thread = threading.Thread(target=self._record_loop, name="recorder", daemon=True)
        out_thread = threading.Thread(target=self._output_loop, name="output", daemon=True)
        in_thread = threading.Thread(target=self._input_loop, name="input", daemon=True)
        recorder_thread.start()
        started = False
        try:
            self._set_state(State.PRETEST, 0)
            self._event(0, "start", f"{self.n_samples} samples at {self.fs:g} Hz")
            self.backend.amplifier.enable()
            self.backend.ao.start()
            self._set_state(State.RAMP_UP, 0)
            out_thread.start()
            started = True
            with self._progress:  # pre-fill two blocks before the input starts
                while self.written < min(2 * self.block, self.n_samples) and self.n_final is None:
                    self._progress.wait(0.5)
            self.backend.ai.start()
            in_thread.start()
            while out_thread.is_alive() or in_thread.is_alive():
                out_thread.join(0.05)
                in_thread.join(0.05)
        except DaqError as exc:
            self.request_abort(f"start: {exc}", exc.kind)
        finally:
            if started:
                out_thread.join(10.0)
                in_thread.join(10.0)
            for action in (self.backend.ao.stop, self.backend.amplifier.disable, self.backend.ai.stop):
                try:
                    action()
                except Exception as exc:  # noqa: BLE001 - keep shutting down
                    self.events.append((self.written / self.fs, "abort", f"shutdown: {exc}"))
            end = self.n_final if self.n_final is not None else self.written
            status = "aborted" if self.aborting else "completed"
            self._event(end, "stop", status if not self.aborting else f"aborted: {self._abort_reason}")
            self._rec_q.put(None)
            recorder_thread.join(30.0)
            self.state = State.ABORTED if self.aborting else State.DONE
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        return SessionResult(status, self._abort_reason or "", end, time.monotonic() - t_wall, list(self.events))

    def _on_signal(self, signum, _frame) -> None:
        self.request_abort(f"interrupted by {signal.Signals(signum).name}", "abort")
