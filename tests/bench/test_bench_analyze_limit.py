"""The FFT-only limit of ``analyze_fft_limit_ratio`` does the analyzer's real spectral work."""
from __future__ import annotations

import numpy as np
import scipy.signal

from bench.bench_analyze_limit import fft_work_s


def test_fft_only_work_gives_the_cross_spectra_scipy_gives():
    rng = np.random.default_rng(5)
    x = rng.standard_normal((3, 40_000))
    x[2] += 0.5 * np.roll(x[0], 3)
    nperseg, noverlap = 1024, 512
    window = scipy.signal.get_window("hann", nperseg)
    _, G = fft_work_s(x, nperseg, noverlap, window, batch=16)  # 77 segments: the last batch is partial
    m = x.shape[0]
    n_seg = (x.shape[1] - noverlap) // (nperseg - noverlap)
    S = (G[:, :m, :m] + G[:, m:, m:]) + 1j * (G[:, m:, :m] - G[:, :m, m:])
    S *= 2.0 / (2000.0 * np.sum(window**2) * n_seg)  # one-sided density (interior bins)
    for i in range(m):
        for j in range(m):
            _, ref = scipy.signal.csd(x[j], x[i], fs=2000.0, window="hann", nperseg=nperseg, noverlap=noverlap,
                                      detrend=False)
            np.testing.assert_allclose(S[1:-1, i, j], ref[1:-1], rtol=1e-9, atol=1e-12 * np.abs(ref).max())
