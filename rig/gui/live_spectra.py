"""Running spectral estimates and display decimation for the live view (no Qt).

:class:`RunningWelch` accumulates the cross-spectral matrix of all channels segment by
segment as blocks arrive, with the segmentation of ``scipy.signal.welch`` (segments start
at the first sample fed after a reset or a gap, hop ``nperseg - noverlap``, only complete
segments count), one-sided density scaling (unit^2/Hz) and either

- ``"linear"`` averaging: the mean of all segments since the last reset (equals
  ``scipy.signal.welch`` / ``csd`` over the same samples), or
- ``"exponential"`` averaging: weight ``max(1/k, 1/n_exponential)`` for the k-th segment,
  i.e. linear until ``n_exponential`` segments, then an exponential forgetting with time
  constant ``n_exponential`` segments.

Cross-spectra follow :mod:`analysis.spectra`: ``S[:, i, j] = E[X_i conj(X_j)]``.

:func:`decimate_minmax` reduces a trace for display only (recording never sees it): per
bucket the minimum and the maximum sample, kept at their own times, so peaks survive.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

AVERAGING_MODES = ("linear", "exponential")


@dataclass(frozen=True)
class LiveSpectraOptions:
    """Welch parameters of the live spectra: ``nperseg`` samples per segment, ``overlap``
    fraction (0..<1), ``window`` name (scipy), ``averaging`` "linear" | "exponential",
    ``n_exponential``: time constant of exponential averaging, in segments."""

    nperseg: int = 4096
    overlap: float = 0.5
    window: str = "hann"
    averaging: str = "linear"
    n_exponential: int = 16

    def __post_init__(self):
        if self.averaging not in AVERAGING_MODES:
            raise ValueError(f"averaging must be one of {AVERAGING_MODES}, not {self.averaging!r}")
        if self.nperseg < 8:
            raise ValueError("nperseg must be at least 8")
        if not 0 <= self.overlap < 1:
            raise ValueError("overlap must be in [0, 1)")
        if self.n_exponential < 1:
            raise ValueError("n_exponential must be at least 1")

    @property
    def noverlap(self) -> int:
        return int(self.nperseg * self.overlap)

    @property
    def hop(self) -> int:
        return self.nperseg - self.noverlap


class RunningWelch:
    """Cross-spectral matrix of ``n_channels`` signals, updated as blocks arrive.

    ``feed(start, x)``: ``x`` (n, n_channels) in engineering units starting at sample
    ``start``; a ``start`` that does not continue the previous block is a gap: the partial
    segment is discarded and segmentation restarts there (averages are kept).
    """

    def __init__(self, n_channels: int, fs_hz: float, options: LiveSpectraOptions = LiveSpectraOptions()):
        self.n_channels, self.fs, self.options = int(n_channels), float(fs_hz), options
        self.window = scipy.signal.get_window(options.window, options.nperseg)
        self.frequency_hz = np.fft.rfftfreq(options.nperseg, 1.0 / self.fs)
        scale = np.full(self.frequency_hz.size, 2.0 / (self.fs * np.sum(self.window**2)))
        scale[0] /= 2
        if options.nperseg % 2 == 0:
            scale[-1] /= 2
        self._scale = scale
        self.reset()

    def reset(self) -> None:
        """Forget all averages and the partial segment (the next sample fed starts a segment)."""
        self.S = np.zeros((self.frequency_hz.size, self.n_channels, self.n_channels), dtype=complex)
        self.n_averages = 0
        self._pending = np.zeros((0, self.n_channels))
        self._next: int | None = None
        self.first_segment_start: int | None = None
        self.last_segment_end: int | None = None

    def set_options(self, options: LiveSpectraOptions) -> None:
        """Change averaging (keeps the window if nperseg/window are unchanged); resets."""
        if (options.nperseg, options.window) != (self.options.nperseg, self.options.window):
            self.__init__(self.n_channels, self.fs, options)
        else:
            self.options = options
            self.reset()

    def feed(self, start: int, x: np.ndarray) -> int:
        """Add a block; returns the number of new segments averaged."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_channels:
            raise ValueError(f"feed wants (n, {self.n_channels}) samples, got {x.shape}")
        if self._next is None or start != self._next:
            self._pending = np.zeros((0, self.n_channels))
            self._pending_start = int(start)
        self._next = int(start) + len(x)
        self._pending = np.concatenate([self._pending, x]) if len(self._pending) else x.copy()
        nper, hop = self.options.nperseg, self.options.hop
        added = 0
        while len(self._pending) >= nper:
            self._add_segment(self._pending[:nper])
            if self.first_segment_start is None:
                self.first_segment_start = self._pending_start
            self.last_segment_end = self._pending_start + nper
            self._pending = self._pending[hop:]
            self._pending_start += hop
            added += 1
        return added

    def _add_segment(self, seg: np.ndarray) -> None:
        seg = seg - seg.mean(axis=0)  # detrend "constant", as scipy's default
        X = np.fft.rfft(seg * self.window[:, None], axis=0)  # (n_f, n_ch)
        P = np.einsum("fi,fj->fij", X, X.conj()) * self._scale[:, None, None]
        self.n_averages += 1
        k = self.n_averages
        weight = 1.0 / k
        if self.options.averaging == "exponential":
            weight = max(weight, 1.0 / self.options.n_exponential)
        self.S += weight * (P - self.S)

    @property
    def effective_averages(self) -> int:
        """Averages the estimate stands on: ``n_averages`` (linear) or ``min(n, N)`` (exponential)."""
        if self.options.averaging == "exponential":
            return min(self.n_averages, self.options.n_exponential)
        return self.n_averages

    def psd(self) -> np.ndarray:
        """Auto-spectra (n_f, n_channels), unit^2/Hz."""
        return np.real(np.einsum("fii->fi", self.S))

    def coherence(self, reference: int) -> np.ndarray:
        """Ordinary coherence of every channel with channel ``reference``, (n_f, n_channels), 0..1."""
        p = self.psd()
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.abs(self.S[:, :, reference]) ** 2 / (p * p[:, [reference]])
        return np.clip(np.nan_to_num(c), 0.0, 1.0)

    def csd_of(self, channels: list[int]) -> np.ndarray:
        """Sub-matrix (n_f, m, m) of the cross-spectra of ``channels``."""
        idx = np.asarray(channels, dtype=int)
        return self.S[:, idx[:, None], idx[None, :]]


