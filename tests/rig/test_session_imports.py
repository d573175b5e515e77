"""Issue #20: the default ``rig run`` session path loads no signal processing, statistics, plotting
or Qt (scipy.signal alone took over a second to import). A real ``rig run --no-figures`` in a fresh
interpreter; the modules are listed when the command has returned, the session file checked."""
from __future__ import annotations

import json
import subprocess
import sys

import h5py

from tests.conftest import rig_env

#: never loaded by a session that draws nothing (a package and everything under it)
NOT_ON_THE_SESSION_PATH = ("scipy.signal", "scipy.stats", "scipy.interpolate", "scipy.optimize", "matplotlib",
                           "PySide6", "PyQt5", "PyQt6", "pyqtgraph")

_PROBE = """
import json, sys
from rig.cli import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "modules": sorted(sys.modules)}), file=sys.stderr)
"""


def _heavy(modules: list[str]) -> list[str]:
    return [m for m in modules if any(m == p or m.startswith(p + ".") for p in NOT_ON_THE_SESSION_PATH)]


def test_rig_run_no_figures_imports_no_signal_processing_plotting_or_qt(tmp_path):
    out = tmp_path / "s.h5"
    env = {**rig_env(), "HOME": str(tmp_path), "XDG_CONFIG_HOME": str(tmp_path / "cfg"),
           "XDG_CACHE_HOME": str(tmp_path / "cache"), "XDG_STATE_HOME": str(tmp_path / "state"),
           "MPLCONFIGDIR": str(tmp_path / "mpl")}
    proc = subprocess.run([sys.executable, "-c", _PROBE, "run", "--no-figures", "--quiet", "--duration", "5",
                           "--out", str(out)], env=env, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    *said, last = proc.stderr.strip().splitlines()
    report = json.loads(last)
    assert report["code"] == 0, "\n".join(said)
    with h5py.File(out, "r") as f:  # the session really ran: a completed file of the planned samples
        assert f.attrs["status"] == "completed"
        assert f["ai"].shape[0] == f.attrs["n_samples_planned"] > 0
    modules = report["modules"]
    assert {"h5py", "scipy.linalg", "sim_backend.plant", "rig.session"} <= set(modules)  # the probe sees them
    assert _heavy(modules) == [], _heavy(modules)
