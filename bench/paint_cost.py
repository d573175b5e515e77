"""The live view's paint cost per curve: one-pixel pens (rig/gui/pens.py) against the wide pens
they replaced (spectra 1.5, predictions 2 dashed), back to back in one window.

    QT_QPA_PLATFORM=offscreen python -m bench.paint_cost FILE.h5 [--rounds 5]
    QT_QPA_PLATFORM=offscreen python -m bench.paint_cost --panel [--frame-samples 32768]

The window replays ``FILE.h5`` all at once (``rig view --speed 0``) until its spectra are
drawn, then times a synchronous repaint of its plots (``viewport().repaint()``: the whole
paint, with the interpreter lock held, as in the live view's thread) with every curve shown,
and with the spectra and predictions hidden; the difference over their count is the cost of
one spectrum or prediction curve. The two pen sets alternate round by round; each figure is
the best of ``rounds`` repaints. Prints one JSON object (milliseconds).

``--panel``: the same for the closed-loop control panel (rig/gui/control_panel.py: reference,
expected and drive spectra, which were 2 and 1.5 wide), fed a snapshot of the shapes a random
controller with ``frame_samples`` at 10 kHz gives (``frame_samples / 2`` lines; the reference
a band-limited track PSD, the expected and drive spectra that shape with chi-squared scatter
of a 16-frame average). The panel's curves have far more points than the window's spectra.
"""
from __future__ import annotations

import argparse
import json
import os
import time


def _repaint_ms(app, view, n: int) -> float:
    """Best of ``n`` synchronous repaints of the widget ``view`` (ms)."""
    best = float("inf")
    for _ in range(n):
        app.processEvents()
        t0 = time.perf_counter()
        view.repaint()
        best = min(best, time.perf_counter() - t0)
    return 1000.0 * best


def _alternate(app, view, pen_sets: dict, curves: list, rounds: int, repaints: int) -> dict:
    """Repaint ``view`` with each pen set (``{name: function that puts it on}``) in turn, round
    by round, with ``curves`` shown and hidden; returns the best repaint times
    ``repaint_<name>_all_ms`` / ``repaint_<name>_without_ms`` and the cost of one curve
    ``per_curve_<name>_ms`` (the difference over their count)."""
    best = {f"{name}_{shown}": float("inf") for name in pen_sets for shown in ("all", "without")}
    for _ in range(rounds):
        for name, put_on in pen_sets.items():
            put_on()
            best[f"{name}_all"] = min(best[f"{name}_all"], _repaint_ms(app, view, repaints))
            for c in curves:
                c.setVisible(False)
            best[f"{name}_without"] = min(best[f"{name}_without"], _repaint_ms(app, view, repaints))
            for c in curves:
                c.setVisible(True)
    return {**{f"repaint_{k}_ms": round(v, 2) for k, v in best.items()},
            **{f"per_curve_{name}_ms": round((best[f"{name}_all"] - best[f"{name}_without"]) / len(curves), 3)
               for name in pen_sets}}


def _set_pens(win, wide: bool) -> None:
    import pyqtgraph as pg
    from PySide6 import QtCore

    from rig.gui.pens import line_pen

    for i, name in enumerate(win.meta.names):
        if name in win.psd_curves:
            colour = win._color(i)
            win.psd_curves[name].setPen(pg.mkPen(colour, width=1.5) if wide else line_pen(colour))
            win.pred_curves[name].setPen(pg.mkPen(colour, width=2, style=QtCore.Qt.DashLine) if wide
                                         else line_pen(colour, QtCore.Qt.DashLine))


