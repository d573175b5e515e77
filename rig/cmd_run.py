"""``rig run``: one excitation session on a backend, recorded to HDF5.

With no arguments: the default session (FRA class 6, 300 km/h full-scale, 60 s, seed 1)
on the simulated rig, as fast as the twin can run. After a completed session a quick-look
PSD figure (measured vs predicted, carbody centre) is written next to the file.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from pathlib import Path

from drivers.registry import BACKENDS, is_simulated

NAME = "run"
HELP = "Run an excitation session (default: the simulated rig) and record it to HDF5."


def add_arguments(p) -> None:
    p.add_argument("session", nargs="?", help="session TOML (default: the packaged FRA class 6 / 300 km/h session)")
    p.add_argument("--rig", help="rig TOML (default: the packaged simulated rig)")
    p.add_argument("--backend", choices=sorted(BACKENDS), help="override [rig] backend")
    p.add_argument("--duration", type=float, metavar="S", help="override [session] duration_s")
    p.add_argument("--speed-kmh", type=float, metavar="V", help="full-scale speed (300 <-> 12.245 km/h on the model)")
    p.add_argument("--track-class", type=int, choices=range(1, 7), metavar="1..6", help="FRA track class")
    p.add_argument("--seed", type=int, metavar="N", help="excitation seed")
    p.add_argument("--out", metavar="FILE.h5", help="session file (default: rig-output/session-<time>-<pid>.h5)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --out, once the new session has completed (an aborted one is kept "
                        "beside it as <stem>.new-<pid>.h5)")
    p.add_argument("--gui", action="store_true", help="open the live view (the simulated rig then runs in real time)")
    p.add_argument("--realtime", action="store_true", help="pace the simulated rig at real time")
    p.add_argument("--no-figures", action="store_true",
                   help="skip the analysis after the session (figures, exports and report.pdf), as in rig analyze")
    p.add_argument("--no-plot", dest="no_figures", action="store_true", help=argparse.SUPPRESS)  # old spelling
    p.add_argument("--confirm-gain", type=float, metavar="A_PER_V",
                   help="confirm the amplifier's hand-set gain (needed when [amplifier] confirm_gain = true "
                        "and no terminal is there to ask)")
    p.add_argument("--skip-pretest", action="store_true",
                   help="run on hardware without a recent passing `rig check` of this rig (not recommended)")
    p.add_argument("--fault", action="append", default=[], metavar="KIND[@T][:CHANNEL]",
                   help="inject a fault into the simulated rig (repeatable): device-lost, underrun, overrun, "
                        "latency, stuck, dead, saturated, nan, slow-disk, shaker-disconnected (CHANNEL: an output), "
                        "frf-change; e.g. --fault nan@2.5:carbody_centre_z")
    from rig.cmd_view import add_model_argument, add_screenshot_arguments  # --screenshot PNG [--after S], with --gui

    add_screenshot_arguments(p)
    add_model_argument(p)


#: the config key each command-line override sets, and its flag (errors name the flag)
OVERRIDE_FLAGS = {"rig.backend": ("backend", "--backend"), "session.duration_s": ("duration", "--duration"),
                  "excitation.speed_kmh": ("speed_kmh", "--speed-kmh"),
                  "excitation.track_class": ("track_class", "--track-class"), "session.seed": ("seed", "--seed")}


def overrides_from_args(args) -> dict:
    out = {}
    for key, (attr, _flag) in OVERRIDE_FLAGS.items():
        value = getattr(args, attr, None)
        if value is not None:
            out[key] = value
    return out


def parse_fault_arg(text: str) -> dict:
    """``KIND[@T][:CHANNEL]`` -> a ``[backend.sim] faults`` table (checked by the simulated rig)."""
    from rig.cli import UsageError

    rest, _, channel = text.strip().partition(":")
    kind, _, at = rest.partition("@")
    if not kind:
        raise UsageError(f"--fault {text!r}: expected KIND[@T][:CHANNEL], e.g. nan@2.5:carbody_centre_z")
    out = {"kind": kind, "origin": f"--fault {text}"}
    if at:
        try:
            out["at_s"] = float(at)
        except ValueError:
            raise UsageError(f"--fault {text!r}: time {at!r} is not a number of seconds") from None
    if channel:
        out["channel"] = channel
    return out


def with_faults(cfg, fault_args: list[str]):
    """The config with the command line's faults appended to ``[backend.sim] faults``."""
    import dataclasses

    from rig.cli import UsageError

    if not fault_args:
        return cfg
    if not is_simulated(cfg.rig.backend):
        raise UsageError(f"--fault: faults can only be injected into the simulated rig (backend is {cfg.rig.backend!r})")
    options = {k: dict(v) if isinstance(v, dict) else v for k, v in cfg.backend_options.items()}
    sim = options.setdefault(cfg.rig.backend, {})
    if not isinstance(sim, dict):
        raise UsageError(f"{cfg.rig_file}: [backend.{cfg.rig.backend}] must be a table")
    existing = sim.get("faults", [])
    sim["faults"] = (list(existing) if isinstance(existing, list) else [existing]) + [parse_fault_arg(a) for a in fault_args]
    return dataclasses.replace(cfg, backend_options=options)


