"""The quick look after ``rig run``, in a process started alongside the session.

The analysis after a session (``rig analyze``'s summary, exports, PNG figures and
``report.pdf``) needs scipy.signal, matplotlib and the PDF backend: about 2 s of imports and
first-use set-up on this project's 2-core lab PC, which the session itself does not need.
For a session that runs as fast as the simulated rig can (nothing paces it), ``rig run``
therefore starts ``python -m rig.quicklook`` first. That process imports and warms the
analysis stack on the other core while the session runs, then waits for one request on its
stdin, a JSON line ``{"file", "out_dir", "model_file"}`` naming the completed, closed
session file. It writes the analysis exactly as :func:`rig.analyze_session.analyze` does
(the function is the same) and answers with one JSON line on stdout, ``{"summary": ...}``,
or ``{"error": "..."}``; it leaves without an answer when its stdin closes first (the
session did not complete, or ``rig run`` ended). It never touches the rig.

The parent (:class:`QuickLook`) uses the answer when there is one. Without one - the worker
could not start, died, was killed, or reported an error - the analysis runs in ``rig run``'s
own process as before, so an error is reported the usual way and nothing is lost. A
Ctrl-C or a ``rig run`` that fails stops the worker with SIGTERM: it removes its staging
folder (nothing half-written reaches ``out_dir``) and exits; SIGKILL follows after
:data:`STOP_WAIT_S`.

When it is used (:func:`worth_starting`): the session is not paced by real time (a paced
session lasts its duration anyway, and its cores are left to the acquisition), the analysis
is wanted, and this process has not already imported the analysis stack (a Python session
calling :func:`rig.cli.main` repeatedly, or a test run, is faster in-process).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: seconds a stopped worker gets to remove its staging folder before SIGKILL
STOP_WAIT_S = 5.0
#: modules whose presence means this process already paid for the analysis stack
ANALYSIS_STACK = ("matplotlib.pyplot", "scipy.signal")


def worth_starting(paced: bool, analysis_wanted: bool) -> bool:
    """True when an early worker would shorten ``rig run``: an unpaced session whose analysis is
    wanted, in a process that has not imported :data:`ANALYSIS_STACK` yet."""
    return (analysis_wanted and not paced and bool(sys.executable)
            and not all(m in sys.modules for m in ANALYSIS_STACK))


class QuickLook:
    """The parent's handle on one worker. ``start()`` before the session; ``analyze()`` after a
    completed one (returns the summary, or None: then analyse in-process); ``stop()`` always."""

    def __init__(self):
        self.proc: subprocess.Popen | None = None
        self.started_s = float("nan")
        self.ready_s = float("nan")  # when the worker said it had warmed up, from its start
        self.answer_s = float("nan")  # request to answer, seconds
        self.problem = ""  # why the worker's answer was not used, for --verbose
        self.requested = False  # a request was sent: the worker may be writing the analysis
        self._stderr = None

    def start(self) -> None:
        """Start the worker (never raises: a worker that cannot start is simply not used)."""
        import rig

        env = dict(os.environ)
        root = str(Path(rig.__file__).resolve().parents[1])
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        env.setdefault("MPLBACKEND", "Agg")
        try:
            self._stderr = tempfile.TemporaryFile()
            self.started_s = time.perf_counter()
            self.proc = subprocess.Popen([sys.executable, "-m", "rig.quicklook"], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=self._stderr, env=env, close_fds=True)
        except OSError as exc:
            self.proc, self.problem = None, f"could not start the worker ({exc})"

    def analyze(self, file: str | Path, out_dir: str | Path, model_file: str | None = None) -> dict | None:
        """Send the request and wait for the answer; the summary, or None (see ``problem``)."""
        proc = self.proc
        if proc is None:
            self.problem = self.problem or "no worker"
            return None
        request = json.dumps({"file": str(file), "out_dir": str(out_dir), "model_file": model_file}) + "\n"
        t0 = time.perf_counter()
        self.requested = True
        try:
            out, _ = proc.communicate(request.encode("utf-8"))
        except (OSError, ValueError) as exc:  # the worker died before reading: BrokenPipeError
            self.problem = f"the worker is gone ({type(exc).__name__})"
            self.stop()
            return None
        self.answer_s = time.perf_counter() - t0
        lines = out.decode("utf-8", "replace").splitlines()
        if lines and lines[0].startswith("ready "):
            try:
                self.ready_s = float(lines[0].split()[1])
            except (IndexError, ValueError):
                pass
        try:
            answer = json.loads(lines[-1]) if lines else {}
        except ValueError:
            answer = {}
        if not isinstance(answer, dict):
            answer = {}
        if "summary" in answer and proc.returncode == 0:
            self._relay_stderr()
            return answer["summary"]
        self.problem = answer.get("error") or f"the worker exited {proc.returncode} without an answer"
        return None

    def _relay_stderr(self) -> None:
        """The worker's warnings (if any) on this process's stderr."""
        if self._stderr is None:
            return
        try:
            self._stderr.seek(0)
            text = self._stderr.read().decode("utf-8", "replace").strip()
        except OSError:
            return
        if text:
            print(text, file=sys.stderr)

    def stop(self) -> None:
        """End the worker if it still runs: before a request it holds nothing and is killed at
        once; while analysing, SIGTERM lets it remove its staging folder (SIGKILL after
        :data:`STOP_WAIT_S`)."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            if not self.requested:
                proc.kill()
                proc.wait()
            else:
                proc.terminate()
                try:
                    proc.wait(timeout=STOP_WAIT_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        for pipe in (getattr(proc, "stdin", None), getattr(proc, "stdout", None)):
            try:
                if pipe is not None:
                    pipe.close()
            except OSError:
                pass
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None


def warm() -> None:
    """Import and set up what the analysis needs, before the data exists: the analysis and its
    exports here, matplotlib, the PDF backend and the report modules in
    :func:`rig.report_pages.warm` (its figures without the sample drawing: this warm-up, not the
    session, is the longer of the two on the default run)."""
    import scipy.signal  # noqa: F401

    import rig.analyze_session  # noqa: F401
    import rig.exports  # noqa: F401
    from rig.report_pages import warm as warm_pages

    try:
        import pyuff  # noqa: F401 - the UFF exports
    except ImportError:
        pass
    warm_pages(draw=False)


def _stop_on_sigterm(_signum, _frame):
    raise KeyboardInterrupt  # the staging folder's ``finally`` runs, then the process leaves


def main() -> int:
    """The worker: warm up, wait for one request on stdin, analyse, answer on stdout."""
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    t0 = time.perf_counter()
    out = sys.stdout
    try:
        warm()
        out.write(f"ready {time.perf_counter() - t0:.3f}\n")
        out.flush()
        line = sys.stdin.readline()
        if not line.strip():
            return 0  # stdin closed: no completed session to look at
        request = json.loads(line)
        from rig.analyze_session import analyze

        try:
            summary = analyze(request["file"], request["out_dir"], model_file=request.get("model_file"), probe=False)
        except Exception as exc:  # noqa: BLE001 - the parent analyses again and reports it its way
            out.write(json.dumps({"error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"})
                      + "\n")
            return 1
        out.write(json.dumps({"summary": summary}) + "\n")
        out.flush()
        return 0
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the parent went away
        return 0


if __name__ == "__main__":
    code = main()
    try:
        sys.stdout.flush()
    except (BrokenPipeError, OSError):
        pass
    os._exit(code)
