"""The seeded profile stream against independent references: scipy's Welch PSD with its
chi-square band, the closed-form variance, Gaussian kurtosis, cross-correlation delay,
block-size independence, no repetition and constant memory."""
import tracemalloc

import numpy as np
import pytest
from scipy import optimize, signal, stats

from signals import fra
from signals.preview import welch_dof
from signals.profile import ProfileStream

FS = 200.0  # the FRA band at 300 km/h ends at 54.7 Hz < Nyquist
V = 300 / 3.6
T_S = 3000.0


def target(f):
    return fra.vertical_temporal_psd(f, V, 6)


@pytest.fixture(scope="module")
def long_profile():
    stream = ProfileStream(target, FS, seed=7, lowest_frequency_hz=V / 304.8)
    return stream.block(0, int(T_S * FS))[:, 0]


def test_welch_psd_within_chi_square_band(long_profile):
    nperseg = 4096
    f, p = signal.welch(long_profile, FS, window="hann", nperseg=nperseg, noverlap=nperseg // 2, detrend=False)
    n_seg = (len(long_profile) - nperseg) // (nperseg // 2) + 1
    dof = welch_dof(nperseg, n_seg)
    band = (f >= 1.0) & (f <= 50.0)
    ratio = p[band] / target(f[band])
    m = int(band.sum())
    # every bin inside the Bonferroni-corrected 99 % band (conservative for correlated bins)
    lo, hi = stats.chi2.ppf([0.005 / m, 1 - 0.005 / m], dof) / dof
    assert ratio.min() > lo and ratio.max() < hi, (ratio.min(), ratio.max(), lo, hi)
    # and the fraction outside the per-bin 90 % band is consistent with 10 %
    lo90, hi90 = stats.chi2.ppf([0.05, 0.95], dof) / dof
    outside = np.mean((ratio < lo90) | (ratio > hi90))
    m_eff = m / 1.94  # Hann bins: neighbours correlated (welch_dof's bin factor)
    assert abs(outside - 0.10) < 4 * np.sqrt(0.1 * 0.9 / m_eff), outside
    # no bias: the mean ratio over the band
    assert abs(ratio.mean() - 1) < 4 * np.sqrt(2 / dof / m_eff)


def test_variance_matches_integral_of_target(long_profile):
    expected = fra.vertical_variance_m2(6)  # closed form over the band
    f = np.linspace(V / 304.8, V / 1.524, 400001)
    s = target(f)
    dof = 2 * T_S * np.trapezoid(s, f) ** 2 / np.trapezoid(s**2, f)  # of the sample variance
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], dof) / dof
    assert lo < np.var(long_profile) / expected < hi, (np.var(long_profile) / expected, lo, hi)


def test_kurtosis_is_gaussian(long_profile):
    # asymptotic variance of the sample kurtosis of a Gaussian process: (24 / n) sum_k rho_k^4
    n = len(long_profile)
    f = np.fft.rfftfreq(n, 1 / FS)
    acf = np.fft.irfft(target(f), n=n)
    rho = acf / acf[0]
    se = np.sqrt(24 / n * np.sum(rho**4))
    kurt = stats.kurtosis(long_profile, fisher=False)
    assert abs(kurt - 3.0) < 3.3 * se, (kurt, se)
    skew_se = np.sqrt(6 / n * np.sum(rho**3))  # likewise (6 / n) sum_k rho_k^3
    assert abs(stats.skew(long_profile)) < 3.3 * skew_se


def _xcorr_delay_samples(x, y):
    """Lag (samples, fractional) maximising the band-limited cross-correlation of y against x."""
    n = len(x)
    X, Y = np.fft.rfft(x, 2 * n), np.fft.rfft(y, 2 * n)
    cross = np.conj(X) * Y
    k = np.arange(cross.size)
    r = np.fft.irfft(cross)
    lag0 = int(np.argmax(r[:n]))

    def neg_r(tau):  # band-limited interpolation of the cross-correlation at a fractional lag
        return -np.real(np.sum(cross * np.exp(2j * np.pi * k * tau / (2 * n)) * np.where(k == 0, 1, 2)))

    res = optimize.minimize_scalar(neg_r, bounds=(lag0 - 1, lag0 + 1), method="bounded",
                                   options={"xatol": 1e-6})
    return res.x


@pytest.mark.parametrize("speed_kmh", [275.0, 212.3])
def test_rear_delay_by_cross_correlation(speed_kmh):
    v = speed_kmh / 3.6
    delay_s = 17.5 / v
    fs = 500.0
    psd = lambda f: fra.vertical_temporal_psd(f, v, 6)  # noqa: E731
    z = ProfileStream(psd, fs, seed=3, delays_s=(0.0, delay_s), lowest_frequency_hz=v / 304.8).block(0, int(400 * fs))
    assert (delay_s * fs) % 1 > 0.05  # a genuinely fractional delay
    measured = _xcorr_delay_samples(z[:, 0], z[:, 1])
    assert abs(measured - delay_s * fs) < 0.01, (measured, delay_s * fs)


def test_whole_sample_delay_is_an_exact_shift():
    z = ProfileStream(target, 2000.0, seed=5, delays_s=(0.0, 0.21), segment_samples=2**14).block(0, 50000)
    d = 420
    np.testing.assert_allclose(z[d:, 1], z[:-d, 0], rtol=0, atol=1e-12 * np.abs(z).max())


def test_same_seed_identical_whatever_the_block_size():
    def run(sizes, n_total=70000):
        s = ProfileStream(target, FS, seed=11, delays_s=(0.0, 0.2345), segment_samples=2**13)
        out, start = [], 0
        rng = np.random.default_rng(0)
        while start < n_total:
            n = min(int(sizes(rng)), n_total - start)
            out.append(s.block(start, n))
            start += n
        return np.vstack(out)

    a = run(lambda r: 200)
    b = run(lambda r: 4096)
    c = run(lambda r: r.integers(1, 9000))
    assert np.array_equal(a, b) and np.array_equal(a, c)
    other = ProfileStream(target, FS, seed=12, delays_s=(0.0, 0.2345), segment_samples=2**13).block(0, 1000)
    assert not np.allclose(other, a[:1000])


def test_no_repetition_within_the_session():
    flat = lambda f: np.where((f > 1) & (f < 50), 1.0, 0.0)  # noqa: E731 - broadband: many dof
    n_seg = 2**12
    s = ProfileStream(flat, FS, seed=2, segment_samples=n_seg)
    z = s.block(0, 20 * n_seg)[:, 0]
    first = z[:n_seg]
    n_eff = 2 * 49.0 * n_seg / FS  # 2 B T independent samples per stretch
    for lag in (n_seg // 2, n_seg, 2 * n_seg, 7 * n_seg, 19 * n_seg):
        other = z[lag:lag + n_seg]
        r = np.corrcoef(first, other)[0, 1]
        assert abs(r) < 4.5 / np.sqrt(n_eff), (lag, r)


def test_constant_memory_and_bounded_cache():
    def peak_bytes(duration_s):
        s = ProfileStream(target, FS, seed=1, delays_s=(0.0, 0.21), lowest_frequency_hz=V / 304.8)
        tracemalloc.start()
        most = 0
        for start in range(0, int(duration_s * FS), 2000):
            s.block(start, 2000)
            most = max(most, s.cached_segments)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return peak, most, s.n

    short, cache_short, n = peak_bytes(600)
    long_, cache_long, _ = peak_bytes(3 * 3600)
    assert cache_long <= 4 and cache_short <= 4
    assert long_ < 1.2 * short + 8 * n * 8  # 18 x longer, same footprint (+ a segment of slack)
