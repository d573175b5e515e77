"""The assembled FRF against a direct time-domain simulation of the same model.

Both shakers are driven by independent zero-order-hold white noise; the state-space model is
discretised exactly (scipy.signal.cont2discrete, "zoh") and run with scipy.signal.dlsim.
For a ZOH input the sampled output's transfer function is the aliased sum
``H_d(f) = sum_m H(f + m fs) sinc((f + m fs)/fs) exp(-i pi (f + m fs)/fs)`` of the continuous
FRF, so the expected one-sided output PSD is ``2 dt sigma^2 sum_k |H_d,k|^2`` with H from the
assembly. The estimate is the mean over non-overlapping Hann-windowed segments, band-averaged
over 1 Hz; its standard error comes from the segment-to-segment scatter.
"""
import numpy as np
import pytest
import scipy.signal as ss

from analysis.scale_model import ScaleModel

FS_HZ = 250.0
DURATION_S = 1230.0
SETTLE_S = 30.0
SEGMENT_S = 30.0
OUTPUTS = ["carbody_centre_z", "carbody_front_z", "bogie_front_x", "rod_rear_deflection"]


def _simulate(sm: ScaleModel, seed: int):
    A, B = sm.model.state_space()
    n = len(sm.model.dofs)
    rows = np.array([sm.outputs[o].row for o in OUTPUTS])
    accel = np.array([sm.outputs[o].quantity == "acceleration" for o in OUTPUTS])
    C = np.zeros((len(OUTPUTS), 2 * n))
    C[~accel, :n] = rows[~accel]
    C[accel] = rows[accel] @ A[n:]  # acceleration = rows . (A s + B f)[n:]
    D = np.zeros((len(OUTPUTS), 2))
    D[accel] = rows[accel] @ B[n:]
    assert np.all(D == 0)  # these outputs have no feedthrough (the aliasing sum below needs it)
    Ad, Bd, Cd, Dd, dt = ss.cont2discrete((A, B, C, D), 1 / FS_HZ, method="zoh")
    rng = np.random.default_rng(seed)
    sigma_n = np.array([0.02, 0.015])
    u = rng.standard_normal((int(DURATION_S * FS_HZ), 2)) * sigma_n
    _, y, _ = ss.dlsim((Ad, Bd, Cd, Dd, dt), u)
    return y[int(SETTLE_S * FS_HZ):], sigma_n


def _expected_psd(sm, f, sigma_n):
    dt = 1 / FS_HZ
    Hd = np.zeros((f.size, len(OUTPUTS), 2), dtype=complex)
    for m in range(-25, 26):
        fm = f + m * FS_HZ
        Hd += sm.frf(fm, OUTPUTS) * (np.sinc(fm * dt) * np.exp(-1j * np.pi * fm * dt))[:, None, None]
    return 2 * dt * np.einsum("fok,k->fo", np.abs(Hd) ** 2, sigma_n**2)


@pytest.mark.parametrize("seed", [11])
def test_frf_matches_white_noise_simulation(seed):
    sm = ScaleModel()
    y, sigma_n = _simulate(sm, seed)
    nper = int(SEGMENT_S * FS_HZ)
    f, _, P = ss.spectrogram(y.T, FS_HZ, window="hann", nperseg=nper, noverlap=0, detrend=False,
                             scaling="density", mode="psd")  # P: (n_out, n_f, n_seg)
    n_seg = P.shape[-1]
    assert n_seg == 40
    expected = _expected_psd(sm, f, sigma_n)
    edges = np.arange(1.0, 61.0, 1.0)
    z_all = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        band = (f >= lo) & (f < hi)
        per_seg = P[:, band, :].mean(axis=1)  # (n_out, n_seg)
        est = per_seg.mean(axis=1)
        se = per_seg.std(axis=1, ddof=1) / np.sqrt(n_seg)
        exp = expected[band].mean(axis=0)
        z = (est - exp) / se
        z_all.append(z)
        assert np.all(np.abs(z) < 4.5), (lo, OUTPUTS, z)
        assert np.all(np.abs(est / exp - 1) < 0.25), (lo, est / exp)
    z_all = np.array(z_all)
    # calibrated overall: mean z^2 ~ 1 (chi-square / dof) and no systematic bias per output
    assert 0.5 < np.mean(z_all**2) < 1.6
    assert np.all(np.abs(z_all.mean(axis=0)) < 4.5 / np.sqrt(z_all.shape[0]))


def test_frf_mismatch_would_be_detected():
    """The same statistics reject a model whose rod is 10 % stiffer (the test can fail)."""
    from analysis.scale_model import ScaleModelOptions

    sm = ScaleModel()
    y, sigma_n = _simulate(sm, 12)
    nper = int(SEGMENT_S * FS_HZ)
    f, _, P = ss.spectrogram(y.T, FS_HZ, window="hann", nperseg=nper, noverlap=0, detrend=False,
                             scaling="density", mode="psd")
    wrong = ScaleModel(ScaleModelOptions(k_t_n_per_m=1.1 * sm.k_t_n_per_m))
    expected = _expected_psd(wrong, f, sigma_n)
    worst = 0.0
    for lo in np.arange(1.0, 60.0, 1.0):
        band = (f >= lo) & (f < lo + 1)
        per_seg = P[:, band, :].mean(axis=1)
        se = per_seg.std(axis=1, ddof=1) / np.sqrt(per_seg.shape[1])
        worst = max(worst, float(np.max(np.abs(per_seg.mean(axis=1) - expected[band].mean(axis=0)) / se)))
    assert worst > 4.5
