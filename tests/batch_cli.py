"""Many `rig` command lines through ONE real child process (``python -m rig.batch``): the
interpreter start-up and the imports are paid once, each command line still goes through
:func:`rig.cli.main` as the ``rig`` command runs it, with its own stderr and exit status.

For tests of bad input (argument and config checking) that are run for many cases; every
behaviour also keeps at least one test through a plain ``python -m rig`` process (conftest.run_rig)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.conftest import rig_env


def run_batch(argvs: list[list], work: Path, timeout: float = 300) -> list[dict]:
    """Run every argv in one child; per argv ``{"rc": exit status, "stderr": text, "seconds"}``.
    Fails (AssertionError) if the child does not answer every entry."""
    listing = work / "batch.jsonl"
    listing.write_text("".join(json.dumps({"argv": [str(a) for a in argv]}) + "\n" for argv in argvs))
    proc = subprocess.run([sys.executable, "-m", "rig.batch", str(listing)], cwd=work, env=rig_env(),
                          capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    results = [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]
    assert proc.returncode == 0 and len(results) == len(argvs), (proc.returncode, proc.stderr[-2000:])
    return results
