"""A session file whose excitation record gives a bogie delay no vehicle has (``speed_kmh =
-300`` or ``0`` in ``excitation_json``) in the live view. The delay went into the anti-peak list,
built in a loop that for a negative delay never ended: under the file campaign's 3 GiB
address-space limit the long-lived ``rig view`` child (python -m rig.batch) then ended in a C++
``std::bad_alloc`` (the error handler's first Qt allocation failed while the list held the whole
address space), or, alone, in a MemoryError. Now the record is not used: the window shows the
measurement without prediction or anti-peaks and says why in its title.

Checked on a real offscreen window replaying a real session file, and through a real
``python -m rig.batch`` child under the campaign's memory limit, with the child's address space
read from /proc after every file (it must not grow from file to file)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("pytestqt")
from bench import file_campaign as fc  # noqa: E402
from rig.gui.view_state import SessionMeta  # noqa: E402

BAD_SPEEDS_KMH = (-300.0, 0.0, 1e-300)


def with_speed(src: Path, dst: Path, speed_kmh: float) -> Path:
    """A copy of ``src`` whose excitation record says ``speed_kmh`` (and track class 9, as in the campaign)."""
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        record = json.loads(f.attrs["excitation_json"])
        record.update(speed_kmh=speed_kmh, track_class=9)
        f.attrs["excitation_json"] = json.dumps(record)
    return dst


def open_window(qtbot, path: Path):
    from rig.gui.sources import FileSource
    from rig.gui.window import LiveWindow

    source = FileSource(path, speed=0)
    win = LiveWindow(SessionMeta.from_file(source.sf), source)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitUntil(lambda: (win.refresh() or True) and win.state.welch.n_averages > 0, timeout=20_000)
    return win, source


def drawn(curves: dict) -> list[int]:
    return [0 if c.getData()[1] is None else len(c.getData()[1]) for c in curves.values()]


def test_the_recorded_file_shows_prediction_and_anti_peaks(qtbot, default_session_file):
    win, source = open_window(qtbot, default_session_file)
    try:
        delay_s = win.meta.spec.delay_s
        shown = [fa for fa, _ in win.anti_peak_lines]
        assert shown and shown[0] == pytest.approx(1 / (2 * delay_s)) and max(shown) <= 200.0
        assert min(drawn(win.pred_curves)) > 10 and min(drawn(win.psd_curves)) > 10
    finally:
        win.close()
        source.close()


@pytest.mark.parametrize("speed_kmh", BAD_SPEEDS_KMH)
def test_an_unusable_excitation_record_is_shown_without_prediction(qtbot, default_session_file, tmp_path, speed_kmh):
    path = with_speed(default_session_file, tmp_path / "s.h5", speed_kmh)
    win, source = open_window(qtbot, path)
    try:
        assert win.meta.spec is None and win.anti_peak_lines == []
        assert f"excitation record not used: speed_kmh = {speed_kmh:g}" in win.windowTitle()
        assert max(drawn(win.pred_curves)) == 0  # no prediction from a nonsense speed
        assert min(drawn(win.psd_curves)) > 10 and all(np.all(np.isfinite(c.getData()[1])) for c in win.psd_curves.values())
        win.save_screenshot(tmp_path / "v.png")
        assert (tmp_path / "v.png").stat().st_size > 10_000
    finally:
        win.close()
        source.close()


def vm_kib(pid: int) -> dict[str, int]:
    status = Path(f"/proc/{pid}/status").read_text()
    return {line.split(":")[0]: int(line.split()[1]) for line in status.splitlines()
            if line.startswith(("VmSize", "VmPeak", "VmRSS"))}


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the child's memory from /proc")
def test_the_long_lived_view_child_under_its_memory_limit(default_session_file, tmp_path):
    """The campaign's situation: one ``rig.batch`` child under RLIMIT_AS, files shown before and
    after the bad ones. Every file is shown (exit 0, a PNG), and the address space after the last
    file is within 64 MiB of that after the first (no window, curve or cache left per file)."""
    good = tmp_path / "good.h5"
    shutil.copy(default_session_file, good)
    files = [good, *(with_speed(default_session_file, tmp_path / f"bad{i}.h5", v) for i, v in enumerate(BAD_SPEEDS_KMH)),
             good, good]
    listing = tmp_path / "views.jsonl"
    listing.write_text("".join(json.dumps({"argv": fc.command_argv("view", str(p), tmp_path, i)}) + "\n"
                               for i, p in enumerate(files)))
    proc = subprocess.Popen([sys.executable, "-m", "rig.batch", str(listing)], cwd=tmp_path, env=fc.env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=fc.limit_memory(fc.MEMORY_LIMIT_VIEW))
    memory = []
    try:
        for i, path in enumerate(files):
            line = proc.stdout.readline()
            assert line, f"the child ended at file {i} ({path.name}): {proc.communicate(timeout=30)[1][-500:]}"
            rec = json.loads(line)
            assert rec["rc"] == 0 and (tmp_path / f"v{i:04d}.png").exists(), (path.name, rec)
            memory.append(vm_kib(proc.pid))
        proc.stdout.close()
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    peak_mib = max(m["VmPeak"] for m in memory) / 1024
    growth_mib = (memory[-1]["VmSize"] - memory[0]["VmSize"]) / 1024
    assert peak_mib < fc.MEMORY_LIMIT_VIEW / 2**20 / 2 and growth_mib < 64, memory
