"""The live-view window over a real simulated session (offscreen Qt, real HDF5 files).

The plotted curves are read back from the PlotDataItems and compared with the recorded
file (traces, Welch PSD, coherence via scipy) and with the model prediction computed
independently from the simulated rig's state-space form.
"""
from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest
import scipy.signal

pytest.importorskip("pytestqt")
from PySide6 import QtCore  # noqa: E402

from rig.config import load_config  # noqa: E402
from rig.gui.sources import BusSource  # noqa: E402
from rig.gui.view_state import SessionMeta  # noqa: E402
from rig.gui.window import LiveWindow  # noqa: E402
from rig.gui_run import SessionController  # noqa: E402
from rig.runner import prepare  # noqa: E402
from replay_window import replay_window  # noqa: E402

RESPONSE = "carbody_centre_z"


def _live(qtbot, tmp_path, duration_s: float, ramp_s: float = 0.5):
    cfg = load_config(None, None, {"session.duration_s": duration_s, "session.ramp_s": ramp_s})
    # the nominal unit of the simulated rig (the packaged unit 7 differs from the model on purpose)
    sim = dict(cfg.backend_options.get("sim", {}), unit="nominal")
    cfg = dataclasses.replace(cfg, backend_options={**cfg.backend_options, "sim": sim})
    prepared = prepare(cfg, tmp_path / "s.h5", realtime=True)
    controller = SessionController(prepared)
    source = BusSource(prepared.live_bus, lambda: controller.runner, prepared.out, lambda: controller.finished)
    win = LiveWindow(SessionMeta.from_prepared(prepared), source, controller)
    qtbot.addWidget(win)
    win.show()
    return prepared, controller, win


def _curve(item):
    x, y = item.getOriginalDataset()
    if x is None:  # an emptied curve
        return np.zeros(0), np.zeros(0)
    return np.asarray(x), np.asarray(y)


def _state_space_prediction(prepared, f: np.ndarray, location: str) -> np.ndarray:
    """Independent route: the twin's continuous state space (volts = newtons here), front input
    z0 and rear input z0 delayed, each as the drive law's force (2 k_pz + i w 2 c_pz) z0."""
    from sim_backend.backend import model_state_space

    A, B, C, D = model_state_space(prepared.model, [location], 1.0)
    spec = prepared.excitation.spec
    out = np.empty(f.size)
    eye = np.eye(A.shape[0])
    for k, fk in enumerate(f):
        s = 2j * np.pi * fk
        H = C @ np.linalg.solve(s * eye - A, B) + D  # (1, 2) per newton
        combined = H[0, 0] + H[0, 1] * np.exp(-s * spec.delay_s)
        gain = abs(spec.force_per_metre_n_per_m + s * spec.damping_per_metre_n_s_per_m) ** 2
        out[k] = abs(combined) ** 2 * gain * spec.z0_psd_model(np.array([fk]))[0]
    return out


