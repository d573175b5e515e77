"""The session runner: output, input and recording threads around one backend.

States (docs/safety.md)::

    idle -> pretest -> ramp-up -> run -> ramp-down -> done
                 \\________ any fault, limit or interrupt ______/-> aborted

The output thread streams drive blocks to ``backend.ao`` no more than ``lead_blocks`` ahead
of what the device has played (on the virtual clock: what the input has read back; in real time:
:class:`rig.play_clock.PlayClock`'s estimate from the reads, so that a late input thread does not
starve the device; an input more than ``max_input_lag_s`` behind aborts), so that an abort can bring
the drive to zero within ``ramp_down_max_s`` of being requested (on the virtual clock, once the lead
is full, it waits for two free blocks and writes both: half the thread wake-ups, never more lead);
it synthesises the next block while it waits for that block's slot (a slow block of the drive
source then eats less of the lead), and applies the level and any abort ramp only once the slot
is free. The excitation carries
the session's fade-in/out; every other level change (:meth:`SessionRunner.set_level`, the
abort) is a raised-cosine ramp of :class:`rig.safety.LevelRamp`. The input thread reads
``backend.ai`` block by block, runs the safety monitors (non-finite samples, over-range,
per-channel peak and running-rms abort limits, stuck and dead sensors in every state, see
:mod:`rig.health`) and feeds the live bus; the
recorder thread writes both to HDF5 through a bounded queue (a full queue in real time is a
write error: acquisition and output never wait on the disk).

Every way a session ends other than completion - SIGINT, SIGTERM, SIGHUP, SIGQUIT, a device error, an
underrun, an overrun, a limit, a write error, a full disk - requests an abort: the drive is
ramped from its present level to zero, the amplifier disabled, the reason written to
``/events`` (and by the caller to ``abort_reason``) and the status is "aborted". A lost
output device cannot be ramped: the amplifier is disabled at once (docs/safety.md).
"""
from __future__ import annotations

import signal
import threading
import time

import numpy as np

from drivers.interfaces import Backend, DaqError, DeviceLostError, InputOverrunError
from rig.blas import one_blas_thread
from rig.block_checks import BlockChecker
from rig.endings import SESSION_SIGNALS, SIGNAL_KINDS, disable_confirmed
from rig.play_clock import PlayClock
from drivers.registry import is_simulated
from rig.recorder import SessionRecorder
from rig.record_queue import RecordQueue
from rig.recorder_thread import RecorderThread
from rig.session_types import LiveBus, SessionResult, State  # noqa: F401 - re-exported
from rig.thread_affinity import one_core
from rig.safety import ChannelLimit, LevelRamp

IMMEDIATE_OFF_KINDS = ("device-lost",)  # faults after which the drive cannot be ramped
ZERO_TAIL_SAMPLES = 50

def _hardware_timed(backend) -> bool:
    """Whether the backend's D/A plays by a hardware clock (its capabilities say so)."""
    try:
        return bool(backend.ao.capabilities().hardware_timed)
    except Exception:  # noqa: BLE001 - a backend that cannot say: count the lead from the reads
        return False


