"""rig.block_checks: the session's fused per-block checks give the verdicts of the separate checks.

The reference is the check sequence the session ran before the checks shared one set of column
statistics, built from the separately written functions of rig.safety and rig.health
(``check_block`` on the block, ``RmsWindow.update``, ``HealthMonitor.update`` with its two-pass
sums) and, for stuck channels, the rule applied sample by sample (:class:`StuckByRuns`); the
array form of the stuck rule (``StuckDetector.update``) is checked against the same."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rig.block_checks import BlockChecker, column_stats
from rig.health import HealthMonitor
from rig.safety import ChannelLimit, RmsWindow, StuckDetector, check_block

FS = 2000.0
BLOCK = 200


class StuckByRuns:
    """The stuck rule sample by sample: a channel that has ever changed from one sample to the
    next and whose latest run of equal samples is ``window`` long or longer is stuck."""

    def __init__(self, names, window):
        self.names, self.window = names, window
        self.last = [None] * len(names)
        self.run = [0] * len(names)
        self.moved = [False] * len(names)

    def update(self, volts):
        for i in range(len(self.names)):
            for x in volts[:, i].tolist():
                if x == self.last[i]:
                    self.run[i] += 1
                else:
                    self.moved[i] = self.moved[i] or self.last[i] is not None
                    self.last[i], self.run[i] = x, 1
        return [("stuck", f"{name}: reading stuck at {self.last[i]:.6g} V for {self.run[i]} samples")
                for i, name in enumerate(self.names) if self.moved[i] and self.run[i] >= self.window]


class SeparateChecks:
    """The session's checks one by one, each reducing the block itself (stuck: sample by sample)."""

    def __init__(self, limits, fs, rms_window_s, stuck_window_s):
        self.limits = limits
        self.peak_limits = [dataclasses.replace(lim, rms_units=None) for lim in limits]
        self.rms = RmsWindow(int(round(rms_window_s * fs)))
        self.window_s = self.rms.window / fs
        self.stuck = StuckByRuns([lim.name for lim in limits], int(round(stuck_window_s * fs)))
        self.health = HealthMonitor([lim.name for lim in limits], fs)

    def check(self, volts, drive):
        rms_v = self.rms.update(volts) if np.all(np.isfinite(volts)) else None
        found = check_block(self.peak_limits, volts)
        if rms_v is None:
            return found, []
        for i, lim in enumerate(self.limits):
            units = rms_v[i] / lim.sensitivity_v_per_unit
            if lim.rms_units is not None and units > lim.rms_units:
                found.append(("limit", f"{lim.name}: rms {units:.4g} {lim.unit} over the last {self.window_s:g} s "
                                       f"exceeds the abort limit {lim.rms_units:g} {lim.unit}"))
        stuck = self.stuck.update(volts)
        for _, detail in stuck:
            self.health.mark(detail.split(":", 1)[0], "stuck")
        return found + stuck, self.health.update(volts, drive)


LIMITS = [
    ChannelLimit("quiet", 0.1, 10.0, None, None, "m/s^2"),
    ChannelLimit("peaky", 0.1, 10.0, 30.0, None, "m/s^2"),
    ChannelLimit("rms", 0.05, 5.0, None, 8.0, "m/s^2"),
    ChannelLimit("both", 0.1, 2.0, 15.0, 6.0, "m/s^2"),
    ChannelLimit("sensor", 0.1, 10.0, 100.0, 100.0, "m/s^2"),
]


