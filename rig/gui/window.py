"""The live-view window (PySide6 + pyqtgraph): panels, controls, status bar.

Panels: scrolling time traces of the checked channels (min/max-decimated for display),
the running PSD of each checked response channel on log-log axes with the predicted PSD
overlaid (dashed) and the bogie-base anti-peaks marked (dotted verticals), the coherence
of each response with the front drive, and the drive / response levels of the last
second as a fraction of their limits (1 = limit). Controls: Start, Stop (ramp down),
Abort (only with a controller, i.e. ``rig run --gui``), channel selection, averaging
mode and time constant, averaging reset, the prediction shown. Status bar: state,
elapsed and remaining time, samples, dropped display frames, over-range flags, file size.

A ``QTimer`` calls :meth:`LiveWindow.refresh` at ``refresh_hz``: it drains the source
(never blocking the session's threads), feeds :class:`rig.gui.view_state.ViewState` and
redraws. ``refresh_times_s`` keeps how long each refresh took. The interval stretches (up to
1 s) when the window's own thread uses more than :data:`MAX_GUI_CPU_SHARE` of a core between
ticks, drawing and painting included (:func:`refresh_interval_ms`): a busy view (16 channels at
10 kHz) then refreshes less often instead of holding the interpreter lock the session's
threads need to keep the drive and the recorder on time.
"""
from __future__ import annotations

import time
from collections import deque
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtWidgets

from rig.gui.axes import LogAxis
from rig.gui.live_spectra import AVERAGING_MODES, LiveSpectraOptions, decimate_minmax
from rig.gui.pens import line_pen
from rig.gui.view_state import PREDICTIONS, ViewState
from rig.labels import psd_label

F_MIN_HZ, F_MAX_HZ = 0.5, 200.0
TRACE_POINTS = 1500
MAX_GUI_CPU_SHARE = 0.3   # of one core, the window's thread (feeding, drawing, painting)
MAX_REFRESH_INTERVAL_MS = 1000


def refresh_interval_ms(base_ms: int, cpu_s_per_tick: float, max_share: float = MAX_GUI_CPU_SHARE,
                        max_ms: int = MAX_REFRESH_INTERVAL_MS) -> int:
    """Timer interval (ms) that keeps ``cpu_s_per_tick`` (CPU seconds the window's thread spent
    per tick) within ``max_share`` of one core: ``cpu / max_share``, never below ``base_ms`` (the
    asked refresh rate) nor above ``max_ms``."""
    return int(min(max_ms, max(base_ms, round(1000.0 * cpu_s_per_tick / max_share))))


def _fmt_time(s: float) -> str:
    s = max(0.0, s)
    return f"{int(s // 60)}:{s % 60:04.1f}"


def _fmt_size(n: int | None) -> str:
    if n is None:
        return "–"
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return ""


