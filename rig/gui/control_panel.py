"""The live view's control panel: reference with alarm and abort lines, the control spectra,
the drive spectra, and the control error per update (random) or per iteration (TWR).

It reads :meth:`rig.control_drive.ControlledDrive.snapshot` on its own slow timer (the drive
source's lock is held only to copy references), so it never slows the session's threads.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from pyqtgraph.Qt import QtCore, QtWidgets
from rig.gui.pens import line_pen

COLOURS = ((31, 119, 180), (214, 39, 40))


class ControlPanel(QtWidgets.QWidget):
    """``drive``: an object with ``snapshot()`` (the controlled drive source)."""

    def __init__(self, drive, refresh_hz: float = 2.0):
        super().__init__()
        self.drive = drive
        lay = QtWidgets.QVBoxLayout(self)
        self.status = QtWidgets.QLabel("control: waiting for the first update")
        legend = QtWidgets.QLabel("reference: black; alarm lines: orange; abort lines: red; control channel "
                                  "(expected spectrum of the last update): colour")
        lay.addWidget(legend)
        lay.addWidget(self.status)
        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setBackground("w")
        lay.addWidget(self.graphics)
        self.spec_plots, self.curves = [], {}
        names = drive.plan.channel_names
        for i, name in enumerate(names):
            plot = self.graphics.addPlot(row=0, col=i, title=f"{name} (unit²/Hz)")
            plot.setLogMode(True, True)
            plot.setLabel("bottom", "frequency", "Hz")
            plot.showGrid(True, True, 0.3)
            for key, pen in (("reference", line_pen("k")),
                             ("alarm_hi", pg.mkPen((230, 140, 0), style=QtCore.Qt.DashLine)),
                             ("alarm_lo", pg.mkPen((230, 140, 0), style=QtCore.Qt.DashLine)),
                             ("abort_hi", pg.mkPen("r", style=QtCore.Qt.DashLine)),
                             ("abort_lo", pg.mkPen("r", style=QtCore.Qt.DashLine)),
                             ("expected", line_pen(COLOURS[i]))):
                self.curves[(i, key)] = plot.plot([], [], pen=pen)
            self.spec_plots.append(plot)
        self.drive_plot = self.graphics.addPlot(row=1, col=0, title="drive PSD (V²/Hz)")
        self.drive_plot.setLogMode(True, True)
        self.drive_plot.setLabel("bottom", "frequency", "Hz")
        self.error_plot = self.graphics.addPlot(row=1, col=1, title=(
            "TWR rms error / reference rms per iteration" if drive.plan.mode == "twr"
            else "worst one-third-octave error per update (dB)"))
        for i in range(2):
            self.curves[(i, "drive")] = self.drive_plot.plot([], [], pen=line_pen(COLOURS[i]))
            self.curves[(i, "error")] = self.error_plot.plot([], [], pen=line_pen(COLOURS[i]),
                                                             symbol="o", symbolSize=5, symbolBrush=COLOURS[i])
        for plot in (*self.spec_plots, self.drive_plot, self.error_plot):
            for side in ("left", "bottom"):
                plot.getAxis(side).enableAutoSIPrefix(False)
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(max(1, int(round(1000.0 / refresh_hz))))
        self.timer.timeout.connect(self.refresh)
        self.timer.start()
        self.refresh()

    def refresh(self) -> None:
        snap = self.drive.snapshot()
        f = snap["frequency_hz"]
        pos = f > 0
        f = f[pos]
        for i in range(2):
            ref = snap["reference"][pos, i]
            self.curves[(i, "reference")].setData(f, ref)
            for key, db in (("alarm_hi", snap["alarm_db"]), ("alarm_lo", -snap["alarm_db"]),
                            ("abort_hi", snap["abort_db"]), ("abort_lo", -snap["abort_db"])):
                self.curves[(i, key)].setData(f, ref * 10 ** (db / 10))
            if snap["expected"] is not None:
                self.curves[(i, "expected")].setData(f, np.maximum(snap["expected"][pos, i], 1e-30))
            self.curves[(i, "drive")].setData(f, np.maximum(snap["drive"][pos, i], 1e-30))
            if snap["mode"] == "twr":
                e = snap["twr_rms_error"]
                self.curves[(i, "error")].setData(np.arange(len(e)), e[:, i] if len(e) else [])
            else:
                h = snap["history"]
                self.curves[(i, "error")].setData([t for t, _ in h], [e[i] for _, e in h])
        states = snap["states"] or ["-", "-"]
        self.status.setText(f"control ({snap['mode']}): level {snap['level_db']:+g} dB; "
                            + ", ".join(f"{n}: {s}" for n, s in zip(snap["channels"], states)))


def add_control_dock(window: QtWidgets.QMainWindow, drive) -> ControlPanel:
    """Dock a :class:`ControlPanel` at the bottom of the live view's window."""
    panel = ControlPanel(drive)
    dock = QtWidgets.QDockWidget("control", window)
    dock.setWidget(panel)
    window.addDockWidget(QtCore.Qt.BottomDockWidgetArea, dock)
    window.control_panel = panel
    return panel
