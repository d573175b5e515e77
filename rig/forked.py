"""Two pieces of independent work at once: one in this process, one in a forked child.

For drawing figures (matplotlib holds the GIL, so threads would not help): the child
inherits every module already imported and the data, writes its files and leaves with
``os._exit``; this process does its part, then waits. Without ``fork``, with one core, or with
another thread running (its locks would stay held in the child), both run here one after
the other. The result is the same either way.
"""
from __future__ import annotations

import mmap
import os
import signal
import struct
import sys
import threading
from typing import Callable


def can_fork() -> bool:
    """fork exists, two cores, and no other Python thread runs (the child uses no Qt, so the
    native threads of a live view's process do not matter: they are simply absent there)."""
    return hasattr(os, "fork") and (os.cpu_count() or 1) > 1 and threading.active_count() == 1


#: signals held while forking: their Python handlers would otherwise run inside the interpreter's
#: at-fork callbacks (logging's lock release, ...), where the exception a handler raises to stop
#: the work (KeyboardInterrupt) is printed and ignored, and the work goes on
HELD_ACROSS_FORK = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                         if hasattr(signal, name))


def in_two_processes(here: Callable[[], object], there: Callable[[], None], what: str,
                     parallel: bool = True) -> object:
    """Run ``there`` in a forked child while ``here`` runs in this process; returns what
    ``here`` returns. A failure of the child raises OSError naming ``what`` (e.g. the file it
    writes) and the child's error; if ``here`` fails or is interrupted the child is killed."""
    if not (parallel and can_fork()):
        there()
        return here()
    read_end, write_end = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_ACROSS_FORK)  # given back once the child is known
    try:
        pid = os.fork()
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        raise
    if pid == 0:  # the child: its part, then leave without running the parent's exit handlers
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        os.close(read_end)
        code = 0
        try:
            there()
        except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises it
            os.write(write_end, f"{type(exc).__name__}: {exc}".encode("utf-8", "replace")[:2000])
            code = 1
        finally:
            os._exit(code)
    os.close(write_end)
    reaped = False
    try:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a signal held meanwhile is handled here: the child is killed
        result = here()
        with os.fdopen(read_end, "rb") as errors:
            read_end = None
            message = errors.read().decode("utf-8", "replace")
        _, status = os.waitpid(pid, 0)
        reaped = True
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            raise OSError(f"{what}: writing it failed ({message or f'exit status {code}'})")
        return result
    finally:
        if read_end is not None:
            os.close(read_end)
        if not reaped:  # this process failed or was interrupted: the child's work is not wanted
            try:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
            except OSError:
                pass


class Claims:
    """Items ``0 .. n-1`` to be shared out between this process and a child forked after this
    object was made: :meth:`take_front` hands out the lowest item not yet taken,
    :meth:`take_back` the highest, each item once across both processes, so the two take
    work until they meet and the faster one simply takes more. The two counters live in an
    anonymous shared memory page, changed under a process-shared lock."""

    def __init__(self, n: int):
        import multiprocessing

        self._lock = multiprocessing.get_context("fork").Lock()
        self._memory = mmap.mmap(-1, 8)  # int32 next front item, int32 one past the next back item
        struct.pack_into("ii", self._memory, 0, 0, n)

    def _take(self, front: bool) -> int | None:
        with self._lock:
            lo, hi = struct.unpack_from("ii", self._memory, 0)
            if lo >= hi:
                return None
            item = lo if front else hi - 1
            struct.pack_into("ii", self._memory, 0, lo + 1 if front else lo, hi if front else hi - 1)
            return item

    @classmethod
    def if_possible(cls, n: int) -> "Claims | None":
        """Claims over ``n`` items where a child can be forked and a process-shared lock made;
        None otherwise (no fork, or a locked-down /dev/shm): the caller then does all the work."""
        if not can_fork():
            return None
        try:
            return cls(n)
        except OSError:  # no process-shared semaphore here
            return None

    def take_front(self) -> int | None:
        """The lowest item nobody took yet (and it is now taken), or None when all are."""
        return self._take(True)

    def take_back(self) -> int | None:
        """The highest item nobody took yet (and it is now taken), or None when all are."""
        return self._take(False)
