"""The live view's paint cost per curve: one-pixel pens (rig/gui/pens.py) against the wide pens
they replaced (spectra 1.5, predictions 2 dashed), back to back in one window.

    QT_QPA_PLATFORM=offscreen python -m bench.paint_cost FILE.h5 [--rounds 5]

The window replays ``FILE.h5`` all at once (``rig view --speed 0``) until its spectra are
drawn, then times a synchronous repaint of its plots (``viewport().repaint()``: the whole
paint, with the interpreter lock held, as in the live view's thread) with every curve shown,
and with the spectra and predictions hidden; the difference over their count is the cost of
one spectrum or prediction curve. The two pen sets alternate round by round; each figure is
the best of ``rounds`` repaints. Prints one JSON object (milliseconds).
"""
from __future__ import annotations

import argparse
import json
import os
import time


def _repaint_ms(app, win, n: int) -> float:
    best = float("inf")
    view = win.graphics.viewport()
    for _ in range(n):
        app.processEvents()
        t0 = time.perf_counter()
        view.repaint()
        best = min(best, time.perf_counter() - t0)
    return 1000.0 * best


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
    best = {k: float("inf") for k in ("wide_all", "wide_without", "thin_all", "thin_without")}
    for _ in range(rounds):
        for wide in (True, False):
            _set_pens(win, wide)
            key = "wide" if wide else "thin"
            best[f"{key}_all"] = min(best[f"{key}_all"], _repaint_ms(app, win, repaints))
            for c in spectra:
                c.setVisible(False)
            best[f"{key}_without"] = min(best[f"{key}_without"], _repaint_ms(app, win, repaints))
            for c in spectra:
                c.setVisible(True)
    win.close()
    source.close()
    n = len(spectra)
    out = {"file": str(path), "channels": len(win.meta.names), "spectrum_and_prediction_curves": n,
           "points_per_curve": max(points) if points else 0, "rounds": rounds,
           **{f"repaint_{k}_ms": round(v, 2) for k, v in best.items()},
           "per_curve_wide_ms": round((best["wide_all"] - best["wide_without"]) / n, 3),
           "per_curve_thin_ms": round((best["thin_all"] - best["thin_without"]) / n, 3),
           "load_average": os.getloadavg()[0]}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    print(json.dumps(paint_cost(args.file, args.rounds)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
