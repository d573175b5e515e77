"""Independent real ``rig`` processes of a module's tests, started up front two at a time.

A test module whose tests each run their own ``python -m rig ...`` (processes that depend on
nothing but their inputs and that no timing assertion watches) lists them in a module-scoped
fixture; they then run side by side on the machine's two cores while pytest waits, instead of
one after the other, and each test takes its own finished process::

    @pytest.fixture(scope="module")
    def procs(tmp_path_factory):
        with Prestarted({"help": ("--help",), "bad": ("run", "--duration", "-1")}) as started:
            yield started

    def test_help(procs):
        assert procs["help"].returncode == 0

Each process is still a plain ``python -m rig`` as :func:`tests.conftest.run_rig` starts it (its
own interpreter, exit status and stderr), with the environment of :func:`tests.conftest.rig_env`
as it was when the fixture listed the jobs (a test that changes ``os.environ`` later does not
reach them); only the waiting is shared. Jobs start in the order given, so list them in the order
of the tests that use them.
"""
from __future__ import annotations

import subprocess
import sys
from concurrent.futures import Future, ThreadPoolExecutor

from tests.conftest import rig_env


def _run(args: tuple, env: dict, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rig", *map(str, args)], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout, stdin=subprocess.DEVNULL)


#: processes at once: the CI machine's cores (pytest itself only waits meanwhile)
WORKERS = 2


class Prestarted:
    """``{name: args}`` (or ``{name: Job(args, cwd=...)}``) run as
    ``python -m rig ARGS``; ``started[name]`` waits for that one and returns its
    :class:`subprocess.CompletedProcess`."""

    def __init__(self, jobs: dict, workers: int = WORKERS):
        self._pool = ThreadPoolExecutor(max_workers=workers)
        self._futures: dict[str, Future] = {}
        env = rig_env()
        for name, job in jobs.items():
            args, kwargs = job if isinstance(job, Job) else (tuple(job), {})
            self._futures[name] = self._pool.submit(_run, args, env, **kwargs)

    def __getitem__(self, name: str) -> subprocess.CompletedProcess:
        return self._futures[name].result()

    def close(self) -> None:
        """Drop the jobs not started yet; wait for the running ones (each has its timeout, 300 s unless given)."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> "Prestarted":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Job(tuple):
    """``Job(args, cwd=..., timeout=...)``: a job with a working folder or its own timeout (s)."""

    def __new__(cls, args, **kwargs):
        return super().__new__(cls, (tuple(args), kwargs))
