"""Ride comfort: EN 12299 / ISO 2631 frequency weightings, a_w and N_MV.

``W = K H_h H_l H_t H_s`` with ``p = i 2 pi f`` (ISO 8041 form). Two variants:
``"iso2631"`` (default; W_b: Q4 0.55, Q5 0.90, Q6 0.95, K 1.024) and ``"en12299"``
(the circulating variant: Q4 0.63, Q5 = Q6 = 0.8).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Weighting:
    """Band-limiting, transition and step parameters of one weighting (Hz, -)."""

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float | None = None
    q5: float | None = None
    f6: float | None = None
    q6: float | None = None
    gain: float = 1.0


WEIGHTINGS = {
    ("b", "iso2631"): Weighting(0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.90, 4.0, 0.95, 1.024),
    ("b", "en12299"): Weighting(0.4, 100.0, 16.0, 16.0, 0.63, 2.5, 0.80, 4.0, 0.80, 1.024),  # only the Qs differ
    ("d", "iso2631"): Weighting(0.4, 100.0, 2.0, 2.0, 0.63),
    ("d", "en12299"): Weighting(0.4, 100.0, 2.0, 2.0, 0.63),
}


def weighting_response(frequency_hz: np.ndarray, kind: str = "b", variant: str = "iso2631") -> np.ndarray:
    """Complex weighting W(f), shape of ``frequency_hz``. ``kind`` "b" (vertical) or "d" (horizontal)."""
    try:
        w = WEIGHTINGS[(kind, variant)]
    except KeyError:
        raise ValueError(f"unknown weighting W_{kind} variant {variant!r}") from None
    f = np.asarray(frequency_hz, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = 2j * np.pi * f
        w1, w2, w3, w4 = (2 * np.pi * x for x in (w.f1, w.f2, w.f3, w.f4))
        h_h = 1.0 / (1 + np.sqrt(2) * w1 / p + (w1 / p) ** 2)
        h_l = 1.0 / (1 + np.sqrt(2) * p / w2 + (p / w2) ** 2)
        h_t = (1 + p / w3) / (1 + p / (w.q4 * w4) + (p / w4) ** 2)
        total = w.gain * h_h * h_l * h_t
        if w.f5 is not None:
            w5, w6 = 2 * np.pi * w.f5, 2 * np.pi * w.f6
            h_s = (1 + p / (w.q5 * w5) + (p / w5) ** 2) / (1 + p / (w.q6 * w6) + (p / w6) ** 2) * (w5 / w6) ** 2
            total = total * h_s
    return np.where(f > 0, total, 0.0)


def weighting_power(frequency_hz: np.ndarray, kind: str = "b", variant: str = "iso2631") -> np.ndarray:
    """``|W(f)|^2``, shape of ``frequency_hz`` (what :func:`weighted_rms_from_psd` integrates with)."""
    return np.abs(weighting_response(np.asarray(frequency_hz, dtype=float), kind, variant)) ** 2


def weighted_rms_from_psd(frequency_hz: np.ndarray, psd: np.ndarray, kind: str = "b",
                          variant: str = "iso2631", power: np.ndarray | None = None) -> float:
    """``a_w = sqrt(integral |W|^2 G_a df)`` from a one-sided acceleration PSD (m^2/s^4/Hz).

    ``power``: :func:`weighting_power` of the same grid, kind and variant, when the caller
    evaluates many PSDs on one grid (computed here otherwise; the result is the same)."""
    f = np.asarray(frequency_hz, dtype=float)
    w2 = weighting_power(f, kind, variant) if power is None else power
    return float(np.sqrt(np.trapezoid(w2 * np.asarray(psd), f)))


def weight_time_series(acceleration: np.ndarray, sample_rate_hz: float, kind: str = "b",
                       variant: str = "iso2631") -> np.ndarray:
    """Apply the weighting to a time series (m/s^2) in the frequency domain (zero-phase magnitude
    would change the crest; the complex response is applied); shape of ``acceleration``."""
    a = np.asarray(acceleration, dtype=float)
    n = a.shape[0]
    f = np.fft.rfftfreq(n, 1.0 / sample_rate_hz)
    spectrum = np.fft.rfft(a, axis=0)
    w = weighting_response(f, kind, variant)
    return np.fft.irfft(spectrum * (w if a.ndim == 1 else w[:, None]), n=n, axis=0)


#: the standard's evaluation: sixty 5-s windows (5 minutes)
STANDARD_INTERVALS = 60


def n_mv_vertical(acceleration: np.ndarray, sample_rate_hz: float, variant: str = "iso2631",
                  interval_s: float = 5.0, percentile: float = 95.0, expect_intervals: int | None = None) -> dict:
    """``N_MVz = 6 a_ZP95^Wb`` from a vertical acceleration time series (m/s^2).

    The series is W_b-weighted, cut into consecutive ``interval_s`` windows whose rms
    values are taken; their 95th percentile is ``a_ZP95``. Returns a dict with
    ``N_MVz``, ``a_zp95``, ``n_intervals`` and the interval rms values. ``expect_intervals``
    (e.g. :data:`STANDARD_INTERVALS`): ValueError unless the record holds exactly that many windows.
    """
    weighted = weight_time_series(acceleration, sample_rate_hz, "b", variant)
    n = int(round(interval_s * sample_rate_hz))
    count = len(weighted) // n
    if count < 1:
        raise ValueError(f"need at least {interval_s} s of data for N_MV, got {len(weighted) / sample_rate_hz:.2f} s")
    if expect_intervals is not None and count != expect_intervals:
        raise ValueError(f"N_MV needs {expect_intervals} windows of {interval_s} s, the record holds {count}")
    rms = np.sqrt(np.mean(weighted[: count * n].reshape(count, n) ** 2, axis=1))
    p95 = float(np.percentile(rms, percentile))
    return {"N_MVz": 6.0 * p95, "a_zp95": p95, "n_intervals": int(count), "interval_rms": rms.tolist()}


def comfort_scale(n_mv: float) -> str:
    """The standard's verbal scale for a mean comfort index."""
    for limit, label in ((1, "very comfortable"), (2, "comfortable"), (4, "medium"), (5, "uncomfortable")):
        if n_mv < limit:
            return label
    return "very uncomfortable"
