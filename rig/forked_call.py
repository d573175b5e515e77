"""A function computed in a forked child while this process goes on; its value comes back.

For independent pieces of pure numerics (``rig reproduce``: the study's second stage while
this process computes the first): :class:`ForkedCall` forks at once, the child computes
``fn()``, pickles the value (or the exception it raised) into a pipe and leaves with
``os._exit``; :meth:`ForkedCall.result` reads it, reaps the child and returns the value or
raises the child's exception here. Closing it before (an error or Ctrl-C in this process)
kills the child. Without fork (see :func:`rig.forked.can_fork`) ``fn()`` runs in this
process when :meth:`~ForkedCall.result` is called: the value is the same either way.
"""
from __future__ import annotations

import os
import pickle
import signal
import sys
from typing import Callable

from rig.forked import HELD_ACROSS_FORK, can_fork


class ForkedCall:
    """``fn()`` in a forked child (``parallel`` and :func:`rig.forked.can_fork`), else here on
    :meth:`result`. ``what`` names the work in the error raised when the child dies without an
    answer. Use as a context manager (or call :meth:`close`) so that the child never outlives it."""

    def __init__(self, fn: Callable[[], object], what: str, parallel: bool = True):
        self._fn, self._what, self._pid, self._read = fn, what, None, None
        if not (parallel and can_fork()):
            return
        read_end, write_end = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_ACROSS_FORK)  # see rig.forked
        try:
            pid = os.fork()
        except BaseException:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            os.close(read_end)
            os.close(write_end)
            raise
        if pid == 0:  # the child: compute, answer, leave without the parent's exit handlers
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            os.close(read_end)
            code = 0
            try:
                try:
                    answer = pickle.dumps(("value", fn()), protocol=pickle.HIGHEST_PROTOCOL)
                except BaseException as exc:  # noqa: BLE001 - raised again in the parent
                    code = 1
                    try:
                        answer = pickle.dumps(("error", exc), protocol=pickle.HIGHEST_PROTOCOL)
                    except Exception:  # noqa: BLE001 - an exception that does not pickle
                        answer = pickle.dumps(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))
                with os.fdopen(write_end, "wb") as pipe:
                    pipe.write(answer)
            finally:
                os._exit(code)
        os.close(write_end)
        self._pid, self._read = pid, read_end
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    @property
    def forked(self) -> bool:
        """True while a child computes (or holds) the value."""
        return self._pid is not None

    def result(self):
        """The value of ``fn()``; the child's exception is raised here."""
        if self._pid is None:
            return self._fn()
        read_end, self._read = self._read, None
        with os.fdopen(read_end, "rb") as pipe:
            answer = pipe.read()
        _, status = os.waitpid(self._pid, 0)
        self._pid = None
        if not answer:
            raise OSError(f"{self._what}: the child computing it died "
                          f"(exit status {os.waitstatus_to_exitcode(status)})")
        kind, payload = pickle.loads(answer)
        if kind == "error":
            raise payload
        return payload

    def close(self) -> None:
        """Kill and reap the child if it has not answered (nothing is left running)."""
        if self._read is not None:
            os.close(self._read)
            self._read = None
        if self._pid is not None:
            pid, self._pid = self._pid, None
            try:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
            except OSError:
                pass

    def __enter__(self) -> "ForkedCall":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