def decimate_minmax(t: np.ndarray, y: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Display decimation: at most ``max_points`` points, each one of the input samples.

    ``t``, ``y``: (n,). Splits into ``max_points // 2`` buckets and keeps each bucket's
    minimum and maximum sample in time order. Returns the input unchanged if it is short.
    """
    t, y = np.asarray(t), np.asarray(y)
    n = y.size
    n_buckets = max(1, int(max_points) // 2)
    if n <= max(2, int(max_points)):
        return t, y
    size = -(-n // n_buckets)  # ceil: equal buckets, the last one padded with the last sample
    n_buckets = -(-n // size)
    padded = np.concatenate([y, np.full(n_buckets * size - n, y[-1])]).reshape(n_buckets, size)
    base = np.arange(n_buckets) * size
    idx_lo = np.minimum(base + np.argmin(padded, axis=1), n - 1)
    idx_hi = np.minimum(base + np.argmax(padded, axis=1), n - 1)
    idx = np.column_stack([np.minimum(idx_lo, idx_hi), np.maximum(idx_lo, idx_hi)]).ravel()
    return t[idx], y[idx]


class TraceBuffer:
    """The last ``window_s`` seconds of every channel (engineering units), for the traces.

    ``feed(start, x)``; ``view()`` returns sample indices (m,) and values (m, n_ch)."""

    def __init__(self, n_channels: int, fs_hz: float, window_s: float = 10.0):
        self.fs = float(fs_hz)
        self.capacity = max(1, int(round(window_s * self.fs)))
        self.data = np.zeros((self.capacity, int(n_channels)))
        self.index = np.full(self.capacity, -1, dtype=np.int64)
        self.latest = -1

    def feed(self, start: int, x: np.ndarray) -> None:
        n = len(x)
        if n == 0:
            return
        if n > self.capacity:
            start, x = start + n - self.capacity, x[-self.capacity:]
            n = self.capacity
        pos = (np.arange(start, start + n)) % self.capacity
        self.data[pos] = x
        self.index[pos] = np.arange(start, start + n)
        self.latest = max(self.latest, start + n - 1)

    def view(self) -> tuple[np.ndarray, np.ndarray]:
        if self.latest < 0:
            return np.zeros(0, dtype=np.int64), np.zeros((0, self.data.shape[1]))
        lo = self.latest - self.capacity + 1
        valid = (self.index >= lo) & (self.index >= 0)
        idx = self.index[valid]
        order = np.argsort(idx)
        return idx[order], self.data[valid][order]
