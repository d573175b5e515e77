"""The session's small types: its states, its result and the live bus to a viewer (:mod:`rig.session`)."""
from __future__ import annotations

import enum
import threading
from dataclasses import dataclass, field

import numpy as np


class State(str, enum.Enum):
    IDLE = "idle"
    PRETEST = "pretest"
    RAMP_UP = "ramp-up"
    RUN = "run"
    RAMP_DOWN = "ramp-down"
    DONE = "done"
    ABORTED = "aborted"


@dataclass
class SessionResult:
    status: str  # "completed" | "aborted"
    abort_reason: str
    n_samples: int
    wall_s: float
    events: list = field(default_factory=list)
    abort_kind: str = ""
    ramp_end_sample: int | None = None  # last commanded sample + 1 after an abort ramp
    recorder: object = None  # set by rig.runner.run_prepared
    amplifier_error: str = ""  # the amplifier could not be confirmed off: the operator must act


class LiveBus:
    """Bounded ring buffer from the input thread to a viewer; never blocks the producer.

    ``push`` appends ``(start_sample, block)``; when full the oldest entry is dropped and
    counted in ``dropped``. ``drain`` returns and removes everything queued."""

    def __init__(self, max_blocks: int = 256):
        from collections import deque

        self._q = deque(maxlen=max_blocks)
        self._lock = threading.Lock()
        self.dropped = 0

    def push(self, start: int, block: np.ndarray) -> None:
        with self._lock:
            if len(self._q) == self._q.maxlen:
                self.dropped += 1
            self._q.append((start, block))

    def drain(self) -> list:
        with self._lock:
            items = list(self._q)
            self._q.clear()
        return items
