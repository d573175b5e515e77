"""One BLAS thread while a session runs.

A session works on small blocks (a few hundred samples, a few dozen states) in several Python
threads at once: the output, input and recorder threads, the controller and the live view.
OpenBLAS's own worker threads buy nothing at these sizes and, on a machine with few cores,
compete with the session's threads for them: on 2 busy cores the simulated rig's twin plant
ran about 8x slower in CPU time with OpenBLAS on two threads than on one (docs/performance.md,
"Session at scale"). :func:`one_blas_thread` limits every loaded BLAS library to one thread for
the duration of a ``with`` block (``threadpoolctl``) and restores the previous setting after.
"""
from __future__ import annotations

import contextlib


def one_blas_thread():
    """Context manager: BLAS on one thread inside, the previous limits restored on exit.

    Without ``threadpoolctl`` (a dependency, but absent from a bare environment) it does nothing."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")
