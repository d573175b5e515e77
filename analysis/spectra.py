"""Spectral estimates of recorded signals: Welch PSD, cross-spectral matrix, H1 FRF, coherence.

All one-sided, density scaling (unit^2/Hz), thin wrappers over ``scipy.signal`` so that the
parameters are explicit and recorded (:class:`WelchParams`).
Cross-spectra follow ``S[i, j] = E[X_i conj(X_j)]`` (= ``scipy.signal.csd(x_j, x_i)``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import scipy.signal


@dataclass(frozen=True)
class WelchParams:
    """Welch parameters: segment length, overlap (samples), window and detrend."""

    nperseg: int = 8192
    noverlap: int | None = None
    window: str = "hann"
    detrend: str = "constant"

    def resolved(self, n_samples: int) -> "WelchParams":
        nper = int(min(self.nperseg, n_samples))
        return WelchParams(nper, self.noverlap if self.noverlap is not None else nper // 2, self.window, self.detrend)

    def kwargs(self) -> dict:
        return {"nperseg": self.nperseg, "noverlap": self.noverlap, "window": self.window, "detrend": self.detrend}

    def as_dict(self) -> dict:
        return asdict(self)


def psd(x: np.ndarray, fs: float, params: WelchParams = WelchParams()) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD along axis 0. ``x``: (n,) or (n, n_ch). Returns f (n_f,), P (n_f,) or (n_f, n_ch)."""
    p = params.resolved(len(x))
    f, pxx = scipy.signal.welch(np.asarray(x, dtype=float), fs=fs, axis=0, **p.kwargs())
    return f, pxx


def csd_matrix(x: np.ndarray, fs: float, params: WelchParams = WelchParams()) -> tuple[np.ndarray, np.ndarray]:
    """Cross-spectral matrix of the columns of ``x`` (n, m): returns f and S (n_f, m, m),
    ``S[:, i, j] = E[X_i conj(X_j)]``."""
    x = np.asarray(x, dtype=float)
    p = params.resolved(len(x))
    m = x.shape[1]
    f = None
    S = None
    for i in range(m):
        for j in range(i, m):
            f, sij = scipy.signal.csd(x[:, j], x[:, i], fs=fs, **p.kwargs())
            if S is None:
                S = np.zeros((f.size, m, m), dtype=complex)
            S[:, i, j] = sij
            S[:, j, i] = np.conj(sij)
    return f, S


def h1_frf(drive: np.ndarray, response: np.ndarray, fs: float,
           params: WelchParams = WelchParams()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Single-input H1 estimate ``S_xy / S_xx`` and coherence from ``drive`` to ``response`` (n,).

    Returns f, H (complex), coherence (0..1)."""
    p = params.resolved(len(drive))
    f, sxy = scipy.signal.csd(drive, response, fs=fs, **p.kwargs())
    _, sxx = scipy.signal.welch(drive, fs=fs, **p.kwargs())
    _, syy = scipy.signal.welch(response, fs=fs, **p.kwargs())
    with np.errstate(divide="ignore", invalid="ignore"):
        H = sxy / sxx
        coh = np.abs(sxy) ** 2 / (sxx * syy)
    return f, H, np.nan_to_num(coh)


def band_mask(f: np.ndarray, band_hz: tuple[float, float]) -> np.ndarray:
    return (f >= band_hz[0]) & (f <= band_hz[1])


def mean_abs_db_error(f: np.ndarray, measured: np.ndarray, predicted: np.ndarray,
                      band_hz: tuple[float, float]) -> float:
    """Mean of ``|10 log10(measured / predicted)|`` over the bins inside ``band_hz``."""
    sel = band_mask(f, band_hz) & (measured > 0) & (predicted > 0)
    if not sel.any():
        raise ValueError(f"no frequency bins with positive PSD in {band_hz} Hz")
    return float(np.mean(np.abs(10 * np.log10(measured[sel] / predicted[sel]))))


def mean_db_error(f: np.ndarray, measured: np.ndarray, predicted: np.ndarray,
                  band_hz: tuple[float, float]) -> float:
    """Signed mean of ``10 log10(measured / predicted)`` over the bins inside ``band_hz``:
    positive where the rig responds more than the model predicts (a bias that the mean
    |error| hides)."""
    sel = band_mask(f, band_hz) & (measured > 0) & (predicted > 0)
    if not sel.any():
        raise ValueError(f"no frequency bins with positive PSD in {band_hz} Hz")
    return float(np.mean(10 * np.log10(measured[sel] / predicted[sel])))


def peak_frequencies(f: np.ndarray, p: np.ndarray, band_hz: tuple[float, float] = (1.0, 100.0),
                     count: int = 3, min_prominence_db: float = 3.0) -> list[float]:
    """The ``count`` highest PSD peaks inside ``band_hz`` (Hz), by decreasing PSD value.

    A peak counts when it stands at least ``min_prominence_db`` above the higher of the two
    valleys that separate it from higher ground (``scipy.signal.find_peaks`` prominence of
    ``10 log10 p``); ripples of the estimate and the shoulders of a larger peak do not."""
    sel = band_mask(f, band_hz)
    fs, ps = f[sel], p[sel]
    if ps.size < 3 or not np.any(ps > 0):
        return []
    db = 10 * np.log10(np.maximum(ps, np.max(ps) * 1e-15))
    idx, _ = scipy.signal.find_peaks(db, prominence=float(min_prominence_db))
    order = np.argsort(db[idx])[::-1][:count]
    return [float(fs[i]) for i in idx[order]]


MAX_ANTI_PEAKS = 100_000  # a 100 s delay (the longest a session file may record) gives 40 000 below 200 Hz


def bogie_base_anti_peaks_hz(delay_s: float, f_max_hz: float, symmetric: bool = True) -> list[float]:
    """Zeros of the bogie-base filter up to ``f_max_hz``: ``(2k+1)/(2 tau)`` (symmetric modes) or
    ``k/tau``, k >= 1 (antisymmetric); ``tau = delay_s``. Counted in closed form, so a bad delay
    cannot loop: ``delay_s`` must be finite and > 0 and the list at most :data:`MAX_ANTI_PEAKS`
    long, else ValueError. (A while loop here once ran until the address space was full for a
    negative delay, from a session file's ``speed_kmh = -300``.)"""
    delay_s, f_max_hz = float(delay_s), float(f_max_hz)
    if not (np.isfinite(delay_s) and delay_s > 0):
        raise ValueError(f"bogie delay {delay_s:g} s: must be finite and > 0")
    if not np.isfinite(f_max_hz):
        raise ValueError(f"f_max {f_max_hz:g} Hz: must be finite")
    # symmetric: (2k+1)/(2 tau) <= f_max <=> k <= f_max tau - 1/2; antisymmetric: k <= f_max tau
    cycles = f_max_hz * delay_s  # about the number of anti-peaks (inf for an absurd delay)
    if not cycles <= MAX_ANTI_PEAKS:
        raise ValueError(f"bogie delay {delay_s:g} s: {cycles:.3g} anti-peaks below {f_max_hz:g} Hz "
                         f"(at most {MAX_ANTI_PEAKS})")
    n = int(np.floor(cycles - 0.5)) + 1 if symmetric else int(np.floor(cycles))
    k = np.arange(max(n, 0), dtype=float)
    f0 = (2 * k + 1) / (2 * delay_s) if symmetric else (k + 1) / delay_s
    return [float(x) for x in f0 if x <= f_max_hz]
