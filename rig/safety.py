"""Safety monitors applied to every acquired block, and the ramps of the drive level.

Monitors are checks on a block of input volts; each returns the list of violations
``(kind, detail)``; the session runner turns the first into an abort. :class:`RmsWindow`
keeps the running rms over a window longer than one block (the rms abort limits);
:class:`StuckDetector` flags a sensor whose reading stops changing while it is driven.
:class:`LevelRamp` makes every change of the drive level (ramp-up, a new level, the abort
ramp-down) a raised-cosine transition instead of a step.
"""
from __future__ import annotations

from collections import deque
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


#: a reading at this fraction of its converter's range or beyond is over-range (the rail)
OVER_RANGE_FRACTION = 0.995


def check_block(limits: list[ChannelLimit], volts: np.ndarray, over_range_fraction: float = OVER_RANGE_FRACTION,
                rms_window: np.ndarray | None = None) -> list[tuple[str, str]]:
    """Violations in one block ``volts`` (n, n_channels); ``rms_window``: optional longer
    history (m, n_channels) for the rms limits (defaults to the block)."""
    if not np.all(np.isfinite(volts)):
        return [non_finite_violation(limits, volts)]
    rms_v = None
    if any(lim.rms_units is not None for lim in limits):  # the session's peak checks have none: no rms
        hist = volts if rms_window is None else rms_window
        rms_v = np.sqrt(np.mean(hist**2, axis=0))
    return limit_violations(limits, np.abs(volts).max(axis=0), over_range_fraction, rms_v=rms_v)


def non_finite_violation(limits: list[ChannelLimit], volts: np.ndarray) -> tuple[str, str]:
    """The ``("nan", detail)`` violation of a block ``volts`` (n, n_ch) holding a NaN or an
    infinity, naming every channel that does."""
    bad = [limits[i].name for i in range(volts.shape[1]) if not np.all(np.isfinite(volts[:, i]))]
    return ("nan", f"non-finite samples on {', '.join(bad)}")


def limit_violations(limits: list[ChannelLimit], peak_v: np.ndarray, over_range_fraction: float = OVER_RANGE_FRACTION,
                     rms_v: np.ndarray | None = None) -> list[tuple[str, str]]:
    """Over-range and abort-limit violations of channels with peaks ``peak_v`` (n_ch,) V and rms
    ``rms_v`` (n_ch,) V (None: the rms limits are not judged); per channel in order: over-range,
    peak, rms."""
    found: list[tuple[str, str]] = []
    for i, lim in enumerate(limits):
        if peak_v[i] >= over_range_fraction * lim.range_v:
            found.append(("over-range", f"{lim.name}: {peak_v[i]:.4g} V reaches the +/-{lim.range_v:g} V range"))
        peak_units = peak_v[i] / lim.sensitivity_v_per_unit
        if lim.peak_units is not None and peak_units > lim.peak_units:
            found.append(("limit", f"{lim.name}: peak {peak_units:.4g} {lim.unit} exceeds the abort limit "
                                   f"{lim.peak_units:g} {lim.unit}"))
        if rms_v is not None and lim.rms_units is not None and rms_v[i] / lim.sensitivity_v_per_unit > lim.rms_units:
            rms_units = rms_v[i] / lim.sensitivity_v_per_unit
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


class RmsWindow:
    """Running rms per channel over the last ``window_samples`` (whole blocks; bounded memory).

    ``update(volts (n, n_ch))`` returns the rms (n_ch,) over the window including this block."""

    def __init__(self, window_samples: int):
        self.window = max(1, int(window_samples))
        self._blocks: deque[tuple[int, np.ndarray]] = deque()
        self._n = 0
        self._sum: np.ndarray | None = None

    def update(self, volts: np.ndarray) -> np.ndarray:
        return self.add(np.sum(np.asarray(volts, dtype=float) ** 2, axis=0), len(volts))

    def add(self, sum_sq: np.ndarray, n: int) -> np.ndarray:
        """One block given by its per-channel sum of squares ``sum_sq`` (n_ch,) V^2 over ``n``
        samples; returns the rms (n_ch,) V over the window including it."""
        sq = np.array(sum_sq, dtype=float)
        self._blocks.append((n, sq))
        self._n += n
        self._sum = sq.copy() if self._sum is None else self._sum + sq
        while len(self._blocks) > 1 and self._n - self._blocks[0][0] >= self.window:
            n0, s0 = self._blocks.popleft()
            self._n -= n0
            self._sum -= s0
        return np.sqrt(np.maximum(self._sum, 0.0) / self._n)


