"""Prepare and run one session from a validated config: the glue between CLI and runner.

``prepare`` does everything that can fail on bad input *before* any file or output
exists (model, excitation, drive-limit check, backend spec); ``run_prepared`` opens the
backend, creates the recorder, runs :class:`rig.session.SessionRunner` and always closes
backend and file with the session's status.
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.interfaces import BackendSpec, DaqError
from drivers.registry import UnknownBackendError, open_backend
from rig.config import Config, ConfigError
from rig.recorder import RecorderError, SessionRecorder
from rig.endings import SESSION_SIGNALS
from rig.session import LiveBus, SessionResult, SessionRunner
from rig.setup import (DriveLimitError, ai_attributes, backend_spec, channel_limits, check_drive_limits,
                       excitation_spec, file_attributes, scale_model, session_drive)
from signals.drive_source import DriveSource


@dataclass
class PreparedSession:
    cfg: Config
    out: Path
    spec: BackendSpec
    excitation: DriveSource  # the drive source: block(start, n) -> (z0, volts); or a controller's
    attrs: dict
    model: object
    live_bus: LiveBus
    check: object = None  # signals.limits.DriveCheck of the planned drive


MAX_SESSION_S = 48 * 3600.0  # one file per session; longer measurements are split into sessions
MAX_SESSION_SAMPLES = 400_000_000  # 48 h at ~2.3 kHz: the drive check streams the whole plan once


def prepare(cfg: Config, out: str | Path, realtime: bool = False) -> PreparedSession:
    """Build and check everything; raises ConfigError (exit 2) before anything is written."""
    s = cfg.session
    if s.duration_s > MAX_SESSION_S:
        raise ConfigError(f"{cfg.session_file}: [session] duration_s = {s.duration_s!r}: longer than the "
                          f"{MAX_SESSION_S / 3600:g} h limit of one session; split it into several sessions")
    if not s.duration_s * s.sample_rate_hz <= MAX_SESSION_SAMPLES:
        raise ConfigError(f"{cfg.session_file}: [session] sample_rate_hz = {s.sample_rate_hz!r}: "
                          f"{s.duration_s * s.sample_rate_hz:.3g} samples is more than the "
                          f"{MAX_SESSION_SAMPLES:.3g} of one session")
    try:
        model = scale_model(cfg)
    except ValueError as exc:
        raise ConfigError(f"{cfg.rig_file}: [model] {exc}") from None
    excitation = session_drive(cfg, model)  # ConfigError naming the session file on bad input
    try:
        with np.errstate(all="ignore"):  # an absurd plan is refused by its peaks, not by numpy's warnings
            check = check_drive_limits(cfg, excitation, model)
    except DriveLimitError as exc:
        raise ConfigError(f"{cfg.session_file}: {exc}") from None
    except (ValueError, ArithmeticError, MemoryError) as exc:  # e.g. a speed so low the bogie delay overflows
        raise ConfigError(f"{cfg.session_file}: [excitation] cannot synthesise this drive "
                          f"({type(exc).__name__}: {exc}); check speed_kmh and the wavelength band") from None
    options = cfg.backend_options.get(cfg.rig.backend, {})
    if not isinstance(options, dict):
        raise ConfigError(f"{cfg.rig_file}: [backend.{cfg.rig.backend}] must be a table, not {options!r}")
    bspec = backend_spec(cfg, realtime=realtime, model=model)
    attrs = file_attributes(cfg, excitation, model, check.peaks())
    if cfg.controller.mode != "off":  # closed loop: the controller's drive source (rig.control_setup)
        from rig.control_setup import controlled_drive

        excitation = controlled_drive(cfg, excitation_spec(cfg, model))
    return PreparedSession(cfg, Path(out), bspec, excitation, attrs, model, LiveBus(), check)


#: the fewest rows of a session file's chunk: the recorder flushes before a dataset holds more than
#: a chunk beyond what is on disk, so on the virtual clock (50-100x real time) the chunk sets the
#: flush rate; 1000 rows meant about 100 flushes a wall second at 2 kHz, 4096 rows about 25
#: (a third less session machinery, issue 20)
MIN_CHUNK_ROWS = 4096


def chunk_samples(cfg: Config) -> int:
    """Rows per HDF5 chunk of a session file: at least a block, :data:`MIN_CHUNK_ROWS` and one flush
    interval (rig.recorder.FLUSH_INTERVAL_S), so that the recorder flushes on time, not per chunk."""
    from rig.recorder import FLUSH_INTERVAL_S

    return max(cfg.session.block_size, MIN_CHUNK_ROWS, int(round(FLUSH_INTERVAL_S * cfg.session.sample_rate_hz)))


def open_prepared_backend(prepared: PreparedSession):
    try:
        return open_backend(prepared.spec)
    except UnknownBackendError as exc:
        raise ConfigError(f"{prepared.cfg.rig_file}: [rig] backend: {exc}") from None
    except DaqError as exc:
        raise ConfigError(f"backend {prepared.spec.name!r}: {exc}") from None
    except (ValueError, TypeError, ArithmeticError) as exc:  # backend options of the wrong type or size
        raise ConfigError(f"{prepared.cfg.rig_file}: [backend.{prepared.spec.name}] {exc}") from None


def run_prepared(prepared: PreparedSession, progress: bool = False, runner_hook=None,
                 runner_options: dict | None = None, recorder_options: dict | None = None) -> SessionResult:
    """Open the backend, record the session, close everything; returns the result.

    ``progress``: report on stderr while it runs (:class:`rig.progress.SessionProgress`: a live
    display on a terminal, a line every few seconds otherwise); it drains the live bus, so
    leave it off when a live view is attached.
    ``runner_hook(runner)`` is called once the runner exists (the GUI uses it);
    ``runner_options`` / ``recorder_options``: extra keyword arguments of
    :class:`SessionRunner` / :class:`SessionRecorder` (queue size, disk reserve, ...).
    ``result.recorder`` is the recorder (``poisoned``, ``close_error`` tell about write failures)."""
    cfg = prepared.cfg
    backend = open_prepared_backend(prepared)
    recorder = None
    result = None
    try:
        try:
            backend.ao.configure(cfg.session.sample_rate_hz, prepared.spec.ao_channels)
            backend.ai.configure(cfg.session.sample_rate_hz, prepared.spec.ai_channels)
        except (ValueError, DaqError) as exc:
            raise ConfigError(f"backend {prepared.spec.name!r}: {exc}") from None
        rec_opts = {"io_hook": backend.extras.get("recorder_io_hook"), **(recorder_options or {})}
        try:
            recorder = SessionRecorder(prepared.out, prepared.attrs, ai_attributes(cfg), list(cfg.daq.ao_channels),
                                       chunk_samples=chunk_samples(cfg), **rec_opts)
        except RecorderError as exc:
            raise ConfigError(str(exc)) from None
        runner = SessionRunner(backend, recorder, prepared.excitation, cfg.n_samples, cfg.session.sample_rate_hz,
                               cfg.session.block_size, cfg.session.ramp_s, cfg.session.ramp_down_max_s,
                               channel_limits(cfg), live_bus=prepared.live_bus,
                               **{"max_input_lag_s": cfg.session.max_input_lag_s, **(runner_options or {})})
        if runner_hook is not None:
            runner_hook(runner)
        printer = None
        if progress:  # drains the live bus: only when no live view does
            from rig.progress import SessionProgress

            printer = SessionProgress(runner, prepared.live_bus, channel_limits(cfg), cfg.n_samples,
                                      cfg.session.sample_rate_hz).start()
        try:
            result = runner.run(install_signal_handlers=threading.current_thread() is threading.main_thread())
        finally:
            if printer:
                printer.stop()
        result.recorder = recorder
        return result
    finally:
        quiet = threading.current_thread() is threading.main_thread()
        # amplifier off and the file's status: a second Ctrl-C / SIGTERM / SIGHUP cannot cut them short
        old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in SESSION_SIGNALS} if quiet else {}
        try:
            backend.close()
            _close_recorder(backend, recorder, result)
            if hasattr(prepared.excitation, "plan") and recorder is not None and not recorder.close_error:
                from rig.control_setup import record_control

                record_control(prepared, result)
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)


def _close_recorder(backend, recorder, result) -> None:
    """Write the final status (never raises; see SessionRecorder.close)."""
    if recorder is None:
        return
    status = result.status if result is not None else "aborted"
    reason = result.abort_reason if result is not None else "session runner failed"
    timing = {}
    try:
        timing = backend.ao.timing_report() if hasattr(backend.ao, "timing_report") else {}
    except Exception:  # noqa: BLE001 - a lost device may not report
        pass
    n_rec = recorder.n_rows()
    recorder.close(status, reason, {"n_samples_recorded": n_rec,
                                    "closed_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                                    "output_timing_json": timing or {}})