class SessionRunner(RecorderThread):
    """Runs one session; see the module docstring. ``excitation.block(start, n)`` returns
    ``(z0 (n, 2), volts (n, 2))``; ``limits``: one :class:`ChannelLimit` per input channel.
    If the excitation has ``feedback(start, volts)`` it is called with every acquired block
    (volts (n, n_ai), input thread) and ``attach_runner(runner)`` once (closed-loop control).

    ``realtime``: the backend plays by a wall clock (hardware, or the simulated rig with
    ``--realtime``); None = ask the backend. Then a recorder queue full for ``queue_wait_s``
    ends the session, the output's lead counts from the play position :attr:`clock` estimates,
    and an input more than ``max_input_lag_s`` behind it ends the session (``input-lag``); on
    the virtual clock the disk only slows the session down."""

    def __init__(self, backend: Backend, recorder: SessionRecorder, excitation, n_samples: int,
                 sample_rate_hz: float, block_size: int, ramp_s: float, ramp_down_max_s: float,
                 limits: list[ChannelLimit], live_bus: LiveBus | None = None, queue_blocks: int = 64,
                 realtime: bool | None = None, lead_blocks: int = 3, rms_window_s: float = 1.0,
                 stuck_window_s: float = 0.5, queue_wait_s: float = 0.05, abort_drain_s: float | None = None,
                 max_input_lag_s: float = 1.0):
        self.backend, self.recorder, self.excitation = backend, recorder, excitation
        self.n_samples, self.fs, self.block = int(n_samples), float(sample_rate_hz), int(block_size)
        self.ramp_samples = int(round(ramp_s * self.fs))
        self.ramp_down_samples = max(1, int(round(ramp_down_max_s * self.fs)))
        self.lead_samples = max(1, int(lead_blocks)) * self.block
        self.limits = limits
        self.live_bus = live_bus
        if realtime is None:
            realtime = bool(backend.extras.get("realtime", not is_simulated(backend.name)))
        self.realtime = realtime
        # Once the lead is full the output waits for this much lead to be left before it writes again:
        # one block freed in real time (the device plays on), two on the virtual clock with a lead of
        # 3 blocks or more (the input waits for nothing then; one wake-up of the output per two blocks)
        self._refill_two = not realtime and int(lead_blocks) >= 3
        self._refill_samples = self.lead_samples - (2 if self._refill_two else 1) * self.block
        self.queue_wait_s = float(queue_wait_s) if realtime else 600.0
        # Real time: the device plays on while the input is late; the lead counts from its estimated
        # play position, and an input further behind than this aborts (the limits would act on old data)
        # (hardware-timed outputs only: a software-timed D/A, bmcm's, plays by its own thread and may
        # lag the A/D's clock; its lead still counts from the reads)
        self.clock = PlayClock(self.fs) if realtime and _hardware_timed(backend) else None
        self.max_input_lag_samples = int(round(float(max_input_lag_s) * self.fs))
        self.max_input_lag_seen = 0  # samples: the largest lag of the input behind the play position
        self.state = State.IDLE
        self.written = 0  # drive samples handed to the output
        self.acquired = 0  # input samples read (the device has played this far)
        self.n_final: int | None = None
        self.level = LevelRamp(1.0)
        self._level_lock = threading.Lock()
        self._abort_reason: str | None = None
        self._abort_kind = ""
        self._abort_sample = 0  # samples played (at least) when the abort was requested: its /events time
        self._abort_lock = threading.RLock()
        self._progress = threading.Condition()  # an RLock inside: safe from the signal handler
        self._rec_q = RecordQueue(max(4, int(queue_blocks)))  # wakes the recorder once per few items
        self._pending_events: list[tuple[float, str, str]] = []
        self._events_lock = threading.Lock()
        self._record_data = True  # False after a dropped block: the file ends where it is contiguous
        self._input_done = False
        self._threads_done = threading.Event()
        self._output_done = False
        self._amp_off = False
        self._ramp_end: int | None = None
        self._abort_logged = False
        self.checks = BlockChecker(limits, self.fs, rms_window_s, stuck_window_s)  # every input block's checks
        # a dead abort channel aborts (its limits are blind); a closed-loop control channel is judged
        # by the controller itself (it aborts with "no response to the drive"): a warning here
        self._control_channels = set(getattr(getattr(excitation, "plan", None), "channel_names", ()) or ())
        self._abort_channels = {lim.name for lim in limits if lim.peak_units is not None
                                or lim.rms_units is not None} - self._control_channels
        self._drive_blocks: dict[int, np.ndarray] = {}  # commanded drive by start sample, until read back
        # After an abort the recorder may go on writing for this long once input and output have
        # stopped; then it drops the rest (the file ends where it is contiguous): a slow disk
        # cannot hold the exit. On the virtual clock the disk only slows the run: a long bound.
        self.abort_drain_s = (0.25 if realtime else 30.0) if abort_drain_s is None else float(abort_drain_s)
        self._drain_deadline: float | None = None
        self.dropped_blocks = 0  # blocks left unwritten by the bounded drain
        self.amplifier_error = ""
        self.events: list[tuple[float, str, str]] = []
        # A closed-loop drive source (rig.control_drive) is fed back every acquired block.
        self.feedback = getattr(excitation, "feedback", None)
        if hasattr(excitation, "attach_runner"):
            excitation.attach_runner(self)

    @property
    def health(self) -> dict[str, str]:
        """Per input channel: "ok", "learning", "dead" or "stuck" (for the live view)."""
        return dict(self.checks.health.status)

    # -- control ------------------------------------------------------------------------
    def request_abort(self, reason: str, kind: str = "abort") -> None:
        """Ask for a ramp-down to zero and an aborted session (thread- and signal-safe)."""
        with self._abort_lock:
            if self._abort_reason is None:
                self._abort_reason, self._abort_kind, self._abort_sample = reason, kind, self.played()
        if kind in IMMEDIATE_OFF_KINDS:
            self._amplifier_off(f"{kind}: the drive cannot be ramped, amplifier disabled at once")
        with self._progress:
            self._progress.notify_all()

    @property
    def aborting(self) -> bool:
        return self._abort_reason is not None

    def set_level(self, level: float, ramp_s: float | None = None) -> None:
        """Change the drive level (0..1 of the planned drive) along a raised-cosine ramp."""
        if not 0.0 <= float(level) <= 1.0:
            raise ValueError(f"level {level!r}: must be between 0 and 1 (the drive limits were checked at 1)")
        n = self.ramp_samples if ramp_s is None else int(round(float(ramp_s) * self.fs))
        with self._level_lock:
            at = self.written
            self.level.set(float(level), at, max(n, 1))
        self._event(at, "level", f"level -> {float(level):g} over {max(n, 1) / self.fs:g} s")

    def _poll_output_timing(self) -> None:
        """Software-timed outputs (bmcm) report missed updates and jitter per second: they go to
        /events; a second over the backend's allowed share of missed updates aborts the session."""
        poll = getattr(self.backend.ao, "poll_timing_events", None)
        if poll is None:
            return
        try:
            found = poll()
        except Exception:  # noqa: BLE001 - a lost device may not report
            return
        for time_s, kind, detail, abort in found:
            self._event(int(round(time_s * self.fs)), kind, detail)
            if abort and not self.aborting:
                self.request_abort(f"output timing: {detail}", "output-timing")

    def _amplifier_off(self, why: str) -> None:
        """Disable the amplifier and confirm it by read-back; retried, then reported loudly."""
        with self._abort_lock:
            if self._amp_off:
                return
            self._amp_off = True
        error = disable_confirmed(self.backend.amplifier)
        if error is None:
            self._event(self.acquired, "amplifier", f"disabled ({why})")
            return
        self.amplifier_error = error
        self._event(self.acquired, "amplifier", self.amplifier_error)
        with self._abort_lock:  # the session cannot count as completed; the reason names the failure
            if self._abort_reason is None:
                self._abort_reason, self._abort_kind, self._abort_sample = self.amplifier_error, "amplifier", self.played()
            else:
                self._abort_reason = f"{self._abort_reason}; {self.amplifier_error}"

    def _log_abort(self) -> None:
        with self._abort_lock:
            if self._abort_logged:
                return
            self._abort_logged = True
        self._event(self._abort_sample, "abort", f"{self._abort_kind}: {self._abort_reason}")

    def _event(self, sample: int, kind: str, detail: str = "") -> None:
        ev = (sample / self.fs, kind, detail)
        with self._events_lock:
            self.events.append(ev)
            self._pending_events.append(ev)

    def _set_state(self, state: State, sample: int, detail: str = "") -> None:
        if state != self.state:
            self.state = state
            if state in (State.RAMP_UP, State.RAMP_DOWN, State.RUN):
                self._event(sample, "ramp" if state != State.RUN else "run", detail or state.value)

    def _state_for(self, pos: int) -> State:
        if self.aborting or pos >= self.n_samples - self.ramp_samples:
            return State.RAMP_DOWN
        if pos < self.ramp_samples:
            return State.RAMP_UP
        with self._level_lock:
            moving = pos <= self.level.done_at()
            up = self.level.target >= self.level.level_at(pos)
        if moving:
            return State.RAMP_UP if up else State.RAMP_DOWN
        return State.RUN

    # -- threads --------------------------------------------------------------------------
    def _start_abort_ramp(self, pos: int) -> int:
        """Ramp from ``pos`` so the drive is zero ``ramp_down_max_s`` after the request; returns the end."""
        queued = max(0, pos - self._abort_sample)  # played at the old level after the request, at most
        n = self.ramp_down_samples - queued
        n = max(n, min(self.block, self.ramp_down_samples) // 2, 2)
        tail = min(ZERO_TAIL_SAMPLES, n // 4)  # a few exact zeros after the ramp: the D/A settles at 0 V
        with self._level_lock:
            self.level.set(0.0, pos, n - tail)
        self._set_state(State.RAMP_DOWN, pos, f"abort ramp-down over {n} samples ({n / self.fs:g} s)")
        self._log_abort()
        return min(self.n_samples, pos + n)

    def _output_loop(self) -> None:
        pos, end, failures = 0, self.n_samples, 0
        ahead = None  # (pos, z0, volts): the next block, synthesised while waiting for its slot
        try:
            while pos < end:
                if ahead is None and not self.aborting:  # off the critical path: the drive source's
                    ahead = (pos, *self.excitation.block(pos, min(self.block, end - pos)))  # bursts overlap the wait
                with self._progress:
                    if self._refill_two and pos - self.acquired >= self.lead_samples:  # full: wait for 2 free
                        while (pos - self.acquired > self._refill_samples and not self.aborting
                               and not self._input_done):
                            self._progress.wait(0.2)
                    while (pos - self.played() >= self.lead_samples and not self.aborting
                           and not self._input_done):
                        self._progress.wait(self._slot_wait_s(pos))
                if self.aborting and self._ramp_end is None:
                    if self._abort_kind in IMMEDIATE_OFF_KINDS:
                        self._log_abort()
                        break
                    end = self._ramp_end = self._start_abort_ramp(pos)
                    if pos >= end:
                        break
                n = min(self.block, end - pos)
                if ahead is not None and ahead[0] == pos and len(ahead[2]) == n:
                    _, z0, volts = ahead
                else:  # the abort ramp shortened the block: synthesise it as it is now
                    z0, volts = self.excitation.block(pos, n)
                ahead = None
                with self._level_lock:
                    volts = volts * self.level.factor(np.arange(pos, pos + n))[:, None]
                if self._ramp_end is not None and pos + n >= self._ramp_end:
                    volts[-1] = 0.0  # the ramp ends on zero exactly
                self._set_state(self._state_for(pos), pos)
                try:
                    self.backend.ao.write(volts)
                except DaqError as exc:
                    self.request_abort(f"output: {exc}", exc.kind)
                    failures += 1
                    if isinstance(exc, DeviceLostError) or failures > 2:
                        break
                    continue  # the device is still there: this block again, now on the ramp
                self._poll_output_timing()
                self._put(("out", pos, volts, z0))
                with self._progress:
                    self._drive_blocks[pos] = volts
                pos += n
                with self._progress:
                    self.written = pos
                    self._progress.notify_all()
        except Exception as exc:  # noqa: BLE001 - any failure must still end the session cleanly
            self.request_abort(f"output thread failed: {type(exc).__name__}: {exc}", "abort")
        finally:
            with self._progress:
                self.n_final = pos
                self._output_done = True
                if self._input_done:
                    self._threads_done.set()
                self._progress.notify_all()

    def _input_loop(self) -> None:
        pos, errors, record = 0, 0, True
        give_up = max(3, int(self.ramp_down_samples / max(self.block, 1)) * 2)
        try:
            while True:
                with self._progress:
                    while self.written <= pos and self.n_final is None:
                        self._progress.wait(0.2)
                    limit = self.n_final if self.n_final is not None else self.written
                if pos >= limit:
                    break
                n = min(self.block, limit - pos)
                try:
                    volts = self.backend.ai.read(n)
                except DeviceLostError as exc:
                    self.request_abort(f"input: {exc}", exc.kind)
                    break
                except InputOverrunError as exc:  # these samples are gone; the device plays on
                    self.request_abort(f"input: {exc}", exc.kind)
                    record = False
                    pos += n
                    self._advance(pos, read=False)
                    continue
                except DaqError as exc:
                    self.request_abort(f"input: {exc}", exc.kind)
                    errors += 1
                    if errors > give_up:
                        break
                    time.sleep(min(0.05, self.block / self.fs / 2))
                    continue
                errors = 0
                if record:
                    self._put(("in", pos, volts))
                if self.live_bus is not None:
                    self.live_bus.push(pos, volts)
                pos += n
                self._advance(pos)
                self._check(pos - n, n, volts)
                if self.feedback is not None and record:
                    self.feedback(pos - n, volts)
        except Exception as exc:  # noqa: BLE001
            self.request_abort(f"input thread failed: {type(exc).__name__}: {exc}", "abort")
        finally:
            with self._progress:
                self._input_done = True
                if self._output_done:
                    self._threads_done.set()
                self._progress.notify_all()

    def played(self) -> int:
        """Samples the device has played at least: read back, or in real time the clock's estimate."""
        if self.clock is None:
            return self.acquired
        return max(self.acquired, self.clock.played(time.monotonic()))

    def _slot_wait_s(self, pos: int) -> float:
        """How long the output sleeps before it looks again for a free slot for the block at ``pos``."""
        until = None if self.clock is None else self.clock.seconds_until(pos - self.lead_samples + 1, time.monotonic())
        return 0.2 if until is None else min(0.2, max(0.002, until))

    def _advance(self, pos: int, read: bool = True) -> None:
        if self.clock is not None and read:
            self.clock.note_read(pos, time.monotonic())
            lag = self.clock.played(time.monotonic()) - pos
            if lag > self.max_input_lag_seen:
                self.max_input_lag_seen = lag
            if lag > self.max_input_lag_samples and not self.aborting:
                self.request_abort(f"input: {lag / self.fs:.2f} s behind the device (the limit is "
                                   f"{self.max_input_lag_samples / self.fs:g} s): the safety checks would act "
                                   "on old samples", "input-lag")
        with self._progress:
            self.acquired = pos
            if not self._refill_two or self.written - pos <= self._refill_samples:  # else the output sleeps on
                self._progress.notify_all()

    def _check(self, pos: int, n: int, volts: np.ndarray) -> None:
        with self._progress:
            drive = self._drive_blocks.pop(pos, None)
            for old in [k for k in self._drive_blocks if k < pos]:
                del self._drive_blocks[old]
        # stuck and dead channels are watched in every state, the fades included
        found, dead = self.checks.check(volts, drive if drive is not None and len(drive) == n else None)
        for name, detail in dead:
            if name in self._abort_channels:
                found.append(("dead", f"{detail} (an abort channel: its limits are blind)"))
            else:
                self._event(pos + n, "health", f"warning: {detail}")
        if found and not self.aborting:
            kind, detail = found[0]
            self._event(pos + n, kind, detail)
            self.request_abort(detail, kind)

    # -- main ----------------------------------------------------------------------------------
    def run(self, install_signal_handlers: bool = True) -> SessionResult:
        """Run the session to its end (see the module docstring); BLAS on one thread meanwhile
        (:mod:`rig.blas`: small blocks, several threads), and on the virtual clock the session's
        threads on one core (:mod:`rig.thread_affinity`: they hand the interpreter lock to each
        other every block)."""
        with one_blas_thread(), one_core(enabled=not self.realtime):
            return self._run(install_signal_handlers)

    def _run(self, install_signal_handlers: bool) -> SessionResult:
        t_wall = time.monotonic()
        previous = {}
        if install_signal_handlers and threading.current_thread() is threading.main_thread():
            for sig in SESSION_SIGNALS:
                previous[sig] = signal.signal(sig, self._on_signal)
        recorder_thread = threading.Thread(target=self._record_loop, name="recorder", daemon=True)
        out_thread = threading.Thread(target=self._output_loop, name="output", daemon=True)
        in_thread = threading.Thread(target=self._input_loop, name="input", daemon=True)
        recorder_thread.start()
        started = False
        try:
            self._set_state(State.PRETEST, 0)
            self._event(0, "start", f"{self.n_samples} samples at {self.fs:g} Hz, ramp-down max "
                                    f"{self.ramp_down_samples / self.fs:g} s")
            if not self.aborting:
                self.backend.amplifier.enable()
                self.backend.ao.start()
                self._set_state(State.RAMP_UP, 0)
                out_thread.start()
                started = True
                with self._progress:  # pre-fill the lead before the input starts
                    while self.written < min(self.lead_samples, self.n_samples) and self.n_final is None:
                        self._progress.wait(0.2)
                self.backend.ai.start()
                in_thread.start()
                while not self._threads_done.wait(0.05):  # short waits: signal handlers run in between
                    pass
        except DaqError as exc:
            self.request_abort(f"start: {exc}", exc.kind)
        except Exception as exc:  # noqa: BLE001
            self.request_abort(f"start failed: {type(exc).__name__}: {exc}", "abort")
        finally:
            if started:
                with self._progress:
                    self._progress.notify_all()
                out_thread.join(10.0)
                in_thread.join(10.0)
            lost = self._abort_kind in IMMEDIATE_OFF_KINDS
            if not lost:
                try:
                    self.backend.ao.stop()
                except Exception as exc:  # noqa: BLE001 - keep shutting down
                    self._event(self.written, "abort", f"output stop failed: {exc}")
            self._poll_output_timing()  # the last second of a software-timed output
            self._amplifier_off("session ended" if not self.aborting else "after the ramp-down")
            try:
                self.backend.ai.stop()
            except Exception:  # noqa: BLE001
                pass
            if self.aborting:
                self._log_abort()  # also when the abort came after the last block was written
            end = min(self.n_final if self.n_final is not None else self.written, self.acquired)
            status = "aborted" if self.aborting else "completed"
            self._event(max(self.written, self.acquired), "stop",
                        status if not self.aborting else f"aborted: {self._abort_reason}")
            self._finish_recorder(recorder_thread)
            self.state = State.ABORTED if self.aborting else State.DONE
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        return SessionResult(status, self._abort_reason or "", end, time.monotonic() - t_wall, list(self.events),
                             self._abort_kind, self._ramp_end, amplifier_error=self.amplifier_error)

    def _on_signal(self, signum, _frame) -> None:
        name = signal.Signals(signum).name
        self.request_abort(f"interrupted by {name}", SIGNAL_KINDS.get(name, "terminate"))
