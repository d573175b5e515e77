"""Welch cross-spectral matrix accumulated chunk by chunk, in constant memory.

:class:`CsdAccumulator` takes the samples of ``m`` channels in consecutive chunks of any
size and forms exactly the segments ``scipy.signal.welch`` / ``scipy.signal.csd`` form for
the same parameters (segment starts ``0, step, 2 step, ...`` with ``step = nperseg -
noverlap``, no boundary extension, no padding, trailing samples that do not fill a segment
dropped), with the same periodic window (``scipy.signal.get_window``), the same per-segment
detrend and the same one-sided density scaling. So the result equals scipy's to rounding
(relative differences ~1e-13; see docs/analysis.md for large offsets), whatever the chunk sizes. Memory: the carry-over of at most
``nperseg`` samples (with ``consume(whole_batches=True)``: at most one batch of segments more),
one chunk and one batch of segments, and the (n_f, 2m, 2m) sum.

How (the work per chunk, no per-segment or per-pair Python loop): the samples are kept
channel-major, ``(m, n)`` float64, so each segment is a contiguous row of a strided view;
a batch of ``b`` segments is windowed into one ``(m, b, nperseg)`` array and transformed by
one ``numpy.fft.rfft`` call (a constant detrend is then subtracted in the frequency domain,
see ``__init__``); its real and imaginary parts are copied into
``Z`` ``(n_f, 2m, b)`` (``[Re X; Im X]`` per frequency) and the whole cross-spectral sum
is one batched real product ``G += Z Z^T`` (``(n_f, 2m, 2m)``, symmetric). At the end
``Re S = G_rr + G_ii`` and ``Im S = G_ir - G_ri`` (with ``X = R + iI``: ``X_i conj(X_j) =
R_i R_j + I_i I_j + i (I_i R_j - R_i I_j)``).

Convention (as :mod:`analysis.spectra`): ``S[:, i, j] = E[X_i conj(X_j)]``, i.e.
``scipy.signal.csd(x_j, x_i)``; the diagonal is ``scipy.signal.welch(x_i)``.
"""
from __future__ import annotations

import numpy as np
import scipy.signal

from analysis.spectra import WelchParams


