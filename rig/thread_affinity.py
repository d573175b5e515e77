"""A virtual-clock session's process on one CPU core.

The session's output, input and recorder threads share Python's interpreter lock with every
other thread of the process (a live view, the progress display). On the virtual clock nothing
waits for a device: the threads hand the lock to each other every block (the twin's numpy
calls, h5py and the queues let go of it and take it back many times a block). When the threads
sit on different cores every hand-over wakes a thread on the other core, and on this project's
2-core machine that cost more than the session's work: a 120 s default session with a 30 Hz
viewer thread took 2.0-3.5 CPU seconds and 1.8-3.1 s of wall time on two cores, 1.2-1.6 of each
on one (docs/performance.md, issue 20). A real-time session is left alone: its threads spend
most of their time waiting for the device.

:func:`one_core` moves every thread of the process to the core the caller is running on for the
length of a ``with`` block (threads started inside inherit it from their creator) and gives each
thread its affinity back on exit (a thread started inside gets the caller's). Where the platform
has no affinity call (macOS, Windows) or the process may use one core only, it does nothing.
"""
from __future__ import annotations

import contextlib
import os

TASKS = "/proc/self/task"


def current_cpu() -> int | None:
    """The CPU the calling thread last ran on (Linux ``/proc/thread-self/stat``), or None."""
    try:
        with open("/proc/thread-self/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
        return int(fields[36])  # field 39 of stat(5), "processor"; fields[0] is field 3
    except (OSError, IndexError, ValueError):
        return None


def thread_ids() -> list[int]:
    """Kernel thread ids of this process (Linux); [] where there is no ``/proc``."""
    try:
        return [int(t) for t in os.listdir(TASKS)]
    except (OSError, ValueError):
        return []


def _set(tid: int, cpus) -> bool:
    try:
        os.sched_setaffinity(tid, cpus)
        return True
    except OSError:  # the thread has ended meanwhile, or the set is not allowed
        return False


@contextlib.contextmanager
def one_core(enabled: bool = True):
    """Context manager: every thread of the process on one core inside; yields that core's
    number, or None when nothing was changed."""
    if not enabled or not hasattr(os, "sched_setaffinity") or not hasattr(os, "sched_getaffinity"):
        yield None
        return
    try:
        mine = os.sched_getaffinity(0)
    except OSError:
        mine = set()
    tids = thread_ids()
    if len(mine) < 2 or not tids:
        yield None
        return
    saved = {}
    for tid in tids:
        try:
            saved[tid] = os.sched_getaffinity(tid)
        except OSError:
            pass
    core = current_cpu()
    core = core if core in mine else min(mine)
    if not _set(0, {core}):
        yield None
        return
    for tid in saved:
        _set(tid, {core})
    try:
        yield core
    finally:
        for tid in thread_ids():  # the caller among them
            _set(tid, saved.get(tid, mine))
