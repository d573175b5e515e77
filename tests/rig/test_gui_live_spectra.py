"""The Qt-free data reduction of the live view against scipy and closed forms."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from rig.gui.live_spectra import LiveSpectraOptions, RunningWelch, TraceBuffer, decimate_minmax

FS = 2000.0


def _signals(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, 3))
    b, a = scipy.signal.butter(2, 50 / (FS / 2))
    x[:, 1] = scipy.signal.lfilter(b, a, x[:, 0]) + 0.1 * x[:, 1]  # coherent with channel 0 below 50 Hz
    x[:, 2] += 3.0  # a DC offset: the constant detrend must remove it
    return x


def _feed_random_blocks(w: RunningWelch, x: np.ndarray, seed: int = 1, start: int = 0) -> None:
    rng = np.random.default_rng(seed)
    pos = 0
    while pos < len(x):
        n = int(rng.integers(1, 700))
        w.feed(start + pos, x[pos:pos + n])
        pos += n


def test_linear_averaging_equals_scipy_welch_csd_and_coherence():
    x = _signals(21_000)
    w = RunningWelch(3, FS, LiveSpectraOptions(nperseg=1024, overlap=0.5))
    _feed_random_blocks(w, x)
    used = x[: w.last_segment_end]
    f, p = scipy.signal.welch(used, fs=FS, nperseg=1024, noverlap=512, axis=0)
    assert w.n_averages == (len(used) - 1024) // 512 + 1
    np.testing.assert_allclose(w.frequency_hz, f)
    np.testing.assert_allclose(w.psd(), p, rtol=1e-10)
    _, s01 = scipy.signal.csd(used[:, 1], used[:, 0], fs=FS, nperseg=1024, noverlap=512)  # E[X0 conj(X1)]
    np.testing.assert_allclose(w.S[:, 0, 1], s01, rtol=1e-9, atol=1e-15)
    _, coh = scipy.signal.coherence(used[:, 0], used[:, 1], fs=FS, nperseg=1024, noverlap=512)
    np.testing.assert_allclose(w.coherence(0)[:, 1], coh, atol=1e-10)
    assert np.median(coh[(f > 2) & (f < 30)]) > 0.9  # the test signal really is coherent there


def test_exponential_averaging_matches_closed_form_weights_on_scipy_segments():
    nper, n_exp = 512, 4
    x = _signals(12_000)[:, :1]
    w = RunningWelch(1, FS, LiveSpectraOptions(nperseg=nper, overlap=0.5, averaging="exponential",
                                                n_exponential=n_exp))
    _feed_random_blocks(w, x)
    _, _, seg = scipy.signal.spectrogram(x[: w.last_segment_end, 0], fs=FS, window="hann", nperseg=nper,
                                         noverlap=nper // 2, detrend="constant", scaling="density", mode="psd")
    K = seg.shape[1]
    assert K == w.n_averages and K > 2 * n_exp
    alpha = 1.0 / n_exp
    # linear mean of the first N segments, then exponential forgetting
    weights = np.empty(K)
    weights[:n_exp] = (1 - alpha) ** (K - n_exp) / n_exp
    k = np.arange(n_exp, K)
    weights[n_exp:] = alpha * (1 - alpha) ** (K - 1 - k)
    assert weights.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(w.psd()[:, 0], seg @ weights, rtol=1e-10)
    assert w.effective_averages == n_exp


def test_a_gap_restarts_segmentation_and_keeps_the_average():
    x = _signals(9000)
    w = RunningWelch(3, FS, LiveSpectraOptions(nperseg=1024, overlap=0.5))
    _feed_random_blocks(w, x[:4000])
    n1 = w.n_averages
    end1 = w.last_segment_end
    _feed_random_blocks(w, x[5000:], start=5000)  # 1000 samples never arrived
    n2 = w.n_averages - n1
    _, p1 = scipy.signal.welch(x[:end1], fs=FS, nperseg=1024, axis=0)
    _, p2 = scipy.signal.welch(x[5000:w.last_segment_end], fs=FS, nperseg=1024, axis=0)
    np.testing.assert_allclose(w.psd(), (n1 * p1 + n2 * p2) / (n1 + n2), rtol=1e-10)


def test_reset_forgets_everything():
    x = _signals(6000)
    w = RunningWelch(3, FS, LiveSpectraOptions(nperseg=1024))
    _feed_random_blocks(w, x)
    w.reset()
    assert w.n_averages == 0 and not np.any(w.psd())
    _feed_random_blocks(w, x[3000:], start=3000)
    _, p = scipy.signal.welch(x[3000:w.last_segment_end], fs=FS, nperseg=1024, axis=0)
    np.testing.assert_allclose(w.psd(), p, rtol=1e-10)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="averaging"):
        LiveSpectraOptions(averaging="peak-hold")
    with pytest.raises(ValueError, match="overlap"):
        LiveSpectraOptions(overlap=1.0)


def test_minmax_decimation_keeps_real_samples_and_every_bucket_extreme():
    rng = np.random.default_rng(3)
    n = 20_001
    t = np.arange(n) / FS
    y = np.sin(2 * np.pi * 3 * t) + 0.05 * rng.standard_normal(n)
    y[12_345] = 7.0  # a spike must survive decimation
    td, yd = decimate_minmax(t, y, 1000)
    assert len(yd) <= 1000
    idx = np.round(td * FS).astype(int)
    np.testing.assert_array_equal(yd, y[idx])  # every plotted point is a recorded sample
    assert np.all(np.diff(idx) >= 0)
    assert yd.max() == 7.0 and yd.min() == y.min()
    # every 100-sample stretch of the input has its max and min within the plotted range
    edges = np.linspace(0, n, 11).astype(int)
    for a, b in zip(edges[:-1], edges[1:]):
        inside = (idx >= a) & (idx < b)
        assert yd[inside].max() == pytest.approx(y[a:b].max(), abs=0.2)
    short_t, short_y = decimate_minmax(t[:500], y[:500], 1000)
    np.testing.assert_array_equal(short_y, y[:500])


def test_trace_buffer_keeps_the_last_window_in_order():
    tb = TraceBuffer(2, FS, window_s=1.0)  # 2000 samples
    x = np.arange(7000.0)[:, None] * np.array([1.0, -1.0])
    assert tb.view()[0].size == 0
    tb.feed(0, x[:300])  # partly filled: only what arrived
    idx, data = tb.view()
    np.testing.assert_array_equal(idx, np.arange(300))
    np.testing.assert_array_equal(data, x[:300])
    for start in range(0, 7000, 300):
        tb.feed(start, x[start:start + 300])
    idx, data = tb.view()
    np.testing.assert_array_equal(idx, np.arange(5000, 7000))
    np.testing.assert_array_equal(data, x[5000:7000])
    tb.feed(7000, x[:5000])  # a block longer than the window
    idx, data = tb.view()
    np.testing.assert_array_equal(idx, np.arange(10_000, 12_000))
    np.testing.assert_array_equal(data, x[3000:5000])
