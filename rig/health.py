"""Channel health during a session: dead, stuck and railed inputs, in every state.

A sensor can fail without producing a value a limit would catch: a broken cable leaves only
the converter's noise floor (``dead``), a frozen conditioner repeats one value (``stuck``,
:class:`rig.safety.StuckDetector`), an open IEPE input sits at its rail (``over-range``,
:func:`rig.safety.check_block`). :class:`HealthMonitor` watches for ``dead`` from running
statistics, in every state of the session (the fades and the abort ramp included):

- every input block is summed into windows of ``window_s`` (0.5 s): the response rms of each
  channel (each block's mean removed), its *noise level* (the rms of the sample-to-sample
  differences over sqrt 2: white noise passes, a drive far below the sample rate hardly
  does) and the rms of the commanded drive over the same samples;
- the **noise floor** of a channel is the lowest block noise level seen so far (the session
  starts at zero drive; a pre-test value can be given instead); the **gain** of a channel is
  the median ratio response rms / drive rms over its first ``learn_windows`` healthy windows;
- the **expected level** of a window is ``gain x drive rms``. A channel whose expected level is
  at least ``min_snr`` (10) times its noise floor, but whose response is below ``dead_ratio``
  (0.1, i.e. 20 dB down) of it *and* whose noise level is within 3 x its floor, for
  ``confirm_windows`` (2) windows in a row, is ``dead``. The drive is scaled by the ramps, so
  the rule holds during the fades; at a drive too low to tell nothing is judged.

A channel is an *abort channel* when it carries an abort limit (``abort_peak_units`` or
``abort_rms_units``): its limits are blind when it is dead, so the session aborts; on any other
channel a ``health`` warning event is recorded and the session goes on. ``status`` holds the
present verdict per channel ("ok", "dead", "stuck", "learning") for the live view.
"""
from __future__ import annotations

import statistics

import numpy as np


class HealthMonitor:
    """Dead-channel detection; ``names`` (n_ch,), ``fs`` (Hz); ``noise_floor_v``: optional
    (n_ch,) pre-test noise floors (V rms), else learned from the quietest block."""

    def __init__(self, names: list[str], fs: float, window_s: float = 0.5, min_snr: float = 10.0,
                 dead_ratio: float = 0.1, confirm_windows: int = 2, learn_windows: int = 20,
                 noise_floor_v: np.ndarray | None = None):
        self.names = list(names)
        n = len(self.names)
        self.window = max(1, int(round(window_s * fs)))
        self.min_snr, self.dead_ratio = float(min_snr), float(dead_ratio)
        self.confirm, self.learn = max(1, int(confirm_windows)), max(1, int(learn_windows))
        self.floor = np.full(n, np.inf) if noise_floor_v is None else np.asarray(noise_floor_v, float).copy()
        self._learn_floor = noise_floor_v is None
        self._ratios: list[list[float]] = [[] for _ in range(n)]
        self._sq = np.zeros(n)
        self._dsq = np.zeros(n)
        self._dn = 0
        self._drive_sq = 0.0
        self._count = 0
        self._low = np.zeros(n, dtype=int)
        self.status = {name: "learning" for name in self.names}
        self._flagged: set[str] = set()

    def gain(self, i: int) -> float:
        r = self._ratios[i]
        return float(statistics.median(r)) if r else float("nan")  # np.median's value, without its overhead

    def update(self, volts: np.ndarray, drive_volts: np.ndarray | None, stats=None) -> list[tuple[str, str]]:
        """One input block ``volts`` (n, n_ch) and the drive commanded for the same samples
        ``drive_volts`` (n, n_out) or None (unknown); returns the newly dead channels as
        ``[(name, detail)]`` (each channel is reported once). ``stats``: the block's
        :class:`rig.block_checks.ColumnStats`, if the caller has them (the sums are not redone)."""
        v = np.asarray(volts, dtype=float)
        if v.size == 0 or not (np.all(np.isfinite(v)) if stats is None else stats.finite):
            return []
        if stats is None:
            sq = np.sum((v - np.add.reduce(v, axis=0) / len(v)) ** 2, axis=0)  # v.mean(axis=0), bit for bit
            dsq = np.sum(np.diff(v, axis=0) ** 2, axis=0) / 2.0  # white noise: the variance per sample
        else:  # the same sums from the block's: sum (v - mean)^2 = sum v^2 - (sum v)^2 / n, channel by channel
            sq = np.maximum(stats.sum_sq - stats.total**2 / len(v), 0.0)
            step = stats.columns[:, 1:] - stats.columns[:, :-1]
            dsq = np.einsum("ij,ij->i", step, step) / 2.0
        if self._learn_floor and len(v) >= 2:
            self.floor = np.minimum(self.floor, np.sqrt(dsq / (len(v) - 1)))
        if drive_volts is None:
            return []
        self._sq += sq
        self._dsq += dsq
        self._dn += max(len(v) - 1, 0)
        d = np.asarray(drive_volts, dtype=float).ravel()
        self._drive_sq += float(d @ d) / max(1, drive_volts.shape[1])
        self._count += len(v)
        if self._count < self.window:
            return []
        rms = np.sqrt(self._sq / self._count)
        noise = np.sqrt(self._dsq / max(self._dn, 1))
        drive = np.sqrt(self._drive_sq / self._count)
        self._sq[:], self._dsq[:], self._dn, self._drive_sq, self._count = 0.0, 0.0, 0, 0.0, 0
        return self._judge(rms, noise, drive)

    def _judge(self, rms: np.ndarray, noise: np.ndarray, drive: float) -> list[tuple[str, str]]:
        found = []
        for i, name in enumerate(self.names):
            if name in self._flagged:
                continue
            floor = self.floor[i] if np.isfinite(self.floor[i]) and self.floor[i] > 0 else 0.0
            g = self.gain(i)
            expected = g * drive if np.isfinite(g) else float("nan")
            if not (np.isfinite(expected) and floor > 0 and expected >= self.min_snr * floor):
                # nothing to compare with yet: learn the gain where the response stands out of the floor
                if drive > 0 and floor > 0 and rms[i] >= self.min_snr * floor and len(self._ratios[i]) < self.learn:
                    self._ratios[i].append(rms[i] / drive)
                    self.status[name] = "ok" if len(self._ratios[i]) >= 2 else "learning"
                continue
            if rms[i] < self.dead_ratio * expected and noise[i] < 3.0 * floor:
                self._low[i] += 1
                if self._low[i] >= self.confirm:
                    self._flagged.add(name)
                    self.status[name] = "dead"
                    found.append((name, f"{name}: dead: {rms[i]:.3g} V rms for {self._low[i] * self.window} "
                                        f"samples, only noise (floor {floor:.3g} V rms), where the drive should give "
                                        f"{expected:.3g} V rms"))
                continue
            self._low[i] = 0
            self.status[name] = "ok"
            if len(self._ratios[i]) < self.learn and rms[i] >= 0.3 * expected:
                self._ratios[i].append(rms[i] / drive)
        return found

    def mark(self, name: str, status: str) -> None:
        """Record a verdict found elsewhere (e.g. ``stuck``) for the live view."""
        if name in self.status:
            self.status[name] = status
            self._flagged.add(name)