class StuckDetector:
    """Flags a channel whose reading has not changed at all for ``window_samples`` while armed.

    A live accelerometer behind a converter always moves by at least one code (noise, drive);
    an exactly constant reading over the window means a stuck sensor or a dead conditioner,
    and the abort limits on that channel are blind. Arm it only while the drive is on. A channel
    that has never changed (nothing connected, or no response at all) is not flagged."""

    def __init__(self, names: list[str], window_samples: int):
        self.names = list(names)
        self.window = max(2, int(window_samples))
        self._value = np.full(len(names), np.nan)
        self._since = np.zeros(len(names), dtype=np.int64)
        self._moved = np.zeros(len(names), dtype=bool)

    def update(self, volts: np.ndarray, armed: bool) -> list[tuple[str, str]]:
        """One block ``volts`` (n, n_ch); all channels at once (a few array operations per block)."""
        volts = np.asarray(volts, dtype=float)
        if volts.shape[0] == 0:
            return []
        return self.update_columns(np.ascontiguousarray(volts.T), armed)

    def update_columns(self, columns: np.ndarray, armed: bool,
                       constant: np.ndarray | None = None) -> list[tuple[str, str]]:
        """:meth:`update` of a block given channel by channel, ``columns`` (n_ch, n), n >= 1;
        ``constant`` (n_ch,) bool: which channels hold one value throughout, if the caller knows
        (max == min of a finite block)."""
        n = columns.shape[1]
        first, last = columns[:, 0], columns[:, -1]
        tail = np.argmax(columns[:, ::-1] != last[:, None], axis=1)  # the run of equal samples at the end
        const = np.all(columns == first[:, None], axis=1) if constant is None else constant  # one value
        if not const.any():  # every channel moved within the block (as a rule)
            self._moved[:] = True
            self._since, self._value = tail, last.copy()
            if self.window >= n:  # so every run is shorter than the block, and than the window
                return []
        else:
            same = const & (first == self._value)  # ... and the value it was stuck at before
            self._moved |= ~const | (~np.isnan(self._value) & (first != self._value))
            # unchanged since: the block and before / the block / the run of equal samples at its end
            self._since = np.where(same, self._since + n, np.where(const, n, tail))
            self._value = np.where(same, self._value, np.where(const, first, last))
        if not armed:
            return []
        return [("stuck", f"{self.names[i]}: reading stuck at {self._value[i]:.6g} V for {self._since[i]} samples")
                for i in np.flatnonzero(self._moved & (self._since >= self.window))]


class LevelRamp:
    """The drive level as a function of the sample index: raised-cosine transitions.

    ``set(target, at, n)`` starts a transition from the present level at sample ``at`` to
    ``target`` over ``n`` samples; ``factor(index)`` returns the level (n,) for sample indices.
    Only the latest transition matters: it starts from wherever the previous one had got to."""

    def __init__(self, level: float = 1.0):
        self._from = self._to = float(level)
        self._at, self._n = 0, 0

    @property
    def target(self) -> float:
        return self._to

    def level_at(self, index: int) -> float:
        return float(self.factor(np.array([index]))[0])

    def set(self, target: float, at: int, n_samples: int) -> None:
        start = self.level_at(at)
        self._from, self._to, self._at, self._n = start, float(target), int(at), max(0, int(n_samples))

    def factor(self, index: np.ndarray) -> np.ndarray:
        i = np.asarray(index, dtype=float)
        if self._n <= 0:
            return np.where(i < self._at, self._from, self._to)
        x = np.clip((i - self._at + 1) / self._n, 0.0, 1.0)
        shape = 0.5 * (1 - np.cos(np.pi * x))
        return self._from + (self._to - self._from) * shape

    def done_at(self) -> int:
        """First sample index at which the present transition is complete."""
        return self._at + max(self._n - 1, 0)
