"""Session files are never overwritten silently and never written by two processes at once
(real `rig run` processes; rig/outpath.py)."""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

from rig_processes import ROOT, rig_env, run_rig
from rig.outpath import LockedError, WriterLock


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def test_existing_out_is_refused_and_overwrite_replaces_only_a_completed_session(tmp_path):
    out = tmp_path / "precious.h5"
    first = run_rig("run", "--duration", "5", "--out", out, "--seed", "7", "--no-plot", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    before = digest(out)
    # refused: one line naming the path and --overwrite; the file is untouched
    again = run_rig("run", "--duration", "5", "--out", out, "--no-plot", cwd=tmp_path)
    assert again.returncode == 2
    line = one_line(again.stderr)
    assert str(out) in line and "--overwrite" in line
    assert digest(out) == before
    # --overwrite with a run that aborts: the old file stays, the aborted one is kept beside it
    failed = run_rig("run", "--duration", "5", "--out", out, "--seed", "8", "--no-plot", "--overwrite",
                     "--fault", "device-lost@2", cwd=tmp_path)
    assert failed.returncode == 1, failed.stderr
    assert digest(out) == before
    (kept,) = tmp_path.glob("precious.new-*.h5")
    assert f"{out} left unchanged" in failed.stderr and str(kept) in failed.stderr
    with h5py.File(kept, "r") as f:
        assert f.attrs["status"] == "aborted" and int(f.attrs["seed"]) == 8
    # --overwrite with a completed run replaces it; nothing is left beside it but the aborted one
    done = run_rig("run", "--duration", "5", "--out", out, "--seed", "9", "--no-plot", "--overwrite", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "completed" and int(f.attrs["seed"]) == 9
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("precious")) == \
        sorted(["precious.h5", kept.name])


EARLIER_RESULTS_COMMANDS = [
    ["analyze", "{session}", "--no-figures", "--out", "{folder}"],
    ["model", "full", "--out", "{folder}"],
    ["excitation", "--duration", "5", "--out", "{folder}"],
    ["reproduce", "--quick", "--out", "{folder}"],
]


def _folder_with_earlier_results(folder: Path) -> Path:
    folder.mkdir()
    earlier = folder / "earlier.json"
    earlier.write_text("{}")
    return earlier


def _assert_folder_refused(returncode: int, stderr: str, folder: Path, earlier: Path) -> None:
    assert returncode == 2
    line = one_line(stderr)
    assert str(folder) in line and "--overwrite" in line
    assert [p.name for p in folder.iterdir()] == ["earlier.json"] and earlier.read_text() == "{}"


@pytest.fixture(scope="module")
def earlier_results_refusals(tmp_path_factory, default_session_file):
    """Every command of EARLIER_RESULTS_COMMANDS in one child process (tests/batch_cli.py), each
    on its own folder with earlier results; the plain `python -m rig` path is checked by the
    test after the next."""
    from tests.batch_cli import run_batch

    work = tmp_path_factory.mktemp("earlier-results")
    argvs, folders = [], []
    for i, command in enumerate(EARLIER_RESULTS_COMMANDS):
        folder = work / f"case{i}" / "results"
        folder.parent.mkdir()
        folders.append((folder, _folder_with_earlier_results(folder)))
        argvs.append([a.format(session=default_session_file, folder=folder) for a in command])
    return list(zip(run_batch(argvs, work), folders))


@pytest.mark.parametrize("i", range(len(EARLIER_RESULTS_COMMANDS)),
                         ids=[c[0] for c in EARLIER_RESULTS_COMMANDS])
def test_output_folders_with_earlier_results_are_refused(earlier_results_refusals, i):
    res, (folder, earlier) = earlier_results_refusals[i]
    _assert_folder_refused(res["rc"], res["stderr"], folder, earlier)


def test_output_folder_with_earlier_results_refused_through_a_real_process(tmp_path, default_session_file):
    folder = tmp_path / "results"
    earlier = _folder_with_earlier_results(folder)
    args = [a.format(session=default_session_file, folder=folder) for a in EARLIER_RESULTS_COMMANDS[0]]
    proc = run_rig(*args, cwd=tmp_path, timeout=120)
    _assert_folder_refused(proc.returncode, proc.stderr, folder, earlier)


def test_a_second_writer_is_refused_naming_the_first_and_the_first_file_stays_consistent(tmp_path):
    out = tmp_path / "s.h5"
    first = subprocess.Popen([sys.executable, "-m", "rig", "run", "--realtime", "--duration", "6", "--seed", "3",
                              "--out", out, "--no-plot"], cwd=tmp_path, env=rig_env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        pid_file = tmp_path / "s.h5.lock.pid"
        t_end = time.monotonic() + 90
        while not pid_file.exists() and first.poll() is None and time.monotonic() < t_end:
            time.sleep(0.05)
        assert pid_file.exists(), first.communicate()[1]
        for extra in ([], ["--overwrite"]):  # with or without --overwrite: one writer per file
            second = run_rig("run", "--duration", "5", "--seed", "4", "--out", out, "--no-plot", *extra, cwd=tmp_path)
            assert second.returncode == 2
            line = one_line(second.stderr)
            assert str(out) in line and f"being written by process {first.pid}" in line, line
        stdout, stderr = first.communicate(timeout=120)
    finally:
        first.kill()
    assert first.returncode == 0, stderr
    with h5py.File(out, "r") as f:  # only the first session's attributes, samples and events
        assert f.attrs["status"] == "completed" and int(f.attrs["seed"]) == 3
        assert f["ai"].shape[0] == f["ao"].shape[0] == 12000
        kinds = [k.decode() for k in f["events"]["kind"]]
    assert kinds.count("start") == 1 and kinds.count("stop") == 1
    assert not list(tmp_path.glob("s.h5.lock*")) and not list(tmp_path.glob("s.new-*"))


HOLDER = """
import sys, time
from rig.outpath import WriterLock
lock = WriterLock(sys.argv[1]).acquire()
print("held", flush=True)
time.sleep(600)
"""


def test_writer_lock_names_a_live_holder_and_takes_over_a_dead_ones(tmp_path):
    out = tmp_path / "x.h5"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], cwd=ROOT, env=rig_env(),
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(LockedError, match=f"process {holder.pid}"):
            WriterLock(out).acquire()
        holder.kill()  # SIGKILL: the lock files stay, the kernel lock goes
        holder.wait(10)
    finally:
        holder.kill()
    assert (tmp_path / "x.h5.lock.pid").read_text().strip() == str(holder.pid)
    lock = WriterLock(out).acquire()
    try:
        assert lock.stale_pid == holder.pid
        assert (tmp_path / "x.h5.lock.pid").read_text().strip() == str(os.getpid())
    finally:
        lock.release()
    assert not list(tmp_path.glob("x.h5.lock*"))


NAME = """
import datetime as dt
from rig.outpath import default_session_name
print(default_session_name(dt.datetime(2026, 1, 2, 3, 4, 5)))
"""


def test_default_names_of_runs_started_in_the_same_second_differ(tmp_path):
    """Two processes asked for the default name at the same (fixed) time get different names."""
    procs = [subprocess.Popen([sys.executable, "-c", NAME], cwd=ROOT, env=rig_env(), stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    names = [p.communicate(timeout=60)[0].strip() for p in procs]
    assert names[0] != names[1], names
    for name, proc in zip(names, procs):
        assert name == f"session-20260102-030405-{proc.pid}.h5"
    from rig.cmd_run import default_out

    assert default_out().name.endswith(f"-{os.getpid()}.h5") and default_out().parent.name == "rig-output"
