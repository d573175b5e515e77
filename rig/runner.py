"""Prepare and run one session from a validated config: the glue between CLI and runner.

``prepare`` does everything that can fail on bad input *before* any file or output
exists (model, excitation, drive-limit check, backend spec); ``run_prepared`` opens the
backend, creates the recorder, runs :class:`rig.session.SessionRunner` and always closes
backend and file with the session's status.
"""
from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from drivers.interfaces import BackendSpec, DaqError
from drivers.registry import UnknownBackendError, open_backend
from rig.config import Config, ConfigError
from rig.recorder import SessionRecorder
from rig.session import LiveBus, SessionResult, SessionRunner
from rig.setup import (DriveLimitError, ai_attributes, backend_spec, channel_limits, check_drive_limits,
                       excitation_spec, file_attributes, scale_model)
from signals.drive import Excitation


@dataclass
class PreparedSession:
    cfg: Config
    out: Path
    spec: BackendSpec
    excitation: Excitation
    attrs: dict
    model: object
    live_bus: LiveBus


def prepare(cfg: Config, out: str | Path, realtime: bool = False) -> PreparedSession:
    """Build and check everything; raises ConfigError (exit 2) before anything is written."""
    try:
        model = scale_model(cfg)
    except ValueError as exc:
        raise ConfigError(f"{cfg.rig_file}: [model] {exc}") from None
    spec = excitation_spec(cfg, model)
    try:
        excitation = Excitation(spec)
    except ValueError as exc:
        raise ConfigError(f"{cfg.session_file}: [excitation] {exc}") from None
    try:
        peaks = check_drive_limits(cfg, excitation)
    except DriveLimitError as exc:
        raise ConfigError(f"{cfg.session_file}: {exc}") from None
    bspec = backend_spec(cfg, realtime=realtime)
    attrs = file_attributes(cfg, spec, model, peaks)
    return PreparedSession(cfg, Path(out), bspec, excitation, attrs, model, LiveBus())


def open_prepared_backend(prepared: PreparedSession):
    try:
        return open_backend(prepared.spec)
    except UnknownBackendError as exc:
        raise ConfigError(f"{prepared.cfg.rig_file}: [rig] backend: {exc}") from None
    except DaqError as exc:
        raise ConfigError(f"backend {prepared.spec.name!r}: {exc}") from None
    except ValueError as exc:
        raise ConfigError(f"{prepared.cfg.rig_file}: {exc}") from None


def _progress_printer(runner: SessionRunner, total: int, fs: float, stop: threading.Event) -> None:
    while not stop.wait(0.5):
        done = runner.acquired
        sys.stderr.write(f"\r{runner.state.value:>9}  {done / fs:7.1f} / {total / fs:.1f} s  ")
        sys.stderr.flush()
    sys.stderr.write("\n")


def run_prepared(prepared: PreparedSession, progress: bool = False, runner_hook=None) -> SessionResult:
    """Open the backend, record the session, close everything; returns the result.

    ``runner_hook(runner)`` is called once the runner exists (the GUI uses it)."""
    cfg = prepared.cfg
    backend = open_prepared_backend(prepared)
    recorder = None
    result = None
    try:
        backend.ao.configure(cfg.session.sample_rate_hz, prepared.spec.ao_channels)
        backend.ai.configure(cfg.session.sample_rate_hz, prepared.spec.ai_channels)
        recorder = SessionRecorder(prepared.out, prepared.attrs, ai_attributes(cfg), list(cfg.daq.ao_channels),
                                   chunk_samples=max(cfg.session.block_size, 1000))
        runner = SessionRunner(backend, recorder, prepared.excitation, cfg.n_samples, cfg.session.sample_rate_hz,
                               cfg.session.block_size, cfg.session.ramp_s, cfg.session.ramp_down_max_s,
                               channel_limits(cfg), live_bus=prepared.live_bus)
        if runner_hook is not None:
            runner_hook(runner)
        stop = threading.Event()
        printer = None
        if progress:
            printer = threading.Thread(target=_progress_printer, args=(runner, cfg.n_samples,
                                                                       cfg.session.sample_rate_hz, stop), daemon=True)
            printer.start()
        try:
            result = runner.run(install_signal_handlers=threading.current_thread() is threading.main_thread())
        finally:
            stop.set()
            if printer:
                printer.join(1.0)
        return result
    finally:
        backend.close()
        if recorder is not None:
            status = result.status if result is not None else "aborted"
            reason = result.abort_reason if result is not None else "session runner failed"
            timing = backend.ao.timing_report() if hasattr(backend.ao, "timing_report") else {}
            recorder.close(status, reason, {"n_samples_recorded": result.n_samples if result else 0,
                                            "closed_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                                            "output_timing_json": timing or {}})
