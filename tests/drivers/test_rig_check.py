"""`rig check`: the pre-test numerics (rig/pretest.py) and the command on real backends."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from rig.config import default_path
from rig.pretest import ChannelInfo, PretestOptions, assess, multiple_coherence, pretest_drive

FS = 1000.0


def test_multiple_coherence_reduces_to_scipy_coherence_for_one_input():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(8000)
    y = signal.lfilter([1, 0.5], [1, -0.3], x) + 0.5 * rng.standard_normal(8000)
    f, g = multiple_coherence(y, x[:, None], FS, 256)
    f2, g2 = signal.coherence(x, y, FS, nperseg=256)
    np.testing.assert_allclose(f, f2)
    np.testing.assert_allclose(g, g2, atol=1e-10)


def test_multiple_coherence_of_a_sum_of_two_independent_inputs_is_one():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((8000, 2))
    y = signal.lfilter([1, 0.2], [1], x[:, 0]) - 0.7 * x[:, 1]
    _, g = multiple_coherence(y, x, FS, 256)
    _, g_one = multiple_coherence(y, x[:, :1], FS, 256)
    assert np.min(g) > 0.999 and np.median(g_one) < 0.8       # one input alone explains part of it


def test_drive_is_band_limited_at_the_level_with_a_quiet_lead_in():
    opts = PretestOptions(level_v_rms=0.1, band_hz=(5.0, 50.0))
    d, n_quiet = pretest_drive(FS, 2, opts)
    assert n_quiet == 1000 and np.all(d[:n_quiet] == 0) and d.shape == (5000, 2)
    core = d[n_quiet + 300:-300]
    assert np.std(core, axis=0) == pytest.approx([0.1, 0.1], rel=0.1)
    f, p = signal.welch(d[n_quiet:, 0], FS, nperseg=512)
    df = f[1]                                                  # one Welch bin of leakage at each edge
    assert np.sum(p[(f >= 5 - df) & (f <= 50 + df)]) > 0.99 * np.sum(p)
    assert abs(np.corrcoef(core.T)[0, 1]) < 0.1                # independent outputs


def synthetic_rig(fault: str | None = None):
    """Two outputs, two responses (filtered mixtures of the drive) and two loopbacks."""
    drive, nq = pretest_drive(FS, 2, PretestOptions(level_v_rms=0.2))
    rng = np.random.default_rng(3)
    noise = 1e-4 * rng.standard_normal((len(drive), 4))
    resp1 = signal.lfilter([0.3], [1, -0.9], drive[:, 0]) + 0.2 * drive[:, 1]
    resp2 = 0.5 * drive[:, 0] - signal.lfilter([0.1, 0.1], [1], drive[:, 1])
    ai = np.c_[resp1, resp2, drive[:, 0], drive[:, 1]] + noise
    if fault == "dead":
        ai[:, 1] = noise[:, 1]
    elif fault == "saturated":
        ai[:, 0] = np.clip(ai[:, 0] * 20, -1.0, 1.0)
    elif fault == "swapped":
        ai[:, [2, 3]] = ai[:, [3, 2]]
    elif fault == "nan":
        ai[500, 1] = np.nan
    elif fault == "gain":
        ai[:, 3] *= 0.5
    chans = [ChannelInfo("acc1", 1.0), ChannelInfo("acc2", 1.0), ChannelInfo("lf", 10.0, 0), ChannelInfo("lr", 10.0, 1)]
    return assess(ai, drive, nq, chans, FS, ["front", "rear"])


@pytest.mark.parametrize("fault, expected", [(None, set()), ("dead", {("acc2", "dead")}),
                                             ("saturated", {("acc1", "saturated")}),
                                             ("swapped", {("lf", "swapped"), ("lr", "swapped")}),
                                             ("nan", {("acc2", "nan")}), ("gain", {("lr", "loopback-gain")})])
def test_assess_names_the_faulty_channel(fault, expected):
    results, faults = synthetic_rig(fault)
    assert {(f["channel"], f["kind"]) for f in faults} == expected
    if fault is None:
        noise = {r["channel"]: r["noise_floor_v_rms"] for r in results}
        assert noise["acc1"] == pytest.approx(1e-4, rel=0.1)      # the quiet second measures the floor


def _rig_file(tmp_path, backend_table: str) -> str:
    text = default_path("sim-rig.toml").read_text() + "\n" + backend_table + "\n"
    path = tmp_path / "rig.toml"
    path.write_text(text)
    return str(path)


@pytest.fixture(scope="module")
def sim_checks(tmp_path_factory):
    """The `rig check` processes on the simulated rig and the bad-input ones, all independent:
    run two at a time (tests/prestart.py) and all finished before the first test that uses them,
    so none runs beside the bmcm stand-in's software-timed output. ``(started, folders)``."""
    from tests.prestart import Prestarted

    folders = {name: tmp_path_factory.mktemp(name) for name in ("sim-pass", "sim-fault", "bad")}
    d = folders["sim-pass"]
    jobs = {"pass": ("check", "--duration", "2", "--out", d / "c.json", "--record", d / "c.h5")}
    d = folders["sim-fault"]
    rig = _rig_file(d, '[[backend.sim.faults]]\nkind = "dead_channel"\nchannel = "bogie_front_z"\nat_s = 0.0')
    jobs["fault"] = ("check", "--rig", rig, "--duration", "2", "--record", d / "c.h5")
    jobs["bad level"] = ("check", "--level-v", "0")
    jobs["bad rig"] = ("check", "--rig", folders["bad"] / "missing.toml")
    with Prestarted(jobs) as started:
        done = {name: started[name] for name in jobs}
    return done, folders