def _rfft(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``numpy.fft.rfft`` along the last axis into ``out`` (numpy >= 2 writes in place)."""
    try:
        return np.fft.rfft(x, axis=-1, out=out)
    except TypeError:  # numpy 1.x: no ``out``
        return np.fft.rfft(x, axis=-1)


class CsdAccumulator:
    """Accumulates the one-sided Welch CSD matrix of ``n_channels`` channels.

    ``params`` must be resolved (``WelchParams.resolved(n_samples)``: concrete ``noverlap``).
    Feed chunks of shape (n, n_channels) with :meth:`feed`, or channel-major (n_channels, n)
    with :meth:`feed_channels` (no transpose); :meth:`result` returns ``f`` (n_f,) Hz and
    ``S`` (n_f, m, m) complex, unit^2/Hz. ``max_segments_per_batch``: segments transformed
    per FFT call (memory ~ 3 x 8 x m x batch x nperseg bytes).
    """

    def __init__(self, n_channels: int, fs_hz: float, params: WelchParams, max_segments_per_batch: int = 32):
        if params.noverlap is None:
            raise ValueError("CsdAccumulator needs resolved WelchParams (noverlap set)")
        self.m = int(n_channels)
        self.fs_hz = float(fs_hz)
        self.nperseg = int(params.nperseg)
        self.noverlap = int(params.noverlap)
        if not 0 <= self.noverlap < self.nperseg:
            raise ValueError(f"noverlap {self.noverlap} must be in [0, nperseg={self.nperseg})")
        self.step = self.nperseg - self.noverlap
        self.detrend = params.detrend
        if self.detrend not in ("constant", "linear", False, None, "none"):
            raise ValueError(f"unsupported detrend {self.detrend!r}")
        self.window = scipy.signal.get_window(params.window, self.nperseg)
        # constant detrend in the frequency domain: rfft((x - mu) w) = rfft(x w) - mu rfft(w), applied
        # on the bins where rfft(w) exceeds its own rounding (Hann: bins 0 and 1); the samples are
        # stored minus a per-channel offset (the first block's mean), so mu stays of the order of the
        # fluctuation and the FFT's rounding is that of the detrended segment, as in scipy
        w_f = np.fft.rfft(self.window)
        self._w_bins = np.flatnonzero(np.abs(w_f) > 64 * np.finfo(float).eps * np.sum(np.abs(self.window)))
        self._w_f = w_f[self._w_bins]
        self._offset = None
        self.batch = max(1, int(max_segments_per_batch))
        self.n_f = self.nperseg // 2 + 1
        self._gram = np.zeros((self.n_f, 2 * self.m, 2 * self.m))  # sum of Z Z^T, Z = [Re X; Im X]
        self._buf = np.empty((self.m, 0))  # channel-major samples; [:, :_fill] not yet consumed
        self._fill = 0
        self._bufs = None
        self._gram_batch = np.empty_like(self._gram)
        self.n_segments = 0
        self.n_samples = 0

    def feed(self, chunk: np.ndarray) -> None:
        """Add samples (n, m) following the previous ones."""
        x = np.asarray(chunk, dtype=float)
        if x.ndim == 1 and self.m == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != self.m:
            raise ValueError(f"chunk must have shape (n, {self.m}), got {x.shape}")
        self.feed_channels(x.T)

    def feed_channels(self, block: np.ndarray) -> None:
        """Add samples given channel-major, (m, n), following the previous ones (copied)."""
        self.append(block)
        self.consume()

    def append(self, block: np.ndarray) -> None:
        """First half of :meth:`feed_channels`: copy ``block`` (m, n) behind the pending samples
        (the caller's block may be reused as soon as this returns)."""
        if block.ndim != 2 or block.shape[0] != self.m:
            raise ValueError(f"channel-major block must have shape ({self.m}, n), got {block.shape}")
        n = block.shape[1]
        slot = self.reserve(n)
        if self.detrend == "constant":
            np.subtract(block, self._offset_of(block), out=slot)
        else:
            slot[...] = block
        self._fill += n
        self.n_samples += n

    def reserve(self, n: int) -> np.ndarray:
        """The (m, n) view of the pending buffer right behind the pending samples: write the next
        ``n`` samples there (e.g. converted straight from the file, no copy), then :meth:`commit`."""
        need = self._fill + int(n)
        if need > self._buf.shape[1]:  # grows to what is pending at most (x 2), then stays
            grown = np.empty((self.m, max(need, self.nperseg + n, 2 * self._buf.shape[1])))
            grown[:, :self._fill] = self._buf[:, :self._fill]
            self._buf = grown
        return self._buf[:, self._fill:need]

    def commit(self, n: int) -> None:
        """The ``n`` samples written into :meth:`reserve`'s view follow the previous ones (that view
        is changed in place: the per-channel offset of the constant detrend is removed)."""
        slot = self._buf[:, self._fill:self._fill + int(n)]
        if self.detrend == "constant":
            np.subtract(slot, self._offset_of(slot), out=slot)
        self._fill += slot.shape[1]
        self.n_samples += slot.shape[1]

    def _offset_of(self, first: np.ndarray) -> np.ndarray:
        """The per-channel offset (m, 1) removed from every sample: the first samples' mean."""
        if self._offset is None:
            mu = first.mean(axis=1, keepdims=True) if first.shape[1] else np.zeros((self.m, 1))
            self._offset = np.where(np.isfinite(mu), mu, 0.0)  # any constant is exact; NaN/inf are not
        return self._offset

    def consume(self, whole_batches: bool = False) -> None:
        """Second half of :meth:`feed_channels`: every complete segment of the pending samples
        into the sum; the carry-over (< nperseg samples) stays. ``whole_batches``: only as many
        segments as fill whole batches (the rest waits for more samples: small pieces fed one by
        one still give full FFT batches); the same sum once everything is consumed."""
        need = self._fill
        if need < self.nperseg:
            return
        n_seg = (need - self.nperseg) // self.step + 1
        if whole_batches:
            n_seg -= n_seg % self.batch
            if n_seg == 0:
                return
        view = np.lib.stride_tricks.sliding_window_view(self._buf[:, :need], self.nperseg, axis=1)[:, ::self.step]
        means = self._segment_means(n_seg) if self.detrend == "constant" else None
        for s0 in range(0, n_seg, self.batch):
            s1 = min(s0 + self.batch, n_seg)
            self._add_segments(view[:, s0:s1], None if means is None else means[:, s0:s1])  # (m, b, nperseg)
        self.n_segments += n_seg
        used = n_seg * self.step
        self._buf[:, :need - used] = self._buf[:, used:need]  # the carry-over (numpy handles the overlap)
        self._fill = need - used

    def _work(self, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views of reused buffers for ``b <= batch`` segments: windowed (m, b, nperseg), spectra
        (m, b, n_f) complex, Z (n_f, 2m, b); allocated once (no page faults per batch)."""
        if self._bufs is None:
            self._bufs = (np.empty((self.m, self.batch, self.nperseg)),
                          np.empty((self.m, self.batch, self.n_f), dtype=complex),
                          np.empty((self.n_f, 2 * self.m, self.batch)))
        w, X, Z = self._bufs
        return w[:, :b], X[:, :b], Z[:, :, :b]

    def _segment_means(self, n_seg: int) -> np.ndarray | None:
        """Means (m, n_seg, 1) of the first ``n_seg`` pending segments, each sample read once: when
        the step divides the segment (50 % overlap: 2 steps per segment), sums over steps added
        (for 2 steps the same pairwise sum as ``mean`` over the whole segment); None otherwise."""
        k, rem = divmod(self.nperseg, self.step)
        if rem:
            return None
        spans = self._buf[:, :(n_seg - 1 + k) * self.step].reshape(self.m, n_seg - 1 + k, self.step).sum(axis=-1)
        total = spans[:, :n_seg].copy()
        for i in range(1, k):
            total += spans[:, i:i + n_seg]
        return (total / self.nperseg)[:, :, None]

    def _add_segments(self, seg: np.ndarray, means: np.ndarray | None = None) -> None:
        w, X, Z = self._work(seg.shape[1])
        if self.detrend == "linear":
            np.multiply(scipy.signal.detrend(seg, type="linear", axis=-1), self.window, out=w)
        else:
            np.multiply(seg, self.window, out=w)
        X = _rfft(w, X)
        if self.detrend == "constant":
            X[..., self._w_bins] -= (seg.mean(axis=-1, keepdims=True) if means is None else means) * self._w_f
        Z[:, :self.m] = X.real.transpose(2, 0, 1)
        Z[:, self.m:] = X.imag.transpose(2, 0, 1)
        self._gram += np.matmul(Z, Z.transpose(0, 2, 1), out=self._gram_batch)  # symmetric: BLAS syrk

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """``f`` (n_f,) and the averaged one-sided density ``S`` (n_f, m, m)."""
        if self.n_segments == 0:
            raise ValueError(f"fewer samples ({self.n_samples}) than one segment ({self.nperseg})")
        f = np.fft.rfftfreq(self.nperseg, 1.0 / self.fs_hz)
        m, G = self.m, self._gram
        S = (G[:, :m, :m] + G[:, m:, m:]) + 1j * (G[:, m:, :m] - G[:, :m, m:])
        scale = 1.0 / (self.fs_hz * np.sum(self.window**2))
        S *= scale / self.n_segments
        if self.nperseg % 2:
            S[1:] *= 2.0
        else:
            S[1:-1] *= 2.0
        return f, S


def psd_from_csd(S: np.ndarray) -> np.ndarray:
    """Auto-spectra (n_f, m) from a CSD matrix (n_f, m, m)."""
    return np.real(np.diagonal(S, axis1=1, axis2=2)).copy()


def h1_from_csd(S: np.ndarray, drive: int, response: int) -> tuple[np.ndarray, np.ndarray]:
    """Single-input H1 ``S_yx / S_xx`` and ordinary coherence from channel ``drive`` to ``response``.

    Same definition as :func:`analysis.spectra.h1_frf`; returns (H complex (n_f,), coherence (n_f,))."""
    sxx = S[:, drive, drive].real
    syy = S[:, response, response].real
    syx = S[:, response, drive]  # E[Y conj(X)] = scipy.signal.csd(x, y)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = syx / sxx
        coh = np.abs(syx) ** 2 / (sxx * syy)
    return np.nan_to_num(H), np.clip(np.nan_to_num(coh), 0.0, 1.0)


def multiple_coherence_from_csd(S: np.ndarray, drives: list[int], response: int) -> np.ndarray:
    """Multiple coherence (n_f,) of ``response`` with all ``drives`` together:
    ``S_yx S_xx^-1 S_xy / S_yy`` (the share of the response's power that the drives explain
    linearly). ``S_xx`` is inverted by pseudo-inverse, so lines without drive power give 0."""
    d = list(drives)
    sxx = S[:, d][:, :, d]
    syx = S[:, response, d]  # (n_f, m): E[Y conj(X_j)]
    syy = S[:, response, response].real
    num = np.real(np.einsum("fi,fij,fj->f", syx, np.linalg.pinv(sxx), syx.conj()))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(syy > 0, num / syy, 0.0)
    return np.clip(np.nan_to_num(out), 0.0, 1.0)


class MomentAccumulator:
    """Running sum, sum of squares and peak |x| per channel (mean, rms and peak over the record)."""

    def __init__(self, n_channels: int):
        self.n = 0
        self.sum = np.zeros(n_channels)
        self.sum_sq = np.zeros(n_channels)
        self.peak_abs = np.zeros(n_channels)

    def feed(self, chunk: np.ndarray) -> None:
        """Add samples (n, n_channels)."""
        self.feed_channels(np.asarray(chunk, dtype=float).T)

    def feed_channels(self, block: np.ndarray) -> None:
        """Add samples given channel-major, (n_channels, n)."""
        x = np.asarray(block, dtype=float)
        self.n += x.shape[1]
        self.sum += x.sum(axis=1)
        self.sum_sq += np.einsum("ij,ij->i", x, x)
        if x.shape[1]:
            self.peak_abs = np.maximum(self.peak_abs, np.maximum(x.max(axis=1), -x.min(axis=1)))

    def rms(self) -> np.ndarray:
        return np.sqrt(self.sum_sq / max(self.n, 1))
