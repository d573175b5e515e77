"""Bad configuration files: exit status 2, one line naming file and key, no traceback, no file."""
from __future__ import annotations

import shutil
import subprocess

import pytest

from rig.config import default_path

CASES = {
    "unknown key": ("[session]\nduraton_s = 10\n", "duraton_s"),
    "wrong type": ("[session]\nduration_s = \"long\"\n", "duration_s"),
    "syntax error": ("[session\nduration_s = 10\n", "TOML syntax error"),
    "bad class": ("[excitation]\ntrack_class = 9\n", "track_class"),
    "negative speed": ("[excitation]\nspeed_kmh = -3.0\n", "speed_kmh"),
    "unknown table": ("[sesion]\nduration_s = 10\n", "sesion"),
    "bool for float": ("[session]\nsample_rate_hz = true\n", "sample_rate_hz"),
}


@pytest.fixture(scope="module")
def bad_session_results(tmp_path_factory):
    """Every case of CASES through `rig run` in one child process (tests/batch_cli.py); the
    real-process path (`python -m rig`) is checked for the first case by the test below."""
    from tests.batch_cli import run_batch

    work = tmp_path_factory.mktemp("bad-session")
    argvs, paths = [], {}
    for i, case in enumerate(sorted(CASES)):
        d = work / f"case{i}"
        d.mkdir()
        session, out = d / "session.toml", d / "s.h5"
        session.write_text(CASES[case][0])
        argvs.append(["run", session, "--out", out])
        paths[case] = (session, out)
    return {case: (res, *paths[case]) for case, res in zip(sorted(CASES), run_batch(argvs, work))}


def _assert_bad_session_refused(returncode, stderr, session, out, needle):
    assert returncode == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    assert str(session) in lines[0] and needle in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_session_file(case, bad_session_results):
    res, session, out = bad_session_results[case]
    _assert_bad_session_refused(res["rc"], res["stderr"], session, out, CASES[case][1])


def test_bad_session_file_through_a_real_process(rig_cli, tmp_path):
    case = sorted(CASES)[0]
    text, needle = CASES[case]
    session = tmp_path / "session.toml"
    session.write_text(text)
    out = tmp_path / "s.h5"
    proc = rig_cli("run", session, "--out", out)
    _assert_bad_session_refused(proc.returncode, proc.stderr, session, out, needle)


def test_missing_file(rig_cli, tmp_path):
    proc = rig_cli("run", tmp_path / "nope.toml", "--out", tmp_path / "s.h5")
    assert proc.returncode == 2
    assert "nope.toml: file not found" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_bad_rig_channel(rig_cli, tmp_path):
    rig = tmp_path / "rig.toml"
    text = default_path("sim-rig.toml").read_text().replace('location = "loopback:shaker_rear"',
                                                            'location = "loopback:shaker_middle"')
    rig.write_text(text)
    proc = rig_cli("run", "--rig", rig, "--out", tmp_path / "s.h5")
    assert proc.returncode == 2
    assert "shaker_middle" in proc.stderr and str(rig) in proc.stderr
    assert not (tmp_path / "s.h5").exists()


def test_over_limit_drive_is_refused_before_output(rig_cli, tmp_path):
    rig = tmp_path / "rig.toml"
    shutil.copy(default_path("sim-rig.toml"), rig)
    rig.write_text(rig.read_text().replace("gain_a_per_v = 0.1", "gain_a_per_v = 0.001"))
    proc = rig_cli("run", "--rig", rig, "--out", tmp_path / "s.h5")
    assert proc.returncode == 2
    assert "ao_range_v" in proc.stderr and "peak" in proc.stderr
    assert not (tmp_path / "s.h5").exists()


def test_bad_cli_argument(rig_cli, tmp_path):
    proc = rig_cli("run", "--duration", "abc")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_manual_amplifier_gain_must_be_confirmed_on_hardware(rig_cli, tmp_path, monkeypatch):
    """examples/bmcm-rig.toml asks the operator to confirm the hand-set gain before any hardware is opened."""
    from pathlib import Path

    rig = Path(__file__).resolve().parents[2] / "examples" / "bmcm-rig.toml"
    out = tmp_path / "s.h5"
    proc = rig_cli("run", "--rig", rig, "--out", out, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2 and "--confirm-gain 0.1" in proc.stderr and not out.exists()
    proc = rig_cli("run", "--rig", rig, "--confirm-gain", "0.2", "--out", out, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2 and "differs" in proc.stderr
    # confirmed: the next gate is the pre-test, then the (here absent) vendor library
    monkeypatch.setenv("RIG_STATE_DIR", str(tmp_path / "state"))
    proc = rig_cli("run", "--rig", rig, "--confirm-gain", "0.1", "--skip-pretest", "--out", out,
                   stdin=subprocess.DEVNULL)
    assert proc.returncode == 2 and "libad4" in proc.stderr.lower() and not out.exists(), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