class LiveWindow(QtWidgets.QMainWindow):
    """``meta``: :class:`SessionMeta`; ``source``: a :mod:`rig.gui.sources` source;
    ``controller``: object with ``start()``, ``stop()``, ``abort()``, ``started``,
    ``finished`` (None: view only)."""

    def __init__(self, meta, source, controller=None, refresh_hz: float = 12.0,
                 options: LiveSpectraOptions = LiveSpectraOptions(), trace_window_s: float = 10.0):
        super().__init__()
        pg.setConfigOptions(antialias=False, background="w", foreground="k")
        self.meta, self.source, self.controller = meta, source, controller
        self.state = ViewState(meta, options, trace_window_s)
        self.prediction_kind = "nominal"
        self.refresh_times_s: deque = deque(maxlen=10_000)
        self.refresh_stamps: deque = deque(maxlen=10_000)
        self._drawn_averages = -1
        self.on_close = None  # called with no argument when the window closes
        self.setWindowTitle(f"rig live view — {meta.title}")
        self.resize(1400, 900)
        splitter = QtWidgets.QSplitter()
        splitter.addWidget(self._build_controls())
        self.graphics = pg.GraphicsLayoutWidget()
        splitter.addWidget(self.graphics)
        splitter.setStretchFactor(1, 1)
        self.setCentralWidget(splitter)
        self._build_plots()
        self._build_status()
        self.timer = QtCore.QTimer(self)
        self.timer.setTimerType(QtCore.Qt.PreciseTimer)
        self.base_interval_ms = max(1, int(round(1000.0 / refresh_hz)))
        self._tick_cpu_s: float | None = None   # the thread's CPU clock at the last tick
        self._cpu_per_tick_s = 0.0             # smoothed CPU seconds per tick
        self.timer.setInterval(self.base_interval_ms)
        self.timer.timeout.connect(self.refresh)
        self.timer.start()
        self._update_buttons()
        self.refresh()

    # -- construction ------------------------------------------------------------------------
    def _build_controls(self) -> QtWidgets.QWidget:
        w = QtWidgets.QWidget()
        lay = QtWidgets.QVBoxLayout(w)
        self.start_button = QtWidgets.QPushButton("Start")
        self.stop_button = QtWidgets.QPushButton("Stop (ramp down)")
        self.abort_button = QtWidgets.QPushButton("Abort")
        self.abort_button.setStyleSheet("QPushButton { color: white; background: #b00020; font-weight: bold }"
                                        "QPushButton:disabled { color: #8a8a8a; background: #e0e0e0; "
                                        "font-weight: normal }")
        for b, slot in ((self.start_button, self._on_start), (self.stop_button, self._on_stop),
                        (self.abort_button, self._on_abort)):
            b.clicked.connect(slot)
            lay.addWidget(b)
        lay.addWidget(QtWidgets.QLabel("Channels"))
        self.channel_list = QtWidgets.QListWidget()
        for i, name in enumerate(self.meta.names):
            item = QtWidgets.QListWidgetItem(f"{name} [{self.meta.units[i]}]")
            item.setForeground(self._color(i))  # the list is the traces' legend: no legend over the data
            item.setFlags(item.flags() | QtCore.Qt.ItemIsUserCheckable)
            item.setCheckState(QtCore.Qt.Checked if i in self.meta.response else QtCore.Qt.Unchecked)
            self.channel_list.addItem(item)
        self.channel_list.itemChanged.connect(lambda _item: self._redraw_all())
        lay.addWidget(self.channel_list)
        form = QtWidgets.QFormLayout()
        self.averaging_box = QtWidgets.QComboBox()
        self.averaging_box.addItems(list(AVERAGING_MODES))
        self.averaging_box.setCurrentText(self.state.options.averaging)
        self.averaging_box.currentTextChanged.connect(self._on_averaging)
        self.n_exp_box = QtWidgets.QSpinBox()
        self.n_exp_box.setRange(1, 1000)
        self.n_exp_box.setValue(self.state.options.n_exponential)
        self.n_exp_box.valueChanged.connect(lambda _v: self._on_averaging(self.averaging_box.currentText()))
        self.prediction_box = QtWidgets.QComboBox()
        self.prediction_box.addItems(list(PREDICTIONS))
        self.prediction_box.currentTextChanged.connect(self._on_prediction)
        form.addRow("Averaging", self.averaging_box)
        form.addRow("N (exponential)", self.n_exp_box)
        form.addRow("Prediction", self.prediction_box)
        lay.addLayout(form)
        self.reset_button = QtWidgets.QPushButton("Reset averages")
        self.reset_button.clicked.connect(self._on_reset)
        lay.addWidget(self.reset_button)
        self.averages_label = QtWidgets.QLabel()
        self.averages_label.setWordWrap(True)
        lay.addWidget(self.averages_label)
        lay.addStretch(1)
        w.setMaximumWidth(280)
        return w

    def _color(self, i: int):
        return pg.intColor(i, hues=max(len(self.meta.names), 3), values=1, maxValue=200)

    def _build_plots(self) -> None:
        g, meta = self.graphics, self.meta
        self.trace_plot = g.addPlot(row=0, col=0, colspan=2, title="time traces (display-decimated)")
        self.trace_plot.setLabel("bottom", "time", "s")
        self.psd_plot = g.addPlot(row=1, col=0, rowspan=2, title="PSD: measured solid, predicted dashed",
                                  axisItems={"bottom": LogAxis("bottom"),
                                             "left": LogAxis("left", mantissas=(1,), exponent_form=True)})
        self.psd_plot.setLogMode(True, True)
        self.psd_plot.setLabel("bottom", "frequency", "Hz")
        self.psd_plot.showGrid(True, True, 0.3)
        self.psd_plot.setXRange(np.log10(F_MIN_HZ), np.log10(100.0))
        self.coh_plot = g.addPlot(row=1, col=1, title="coherence with the front drive",
                                  axisItems={"bottom": LogAxis("bottom")})
        self.coh_plot.setLogMode(True, False)
        self.coh_plot.setYRange(0, 1.05)
        self.coh_plot.setXRange(np.log10(F_MIN_HZ), np.log10(100.0))
        self.coh_plot.setLabel("bottom", "frequency", "Hz")
        self.level_plot = g.addPlot(row=2, col=1, title="peak of the last second / limit")
        self.level_plot.getAxis("left").setWidth(200)
        self.level_plot.setXRange(0, 1.2)
        self.level_plot.addItem(pg.InfiniteLine(pos=1.0, angle=90, pen=pg.mkPen("r", width=2)))
        self.level_bars = pg.BarGraphItem(x0=[], y=[], height=0.6, width=[], brushes=[])
        self.level_plot.addItem(self.level_bars)
        for plot in (self.trace_plot, self.psd_plot, self.coh_plot, self.level_plot):
            for side in ("left", "bottom"):
                plot.getAxis(side).enableAutoSIPrefix(False)
        g.ci.layout.setRowStretchFactor(0, 3)
        g.ci.layout.setRowStretchFactor(1, 3)
        g.ci.layout.setRowStretchFactor(2, 2)
        g.ci.layout.setColumnStretchFactor(0, 3)
        g.ci.layout.setColumnStretchFactor(1, 2)
        self.trace_curves, self.psd_curves, self.pred_curves, self.coh_curves = {}, {}, {}, {}
        for i, name in enumerate(meta.names):
            pen = line_pen(self._color(i))
            self.trace_curves[name] = self.trace_plot.plot([], [], pen=pen)
            if i in meta.response:
                self.psd_curves[name] = self.psd_plot.plot([], [], pen=line_pen(self._color(i)))
                self.pred_curves[name] = self.psd_plot.plot(
                    [], [], pen=line_pen(self._color(i), QtCore.Qt.DashLine))
                self.coh_curves[name] = self.coh_plot.plot([], [], pen=pen)
        self.anti_peak_lines = []
        for fa in self.state.anti_peaks_hz(F_MAX_HZ):
            line = pg.InfiniteLine(pos=np.log10(fa), angle=90, pen=pg.mkPen((120, 120, 120), style=QtCore.Qt.DotLine))
            self.psd_plot.addItem(line)
            self.anti_peak_lines.append((fa, line))

    def _build_status(self) -> None:
        bar = self.statusBar()
        self.status_labels = {}
        for key in ("state", "time", "samples", "dropped", "display", "over-range", "sensors", "file"):
            lab = QtWidgets.QLabel()
            lab.setContentsMargins(6, 0, 6, 0)
            bar.addWidget(lab)
            self.status_labels[key] = lab

    # -- controls ----------------------------------------------------------------------------
    def checked_channels(self) -> list[str]:
        return [self.meta.names[i] for i in range(self.channel_list.count())
                if self.channel_list.item(i).checkState() == QtCore.Qt.Checked]

    def set_checked(self, names: list[str]) -> None:
        for i in range(self.channel_list.count()):
            self.channel_list.item(i).setCheckState(
                QtCore.Qt.Checked if self.meta.names[i] in names else QtCore.Qt.Unchecked)

    def _on_start(self) -> None:
        if self.controller is not None and not self.controller.started:
            self.controller.start()
        self._update_buttons()

    def _on_stop(self) -> None:
        if self.controller is not None:
            self.controller.stop()
        self._update_buttons()

    def _on_abort(self) -> None:
        if self.controller is not None:
            self.controller.abort()
        self._update_buttons()

    def _on_reset(self) -> None:
        self.state.reset_averages()
        self._redraw_all()

    def _on_averaging(self, mode: str) -> None:
        o = self.state.options
        self.state.set_options(LiveSpectraOptions(o.nperseg, o.overlap, o.window, mode, self.n_exp_box.value()))
        self._redraw_all()

    def _on_prediction(self, kind: str) -> None:
        self.prediction_kind = kind
        self._redraw_all()

    def _update_buttons(self) -> None:
        c = self.controller
        live = c is not None and c.started and not c.finished
        self.start_button.setEnabled(c is not None and not c.started)
        self.stop_button.setEnabled(live)
        self.abort_button.setEnabled(live)
        if c is None:
            for b in (self.start_button, self.stop_button, self.abort_button):
                b.setToolTip("viewing a file: the session is controlled by the process recording it")

    # -- refresh -----------------------------------------------------------------------------
    def refresh(self) -> None:
        """Drain the source, feed the view state, redraw; timed into ``refresh_times_s``."""
        t0 = time.perf_counter()
        self._adapt_interval()
        for start, volts in self.source.poll():
            self.state.feed(start, volts)
        self._draw_traces()
        if self.state.welch.n_averages != self._drawn_averages:
            self._draw_spectra()
        self._draw_levels()
        self._draw_status()
        self._update_buttons()
        self.refresh_times_s.append(time.perf_counter() - t0)
        self.refresh_stamps.append(t0)

    def _adapt_interval(self) -> None:
        """Stretch or restore the timer interval from this thread's CPU time since the last tick."""
        cpu = time.thread_time()
        if self._tick_cpu_s is not None:
            self._cpu_per_tick_s = 0.7 * self._cpu_per_tick_s + 0.3 * (cpu - self._tick_cpu_s)
            interval = refresh_interval_ms(self.base_interval_ms, self._cpu_per_tick_s)
            if interval != self.timer.interval():
                self.timer.setInterval(interval)
        self._tick_cpu_s = cpu

    def _redraw_all(self) -> None:
        self._draw_traces()
        self._draw_spectra()

    def _draw_traces(self) -> None:
        idx, data = self.state.traces.view()
        checked = set(self.checked_channels())
        t = idx / self.meta.fs_hz
        units = set()
        for i, name in enumerate(self.meta.names):
            curve = self.trace_curves[name]
            if name in checked and idx.size:
                x, y = decimate_minmax(t, data[:, i], TRACE_POINTS)
                curve.setData(x, y)
                units.add(self.meta.units[i])
            else:
                curve.setData([], [])
            curve.setVisible(name in checked)
        self.trace_plot.setLabel("left", ", ".join(sorted(units)))

    def _draw_spectra(self) -> None:
        st = self.state
        self._drawn_averages = st.welch.n_averages
        f, p = st.psd()
        sel = (f >= F_MIN_HZ) & (f <= F_MAX_HZ)
        coh = st.coherence()
        pred = st.predicted(self.prediction_kind)
        checked = set(self.checked_channels())
        units = sorted({self.meta.units[i] for i, n in enumerate(self.meta.names) if n in checked and n in self.psd_curves})
        self.psd_plot.setLabel("left", " / ".join(psd_label(u) for u in units) or "PSD")
        for i, name in enumerate(self.meta.names):
            if name not in self.psd_curves:
                continue
            show = name in checked
            if st.welch.n_averages and show:
                ok = sel & (p[:, i] > 0)
                self.psd_curves[name].setData(f[ok], p[ok, i])
            else:
                self.psd_curves[name].setData([], [])
            if name in pred and show:
                ok = sel & (pred[name] > 0)
                self.pred_curves[name].setData(f[ok], pred[name][ok])
            else:
                self.pred_curves[name].setData([], [])
            if coh is not None and show:
                self.coh_curves[name].setData(f[sel], coh[sel, i])
            else:
                self.coh_curves[name].setData([], [])
        o = st.options
        eff = st.welch.effective_averages
        mode = "linear" if o.averaging == "linear" else f"exponential, N = {o.n_exponential}"
        self.averages_label.setText(f"averages: {st.welch.n_averages} ({mode}; effective {eff})\n"
                                    f"segment {o.nperseg} samples, {o.overlap:.0%} overlap, "
                                    f"Δf = {self.meta.fs_hz / o.nperseg:.3g} Hz")
        self.psd_plot.setTitle(f"PSD: measured ({st.welch.n_averages} av., {o.averaging}) solid, "
                               f"predicted ({self.prediction_kind}) dashed, bogie-base anti-peaks dotted")

    def _draw_levels(self) -> None:
        levels = self.state.drive_levels()
        if not levels:
            return
        ratios = np.array([r for _, r, _ in levels])
        brushes = [pg.mkBrush("#2e7d32" if r < 0.7 else "#f9a825" if r < 1.0 else "#c62828") for r in ratios]
        self.level_bars.setOpts(x0=np.zeros(len(levels)), y=np.arange(len(levels)), height=0.6,
                                width=ratios, brushes=brushes)
        ticks = [(k, f"{name.replace('_loopback', '')} ({which})") for k, (name, _, which) in enumerate(levels)]
        self.level_plot.getAxis("left").setTicks([ticks])
        self.level_plot.setYRange(-0.6, len(levels) - 0.4, padding=0)
        self.level_plot.setXRange(0, max(1.2, float(ratios.max()) * 1.05), padding=0)

    def _draw_status(self) -> None:
        st, meta, src = self.state, self.meta, self.source
        acquired = src.acquired()
        n = st.samples_seen if acquired is None else max(int(acquired), st.samples_seen)
        L = self.status_labels
        L["state"].setText(f"state: {src.status()}")
        L["time"].setText(f"elapsed {_fmt_time(n / meta.fs_hz)}  remaining "
                          f"{_fmt_time((meta.n_planned - n) / meta.fs_hz)}")
        L["samples"].setText(f"samples {n} / {meta.n_planned}")
        L["dropped"].setText(f"dropped display frames {src.dropped_blocks + st.gaps}")
        slow = self.timer.interval() > self.base_interval_ms  # stretched: the window's thread is busy
        L["display"].setText(f"display {1000.0 / self.timer.interval():.1f} Hz: busy" if slow else "")
        flags = ", ".join(st.over_range) if st.over_range else "none"
        L["over-range"].setText(f"over-range: {flags}")
        L["over-range"].setStyleSheet("color: #c62828; font-weight: bold" if st.over_range else "")
        sick = src.health() if hasattr(src, "health") else {}  # dead / stuck channels (rig.health)
        L["sensors"].setText("sensors: " + (", ".join(f"{k} {v}" for k, v in sick.items()) if sick else "ok"))
        L["sensors"].setStyleSheet("color: #c62828; font-weight: bold" if sick else "")
        L["file"].setText(f"file {_fmt_size(src.file_size())}")

    # -- screenshots and closing -----------------------------------------------------------
    def save_screenshot(self, path: str | Path) -> Path:
        self.refresh()
        QtWidgets.QApplication.processEvents()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not self.grab().save(str(path)):
            raise OSError(f"{path}: could not write the screenshot")
        return path

    def schedule_screenshot(self, path: str | Path, after_s: float, then=None) -> None:
        """After ``after_s`` seconds write the window to ``path`` (PNG), then call ``then()`` and close."""
        def shoot():
            self.save_screenshot(path)
            if then is not None:
                then()
            self.close()

        QtCore.QTimer.singleShot(int(max(0.0, after_s) * 1000), shoot)

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt name
        self.timer.stop()
        if self.on_close is not None:
            self.on_close()
        super().closeEvent(event)
