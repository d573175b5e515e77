"""rig.forked_call.ForkedCall in a fresh interpreter (forking pytest itself is avoided): the value
comes from another process and equals the one computed here, the child's exception is raised
here with its type, a child that dies without an answer is an error naming the work, and a
ForkedCall closed before its result (the parent failed) leaves no child running."""
from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import rig_env

_PROBE = r"""
import json, os, signal, sys, time
from pathlib import Path
import numpy as np
from rig.forked import can_fork
from rig.forked_call import ForkedCall

tmp = Path(sys.argv[1])

def work():  # numerics after the parent used LAPACK too, returning a big value (more than a pipe holds)
    a = np.random.default_rng(3).normal(size=(300, 20, 20))
    return {"pid": os.getpid(), "x": np.linalg.solve(a, np.ones((300, 20, 1))), "text": "é" * 100000}

np.linalg.solve(np.eye(20)[None] * 2.0, np.ones((1, 20, 1)))
with ForkedCall(work, "the probe's work") as call:
    forked = call.forked
    here = work()
    there = call.result()
out = {"can_fork": can_fork(), "forked": forked, "other_pid": there["pid"] != os.getpid(),
       "same_bits": bool(np.array_equal(here["x"].view(np.uint64), there["x"].view(np.uint64))),
       "text": there["text"] == here["text"]}

def fails():
    raise ValueError("rod deflection out of range")
try:
    with ForkedCall(fails, "the failing work") as call:
        call.result()
except ValueError as exc:
    out["raised"] = f"ValueError: {exc}"

def dies():
    os.kill(os.getpid(), signal.SIGKILL)
try:
    with ForkedCall(dies, "the dying work") as call:
        call.result()
except OSError as exc:
    out["died"] = str(exc)

def slow():
    time.sleep(1.5)
    (tmp / "late.txt").write_text("the child outlived its closed call")
try:
    with ForkedCall(slow, "the slow work"):
        raise KeyboardInterrupt  # this process is interrupted before it asks for the result
except KeyboardInterrupt:
    pass
time.sleep(2.5)
out["late_written"] = (tmp / "late.txt").exists()
out["inline"] = ForkedCall(lambda: os.getpid(), "inline", parallel=False).result() == os.getpid()
print(json.dumps(out))
"""


def test_forked_call_value_error_death_and_close(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _PROBE, str(tmp_path)], env=rig_env(), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["can_fork"] and out["forked"] and out["other_pid"], out
    assert out["same_bits"] and out["text"], out
    assert out["raised"] == "ValueError: rod deflection out of range", out
    assert "the dying work" in out["died"] and "-9" in out["died"], out
    assert not out["late_written"], out
    assert out["inline"], out
