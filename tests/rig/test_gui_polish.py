"""What a lab engineer sees in the live view: an Abort button that looks disabled where it
cannot act, log-axis labels that do not run into each other, no legend over the data, and
one clear line (exit 2) where no window can open."""
from __future__ import annotations

import importlib.abc
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("pytestqt")
from PySide6 import QtGui  # noqa: E402

from rig.gui.axes import log_tick_label  # noqa: E402
from rig.gui.sources import FileSource  # noqa: E402
from rig.gui.view_state import SessionMeta  # noqa: E402
from rig.gui.window import LiveWindow  # noqa: E402
from replay_window import replay_window  # noqa: E402
from tests.conftest import rig_env  # noqa: E402


def _mean_rgb(widget) -> np.ndarray:
    """Mean colour of the widget as rendered (a screenshot of just that widget)."""
    img = widget.grab().toImage().convertToFormat(QtGui.QImage.Format_RGB888)
    w, h = img.width(), img.height()
    buf = np.frombuffer(img.constBits(), np.uint8, count=img.bytesPerLine() * h).reshape(h, img.bytesPerLine())
    return buf[:, : 3 * w].reshape(h, w, 3).reshape(-1, 3).mean(axis=0)


class _Controller:
    """The GUI's controller contract in the state of a running session (no drive here)."""

    started, finished = True, False

    def start(self):
        pass

    stop = abort = start


def test_abort_button_is_visibly_disabled_in_the_viewer(qtbot, default_session_file):
    source = FileSource(default_session_file, speed=0)
    try:
        viewer = LiveWindow(SessionMeta.from_file(source.sf), source)
        live = LiveWindow(SessionMeta.from_file(source.sf), source, controller=_Controller())
        for w in (viewer, live):
            qtbot.addWidget(w)
            w.show()
        assert not viewer.abort_button.isEnabled() and live.abort_button.isEnabled()
        r, g, b = _mean_rgb(live.abort_button)
        assert r > 1.5 * g and r > 1.5 * b  # enabled: the red emergency button
        r, g, b = _mean_rgb(viewer.abort_button)
        assert max(r, g, b) - min(r, g, b) < 20  # disabled: grey, nothing red left that invites a click
        assert "controlled by the process recording it" in viewer.abort_button.toolTip()
    finally:
        viewer.close()
        live.close()
        source.close()


def test_log_axis_labels_only_1_2_5_and_they_do_not_overlap(qtbot, default_session_file):
    assert [log_tick_label(np.log10(v), (1, 2, 5), False) for v in (1, 2, 3, 5, 7, 10, 20, 50)] == \
        ["1", "2", "", "5", "", "10", "20", "50"]
    assert log_tick_label(-6.0, (1,), True) == "1e-6" and log_tick_label(np.log10(3e-6), (1,), True) == ""
    with replay_window(qtbot, default_session_file) as win:
        win.resize(900, 600)  # a small window: where pyqtgraph's own labels collide
        win.show()
        win.refresh()
        qtbot.wait(50)
        for plot in (win.psd_plot, win.coh_plot):
            axis = plot.getAxis("bottom")
            lo, hi = plot.viewRange()[0]
            width_px = axis.width() if axis.width() > 10 else plot.vb.width()
            metrics = QtGui.QFontMetricsF(axis.style.get("tickFont") or axis.font())
            spans = []
            for _spacing, values in axis.tickValues(lo, hi, width_px):
                for v, text in zip(values, axis.tickStrings(values, 1.0, _spacing)):
                    if text:
                        x = (v - lo) / (hi - lo) * plot.vb.width()
                        half = metrics.horizontalAdvance(text) / 2
                        spans.append((x - half, x + half, text))
            spans.sort()
            assert len(spans) >= 3
            assert len({t for *_, t in spans}) == len(spans)  # each label once
            for (a0, a1, ta), (b0, b1, tb) in zip(spans, spans[1:]):
                assert a1 + 2 <= b0, f"labels {ta!r} and {tb!r} overlap"
        assert win.trace_plot.legend is None and win.psd_plot.legend is None  # the channel list is the legend


def test_no_display_is_one_line_naming_the_offscreen_platform(default_session_file, tmp_path):
    env = {k: v for k, v in rig_env().items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    proc = subprocess.run([sys.executable, "-m", "rig", "view", str(default_session_file)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "QT_QPA_PLATFORM=offscreen" in lines[0] and "DISPLAY" in lines[0]
    out = tmp_path / "s.h5"
    proc = subprocess.run([sys.executable, "-m", "rig", "run", "--gui", "--out", str(out)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "QT_QPA_PLATFORM=offscreen" in proc.stderr and not out.exists()


class _Refuse(importlib.abc.MetaPathFinder):
    """At the import boundary: a module that will not load, with the loader's own message."""

    def __init__(self, name: str, exc: ImportError):
        self.name, self.exc = name, exc

    def find_spec(self, fullname, path=None, target=None):
        if fullname == self.name:
            raise self.exc
        return None


@pytest.mark.parametrize("name, exc, expect", [
    ("pyqtgraph", ModuleNotFoundError("No module named 'pyqtgraph'", name="pyqtgraph"), "pip install '.[gui]'"),
    ("PySide6.QtWidgets", ImportError("libEGL.so.1: cannot open shared object file: No such file or directory"),
     "libEGL.so.1 (Debian: apt-get install libegl1)"),
])
def test_missing_gui_extra_or_system_library_is_named(monkeypatch, name, exc, expect):
    from rig.gui import availability

    for mod in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
        monkeypatch.delitem(sys.modules, mod)
    parent, _, child = name.rpartition(".")
    if parent and parent in sys.modules and hasattr(sys.modules[parent], child):
        monkeypatch.delattr(sys.modules[parent], child)  # `from PySide6 import QtWidgets` looks here first
    finder = _Refuse(name, exc)
    monkeypatch.setattr(sys, "meta_path", [finder, *sys.meta_path])
    problem = availability.library_problem()
    assert problem is not None and expect in problem and "\n" not in problem
    assert os.environ.get("QT_QPA_PLATFORM") and availability.display_problem() is None
