"""Every check the session makes on one acquired input block, from one set of column statistics.

The session checks each input block for non-finite samples, over-range, the peak and rms abort
limits (:mod:`rig.safety`), stuck channels (:class:`rig.safety.StuckDetector`) and dead ones
(:class:`rig.health.HealthMonitor`). Each of those needs a few per-channel reductions of the
same block (sum, sum of squares, max, min); :func:`column_stats` computes them once and every
check reads them, instead of each reducing the block again (at 2 kHz and 200-sample blocks the
session makes ten such checks a second per block of work of the twin, so their fixed numpy cost
was a third of the session machinery: issue 20). The verdicts are those of the separate checks:
``tests/rig/test_block_checks.py`` compares them on random, railed, stuck, dead and non-finite
blocks.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.health import HealthMonitor
from rig.safety import (OVER_RANGE_FRACTION, ChannelLimit, RmsWindow, StuckDetector, limit_violations,
                         non_finite_violation)


@dataclass(frozen=True)
class ColumnStats:
    """Per-channel statistics of one block ``volts`` (n, n_ch): ``columns`` (n_ch, n) the block
    channel by channel (contiguous: each reduction runs along memory), ``total``, ``sum_sq``
    (V, V^2), ``high``, ``low`` (V) all (n_ch,); ``finite``: every sample finite (when it is
    False the other fields are not meaningful)."""

    n: int
    finite: bool
    columns: np.ndarray
    total: np.ndarray
    sum_sq: np.ndarray
    high: np.ndarray
    low: np.ndarray

    @property
    def peak(self) -> np.ndarray:
        """Largest |volts| per channel (n_ch,)."""
        return np.maximum(self.high, -self.low)


def column_stats(volts: np.ndarray) -> ColumnStats:
    """:class:`ColumnStats` of ``volts`` (n, n_ch) V, n >= 1: one transposed copy, four reductions.

    A block is finite when its channel sums are (a NaN or an infinity makes its channel's sum
    non-finite); a sum that overflowed is told apart by looking at the samples themselves."""
    cols = np.ascontiguousarray(np.asarray(volts, dtype=float).T)
    with np.errstate(invalid="ignore", over="ignore"):  # inf - inf, an overflow: told apart below
        total = np.add.reduce(cols, axis=1)
    finite = bool(np.isfinite(total).all()) or bool(np.isfinite(cols).all())
    return ColumnStats(cols.shape[1], finite, cols, total, np.einsum("ij,ij->i", cols, cols),
                       np.maximum.reduce(cols, axis=1), np.minimum.reduce(cols, axis=1))


class BlockChecker:
    """The session's input checks over its ``limits`` (one :class:`rig.safety.ChannelLimit` per
    input column) at ``fs`` Hz: rms over ``rms_window_s``, stuck over ``stuck_window_s``, the
    dead-channel monitor (``health``, its ``status`` read by the live view)."""

    def __init__(self, limits: list[ChannelLimit], fs: float, rms_window_s: float, stuck_window_s: float):
        self.limits, self.fs = list(limits), float(fs)
        names = [lim.name for lim in self.limits]
        self.rms = RmsWindow(int(round(rms_window_s * self.fs)))
        self.stuck = StuckDetector(names, int(round(stuck_window_s * self.fs)))
        self.health = HealthMonitor(names, self.fs)
        self._rms_limit = np.array([np.inf if lim.rms_units is None else lim.rms_units for lim in self.limits])
        self._sensitivity = np.array([lim.sensitivity_v_per_unit for lim in self.limits], dtype=float)

    def check(self, volts: np.ndarray, drive_volts: np.ndarray | None) -> tuple[list, list]:
        """One block ``volts`` (n, n_ch) V and the drive commanded for its samples ``drive_volts``
        (n, n_out) V or None. Returns ``(violations, dead)``: violations ``[(kind, detail)]`` in
        the order the separate checks give them (non-finite or over-range/peak, rms, stuck), and
        the newly dead channels ``[(name, detail)]`` (:meth:`HealthMonitor.update`)."""
        if len(volts) == 0:
            return [], []
        stats = column_stats(volts)
        if not stats.finite:  # the exact per-channel report; nothing else can be judged
            return [non_finite_violation(self.limits, volts)], []
        found = limit_violations(self.limits, stats.peak, OVER_RANGE_FRACTION)  # rms: over the window, below
        rms_v = self.rms.add(stats.sum_sq, stats.n)
        rms_units = rms_v / self._sensitivity
        over = rms_units > self._rms_limit
        for i in (np.flatnonzero(over) if over.any() else ()):
            lim = self.limits[i]
            found.append(("limit", f"{lim.name}: rms {rms_units[i]:.4g} {lim.unit} over the last "
                                   f"{self.rms.window / self.fs:g} s exceeds the abort limit "
                                   f"{lim.rms_units:g} {lim.unit}"))
        stuck = self.stuck.update_columns(stats.columns, True, constant=stats.high == stats.low)
        for _, detail in stuck:
            self.health.mark(detail.split(":", 1)[0], "stuck")
        found += stuck
        return found, self.health.update(volts, drive_volts, stats=stats)
