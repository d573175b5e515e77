"""The pens of the live view's curves: one device pixel wide, always.

Qt's raster engine strokes a one-pixel cosmetic line with a fast line drawer, but anything wider
(pyqtgraph's ``width=1.5`` or ``2``) through its general path stroker: 20-90 times the cost for
the same curve (a 2000-point curve: about 0.4 ms against 22-33 ms here), and PySide6 keeps the
interpreter lock for the whole ``drawPath`` call. With 16 channels' spectra and their
predictions in wide pens, one redraw of the live view held the session's output and input
threads off for tens of milliseconds per curve. Curves are told apart by colour and dash style
(the prediction dashed, the reference black), not by width.
"""
from __future__ import annotations

import pyqtgraph as pg
from pyqtgraph.Qt import QtCore


def line_pen(colour, style=QtCore.Qt.SolidLine):
    """A cosmetic one-pixel pen of ``colour`` (anything :func:`pyqtgraph.mkPen` takes) and ``style``."""
    return pg.mkPen(colour, width=1, style=style)
