"""Seeded, streaming synthesis of a stationary Gaussian track profile, with exact delays.

The time line is covered by overlapping segments ``j = -1, 0, 1, ...`` of ``N`` samples
starting at ``j*H`` (hop ``H = N/2``). Segment ``j`` is a periodic band-limited Gaussian
signal ``s_j`` (white noise from ``default_rng([seed, j + 1])`` shaped in the frequency
domain by ``sqrt(S(f) fs / 2)``) under the window ``w(x) = sin(pi (x + 1/2) / N)``
(``-1/2 <= x <= N - 1/2``). Because ``w(x)^2 + w(x + H)^2 = 1`` and segments are
independent, the sum is stationary with PSD ``S`` (up to the window's spectral
smoothing, ``fs/N`` wide) and Gaussian by construction.

The signal is defined for every real time ``t``: ``z(t) = sum_j w(t fs - jH) s_j(t fs - jH)``
with ``s_j`` evaluated as its band-limited periodic interpolant. An output with delay
``tau`` is ``z(t - tau)``, computed exactly (fractional sample delays by a Fourier phase
shift), so the rear bogie sees exactly the front profile delayed by ``2 l_b / v``.

The exact time derivative of the same signal comes with ``block(..., rate=True)``:
``dz/dt = fs sum_j (w' s_j + w s_j')`` with ``s_j'`` the spectral derivative of the segment
(its spectrum times ``i 2 pi f``; the Nyquist bin dropped) and ``w'`` the window's derivative.

Samples depend only on the seed, the PSD, the sample rate and the segment length,
never on the block sizes asked for; memory is a few segments whatever the length (the
cache evicts every segment older than the oldest one the last block needed, so blocks
are expected in increasing order; going back regenerates the same samples, only slower).
A frequency-domain filter (e.g. a zero-phase high-pass) belongs in ``psd``: it then
shapes each segment's spectrum exactly, and the output stays block-size independent.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np


def default_segment_samples(sample_rate_hz: float, lowest_frequency_hz: float) -> int:
    """Power of two >= 20 periods of the lowest frequency (and >= 2^14), at most 2^22."""
    want = max(2**14, int(np.ceil(20.0 * sample_rate_hz / max(lowest_frequency_hz, 1e-6))))
    return int(min(2**22, 2 ** int(np.ceil(np.log2(want)))))


class ProfileStream:
    """Stream ``z(t - delay_k)`` for each delay, sampled at ``sample_rate_hz``.

    ``psd``: callable f (Hz, array) -> one-sided PSD (unit^2/Hz); ``delays_s``: one
    delay per output column (>= 0). ``block(start, n)`` returns (n, n_delays).
    """

    def __init__(self, psd: Callable[[np.ndarray], np.ndarray], sample_rate_hz: float, seed: int,
                 delays_s: Sequence[float] = (0.0,), segment_samples: int | None = None,
                 lowest_frequency_hz: float = 0.25):
        if seed < 0:
            raise ValueError("seed must be >= 0")
        if any(d < 0 for d in delays_s):
            raise ValueError("delays must be >= 0")
        self.sample_rate_hz = float(sample_rate_hz)
        self.seed = int(seed)
        self.delays_s = tuple(float(d) for d in delays_s)
        self.n = int(segment_samples or default_segment_samples(sample_rate_hz, lowest_frequency_hz))
        if self.n % 2:
            raise ValueError("segment_samples must be even")
        self.hop = self.n // 2
        f = np.fft.rfftfreq(self.n, 1.0 / self.sample_rate_hz)
        self._amplitude = np.sqrt(np.maximum(np.asarray(psd(f), dtype=float), 0.0) * self.sample_rate_hz / 2.0)
        self._amplitude[0] = 0.0
        self._k = np.arange(f.size)
        self._cache: dict[tuple[int, int], np.ndarray] = {}
        self._spectra: dict[int, np.ndarray] = {}  # segment j's spectrum, shared by its delays and orders
        self._shifts: dict[float, np.ndarray] = {}  # fractional delay -> its phase factor (n // 2 + 1,)

    # -- segments -------------------------------------------------------------------------
    def _spectrum(self, j: int) -> np.ndarray:
        """Segment j's shaped spectrum (read only: callers multiply it into new arrays); made once
        per segment and evicted with it, however many delays and derivative orders use it."""
        spectrum = self._spectra.get(j)
        if spectrum is None:
            # segment j's noise comes from the seed sequence [seed, (j + 1) mod 2^32]; j >= -1 for the
            # undelayed output, more negative j only under a delay longer than one hop
            rng = np.random.default_rng([self.seed, (j + 1) % 2**32])
            spectrum = self._spectra[j] = np.fft.rfft(rng.standard_normal(self.n)) * self._amplitude
        return spectrum

    def _segment(self, j: int, column: int, frac: float, order: int = 0) -> np.ndarray:
        """``s_j(m - frac)`` (order 0) or its derivative per sample (order 1) for m = 0..N-1
        (periodic band-limited interpolation)."""
        key = (j, column, order)
        seg = self._cache.get(key)
        if seg is None:
            spectrum = self._spectrum(j)
            if frac:
                shift = self._shifts.get(frac)
                if shift is None:  # one per delay (a handful): the fractional-delay phase
                    shift = self._shifts[frac] = np.exp(-2j * np.pi * self._k * frac / self.n)
                spectrum = spectrum * shift
            if order:
                spectrum = spectrum * (2j * np.pi * self._k / self.n)
                spectrum[-1] = 0.0  # Nyquist bin: no unique derivative
            seg = np.fft.irfft(spectrum, n=self.n)
            self._cache[key] = seg
        return seg

    def _window(self, x: np.ndarray) -> np.ndarray:
        inside = (x >= -0.5) & (x <= self.n - 0.5)
        return np.where(inside, np.sin(np.pi * (x + 0.5) / self.n), 0.0)

    def _evict(self, oldest_needed: int) -> None:
        for key in [k for k in self._cache if k[0] < oldest_needed]:
            del self._cache[key]
        for j in [j for j in self._spectra if j < oldest_needed]:
            del self._spectra[j]

    # -- public -----------------------------------------------------------------------------
    def block(self, start: int, n_samples: int, rate: bool = False):
        """Samples ``start .. start + n_samples - 1`` of every output; shape (n_samples, n_delays).

        ``rate=True``: returns ``(z, dz/dt)``, the second the exact time derivative (unit/s)."""
        if start < 0 or n_samples < 0:
            raise ValueError("start and n_samples must be >= 0")
        out = np.zeros((n_samples, len(self.delays_s)))
        dout = np.zeros_like(out) if rate else None
        if n_samples == 0:
            return (out, dout) if rate else out
        idx = np.arange(start, start + n_samples)
        oldest = None
        for col, delay_s in enumerate(self.delays_s):
            d = delay_s * self.sample_rate_hz
            whole = int(np.floor(d))
            frac = d - whole
            # segment j covers positions x = idx - whole - frac - j*H in [-1/2, N - 1/2]
            pos = idx - whole - frac
            j_first = int(np.floor((pos[0] - self.n + 0.5) / self.hop)) + 1
            j_last = int(np.floor((pos[-1] + 0.5) / self.hop))
            oldest = j_first if oldest is None else min(oldest, j_first)
            for j in range(j_first, j_last + 1):
                x = pos - j * self.hop
                w = self._window(x)
                inside = np.flatnonzero(w > 0)
                if not inside.size:
                    continue
                # the window is positive on one interval of x: the rows a..b-1 (slices, not a mask)
                sel = slice(inside[0], inside[-1] + 1) if inside[-1] + 1 - inside[0] == inside.size else w > 0
                m = (idx[sel] - whole - j * self.hop) % self.n
                seg = self._segment(j, col if frac else -1, frac)[m]
                out[sel, col] += w[sel] * seg
                if rate:
                    dw = np.pi / self.n * np.cos(np.pi * (x[sel] + 0.5) / self.n)
                    dseg = self._segment(j, col if frac else -1, frac, 1)[m]
                    dout[sel, col] += self.sample_rate_hz * (dw * seg + w[sel] * dseg)
        self._evict(oldest if oldest is not None else 0)
        return (out, dout) if rate else out

    @property
    def cached_segments(self) -> int:
        """Number of segments held in memory (bounded: a few per output, whatever the length)."""
        return len(self._cache)

    def describe(self) -> dict:
        return {"method": "overlap-add of seeded periodic Gaussian segments, sine window, exact delays",
                "segment_samples": self.n, "hop_samples": self.hop, "seed": self.seed,
                "delays_s": list(self.delays_s), "sample_rate_hz": self.sample_rate_hz}