def paint_cost(path: str, rounds: int = 5, repaints: int = 3) -> dict:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6 import QtWidgets

    from rig.gui.sources import FileSource
    from rig.gui.view_state import SessionMeta
    from rig.gui.window import LiveWindow

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(["rig-bench"])
    source = FileSource(path, speed=0)
    win = LiveWindow(SessionMeta.from_file(source.sf), source)
    win.timer.stop()
    win.show()
    deadline = time.monotonic() + 60
    while win.state.welch.n_averages == 0 and time.monotonic() < deadline:
        win.refresh()
        app.processEvents()
    win.refresh()
    spectra = [*win.psd_curves.values(), *win.pred_curves.values()]
    points = [len(c.getData()[1]) for c in spectra if c.getData()[1] is not None]
    timed = _alternate(app, win.graphics.viewport(), {"wide": lambda: _set_pens(win, True),
                                                      "thin": lambda: _set_pens(win, False)},
                       spectra, rounds, repaints)
    win.close()
    source.close()
    return {"file": str(path), "channels": len(win.meta.names), "spectrum_and_prediction_curves": len(spectra),
            "points_per_curve": max(points) if points else 0, "rounds": rounds, **timed,
            "load_average": os.getloadavg()[0]}


class _SnapshotDrive:
    """What ControlPanel reads from a controlled drive: ``plan`` and ``snapshot()``."""

    def __init__(self, frame_samples: int, fs_hz: float = 10_000.0):
        from types import SimpleNamespace

        import numpy as np

        self.plan = SimpleNamespace(channel_names=("carbody_centre_z", "bogie_front_z"), mode="random")
        f = np.fft.rfftfreq(frame_samples, 1.0 / fs_hz)
        shape = np.where((f >= 2.0) & (f <= 40.0), 1e-3 / (1.0 + (f / 8.0) ** 4), 1e-9)[:, None] * np.ones(2)
        rng = np.random.default_rng(1)
        scatter = lambda: rng.chisquare(32, shape.shape) / 32  # noqa: E731 - 16 frames, 2 dof each
        self.snap = {"frequency_hz": f, "reference": shape, "alarm_db": 3.0, "abort_db": 6.0,
                     "expected": shape * scatter(), "drive": shape * scatter() * 1e-2, "mode": "random",
                     "history": [(t, (1.0, 1.5)) for t in range(20)], "states": ["run", "run"],
                     "channels": list(self.plan.channel_names), "level_db": 0.0}

    def snapshot(self) -> dict:
        return self.snap


def panel_paint_cost(frame_samples: int = 32768, rounds: int = 5, repaints: int = 3) -> dict:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    import pyqtgraph as pg
    from PySide6 import QtWidgets

    from rig.gui.control_panel import COLOURS, ControlPanel
    from rig.gui.pens import line_pen

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(["rig-bench"])
    panel = ControlPanel(_SnapshotDrive(frame_samples))
    panel.timer.stop()
    panel.resize(1400, 500)
    panel.show()
    panel.refresh()
    wide = {(i, "reference"): pg.mkPen("k", width=2) for i in range(2)}
    wide.update({(i, key): pg.mkPen(COLOURS[i], width=1.5) for i in range(2) for key in ("expected", "drive")})
    thin = {k: line_pen("k" if k[1] == "reference" else COLOURS[k[0]]) for k in wide}
    curves = [panel.curves[k] for k in wide]

    def put_on(pens: dict):
        return lambda: [panel.curves[k].setPen(pen) for k, pen in pens.items()]

    timed = _alternate(app, panel.graphics.viewport(), {"wide": put_on(wide), "thin": put_on(thin)},
                       curves, rounds, repaints)
    panel.close()
    return {"panel_frame_samples": frame_samples, "curves": len(curves), "points_per_curve": frame_samples // 2,
            "rounds": rounds, **timed, "load_average": os.getloadavg()[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", nargs="?")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--panel", action="store_true", help="the control panel instead of a file's window")
    ap.add_argument("--frame-samples", type=int, default=32768)
    args = ap.parse_args(argv)
    if args.panel:
        print(json.dumps(panel_paint_cost(args.frame_samples, args.rounds)))
    elif args.file:
        print(json.dumps(paint_cost(args.file, args.rounds)))
    else:
        ap.error("give FILE.h5 or --panel")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
