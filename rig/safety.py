"""Safety monitors applied to every acquired block, and the abort ramp.

Monitors are pure checks on a block of input volts; each returns the list of
violations ``(kind, detail)``; the session runner turns the first into an abort.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ChannelLimit:
    """Limits of one input channel: ``range_v`` of the converter (over-range at 99.5 %),
    ``peak_units`` and ``rms_units`` abort limits in engineering units (None = off)."""

    name: str
    sensitivity_v_per_unit: float
    range_v: float
    peak_units: float | None = None
    rms_units: float | None = None
    unit: str = ""


def check_block(limits: list[ChannelLimit], volts: np.ndarray, over_range_fraction: float = 0.995,
                rms_window: np.ndarray | None = None) -> list[tuple[str, str]]:
    """Violations in one block ``volts`` (n, n_channels); ``rms_window``: optional longer
    history (m, n_channels) for the rms limits (defaults to the block)."""
    found: list[tuple[str, str]] = []
    if not np.all(np.isfinite(volts)):
        bad = [limits[i].name for i in range(volts.shape[1]) if not np.all(np.isfinite(volts[:, i]))]
        found.append(("nan", f"non-finite samples on {', '.join(bad)}"))
        return found
    peak_v = np.abs(volts).max(axis=0)
    hist = volts if rms_window is None else rms_window
    rms_v = np.sqrt(np.mean(hist**2, axis=0))
    for i, lim in enumerate(limits):
        if peak_v[i] >= over_range_fraction * lim.range_v:
            found.append(("over-range", f"{lim.name}: {peak_v[i]:.4g} V reaches the +/-{lim.range_v:g} V range"))
        peak_units = peak_v[i] / lim.sensitivity_v_per_unit
        if lim.peak_units is not None and peak_units > lim.peak_units:
            found.append(("limit", f"{lim.name}: peak {peak_units:.4g} {lim.unit} exceeds the abort limit "
                                   f"{lim.peak_units:g} {lim.unit}"))
        rms_units = rms_v[i] / lim.sensitivity_v_per_unit
        if lim.rms_units is not None and rms_units > lim.rms_units:
            found.append(("limit", f"{lim.name}: rms {rms_units:.4g} {lim.unit} exceeds the abort limit "
                                   f"{lim.rms_units:g} {lim.unit}"))
    return found


def ramp_down_factor(index_since_start: np.ndarray, ramp_samples: int) -> np.ndarray:
    """Raised-cosine factor from 1 to 0 over ``ramp_samples``; 0 afterwards."""
    i = np.asarray(index_since_start, dtype=float)
    if ramp_samples <= 0:
        return np.zeros_like(i)
    out = 0.5 * (1 + np.cos(np.pi * np.clip(i + 1, 0, ramp_samples) / ramp_samples))
    out[i < 0] = 1.0
    return out
