"""A signal that arrives while rig.forked forks is handled, not lost: with a handler that
raises (the quick-look worker's SIGTERM -> KeyboardInterrupt), the exception would otherwise
be raised inside the interpreter's at-fork callbacks, printed and ignored, and the work would
go on. Run in a fresh interpreter: the at-fork callback that sends the signal stays registered."""
from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import rig_env

_PROBE = r"""
import json, os, signal, sys, time
from rig.forked import in_two_processes

def stop(signum, frame):
    raise KeyboardInterrupt

signal.signal(signal.SIGTERM, stop)
os.register_at_fork(before=lambda: os.kill(os.getpid(), signal.SIGTERM))  # the signal lands mid-fork
marker = sys.argv[1]
outcome = "finished"
try:
    in_two_processes(lambda: time.sleep(2.0), lambda: (time.sleep(1.0), open(marker, "w").write("child")),
                     "the test's work")
except KeyboardInterrupt:
    outcome = "interrupted"
time.sleep(1.5)  # had the child survived, it would have written its marker by now
print(json.dumps({"outcome": outcome, "child_wrote": os.path.exists(marker)}))
"""


def test_a_signal_during_the_fork_interrupts_the_work_and_the_child_is_killed(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _PROBE, str(tmp_path / "child-ran")], env=rig_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report == {"outcome": "interrupted", "child_wrote": False}, (report, proc.stderr)
    assert "Exception ignored" not in proc.stderr, proc.stderr
