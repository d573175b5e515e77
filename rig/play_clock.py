"""How far a real-time device has played, estimated from when the input's blocks came back.

In real time the output may run at most ``lead`` samples ahead of what the device has played:
that bounds how long a drive already handed over keeps playing after an abort
(docs/safety.md). The samples the input has *read* are a lower bound of what has played, but a
poor one while the input thread is late (a burst of work in the controller, a redraw of the live
view, a busy machine): the device plays on and the input catches up from the card's buffer, so
an output paced by the reads alone starves the device although it could have written in time.

A read that returns at host time ``t_k`` with ``a_k`` samples acquired in all says that the
device had played at least ``a_k`` samples at ``t_k``: it started no later than
``s_k = t_k - a_k / fs``. The earliest such bound among the recent reads, ``s``, is the start
the on-time reads imply, and ``(now - s) * fs`` never overstates the play position: a late read
only gives a later bound. Only the reads of the last ``window_s`` count, so that a device clock
slower than the host's (crystal tolerances of 1e-4) can overstate it by no more than
``1e-4 * window_s`` seconds (0.5 ms for the default 5 s).

:class:`PlayClock` is written by the input thread (:meth:`note_read`) and read by the output
thread (:meth:`played`): the estimate is published as one float, read without a lock.
"""
from __future__ import annotations

from collections import deque


class PlayClock:
    """Samples played by a device that plays at ``sample_rate_hz`` from an unknown start.

    ``window_s``: how far back the reads count (host seconds)."""

    def __init__(self, sample_rate_hz: float, window_s: float = 5.0):
        if sample_rate_hz <= 0 or window_s <= 0:
            raise ValueError("PlayClock: sample_rate_hz and window_s must be > 0")
        self.fs = float(sample_rate_hz)
        self.window_s = float(window_s)
        self._bounds: deque[tuple[float, float]] = deque()  # (t_k, s_k) of the reads in the window
        self.start_s: float | None = None  # the earliest start bound in the window; None before a read

    def note_read(self, acquired: int, t_s: float) -> None:
        """The input has ``acquired`` samples in all, the last of them returned at host time ``t_s`` (s)."""
        bound = t_s - acquired / self.fs
        self._bounds.append((t_s, bound))
        while self._bounds[0][0] < t_s - self.window_s:
            self._bounds.popleft()
        self.start_s = min(b for _, b in self._bounds)

    def played(self, now_s: float) -> int:
        """Samples the device has played at least by host time ``now_s`` (0 before the first read)."""
        start = self.start_s
        if start is None:
            return 0
        return max(0, int((now_s - start) * self.fs))

    def seconds_until(self, samples: int, now_s: float) -> float | None:
        """Host seconds from ``now_s`` until :meth:`played` reaches ``samples`` (None before a read)."""
        start = self.start_s
        if start is None:
            return None
        return max(0.0, start + samples / self.fs - now_s)
