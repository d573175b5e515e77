"""The fast streaming analyzer (large channel-major blocks, batched FFTs, one Gram product per
batch, FFTs on a second thread) against scipy.signal on the whole record, the block reader
against the plain one, and the file probe on a file of very many chunks."""
from __future__ import annotations

import time

import h5py
import numpy as np
import pytest
import scipy.signal

from analysis.spectra import WelchParams
from bench.analyze_bench import write_synthetic_session
from rig.analyze_session import AnalysisOptions, compute
from rig.session_blocks import iter_channel_blocks
from rig.session_file import open_session, probe_file


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp("stream") / "s.h5"
    write_synthetic_session(path, 14_000_000, seed=3, block_rows=1 << 16)  # 327,680 rows, HDF5 chunks of 8192
    return path


def _whole(path):
    """The whole /ai in SI units, read plainly (h5py slicing, float64 division)."""
    with open_session(path) as sf:
        x = np.asarray(sf.h5["ai"][: sf.n_samples], dtype=float) / sf.sensitivity
        return x, sf.sample_rate_hz, list(sf.names)


@pytest.mark.parametrize("nperseg,noverlap,block", [(3000, 1100, 20_000), (8192, None, 1 << 18)])
def test_streamed_analysis_equals_scipy_on_the_whole_record(session, nperseg, noverlap, block):
    # step 1900 and blocks of 16384 rows: segments straddle block boundaries, batches end mid-block
    params = WelchParams(nperseg=nperseg, noverlap=noverlap)
    with open_session(session) as sf:
        res = compute(sf, AnalysisOptions(welch=params, chunk_samples=block))
    x, fs, names = _whole(session)
    p = params.resolved(len(x))
    f_ref, P_ref = scipy.signal.welch(x, fs=fs, axis=0, **p.kwargs())
    np.testing.assert_array_equal(res.f, f_ref)
    for k, name in enumerate(names):
        np.testing.assert_allclose(res.psd[name], P_ref[:, k], rtol=1e-9, atol=1e-12 * P_ref[:, k].max())
        ch = res.summary["channels"][name]
        np.testing.assert_allclose([ch["rms"], ch["mean"], ch["peak_abs"]],
                                   [np.sqrt(np.mean(x[:, k] ** 2)), np.mean(x[:, k]), np.max(np.abs(x[:, k]))],
                                   rtol=1e-10, atol=1e-15)
    assert res.frf, "the synthetic file has drive loopbacks: FRFs expected"
    for (resp, drive), (H, coh) in res.frf.items():
        d, r = names.index(drive), names.index(resp)
        _, s_dr = scipy.signal.csd(x[:, d], x[:, r], fs=fs, **p.kwargs())
        _, coh_ref = scipy.signal.coherence(x[:, d], x[:, r], fs=fs, **p.kwargs())
        h_ref = s_dr / P_ref[:, d]
        np.testing.assert_allclose(H, h_ref, rtol=1e-8, atol=1e-10 * np.abs(h_ref).max())
        np.testing.assert_allclose(coh, coh_ref, rtol=1e-8, atol=1e-10)
    assert res.summary["welch"]["n_segments"] == (len(x) - p.noverlap) // (p.nperseg - p.noverlap)


def test_block_reader_equals_the_plain_reader(session):
    with open_session(session) as sf:
        for cols in (None, [3, 0], [2]):
            plain = [(s, b.copy()) for s, b in sf.iter_chunks(cols, 8192 * 3)]
            fast = [(s, b.copy()) for s, b in iter_channel_blocks(sf, cols, 8192 * 3 + 17)]  # rounded to chunks
            assert [s for s, _ in fast] == [s for s, _ in plain]
            for (_, a), (_, b) in zip(plain, fast):
                np.testing.assert_array_equal(b, a.T)  # same values, channel-major


def test_probe_walks_a_file_of_many_chunks_quickly(tmp_path):
    # 4 x 30,000 chunks: walking them entry by entry (~1 ms each) exceeded the probe's timeout
    path = tmp_path / "many.h5"
    with h5py.File(path, "w") as f:
        for name in ("a", "b", "c", "d"):
            f.create_dataset(name, data=np.zeros((30_000 * 8, 2), np.float32), chunks=(8, 2), fletcher32=True)
    t0 = time.perf_counter()
    probe_file(path)  # raises SessionFileError ("hangs") on a timeout
    assert time.perf_counter() - t0 < 9.0


@pytest.mark.parametrize("offset,window", [(1e3, "hann"), (-50.0, "blackmanharris"), (7.0, "tukey")])
def test_frequency_domain_detrend_keeps_scipy_precision_under_large_offsets(offset, window):
    from analysis.streaming_spectra import CsdAccumulator

    rng = np.random.default_rng(11)
    x = scipy.signal.lfilter([1.0], [1.0, -0.98], rng.standard_normal((120_000, 2)), axis=0)
    x[:, 1] = 0.5 * x[:, 0] + 0.1 * x[:, 1]
    x += offset * np.array([1.0, -0.3]) + np.linspace(0.0, 0.2, len(x))[:, None]  # offset and a slow drift
    p = WelchParams(2048, None, window).resolved(len(x))
    acc = CsdAccumulator(2, 2000.0, p, max_segments_per_batch=7)
    for k in range(0, len(x), 30_001):
        acc.feed(x[k:k + 30_001])
    _, S = acc.result()
    _, P_ref = scipy.signal.welch(x, fs=2000.0, axis=0, **p.kwargs())
    _, c_ref = scipy.signal.csd(x[:, 1], x[:, 0], fs=2000.0, **p.kwargs())
    np.testing.assert_allclose(np.real(S[:, [0, 1], [0, 1]]), P_ref, rtol=1e-9)
    np.testing.assert_allclose(S[:, 0, 1], c_ref, rtol=1e-9, atol=1e-12 * np.abs(c_ref).max())