def session_blocks(seed: int, n_blocks: int = 120):
    """Input blocks (BLOCK, 5) V and drive blocks (BLOCK, 2) V of a made-up session: responses
    proportional to the drive with noise, a level that wanders through the limits, one channel that
    rails, one that freezes, one that goes dead, and an occasional NaN or infinity."""
    rng = np.random.default_rng(seed)
    gains = np.array([0.5, 1.0, 0.6, 0.4, 0.8])
    freeze_at, dead_at, rail_at = rng.integers(30, 90, 3)
    for b in range(n_blocks):
        level = 0.2 + 2.5 * abs(np.sin(b / 17.0 + seed))
        drive = level * rng.standard_normal((BLOCK, 2))
        volts = drive.mean(axis=1, keepdims=True) * gains + 2e-3 * rng.standard_normal((BLOCK, 5))
        if b >= freeze_at:
            volts[:, 4] = 0.3125  # a frozen conditioner: one value from here on
        if b >= dead_at:
            volts[:, 0] = 2e-3 * rng.standard_normal(BLOCK)  # a broken cable: only the noise floor
        if b == rail_at:
            volts[rng.integers(BLOCK), 3] = 2.0
        if rng.random() < 0.04:
            volts[rng.integers(BLOCK), rng.integers(5)] = rng.choice([np.nan, np.inf, -np.inf])
        yield volts, (drive if rng.random() > 0.05 else None)


@pytest.mark.parametrize("stuck_window_s", [0.4, 0.05])  # longer and shorter than a block
@pytest.mark.parametrize("seed", range(4))
def test_fused_checks_give_the_verdicts_of_the_separate_checks(seed, stuck_window_s):
    fused = BlockChecker(LIMITS, FS, rms_window_s=0.5, stuck_window_s=stuck_window_s)
    separate = SeparateChecks(LIMITS, FS, rms_window_s=0.5, stuck_window_s=stuck_window_s)
    kinds = set()
    for b, (volts, drive) in enumerate(session_blocks(seed)):
        got, want = fused.check(volts, drive), separate.check(volts, drive)
        assert got == want, f"block {b}"
        assert fused.health.status == separate.health.status, f"block {b}"
        kinds.update(k for k, _ in got[0])
        kinds.update("dead" for _ in got[1])
    assert {"nan", "over-range", "limit", "stuck", "dead"} <= kinds  # the blocks exercised every check


def test_column_stats_against_numpy_and_the_finite_rule():
    rng = np.random.default_rng(3)
    v = rng.standard_normal((257, 4))
    s = column_stats(v)
    np.testing.assert_allclose(s.total, v.sum(axis=0), rtol=1e-12)
    np.testing.assert_allclose(s.sum_sq, (v**2).sum(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(s.peak, np.abs(v).max(axis=0))
    assert s.finite
    for bad in (np.nan, np.inf):
        w = v.copy()
        w[100, 2] = bad
        assert not column_stats(w).finite
    pair = v.copy()
    pair[5, 1], pair[9, 1] = np.inf, -np.inf  # their sum is NaN: still non-finite
    assert not column_stats(pair).finite
    huge = np.full((10, 2), 1e308)  # finite samples whose sum overflows: still finite
    assert column_stats(huge).finite


@pytest.mark.parametrize("window", [50, 300])
def test_stuck_detector_follows_the_rule_sample_by_sample(window):
    rng = np.random.default_rng(window)
    names = ["a", "b", "c"]
    det, ref = StuckDetector(names, window), StuckByRuns(names, max(2, window))
    value, flagged = np.zeros(3), 0
    for b in range(60):
        blk = rng.standard_normal((100, 3))
        for i in range(3):  # runs of a held value that start and end anywhere, across block edges
            u = rng.random()
            if u < 0.35:  # the whole block held (at the value before, or at a new one)
                blk[:, i] = value[i] if rng.random() < 0.8 else rng.standard_normal()
            elif u < 0.7:
                a, z = sorted(rng.integers(0, 101, 2))
                blk[a:z, i] = value[i] if rng.random() < 0.5 else rng.standard_normal()
            value[i] = blk[-1, i]
        got = det.update(blk, armed=True)
        assert got == ref.update(blk), f"block {b}"
        flagged += len(got)
    assert flagged >= 3  # the stream held channels long enough to be flagged