def test_live_session_plots_what_is_recorded_and_what_the_model_predicts(qtbot, tmp_path):
    prepared, controller, win = _live(qtbot, tmp_path, duration_s=8.0)
    assert not controller.started and win.start_button.isEnabled() and not win.abort_button.isEnabled()
    qtbot.mouseClick(win.start_button, QtCore.Qt.LeftButton)
    qtbot.waitUntil(lambda: controller.finished, timeout=40_000)
    win.refresh()
    result = controller.wait()
    assert result.status == "completed", (result.abort_kind, result.abort_reason)
    st = win.state
    assert prepared.live_bus.dropped == 0 and st.gaps == 0  # nothing lost: plotted == recorded
    with h5py.File(prepared.out, "r") as f:
        assert f.attrs["status"] == "completed"
        names = list(f["ai"].attrs["names"])
        sens = np.asarray(f["ai"].attrs["sensitivity_v_per_unit"])
        ai = f["ai"][:].astype(float) / sens
    fs = prepared.cfg.session.sample_rate_hz
    n = ai.shape[0]
    assert n == 16_000 and st.samples_seen == n
    i = names.index(RESPONSE)

    # time trace: every plotted point is a recorded sample; the window's extremes survive
    t, y = _curve(win.trace_curves[RESPONSE])
    idx = np.round(t * fs).astype(int)
    np.testing.assert_allclose(y, ai[idx, i], rtol=1e-6, atol=1e-9)
    assert len(y) <= 1500 and idx[-1] >= n - 15 and idx[0] < 15  # the whole 8 s in the 10 s window
    assert y.max() == pytest.approx(ai[:, i].max(), rel=1e-6) and y.min() == pytest.approx(ai[:, i].min(), rel=1e-6)
    assert not win.trace_curves["drive_front_loopback"].isVisible()  # unchecked by default

    # running PSD: Welch over the recorded samples between the ramps
    w = st.welch
    ramp = int(0.5 * fs)
    assert w.first_segment_start == ramp and w.last_segment_end <= n - ramp
    seg = ai[ramp:w.last_segment_end]
    fw, pw = scipy.signal.welch(seg[:, i], fs=fs, nperseg=4096, noverlap=2048)
    assert w.n_averages == (len(seg) - 4096) // 2048 + 1 == 5
    fx, py = _curve(win.psd_curves[RESPONSE])
    sel = np.isin(fw, fx)
    np.testing.assert_allclose(fx, fw[sel])
    # the file holds float32, the view saw float64: rounding noise ~1e-7 of the peak in deep valleys
    np.testing.assert_allclose(py, pw[sel], rtol=1e-4, atol=1e-8 * pw.max())
    assert "averages: 5" in win.averages_label.text()

    # coherence with the front drive loopback
    j = names.index("drive_front_loopback")
    _, coh = scipy.signal.coherence(seg[:, j], seg[:, i], fs=fs, nperseg=4096, noverlap=2048)
    cx, cy = _curve(win.coh_curves[RESPONSE])
    ref = coh[np.isin(fw, cx)]
    # in the excited band; above it both signals are at the noise floor, where the file's
    # float32 rounding alone moves the coherence by ~1e-4
    band = cx <= 50.0
    np.testing.assert_allclose(cy[band], ref[band], atol=1e-5)
    np.testing.assert_allclose(cy, ref, atol=1e-3)

    # nominal prediction against the state-space route
    px, pp = _curve(win.pred_curves[RESPONSE])
    pick = np.searchsorted(px, [2.0, 5.0, 9.8, 15.0, 40.0])
    np.testing.assert_allclose(pp[pick], _state_space_prediction(prepared, px[pick], RESPONSE), rtol=1e-6)

    # measured against predicted from the measured drive over 3-20 Hz (leakage fills the
    # bogie-base dips in 2 s segments, so the median, not every bin, must agree closely)
    win.prediction_box.setCurrentText("measured drive")
    mx, mp = _curve(win.pred_curves[RESPONSE])
    band = (mx >= 3) & (mx <= 20)
    meas = dict(zip(fx, py))
    err_db = np.abs(10 * np.log10(np.array([meas[v] for v in mx[band]]) / mp[band]))
    print("measured vs measured-drive prediction, dB:", np.round(err_db, 1))
    assert np.median(err_db) < 1.25 and err_db.mean() < 2.0
    # and against the nominal prediction (5 averages only: a looser but still telling bound)
    nominal = dict(zip(px, pp))
    err_nom = np.abs(10 * np.log10(np.array([meas[v] for v in mx[band]]) / np.array([nominal[v] for v in mx[band]])))
    print("measured vs nominal prediction, dB:", np.round(err_nom, 1))
    assert np.median(err_nom) < 3.0

    # bogie-base anti-peaks marked at (2k+1) / (2 tau)
    tau = prepared.excitation.spec.delay_s
    marked = [fa for fa, _ in win.anti_peak_lines]
    np.testing.assert_allclose(marked[:3], [1 / (2 * tau), 3 / (2 * tau), 5 / (2 * tau)])

    # drive level of the last second against the D/A range; status bar
    levels = {name: r for name, r, _ in st.drive_levels()}
    last = slice(n - 2000, n)
    assert levels["drive_front_loopback"] == pytest.approx(np.abs(ai[last, j]).max() / 10.24, rel=1e-6)
    texts = {k: lab.text() for k, lab in win.status_labels.items()}
    assert texts["state"] == "state: done" and texts["samples"] == "samples 16000 / 16000"
    assert texts["dropped"] == "dropped display frames 0" and texts["over-range"] == "over-range: none"
    assert "remaining 0:00.0" in texts["time"] and "kB" in texts["file"]
    assert not win.stop_button.isEnabled() and not win.start_button.isEnabled()


@pytest.mark.parametrize("button, reason", [("stop_button", "stopped by the operator"),
                                            ("abort_button", "aborted by the operator")])
