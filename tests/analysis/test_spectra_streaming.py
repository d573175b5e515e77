"""Streaming Welch/CSD against scipy.signal, and the streamed W_b / N_MV against the whole-series version."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from analysis.comfort import n_mv_vertical, weighting_response
from analysis.spectra import WelchParams, h1_frf
from analysis.streaming_comfort import StreamingIntervalRms, weighting_sos
from analysis.streaming_spectra import CsdAccumulator, MomentAccumulator, h1_from_csd, psd_from_csd

FS = 2000.0


def _feed_randomly(acc, x, rng):
    pos = 0
    while pos < len(x):
        n = int(rng.integers(1, 3 * acc.nperseg))
        acc.feed(x[pos:pos + n])
        pos += n


@pytest.mark.parametrize("nperseg,noverlap,window,detrend", [
    (1024, None, "hann", "constant"), (1000, 300, "hamming", "linear"), (777, 0, "boxcar", False),
    (513, 450, "hann", "constant")])
def test_accumulator_equals_scipy_welch_and_csd(nperseg, noverlap, window, detrend):
    rng = np.random.default_rng(nperseg)
    x = rng.standard_normal((20_011, 3))
    x[:, 2] += 0.7 * np.roll(x[:, 0], 5) + 0.3  # correlated, with a mean
    p = WelchParams(nperseg, noverlap, window, detrend).resolved(len(x))
    acc = CsdAccumulator(3, FS, p)
    _feed_randomly(acc, x, rng)
    f, S = acc.result()
    f_ref, P_ref = scipy.signal.welch(x, fs=FS, axis=0, **p.kwargs())
    np.testing.assert_array_equal(f, f_ref)
    np.testing.assert_allclose(psd_from_csd(S), P_ref, rtol=1e-11, atol=0)
    for i in range(3):
        for j in range(3):
            _, ref = scipy.signal.csd(x[:, j], x[:, i], fs=FS, **p.kwargs())  # S[i, j] = E[X_i conj X_j]
            np.testing.assert_allclose(S[:, i, j], ref, rtol=1e-10, atol=1e-14 * np.abs(ref).max())
    assert acc.n_segments == (len(x) - p.noverlap) // (p.nperseg - p.noverlap)


def test_result_does_not_depend_on_chunking():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((30_000, 2))
    p = WelchParams(2048).resolved(len(x))
    whole = CsdAccumulator(2, FS, p)
    whole.feed(x)
    pieces = CsdAccumulator(2, FS, p, max_segments_per_batch=3)
    _feed_randomly(pieces, x, rng)
    np.testing.assert_allclose(pieces.result()[1], whole.result()[1], rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("nperseg,noverlap", [(1024, 768), (1024, None), (1000, 300)])
def test_pieces_written_in_place_and_whole_batches_equal_scipy(nperseg, noverlap):
    # reserve/commit (samples written straight into the buffer), FFTs only in whole batches until the
    # end; 75 % and 50 % overlap take the step-sum segment means, 1000/300 the per-segment mean
    rng = np.random.default_rng(noverlap or 5)
    x = rng.standard_normal((3, 25_013)) * [[1.0], [2.0], [0.5]] + [[40.0], [-3.0], [0.0]]
    p = WelchParams(nperseg, noverlap).resolved(x.shape[1])
    acc = CsdAccumulator(3, FS, p, max_segments_per_batch=5)
    pos = 0
    while pos < x.shape[1]:
        n = min(int(rng.integers(1, 700)), x.shape[1] - pos)
        acc.reserve(n)[...] = x[:, pos:pos + n]
        acc.commit(n)
        acc.consume(whole_batches=True)
        assert acc.n_segments % 5 == 0
        pos += n
    acc.consume()
    f, S = acc.result()
    _, P_ref = scipy.signal.welch(x, fs=FS, axis=1, **p.kwargs())
    np.testing.assert_allclose(psd_from_csd(S), P_ref.T, rtol=1e-10, atol=0)
    _, ref = scipy.signal.csd(x[2], x[0], fs=FS, **p.kwargs())
    np.testing.assert_allclose(S[:, 0, 2], ref, rtol=1e-9, atol=1e-13 * np.abs(ref).max())
    assert acc.n_segments == (x.shape[1] - p.noverlap) // (p.nperseg - p.noverlap)


def test_short_record_is_refused_and_wrong_shape_too():
    acc = CsdAccumulator(2, FS, WelchParams(256).resolved(10_000))
    acc.feed(np.zeros((100, 2)))
    with pytest.raises(ValueError, match="fewer samples"):
        acc.result()
    with pytest.raises(ValueError, match="shape"):
        acc.feed(np.zeros((10, 3)))


def test_h1_and_coherence_from_csd_equal_the_scipy_wrappers():
    rng = np.random.default_rng(2)
    u = rng.standard_normal(40_000)
    b, a = scipy.signal.butter(2, 0.1)
    y = scipy.signal.lfilter(b, a, u) + 0.05 * rng.standard_normal(u.size)
    p = WelchParams(1024).resolved(u.size)
    acc = CsdAccumulator(2, FS, p)
    acc.feed(np.column_stack([u, y]))
    H, coh = h1_from_csd(acc.result()[1], drive=0, response=1)
    f_ref, H_ref, coh_ref = h1_frf(u, y, FS, p)
    np.testing.assert_allclose(H, H_ref, rtol=1e-9)
    np.testing.assert_allclose(coh, coh_ref, rtol=1e-9, atol=1e-12)
    # and H1 recovers the filter where the coherence is high
    _, h_true = scipy.signal.freqz(b, a, worN=f_ref, fs=FS)
    good = coh > 0.95
    assert good.sum() > 100
    assert np.median(np.abs(H[good] / h_true[good] - 1)) < 0.02


def test_moments():
    x = np.random.default_rng(3).standard_normal((5000, 2)) + [1.0, -2.0]
    m = MomentAccumulator(2)
    for part in np.array_split(x, 7):
        m.feed(part)
    np.testing.assert_allclose(m.rms(), np.sqrt(np.mean(x**2, axis=0)), rtol=1e-12)


def test_iir_weighting_matches_the_analog_w_b():
    f = np.linspace(0.3, 100, 4000)
    _, h = scipy.signal.sosfreqz(weighting_sos(FS), worN=f, fs=FS)
    w = weighting_response(f)
    rel = np.abs(np.abs(h) - np.abs(w)) / np.abs(w)
    assert rel[f <= 50].max() < 3e-3
    assert rel.max() < 0.02
    assert np.abs(np.angle(h[f <= 50] / w[f <= 50])).max() < 0.02  # the causal phase, not only |W|
    # pre-warping makes the match exact at the pre-warp frequency
    _, h16 = scipy.signal.sosfreqz(weighting_sos(FS, prewarp_hz=16.0), worN=[16.0], fs=FS)
    assert abs(h16[0] - weighting_response(np.array([16.0]))[0]) < 1e-9


def test_streamed_n_mv_is_chunk_independent_and_matches_the_whole_series():
    rng = np.random.default_rng(4)
    t = np.arange(int(90 * FS)) / FS
    # a swelling 1-20 Hz random vibration, so that the 5-s rms values differ
    b, a = scipy.signal.butter(2, [1.0, 20.0], btype="band", fs=FS)
    accel = scipy.signal.lfilter(b, a, rng.standard_normal(t.size)) * (1 + 0.8 * np.sin(2 * np.pi * t / 90))
    one = StreamingIntervalRms(FS)
    one.feed(accel)
    many = StreamingIntervalRms(FS)
    for part in np.array_split(accel, 41):
        many.feed(part)
    assert many.interval_rms == pytest.approx(one.interval_rms, rel=1e-12)
    ref = n_mv_vertical(accel, FS)
    got = many.n_mv()
    assert got["n_intervals"] == ref["n_intervals"] == 18
    np.testing.assert_allclose(many.interval_rms[1:], ref["interval_rms"][1:], rtol=0.01)
    assert got["N_MVz"] == pytest.approx(ref["N_MVz"], rel=0.005)
    with pytest.raises(ValueError):
        StreamingIntervalRms(FS).n_mv()
