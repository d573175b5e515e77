"""The live window on a session file replayed all at once (``rig view --speed 0``), for the GUI
tests: a real LiveWindow (offscreen Qt) on a real FileSource."""
from __future__ import annotations

import contextlib


@contextlib.contextmanager
def replay_window(qtbot, path, **window_options):
    """Yield a :class:`rig.gui.window.LiveWindow` replaying ``path`` (``window_options`` go to it),
    registered with ``qtbot``; the window and the file are closed afterwards (HDF5 shares open
    files per process: no handle is left behind)."""
    from rig.gui.sources import FileSource
    from rig.gui.view_state import SessionMeta
    from rig.gui.window import LiveWindow

    source = FileSource(path, speed=0)
    win = None
    try:
        win = LiveWindow(SessionMeta.from_file(source.sf), source, **window_options)
        qtbot.addWidget(win)
        yield win
    finally:
        if win is not None:
            win.close()
        source.close()
