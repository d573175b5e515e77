"""`rig run --backend bmcm` against the LIBAD4 stand-in records a session whose /ai loopback
channels match /ao apart from the measured output timing."""
from __future__ import annotations

import json

import h5py
import numpy as np

from rig.config import default_path
from test_conformance import timing_match


def test_rig_run_on_the_bmcm_stand_in_records_the_applied_drive(rig_cli, tmp_path, libad4_path, monkeypatch):
    monkeypatch.setenv("RIG_STATE_DIR", str(tmp_path / "state"))
    rig = tmp_path / "rig.toml"
    rig.write_text(default_path("sim-rig.toml").read_text()
                   + f'\n[backend.bmcm]\nlibrary_path = "{libad4_path}"\nenable_bit = 0\n')
    out = tmp_path / "s.h5"
    # the pre-test gate: no full-level session on hardware before a passing `rig check`
    proc = rig_cli("run", "--rig", rig, "--backend", "bmcm", "--duration", "4", "--out", out, "--no-plot")
    assert proc.returncode == 2 and "rig check" in proc.stderr and not out.exists(), proc.stderr
    # The stand-in's accelerometer inputs are tones, not driven by the shakers, so `rig check` cannot
    # pass on it (it names them dead): record a passing pre-test of this rig as the check would.
    from rig.config import load_config
    from rig.pretest_gate import write_stamp

    write_stamp(load_config(rig, None, {"rig.backend": "bmcm"}), True, [])
    proc = rig_cli("run", "--rig", rig, "--backend", "bmcm", "--duration", "4", "--out", out, "--no-plot")
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "completed" and f.attrs["backend"] == "bmcm"
        ai, ao = f["ai"][:], f["ao"][:]
        names, ao_names = list(f["ai"].attrs["names"]), list(f["ao"].attrs["names"])
        locations = list(f["ai"].attrs["locations"])
        timing = json.loads(f.attrs["output_timing_json"])
    assert ai.shape == (8000, 5) and ao.shape == (8000, 2)
    assert timing["updates"] > 0 and 0 < timing["achieved_rate_hz"] <= 2000 * 1.01
    slack = 2 + int(np.ceil((timing["jitter_max_s"] + timing["max_update_gap_s"]) * 2000.0))
    assert slack < 100, timing
    for k, name in enumerate(ao_names):
        col = locations.index(f"loopback:{name}")
        assert np.ptp(ao[:, k]) > 0.01                              # there is a drive to compare
        best = max(timing_match(ai[:, col], ao[:, k], lag, slack) for lag in range(-60, 61))
        assert best > 0.99, f"{names[col]}: {best:.1%} of samples match /ao apart from timing {timing}"