def launched_as_cli() -> bool:
    """True when this process is the ``rig`` command itself (``python -m rig`` or the console script)."""
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    return getattr(spec, "name", "") == "rig.__main__" or Path(sys.argv[0]).name == "rig"


def default_out() -> Path:
    from rig.outpath import default_session_name

    return Path("rig-output") / default_session_name(_dt.datetime.now())


def confirm_gain(cfg, given_a_per_v: float | None) -> None:
    """The operator confirms the manual amplifier's gain: by ``--confirm-gain`` or at the terminal."""
    from rig.config import ConfigError

    want = cfg.amplifier.gain_a_per_v
    if given_a_per_v is None and sys.stdin.isatty():
        answer = input(f"Amplifier gain knob set to {want:g} A/V? [y/N] ").strip().lower()
        if answer in ("y", "yes"):
            return
        raise ConfigError(f"{cfg.rig_file}: [amplifier] gain_a_per_v = {want:g} not confirmed by the operator")
    if given_a_per_v is None:
        raise ConfigError(f"{cfg.rig_file}: [amplifier] confirm_gain = true: confirm the hand-set gain with "
                          f"--confirm-gain {want:g}")
    if abs(given_a_per_v - want) > 1e-9 * max(abs(want), 1.0):
        raise ConfigError(f"--confirm-gain {given_a_per_v:g}: differs from [amplifier] gain_a_per_v = {want:g} "
                          f"in {cfg.rig_file}; set the knob and the config alike")


def _say(text: str, stream=None) -> None:
    """Print a line; a terminal that went away (closed window, SSH drop) does not stop the ending."""
    try:
        print(text, file=stream or sys.stdout, flush=True)
    except (OSError, ValueError):
        pass


def run(args) -> int:
    from rig.config import load_config

    quick = _start_quick_look(args)  # first: its imports overlap the config, the checks and the session
    try:
        cfg = load_config(args.rig, args.session, overrides_from_args(args),
                          cli_flags={key: flag for key, (_attr, flag) in OVERRIDE_FLAGS.items()})
        cfg = with_faults(cfg, getattr(args, "fault", []))
        if quick is not None and not is_simulated(cfg.rig.backend):
            quick.stop()  # hardware paces the session: its cores are left to the acquisition
            quick = None
        return _run_session(args, cfg, quick)
    finally:
        if quick is not None:
            quick.stop()


def _start_quick_look(args):
    """The analysis process started now, beside the session, when that shortens the command
    (:mod:`rig.quicklook`); None otherwise."""
    from rig.quicklook import QuickLook, worth_starting

    if not worth_starting(paced=bool(args.realtime or args.gui), analysis_wanted=not args.no_figures):
        return None
    quick = QuickLook()
    quick.start()
    return quick


def _quick_look(args, out: Path, model_file, quick) -> dict:
    """The analysis of the completed session ``out``: by the early worker when there is one
    and it answers, else in this process (``rig analyze``'s function either way)."""
    folder = out.with_suffix("").as_posix() + "-analysis"
    summary = quick.analyze(out, folder, model_file=model_file) if quick is not None else None
    if summary is not None:
        if getattr(args, "verbose", False):
            print(f"  quick look: analysed by the process started with the session (warm after {quick.ready_s:.2f} s, "
                  f"answered {quick.answer_s:.2f} s after the session)")
        return summary
    if quick is not None and getattr(args, "verbose", False):
        print(f"  quick look: analysed in this process ({quick.problem})")
    from rig.analyze_session import analyze

    return analyze(out, folder, model_file=model_file, probe=False)  # the file this process recorded and closed


