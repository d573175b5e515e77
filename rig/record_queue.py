"""The bounded queue from the session's output and input threads to its recorder thread.

:class:`queue.Queue` wakes a waiting consumer on every ``put``: the recorder, faster than the
blocks arrive, waits again after each one, so a session on the virtual clock paid two thread
wake-ups (and two hand-overs of the interpreter lock, taken from the thread running the twin)
per block. :class:`RecordQueue` keeps the same contract - at most ``maxsize`` items, ``put``
waits up to its timeout for room and then raises :class:`queue.Full`, ``get`` raises
:class:`queue.Empty` after its timeout - but wakes the consumer once per ``wake_items`` items,
when it is full, for the end marker (``None``) or once the oldest waiting item is ``wake_s``
old, whichever comes first; a consumer that returns to ``get`` with items waiting takes the next
one at once. So the recorder works through the queue in batches; no item waits more than about
``wake_s`` (20 ms) longer than it did, which the recorder's half-second flush interval dwarfs.
"""
from __future__ import annotations

import queue
import threading
import time
from collections import deque

WAKE_ITEMS = 8  # items that wake the consumer (at most a quarter of the queue)
WAKE_S = 0.02  # the longest an item waits for the consumer beyond the queue's own backlog (s)


class RecordQueue:
    """FIFO of at most ``maxsize`` items; ``put(item, timeout)`` / ``get(timeout)`` as
    :class:`queue.Queue` (timeouts in seconds), the consumer woken in batches (module docstring)."""

    def __init__(self, maxsize: int, wake_items: int = WAKE_ITEMS, wake_s: float = WAKE_S):
        self.maxsize = max(1, int(maxsize))
        self.wake_items = max(1, min(int(wake_items), self.maxsize // 4))
        self.wake_s = float(wake_s)
        self._items: deque = deque()
        self._oldest_t = 0.0  # when the oldest waiting item was put (monotonic s)
        lock = threading.Lock()
        self._not_empty = threading.Condition(lock)
        self._not_full = threading.Condition(lock)

    def qsize(self) -> int:
        with self._not_empty:
            return len(self._items)

    def put(self, item, timeout: float | None = None) -> None:
        """Append ``item``; when full wait up to ``timeout`` s (None: for ever), then raise queue.Full."""
        with self._not_full:
            if len(self._items) >= self.maxsize:
                deadline = None if timeout is None else time.monotonic() + max(0.0, float(timeout))
                while len(self._items) >= self.maxsize:
                    left = None if deadline is None else deadline - time.monotonic()
                    if left is not None and left <= 0:
                        raise queue.Full
                    self._not_empty.notify()  # full: the consumer must run (it was woken already)
                    self._not_full.wait(left)
            now = time.monotonic()
            if not self._items:
                self._oldest_t = now
            self._items.append(item)
            n = len(self._items)
            if (n >= self.wake_items or item is None or n >= self.maxsize
                    or now - self._oldest_t >= self.wake_s):
                self._not_empty.notify()

    def get(self, timeout: float | None = None):
        """The oldest item; with none waiting, wait up to ``timeout`` s (None: for ever), then raise
        queue.Empty. Items that are waiting but have not woken the consumer are taken when their
        oldest is ``wake_s`` old."""
        with self._not_empty:
            deadline = None if timeout is None else time.monotonic() + max(0.0, float(timeout))
            while not self._items:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise queue.Empty
                self._not_empty.wait(self.wake_s if left is None else min(left, self.wake_s))
            item = self._items.popleft()
            self._not_full.notify()
            return item