def test_stop_and_abort_ramp_down_and_end_the_session_early(qtbot, tmp_path, button, reason):
    prepared, controller, win = _live(qtbot, tmp_path, duration_s=30.0)
    qtbot.mouseClick(win.start_button, QtCore.Qt.LeftButton)
    qtbot.waitUntil(lambda: controller.runner is not None and controller.runner.acquired > 2000, timeout=20_000)
    qtbot.mouseClick(getattr(win, button), QtCore.Qt.LeftButton)
    qtbot.waitUntil(lambda: controller.finished, timeout=20_000)
    result = controller.wait()
    assert result.status == "aborted" and reason in result.abort_reason
    with h5py.File(prepared.out, "r") as f:
        assert f.attrs["status"] == "aborted" and reason in f.attrs["abort_reason"]
        ao = f["ao"][:]
        kinds = [k.decode() for k in f["events"]["kind"]]
    assert 2000 < len(ao) < 20_000  # ended well before the planned 60000 samples
    assert np.abs(ao[-1]).max() < 1e-6 and np.abs(ao[-2000:-1000]).max() > 1e-3  # ramped to zero from running
    assert "abort" in kinds and kinds[-1] == "stop"


def test_averaging_controls_and_channel_selection_on_a_replayed_file(qtbot, default_session_file):
    with replay_window(qtbot, default_session_file) as win:
        win.refresh()
        assert not win.start_button.isEnabled() and not win.abort_button.isEnabled()  # a viewer does not control
        st = win.state
        with h5py.File(default_session_file, "r", locking=False) as f:  # same locking flag as the viewer's handle
            x = f["ai"][:, 0].astype(float)
            planned = int(f.attrs["n_samples_planned"])
        ramp = 2 * 2000
        assert st.welch.first_segment_start == ramp
        fw, pw = scipy.signal.welch(x[ramp:st.welch.last_segment_end], fs=2000.0, nperseg=4096, noverlap=2048)
        fx, py = _curve(win.psd_curves[RESPONSE])
        np.testing.assert_allclose(py, pw[np.isin(fw, fx)], rtol=1e-4, atol=1e-8 * pw.max())
        assert win.status_labels["state"].text() == "state: completed"
        assert win.status_labels["samples"].text() == f"samples {planned} / {planned}"

        win.n_exp_box.setValue(4)
        win.averaging_box.setCurrentText("exponential")
        assert st.options.averaging == "exponential" and st.options.n_exponential == 4
        assert st.welch.n_averages == 0 and len(_curve(win.psd_curves[RESPONSE])[0]) == 0  # switching resets
        assert "exponential, N = 4" in win.averages_label.text()
        win.set_checked(["bogie_front_z", "drive_rear_loopback"])
        win.refresh()
        assert len(_curve(win.trace_curves["drive_rear_loopback"])[0]) > 0
        assert len(_curve(win.trace_curves[RESPONSE])[0]) == 0 and len(_curve(win.coh_curves[RESPONSE])[0]) == 0


def test_refresh_interval_keeps_the_window_thread_within_its_share():
    from rig.gui.window import MAX_GUI_CPU_SHARE, refresh_interval_ms

    assert refresh_interval_ms(83, 0.005) == 83                      # light: the asked rate
    assert refresh_interval_ms(83, 0.06) == round(60 / MAX_GUI_CPU_SHARE)   # 60 ms of CPU per tick: 200 ms
    assert refresh_interval_ms(83, 5.0) == 1000                      # never slower than once a second


def test_a_busy_window_thread_stretches_the_refresh_and_recovers(qtbot, default_session_file):
    """CPU burnt on the window's thread between ticks (as drawing 16 channels at 10 kHz does)
    stretches the timer interval beyond the asked rate; once the thread is idle again the
    interval comes back to it."""
    import time

    def burn(cpu_s):
        t0 = time.thread_time()
        while time.thread_time() - t0 < cpu_s:
            sum(range(1000))

    with replay_window(qtbot, default_session_file, refresh_hz=12.0) as win:
        win.timer.stop()  # ticks driven by hand, so that only the burnt CPU differs
        base = win.base_interval_ms
        assert win.timer.interval() == base
        for _ in range(6):
            burn(0.1)
            win.refresh()
        busy = win.timer.interval()
        assert busy > 2 * base and busy <= 1000, busy
        assert win.status_labels["display"].text() == f"display {1000 / busy:.1f} Hz: busy"
        for _ in range(40):
            win.refresh()
        assert win.timer.interval() < busy and win.timer.interval() <= 2 * base
        if win.timer.interval() == base:
            assert win.status_labels["display"].text() == ""
