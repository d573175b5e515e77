"""``rig view FILE.h5``: the live view of a session file.

While the file is being recorded by another process (``status = "recording"``) the view
follows it (SWMR, no file lock, so the recorder can still close the file); a finished
file is replayed at ``--speed`` times real time (0: all at once). ``--screenshot PNG
[--after S]`` writes the window to a PNG after S seconds and closes it. The view never
controls the session: Start / Stop / Abort belong to the recording process.
Exit status: 0, or 2 for a file that is not a readable session file.
"""
from __future__ import annotations

from pathlib import Path

NAME = "view"
HELP = "Live view of a session file being recorded (SWMR), or a replay of a finished one."


def add_screenshot_arguments(p) -> None:
    p.add_argument("--screenshot", metavar="PNG", help="write the window to PNG after --after seconds, then close it")
    p.add_argument("--after", type=float, metavar="S", help="seconds before the screenshot (default 5)")


def add_arguments(p) -> None:
    p.add_argument("file", metavar="FILE.h5", help="session file (being recorded, or finished)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="replay speed of a finished file, times real time (0: show it all at once; default 1)")
    add_screenshot_arguments(p)
    add_model_argument(p)


def add_model_argument(p) -> None:
    p.add_argument("--model", metavar="FILE", help="predict with this model file (e.g. rig identify's model.toml)")


def with_model_file(meta, model_file: str | None):
    """``meta`` with its model replaced by the model file's (the session's rod flag kept)."""
    if model_file:
        from rig.model_file import scale_model_from_file

        rod = meta.model.options.traction_rod if meta.model is not None else True
        meta.model = scale_model_from_file(model_file, rod)
    return meta


def check_screenshot_args(args) -> None:
    from rig.cli import UsageError

    if args.after is not None and args.after < 0:
        raise UsageError(f"--after {args.after:g}: must be >= 0 seconds")
    if args.after is not None and not args.screenshot:
        raise UsageError("--after needs --screenshot PNG")
    if args.screenshot and Path(args.screenshot).suffix.lower() != ".png":
        raise UsageError(f"--screenshot {args.screenshot}: the screenshot must end in .png")


def run(args) -> int:
    from rig.cli import UsageError
    from rig.session_file import SessionFileError

    check_screenshot_args(args)
    from rig.gui.availability import gui_problem

    problem = gui_problem()
    if problem:
        raise UsageError(problem)
    if args.speed < 0:
        raise UsageError(f"--speed {args.speed:g}: must be >= 0")
    from rig.gui.sources import FileSource

    try:
        source = FileSource(args.file, speed=args.speed)
    except SessionFileError as exc:
        raise UsageError(str(exc)) from None
    try:
        from rig.gui.view_state import SessionMeta

        meta = with_model_file(SessionMeta.from_file(source.sf), getattr(args, "model", None))
    except SessionFileError as exc:
        source.close()
        raise UsageError(str(exc)) from None
    except (ValueError, TypeError, KeyError, AttributeError, ArithmeticError) as exc:  # config_toml of wrong types
        source.close()
        first = (str(exc).splitlines() or [""])[0][:100]
        raise UsageError(f"{source.path}: the recorded configuration cannot be shown ({type(exc).__name__}: "
                         f"{first})") from None
    return view_file(source, meta, args.screenshot, args.after)


def view_file(source, meta, screenshot=None, after_s=None, on_window=None) -> int:
    """Show ``source`` until the window closes. A file that turns out unreadable while it is
    shown (``source.error``, or an exception from drawing what it holds) closes the window at
    once and becomes the one-line error (exit 2), with no screenshot left behind."""
    import signal
    import sys

    from PySide6 import QtCore, QtWidgets

    from rig.gui.window import LiveWindow

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(["rig"])
    failure: list[str] = []
    path = getattr(source, "path", "the session file")

    def failure_line(kind, exc) -> str:
        first = (str(exc).splitlines() or [""])[0][:100]
        return f"{path}: cannot display it ({kind.__name__}: {first})"

    def on_exception(kind, exc, tb):  # Qt calls slots without a Python caller: catch what they raise
        failure.append(failure_line(kind, exc))
        QtCore.QTimer.singleShot(0, app.closeAllWindows)

    def on_qt_message(kind, context, message):  # the headless platform's notice is not the user's business
        if "propagateSizeHints" not in message:
            sys.stderr.write(f"qt: {message}\n")

    previous_hook, sys.excepthook = sys.excepthook, on_exception
    previous_qt = QtCore.qInstallMessageHandler(on_qt_message)
    window = None
    try:
        try:
            window = LiveWindow(meta, source, controller=None)
        except Exception as exc:  # noqa: BLE001 - what the file holds cannot be shown
            failure.append(failure_line(type(exc), exc))
        if window is None:  # outside the handler: what a failed allocation held is freed before more is asked
            source.close()
            return _view_failed(failure[0], None)
        previous = signal.signal(signal.SIGINT, lambda *_: window.close())
        watch = QtCore.QTimer(window)
        watch.timeout.connect(lambda: (getattr(source, "error", None) or failure) and window.close())
        watch.start(100)
        shot = QtCore.QTimer(window)  # owned by the window: never fires for a window already gone
        shot.setSingleShot(True)
        written: list[bool] = []

        def shoot():
            if getattr(source, "error", None) or failure:
                return
            try:
                window.save_screenshot(screenshot)
                written.append(True)
            except OSError as exc:
                failure.append(f"--screenshot {screenshot}: cannot write it ({exc})")
            window.close()

        shot.timeout.connect(shoot)
        try:
            if screenshot:
                shot.start(int(max(0.0, after_s if after_s is not None else 5.0) * 1000))
            window.show()
            if on_window is not None:
                on_window(window)
            app.exec()
        finally:
            watch.stop()
            shot.stop()
            signal.signal(signal.SIGINT, previous)
            source.close()
            window.deleteLater()
    finally:
        sys.excepthook = previous_hook
        QtCore.qInstallMessageHandler(previous_qt)
    error = getattr(source, "error", None) or (failure[0] if failure else None)
    if error:
        return _view_failed(error, screenshot if written else None)
    if screenshot:
        print(f"screenshot: {screenshot}")
    return 0


def _view_failed(error: str, written_screenshot) -> int:
    """The one-line error; a screenshot this run wrote of the failing file is removed."""
    from rig.cli import UsageError

    if written_screenshot:
        Path(written_screenshot).unlink(missing_ok=True)
    raise UsageError(error)
