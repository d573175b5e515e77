"""Every curve of the live view is drawn with a one-pixel cosmetic pen (rig.gui.pens).

A wider pen makes Qt stroke the curve through its general path stroker, 20-90 times the cost of
a one-pixel line, with the interpreter lock held for the whole call (PySide6): at 16 channels a
redraw then held the session's threads off for tens of milliseconds per curve. Checked on a
real window (offscreen Qt) replaying a real session file, its curves filled, and on the
closed-loop control panel."""
from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")
import pyqtgraph as pg  # noqa: E402
from PySide6 import QtCore  # noqa: E402

from replay_window import replay_window  # noqa: E402


def curve_pens(widget) -> list:
    """(curve, pen) of every PlotCurveItem in the widget's graphics views."""
    found = []
    for view in widget.findChildren(pg.GraphicsView):
        for item in view.scene().items():
            if isinstance(item, pg.PlotCurveItem):
                found.append((item, pg.mkPen(item.opts["pen"])))
    return found


def wide_pens(widget) -> list[str]:
    return [f"{item.name() or item}: width {pen.widthF()}, cosmetic {pen.isCosmetic()}"
            for item, pen in curve_pens(widget) if pen.widthF() > 1.0 or not pen.isCosmetic()]


def test_the_live_window_draws_every_curve_one_pixel_wide(qtbot, default_session_file):
    with replay_window(qtbot, default_session_file) as win:
        win.refresh()
        pens = curve_pens(win)
        drawn = [item for item, _ in pens if item.xData is not None and len(item.xData) > 100]
        assert len(pens) >= 3 * len(win.psd_curves) and len(drawn) >= 3  # traces, spectra, predictions...
        assert wide_pens(win) == []
        dashed = [pen for item, pen in pens if pen.style() == QtCore.Qt.DashLine]
        assert dashed  # the predictions stay told apart by their dash