def test_check_on_the_simulated_rig_passes(sim_checks):
    procs, folders = sim_checks
    proc, tmp_path = procs["pass"], folders["sim-pass"]
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads((tmp_path / "c.json").read_text())
    assert report["faults"] == [] and len(report["channels"]) == 5


def test_check_names_a_faulty_accelerometer_on_the_simulated_rig(sim_checks):
    proc = sim_checks[0]["fault"]
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "FAULT bogie_front_z" in proc.stdout
    assert "FAULT carbody_centre_z" not in proc.stdout


#: these tests judge the wiring, not the software-timed output's punctuality (the stand-in misses
#: a few percent of its D/A updates while it starts; the timing abort has its own test in
#: test_bmcm_session.py::test_missed_output_updates_under_load_abort_the_session)
NO_TIMING_ABORT = "max_missed_update_share = 1.0"


@pytest.fixture(scope="module")
def swapped_check(libad4_build, tmp_path_factory):
    """One `rig check` on the bmcm stand-in with swapped loopback wiring (AO1 wired to AI16, AO2
    to AI15), its own copy of the stand-in and its own state folder (where the failed pre-test is
    recorded). Read-only: shared by the tests that judge its report and the refusal it causes."""
    import os
    import shutil

    from tests.conftest import run_rig

    d = tmp_path_factory.mktemp("swapped-check")
    lib = d / "libad4.so"
    shutil.copy(libad4_build, lib)
    rig = _rig_file(d, f'[backend.bmcm]\nlibrary_path = "{lib}"\n{NO_TIMING_ABORT}')
    saved = {k: os.environ.get(k) for k in ("LIBAD_STANDIN_LOOPBACK", "RIG_STATE_DIR")}
    os.environ.update(LIBAD_STANDIN_LOOPBACK="15:2,16:1", RIG_STATE_DIR=str(d / "state"))
    try:
        proc = run_rig("check", "--rig", rig, "--backend", "bmcm", "--duration", "2", "--out", d / "c.json",
                       "--record", d / "c.h5")
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return d, rig, proc


def test_check_on_the_bmcm_stand_in_finds_swapped_loopback_wiring(swapped_check):
    d, _, proc = swapped_check
    assert proc.returncode == 1, proc.stdout + proc.stderr
    faults = {(f["channel"], f["kind"]) for f in json.loads((d / "c.json").read_text())["faults"]}
    assert ("drive_front_loopback", "swapped") in faults and ("drive_rear_loopback", "swapped") in faults
    # the stand-in's accelerometer inputs carry fixed tones, not a response: not coherent with the drive
    assert ("carbody_centre_z", "dead") in faults


def test_check_on_the_bmcm_stand_in_with_correct_wiring_accepts_the_loopbacks(rig_cli, tmp_path, libad4_path):
    rig = _rig_file(tmp_path, f'[backend.bmcm]\nlibrary_path = "{libad4_path}"\n{NO_TIMING_ABORT}')
    proc = rig_cli("check", "--rig", rig, "--backend", "bmcm", "--duration", "2", "--out", tmp_path / "c.json",
                   "--record", tmp_path / "c.h5")
    report = json.loads((tmp_path / "c.json").read_text())
    loops = {r["channel"]: r for r in report["channels"] if r["role"] == "loopback"}
    assert all(abs(r["loopback_gain"] - 1) < PretestOptions().loopback_gain_tolerance for r in loops.values()), loops
    assert not any(f["channel"].startswith("drive_") for f in report["faults"])
    assert report["output_timing"]["updates"] > 0 and proc.returncode == 1   # tones are not responses


def test_check_bad_input_is_one_line_exit_2(sim_checks):
    proc = sim_checks[0]["bad level"]
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    proc = sim_checks[0]["bad rig"]
    assert proc.returncode == 2 and "missing.toml" in proc.stderr


def test_a_failed_check_refuses_the_hardware_session(rig_cli, swapped_check, tmp_path, monkeypatch):
    """Swapped loopback wiring fails the pre-test; `rig run` on that rig is then refused (exit 2,
    one line naming the faulty channels, nothing written)."""
    d, rig, check = swapped_check
    monkeypatch.setenv("RIG_STATE_DIR", str(d / "state"))  # where that failed check was recorded
    monkeypatch.setenv("LIBAD_STANDIN_LOOPBACK", "15:2,16:1")
    out = tmp_path / "s.h5"
    assert check.returncode == 1, check.stdout + check.stderr
    proc = rig_cli("run", "--rig", rig, "--backend", "bmcm", "--duration", "6", "--out", out, "--no-plot")
    assert proc.returncode == 2 and "FAILED" in proc.stderr and "drive_front_loopback" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not out.exists()


def test_pretest_gate_needs_a_recent_pass_of_the_same_rig(tmp_path, monkeypatch):
    import dataclasses

    from rig.config import ConfigError, load_config
    from rig.pretest_gate import MAX_AGE_H, require_recent_pass, write_stamp

    monkeypatch.setenv("RIG_STATE_DIR", str(tmp_path / "state"))
    cfg = load_config(overrides={"rig.backend": "bmcm"})
    with pytest.raises(ConfigError, match="no pre-test on record"):
        require_recent_pass(cfg)
    write_stamp(cfg, True, [])
    require_recent_pass(cfg)  # passes now
    import time

    with pytest.raises(ConfigError, match="h old"):
        require_recent_pass(cfg, now=time.time() + (MAX_AGE_H + 1) * 3600)
    # another calibration is another rig: its pass does not carry over
    other = dataclasses.replace(cfg, channels=(dataclasses.replace(cfg.channels[0], sensitivity_v_per_unit=2.0),
                                               *cfg.channels[1:]))
    with pytest.raises(ConfigError, match="no pre-test on record"):
        require_recent_pass(other)
