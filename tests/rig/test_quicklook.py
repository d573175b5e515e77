"""The quick-look worker of ``rig run`` (rig/quicklook.py), with real processes and signals:
the worker's analysis equals ``rig analyze``'s; a dead, killed or failing worker leaves the
analysis to ``rig run``'s own process; a worker stopped while analysing leaves nothing
half-written; an interrupted session leaves no worker behind."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import types
import uuid
from pathlib import Path

import pytest

from tests.conftest import rig_env

#: keys of summary.json that name the time or place of the analysis, not its result
PLACE_KEYS = ("figures", "report", "exports", "analysis_utc", "out_dir")


def _tagged_env() -> tuple[dict, str]:
    env = rig_env()
    env["RIG_TEST_TAG"] = tag = uuid.uuid4().hex
    return env, tag


def _processes_with(tag: str) -> list[int]:
    """Live processes whose environment carries ``tag`` (the worker inherits it)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if f"RIG_TEST_TAG={tag}".encode() in (entry / "environ").read_bytes().split(b"\0"):
                status = (entry / "stat").read_text().split(") ")[-1].split()[0]
                if status != "Z":
                    found.append(int(entry.name))
        except OSError:
            continue
    return found


def _wait_gone(tag: str, timeout_s: float = 20.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while (left := _processes_with(tag)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def _result(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in PLACE_KEYS and k != "file"}


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc to find the worker")
def test_rig_run_analyses_in_the_early_worker_exactly_as_rig_analyze(tmp_path):
    env, tag = _tagged_env()
    out = tmp_path / "s.h5"
    proc = subprocess.run([sys.executable, "-m", "rig", "run", "--duration", "6", "--out", str(out), "--verbose"],
                          env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "quick look: analysed by the process started with the session" in proc.stdout, proc.stdout
    assert "Traceback" not in proc.stderr
    folder = tmp_path / "s-analysis"
    written = {p.name for p in folder.iterdir()}
    assert {"summary.json", "report.pdf", "psd.csv"} <= written
    assert len([n for n in written if n.endswith(".png")]) == 7
    assert not list(tmp_path.glob(".*staging*"))
    assert _wait_gone(tag) == []  # the worker left with rig run

    from rig.analyze_session import analyze  # rig analyze's function, in this process

    analyze(out, tmp_path / "again")
    by_worker = json.loads((folder / "summary.json").read_text())
    by_analyze = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert _result(by_worker) == _result(by_analyze)
    assert sorted(Path(p).name for p in by_worker["figures"]) == sorted(Path(p).name for p in by_analyze["figures"])
    assert all(Path(p).parent == folder for p in by_worker["figures"])  # paths of the final folder, not the staging


def _args(verbose: bool = False):
    return types.SimpleNamespace(verbose=verbose)


def test_a_killed_worker_leaves_the_analysis_to_this_process(tmp_path, default_session_file):
    from rig.cmd_run import _quick_look
    from rig.quicklook import QuickLook

    copy = tmp_path / "s.h5"
    shutil.copy(default_session_file, copy)
    quick = QuickLook()
    quick.start()
    os.kill(quick.proc.pid, signal.SIGKILL)  # as the OOM killer would
    quick.proc.wait(timeout=30)
    summary = _quick_look(_args(), copy, None, quick)
    quick.stop()
    assert "exited -9" in quick.problem
    assert summary["status"] == "completed"
    assert (tmp_path / "s-analysis" / "report.pdf").is_file()
    assert json.loads((tmp_path / "s-analysis" / "summary.json").read_text())["channels"] == summary["channels"]


def test_a_failing_worker_answers_with_the_error_and_the_parent_reports_it(tmp_path):
    from rig.quicklook import QuickLook

    quick = QuickLook()
    quick.start()
    assert quick.analyze(tmp_path / "missing.h5", tmp_path / "out") is None
    quick.stop()
    assert "missing.h5" in quick.problem and quick.problem.split(":")[0].endswith("Error"), quick.problem
    assert not (tmp_path / "out").exists()


def test_a_worker_stopped_while_analysing_leaves_nothing_half_written(tmp_path, default_session_file):
    from rig.quicklook import QuickLook

    copy = tmp_path / "s.h5"
    shutil.copy(default_session_file, copy)
    out_dir = tmp_path / "s-analysis"
    quick = QuickLook()
    quick.start()
    pid = quick.proc.pid
    seen = []

    def stop_when_staging_appears():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if list(tmp_path.glob(".s-analysis.staging-*")):
                seen.append(True)
                os.kill(pid, signal.SIGTERM)  # what QuickLook.stop sends after a Ctrl-C of rig run
                return
            time.sleep(0.005)

    watcher = threading.Thread(target=stop_when_staging_appears)
    watcher.start()
    summary = quick.analyze(copy, out_dir)
    watcher.join()
    quick.stop()
    assert seen, "the worker never started writing"
    assert summary is None and "exited 130" in quick.problem, quick.problem
    assert not list(tmp_path.glob(".s-analysis.staging-*")), "staging folder left behind"
    assert not out_dir.exists()


def test_a_worker_interrupted_or_without_a_request_leaves_quietly():
    env = rig_env()
    idle = subprocess.Popen([sys.executable, "-m", "rig.quicklook"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    out, err = idle.communicate(b"", timeout=120)  # stdin closed: no completed session
    assert idle.returncode == 0 and out.decode().startswith("ready ") and err == b""

    hit = subprocess.Popen([sys.executable, "-m", "rig.quicklook"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, env=env)
    time.sleep(0.3)  # inside its imports
    hit.send_signal(signal.SIGINT)  # the terminal's Ctrl-C reaches the worker too
    out, err = hit.communicate(timeout=120)
    assert hit.returncode in (130, -signal.SIGINT) and b"Traceback" not in err, err


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc to find the worker")
def test_an_interrupted_session_leaves_no_worker_behind(tmp_path):
    env, tag = _tagged_env()
    proc = subprocess.Popen([sys.executable, "-m", "rig", "run", "--duration", "900", "--out", str(tmp_path / "s.h5")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.monotonic() + 120
    while not (tmp_path / "s.h5").exists() and time.monotonic() < deadline:  # the session has started
        time.sleep(0.05)
    assert len(_processes_with(tag)) == 2  # rig run and its worker
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert "interrupted" in err.lower() or "abort" in err.lower(), err
    assert _wait_gone(tag) == []
    assert not (tmp_path / "s-analysis").exists()


def test_the_worker_is_started_only_where_it_shortens_the_command():
    import rig.quicklook as q

    loaded = all(m in sys.modules for m in q.ANALYSIS_STACK)
    assert q.worth_starting(paced=True, analysis_wanted=True) is False
    assert q.worth_starting(paced=False, analysis_wanted=False) is False
    assert q.worth_starting(paced=False, analysis_wanted=True) is (not loaded)
