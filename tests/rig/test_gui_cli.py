"""`rig run --gui` and `rig view` as real processes (offscreen Qt): screenshots, SWMR follow,
Ctrl-C, bad input."""
from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from tests.conftest import rig_env

pytest.importorskip("pytestqt")


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()[:24]
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_view_replays_a_finished_file_and_writes_a_screenshot(rig_cli, default_session_file, tmp_path):
    png = tmp_path / "view.png"
    proc = rig_cli("view", default_session_file, "--speed", "0", "--screenshot", png, "--after", "1", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert _png_size(png) == (1400, 900)
    with h5py.File(default_session_file, "r") as f:  # the viewer left the file as it was
        assert f.attrs["status"] == "completed"


GUI_BAD_INPUT = [
    (["view", "{tmp}/missing.h5"], "missing.h5: file not found"),
    (["view", "{tmp}/plain.h5"], "not a rig session file"),
    (["view", "{tmp}/plain.h5", "--after", "2"], "--after needs --screenshot"),
    (["run", "--screenshot", "{tmp}/x.png"], "--screenshot needs --gui"),
    (["run", "--gui", "--screenshot", "{tmp}/x.jpg"], "must end in .png"),
]


def _gui_bad_input_folder(tmp: Path) -> Path:
    with h5py.File(tmp / "plain.h5", "w") as f:
        f["x"] = np.zeros(3)
    return tmp


def _assert_gui_refused(returncode: int, stderr: str, tmp: Path, needle: str) -> None:
    assert returncode == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], stderr
    assert not (tmp / "x.png").exists()


@pytest.fixture(scope="module")
def gui_bad_input_results(tmp_path_factory):
    """Every case of GUI_BAD_INPUT in one child process (tests/batch_cli.py), each in its own
    folder; the plain `python -m rig` path is checked for one case of each command below."""
    from tests.batch_cli import run_batch

    work = tmp_path_factory.mktemp("gui-bad-input")
    tmps = [_gui_bad_input_folder(Path(tmp_path_factory.mktemp(f"case{i}"))) for i in range(len(GUI_BAD_INPUT))]
    argvs = [[a.format(tmp=t) for a in args] for t, (args, _) in zip(tmps, GUI_BAD_INPUT)]
    return list(zip(run_batch(argvs, work), tmps))


@pytest.mark.parametrize("i", range(len(GUI_BAD_INPUT)), ids=[n for _, n in GUI_BAD_INPUT])
def test_bad_input_is_one_line_and_exit_2(gui_bad_input_results, i):
    res, tmp = gui_bad_input_results[i]
    _assert_gui_refused(res["rc"], res["stderr"], tmp, GUI_BAD_INPUT[i][1])


@pytest.mark.parametrize("i", [0, 3], ids=[GUI_BAD_INPUT[0][1], GUI_BAD_INPUT[3][1]])  # one of view, one of run
def test_bad_input_through_a_real_process(rig_cli, tmp_path, i):
    args, needle = GUI_BAD_INPUT[i]
    _gui_bad_input_folder(tmp_path)
    proc = rig_cli(*[a.format(tmp=tmp_path) for a in args], timeout=120)
    _assert_gui_refused(proc.returncode, proc.stderr, tmp_path, needle)


def test_view_follows_a_file_being_recorded_without_blocking_the_recorder(qtbot, tmp_path):
    """Another process records (real time); the viewer follows it with SWMR until the end;
    the recorder must still be able to write its final status."""
    from rig.gui.sources import FileSource
    from rig.gui.view_state import SessionMeta
    from rig.gui.window import LiveWindow

    out = tmp_path / "rec.h5"
    # 8 s: opening the view walks the file in a child process first (libhdf5 probe), seconds on a loaded machine
    rec = subprocess.Popen([sys.executable, "-m", "rig", "run", "--realtime", "--duration", "8", "--out", str(out),
                            "--no-plot"], env=rig_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while True:  # wait for the file and its first block
            if out.exists():
                try:
                    with h5py.File(out, "r", libver="latest", swmr=True, locking=False) as f:
                        if f["ai"].shape[0] > 0:
                            break
                except OSError:
                    pass
            assert time.monotonic() < deadline and rec.poll() is None
            time.sleep(0.05)
        source = FileSource(out)
        assert source.following
        win = LiveWindow(SessionMeta.from_file(source.sf), source)
        qtbot.addWidget(win)
        qtbot.waitUntil(lambda: win.state.samples_seen > 0, timeout=20_000)
        assert win.status_labels["state"].text().startswith("state: following: ")
        seen_while_recording = win.state.samples_seen
        qtbot.waitUntil(lambda: source.finished, timeout=60_000)
        win.refresh()
        _, err = rec.communicate(timeout=30)
        assert rec.returncode == 0, err
        assert win.status_labels["state"].text() == "state: completed"
        assert 0 < seen_while_recording < 16_000
        with h5py.File(out, "r", locking=False) as f:
            assert f.attrs["status"] == "completed"
            ai = f["ai"][:].astype(float)
        assert win.state.samples_seen == len(ai) == 16_000 and win.state.gaps == 0
        # what was plotted while following is what the recorder wrote
        idx, data = win.state.traces.view()
        np.testing.assert_allclose(data, ai[idx] / np.asarray(win.meta.sensitivity), rtol=1e-6)
        win.close()
        source.close()
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait()


def test_run_gui_screenshot_completes_the_session(rig_cli, tmp_path):
    png, out = tmp_path / "live.png", tmp_path / "s.h5"
    proc = rig_cli("run", "--gui", "--duration", "4", "--screenshot", png, "--after", "2", "--out", out,
                   "--no-plot", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert _png_size(png) == (1400, 900)
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "completed" and f["ai"].shape[0] == 8000


def test_ctrl_c_aborts_a_gui_session_with_a_ramp_down(tmp_path):
    out = tmp_path / "s.h5"
    proc = subprocess.Popen([sys.executable, "-m", "rig", "run", "--gui", "--duration", "30", "--out", str(out),
                             "--screenshot", str(tmp_path / "x.png"), "--after", "25", "--no-plot"],
                            env=rig_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while True:  # wait until the session has recorded a second
            if out.exists():
                try:
                    with h5py.File(out, "r", libver="latest", swmr=True, locking=False) as f:
                        if f["ai"].shape[0] > 2000:
                            break
                except OSError:
                    pass
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, err
    assert "interrupted by SIGINT" in err and "Traceback" not in err
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "aborted" and "interrupted by SIGINT" in f.attrs["abort_reason"]
        assert f["ao"].shape[0] < 30_000 and np.abs(f["ao"][-1]).max() < 1e-6
    assert not (tmp_path / "x.png").exists()  # the window closed before its screenshot time
