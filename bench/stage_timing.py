"""Per-stage cost of a running session: CPU and wall time of each call the session threads make.

:func:`instrument` wraps, on one :class:`rig.session.SessionRunner` instance (through
``run_prepared(..., runner_hook=...)``), the calls its threads make per block: the drive source
(``excitation.block``), the output (``backend.ao.write``), the input (``backend.ai.read``: on the
simulated rig the twin plant, noise and ADC; with ``--realtime`` also the wait for the wall
clock), the safety and health checks (``_check``), the live bus (``push``), the controller's
feedback, the recorder's writes (``write_input`` / ``write_output``, flushes included) and its
events. Each wrapper adds the call's thread CPU time (``time.thread_time``, waits excluded)
and wall time (``time.perf_counter``). Nothing is changed in the session but the timing.
"""
from __future__ import annotations

import threading
import time
from collections import defaultdict

#: stage name -> (attribute path on the runner, method name)
STAGES = {
    "drive source (excitation.block)": ("excitation", "block"),
    "output (ao.write)": ("backend.ao", "write"),
    "input (ai.read: twin plant, noise, ADC)": ("backend.ai", "read"),
    "safety + health checks": (None, "_check"),
    "live bus push": ("live_bus", "push"),
    "controller feedback": (None, "feedback"),
    "recorder write_input": ("recorder", "write_input"),
    "recorder write_output": ("recorder", "write_output"),
    "recorder event": ("recorder", "event"),
}
MACHINERY = ("safety + health checks", "live bus push", "recorder write_input", "recorder write_output",
             "recorder event", "output (ao.write)")  # the session's own cost (no plant, no drive synthesis)


class StageTimes:
    """Accumulated (calls, cpu_s, wall_s) per stage; thread-safe."""

    def __init__(self):
        self._lock = threading.Lock()
        self.calls: dict[str, int] = defaultdict(int)
        self.cpu_s: dict[str, float] = defaultdict(float)
        self.wall_s: dict[str, float] = defaultdict(float)
        self.max_wall_s: dict[str, float] = defaultdict(float)  # the slowest single call

    def wrap(self, name: str, fn):
        def timed(*args, **kwargs):
            c0, w0 = time.thread_time(), time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                c1, w1 = time.thread_time(), time.perf_counter()
                with self._lock:
                    self.calls[name] += 1
                    self.cpu_s[name] += c1 - c0
                    self.wall_s[name] += w1 - w0
                    self.max_wall_s[name] = max(self.max_wall_s[name], w1 - w0)
        return timed

    def per_block_ms(self, n_blocks: int) -> dict[str, dict]:
        """{stage: {"calls", "cpu_ms_per_block", "wall_ms_per_block", "max_wall_ms"}} over ``n_blocks``
        blocks (``max_wall_ms``: the slowest single call)."""
        n = max(1, int(n_blocks))
        return {k: {"calls": self.calls[k], "cpu_ms_per_block": round(1e3 * self.cpu_s[k] / n, 4),
                    "wall_ms_per_block": round(1e3 * self.wall_s[k] / n, 4),
                    "max_wall_ms": round(1e3 * self.max_wall_s[k], 3)} for k in self.calls}

    def machinery_cpu_s(self) -> float:
        return sum(self.cpu_s[k] for k in MACHINERY if k in self.cpu_s)


def _resolve(runner, path: str | None):
    obj = runner
    for part in (path.split(".") if path else ()):
        obj = getattr(obj, part, None)
        if obj is None:
            return None
    return obj


def instrument(runner, times: StageTimes) -> None:
    """Wrap the per-block calls of ``runner`` (call from a ``runner_hook``, before ``run``)."""
    for name, (path, attr) in STAGES.items():
        owner = _resolve(runner, path)
        fn = getattr(owner, attr, None) if owner is not None else None
        if fn is None:
            continue
        setattr(owner, attr, times.wrap(name, fn))
