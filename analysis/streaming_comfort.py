"""N_MV from a series streamed chunk by chunk: W_b as a causal IIR filter with state.

Choice (recorded in every output as ``weighting_filter``): the analog weighting
``W = K H_h H_l H_t H_s`` of :mod:`analysis.comfort` is discretised section by section
with the bilinear transform (each factor is a ratio of polynomials of degree <= 2 in
``p = i 2 pi f``, so it maps to one second-order section), optionally pre-warped at
``prewarp_hz``. The cascade runs as ``scipy.signal.sosfilt`` with its state carried across
chunks, so the weighted series, and hence the 5-s rms values, do not depend on how the
file is chunked. This is the causal filter a ride-comfort meter applies; the whole-series
:func:`analysis.comfort.n_mv_vertical` applies the same complex response by FFT over the
whole record (circular). The two differ only through the bilinear frequency warping
(at fs = 2 kHz, pre-warped at 16 Hz: |W| within 0.2 % up to 50 Hz, 1.6 % at 100 Hz) and the start-up transient of the
0.4 Hz high-pass (and the FFT's wrap-around), which tests bound on real sessions.
"""
from __future__ import annotations

import numpy as np
import scipy.signal

from analysis.comfort import WEIGHTINGS


def _analog_sections(kind: str, variant: str) -> list[tuple[list[float], list[float]]]:
    """(b, a) polynomial coefficients in ``s`` (highest power first) of each factor of W."""
    try:
        w = WEIGHTINGS[(kind, variant)]
    except KeyError:
        raise ValueError(f"unknown weighting W_{kind} variant {variant!r}") from None
    w1, w2, w3, w4 = (2 * np.pi * x for x in (w.f1, w.f2, w.f3, w.f4))
    sections = [
        ([1.0, 0.0, 0.0], [1.0, np.sqrt(2) * w1, w1**2]),          # H_h = 1 / (1 + sqrt2 w1/s + (w1/s)^2)
        ([0.0, 0.0, w2**2], [1.0, np.sqrt(2) * w2, w2**2]),         # H_l = 1 / (1 + sqrt2 s/w2 + (s/w2)^2)
        ([0.0, w4**2 / w3, w4**2], [1.0, w4 / w.q4, w4**2]),        # H_t = (1 + s/w3) / (1 + s/(q4 w4) + (s/w4)^2)
    ]
    if w.f5 is not None:
        w5, w6 = 2 * np.pi * w.f5, 2 * np.pi * w.f6
        # H_s = (1 + s/(q5 w5) + (s/w5)^2) / (1 + s/(q6 w6) + (s/w6)^2) * (w5/w6)^2
        sections.append(([1.0, w5 / w.q5, w5**2], [1.0, w6 / w.q6, w6**2]))
    b0, a0 = sections[0]
    sections[0] = ([w.gain * c for c in b0], a0)
    return sections


def weighting_sos(fs_hz: float, kind: str = "b", variant: str = "iso2631",
                  prewarp_hz: float | None = 16.0) -> np.ndarray:
    """Second-order sections (n_sec, 6) of the bilinear-transformed weighting at ``fs_hz``.

    ``prewarp_hz``: frequency where the digital response matches the analog one exactly
    (None: no pre-warping)."""
    fs = float(fs_hz)
    if prewarp_hz:
        wp = 2 * np.pi * prewarp_hz
        fs_eff = wp / (2 * np.tan(wp / (2 * fs)))
    else:
        fs_eff = fs
    rows = []
    for b, a in _analog_sections(kind, variant):
        bz, az = scipy.signal.bilinear(b, a, fs=fs_eff)
        bz = np.concatenate([np.zeros(3 - len(bz)), bz])
        az = np.concatenate([np.zeros(3 - len(az)), az])
        rows.append(np.concatenate([bz / az[0], az / az[0]]))
    return np.array(rows)


class StreamingIntervalRms:
    """W_b-weighted rms over consecutive ``interval_s`` windows of a streamed series.

    Feed the acceleration (m/s^2, shape (n,)) chunk by chunk; :meth:`n_mv` returns
    ``N_MVz = 6 a_ZP95`` with the 95th percentile of the interval rms values, as
    :func:`analysis.comfort.n_mv_vertical` does.
    """

    def __init__(self, fs_hz: float, interval_s: float = 5.0, kind: str = "b", variant: str = "iso2631",
                 prewarp_hz: float | None = 16.0):
        self.fs_hz = float(fs_hz)
        self.interval_s = float(interval_s)
        self.n_per_interval = int(round(interval_s * fs_hz))
        self.variant = variant
        self.prewarp_hz = prewarp_hz
        self.sos = weighting_sos(fs_hz, kind, variant, prewarp_hz)
        self._zi = np.zeros((self.sos.shape[0], 2))
        self._partial_sum_sq = 0.0
        self._partial_n = 0
        self.interval_rms: list[float] = []

    def feed(self, acceleration: np.ndarray) -> None:
        y, self._zi = scipy.signal.sosfilt(self.sos, np.asarray(acceleration, dtype=float), zi=self._zi)
        pos = 0
        while pos < y.size:
            take = min(self.n_per_interval - self._partial_n, y.size - pos)
            part = y[pos:pos + take]
            self._partial_sum_sq += float(np.dot(part, part))
            self._partial_n += take
            pos += take
            if self._partial_n == self.n_per_interval:
                self.interval_rms.append(float(np.sqrt(self._partial_sum_sq / self.n_per_interval)))
                self._partial_sum_sq, self._partial_n = 0.0, 0

    def n_mv(self, percentile: float = 95.0) -> dict:
        """``{"N_MVz", "a_zp95", "n_intervals"}``; raises ValueError with fewer than one interval."""
        if not self.interval_rms:
            raise ValueError(f"need at least {self.interval_s:g} s of data for N_MV")
        p95 = float(np.percentile(self.interval_rms, percentile))
        return {"N_MVz": 6.0 * p95, "a_zp95": p95, "n_intervals": len(self.interval_rms)}

    def describe(self) -> str:
        warp = f", pre-warped at {self.prewarp_hz:g} Hz" if self.prewarp_hz else ""
        return f"causal IIR, bilinear transform of analog W_b ({self.variant}){warp}, state kept across chunks"