def _run_session(args, cfg, quick) -> int:
    from rig.runner import prepare, run_prepared

    model_file = getattr(args, "model", None)
    if model_file:  # refused before anything moves; used by the live view and the quick look, not the drive
        from rig.model_file import load_model_file

        load_model_file(model_file)
    if cfg.amplifier.confirm_gain and not is_simulated(cfg.rig.backend):
        confirm_gain(cfg, args.confirm_gain)
    pretest = {"verdict": "not required", "detail": "simulated rig"}
    if not is_simulated(cfg.rig.backend):
        pretest = {"verdict": "skipped", "detail": "--skip-pretest"}
        if not args.skip_pretest:
            from rig.pretest_gate import require_recent_pass

            pretest = require_recent_pass(cfg)  # a full-level session on hardware needs a passing pre-test
    out = Path(args.out) if args.out else default_out()
    if out.suffix.lower() not in (".h5", ".hdf5"):
        from rig.cli import UsageError

        raise UsageError(f"--out {out}: the session file must end in .h5")
    from rig.outpath import SessionOutput

    output = SessionOutput(out, overwrite=getattr(args, "overwrite", False))  # refuses an existing --out
    if getattr(args, "screenshot", None) or getattr(args, "after", None) is not None:
        from rig.cli import UsageError
        from rig.cmd_view import check_screenshot_args

        if not args.gui:
            raise UsageError("--screenshot needs --gui")
        check_screenshot_args(args)
    if args.gui:
        from rig.cli import UsageError
        from rig.gui.availability import gui_problem

        problem = gui_problem()  # before anything moves: no Qt abort mid-session
        if problem:
            raise UsageError(f"--gui: {problem}")
    realtime = bool(args.realtime or args.gui)
    prepared = prepare(cfg, output.write_path, realtime=realtime)
    prepared.attrs["pretest_json"] = json.dumps(pretest)  # the summary page of report.pdf shows it
    output.acquire()  # one writer per session file: a second `rig run --out` of it is refused
    if output.stale_pid is not None:
        print(f"{out}: took over the lock of process {output.stale_pid}, which is no longer running",
              file=sys.stderr)
    result = None
    try:
        if args.gui:
            from rig.gui_run import run_with_gui  # the live view (issue 8)

            result = run_with_gui(prepared, screenshot=args.screenshot, after_s=args.after, model_file=model_file)
            if args.screenshot:
                print(f"screenshot: {args.screenshot}")
        else:
            result = run_prepared(prepared, progress=True)
    finally:
        out, note = output.finish(result.status if result is not None else "failed")
        output.release()
        if note:
            print(note, file=sys.stderr)
    _say(f"session file: {out}  ({result.status}, {result.n_samples} samples, {result.wall_s:.1f} s wall)")
    if getattr(result, "amplifier_error", ""):
        _say(f"rig run: DANGER: {result.amplifier_error}", sys.stderr)
    if result.status != "completed":
        _say(f"aborted: {result.abort_reason}", sys.stderr)
        recorder = getattr(result, "recorder", None)
        if recorder is not None and recorder.close_error:
            _say(f"session file: {recorder.close_error} (status in {out.name}.status.txt)", sys.stderr)
        if launched_as_cli():
            # The drive is off, the amplifier disabled and the file closed: leave at once (an
            # interrupted session exits within a second; the interpreter's teardown of scipy takes
            # ~0.25 s). After a failed write this is required: libhdf5 cannot close such a file
            # and may crash trying to at exit.
            import os

            if quick is not None:
                quick.stop()  # it holds nothing yet: killed at once
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):  # the terminal is gone (SIGHUP)
                    pass
            os._exit(1)
        return 1
    if getattr(args, "verbose", False):
        for t, kind, detail in result.events:
            print(f"  event {t:9.3f} s  {kind}: {detail}")
    if not args.no_figures:
        summary = _quick_look(args, out, model_file, quick)
        for name, cmp in summary["model_comparison"].items():
            signed = cmp.get("mean_db_error")
            bias = "" if signed is None else f", mean error {signed:+.2f} dB"
            print(f"  {name}: measured vs predicted PSD, mean |error| {cmp['mean_abs_db_error']:.2f} dB{bias} "
                  f"over {cmp['band_hz'][0]:g}-{cmp['band_hz'][1]:g} Hz")
            for d in cmp.get("discrepancies", []):
                print(f"    {d['text']}")
        for name, ch in (summary.get("control") or {}).get("channels", {}).items():
            worst = max(ch["error_db"], key=abs)
            print(f"  {name}: control error ({summary['control']['mode']}), worst one-third octave {worst:+.2f} dB "
                  f"over {summary['control']['band_hz'][0]:g}-{summary['control']['band_hz'][1]:g} Hz")
        if summary.get("report"):
            print(f"report: {summary['report']}")
        for fig in summary.get("figures", []):
            print(f"figure: {fig}")
    return 0
