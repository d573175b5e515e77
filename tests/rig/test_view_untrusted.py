"""The viewer's file source on damaged files: a corrupt data chunk found during the replay ends the
view with the one-line error (exit 2, no screenshot); following a crash file gives up after
``stale_s`` without new samples instead of waiting for ever."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from bench import file_campaign as fc
from rig.gui.sources import FileSource


@pytest.fixture(scope="module")
def recorded(campaign_bases) -> dict[str, Path]:
    return campaign_bases


def corrupt_middle_chunk(src: Path, dst: Path) -> None:
    """Flip bytes inside a middle /ai chunk: the metadata stays valid, the chunk fails its checksum."""
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "r") as f:
        ai = f["ai"]
        info = ai.id.get_chunk_info(ai.id.get_num_chunks() // 2)
    buf = bytearray(dst.read_bytes())
    for k in range(16):
        buf[info.byte_offset + 40 + k] ^= 0x5A
    dst.write_bytes(bytes(buf))


def test_corrupt_chunk_ends_the_replay_with_an_error(recorded, tmp_path):
    bad = tmp_path / "bad.h5"
    corrupt_middle_chunk(recorded["completed"], bad)
    src = FileSource(bad, speed=0)
    for _ in range(20):
        src.poll()
        if src.finished:
            break
    assert src.finished and src.error and str(bad) in src.error and "\n" not in src.error
    assert src.status() == "unreadable" and src.poll() == []
    src.close()

    png = tmp_path / "v.png"
    proc = subprocess.run([sys.executable, "-m", "rig", "view", str(bad), "--speed", "0", "--screenshot", str(png),
                           "--after", "1"], cwd=tmp_path, env=fc.env(), capture_output=True, text=True, timeout=120,
                          preexec_fn=fc.limit_memory(fc.MEMORY_LIMIT_VIEW))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert str(bad) in lines[0] and "cannot read /ai" in lines[0]
    assert not png.exists()


def test_a_crash_file_whose_writer_is_dead_is_not_followed(recorded):
    """The killed writer left its pid file: the viewer shows what was recorded at once and names
    `rig recover`, instead of following a writer that is gone."""
    from rig.outpath import lock_paths, read_holder

    pid = read_holder(recorded["crashed"])
    assert pid is not None and lock_paths(recorded["crashed"])[1].exists()
    src = FileSource(recorded["crashed"], speed=0)
    assert not src.following
    assert f"pid {pid} not running" in src.status() and "rig recover crashed.h5" in src.status()
    got = sum(len(b) for _, b in src.poll())
    with h5py.File(recorded["crashed"], "r", locking=False) as f:
        assert got == f["ai"].shape[0] > 0
    assert src.finished
    src.close()


def test_following_a_crash_file_gives_up_when_no_sample_comes(recorded, tmp_path):
    """Without the writer's pid file (a file copied from the rig's PC) only the staleness tells."""
    copy = tmp_path / "crashed.h5"
    copy.write_bytes(recorded["crashed"].read_bytes())
    now = [0.0]
    src = FileSource(copy, speed=1.0, clock=lambda: now[0], stale_s=20.0)
    assert src.following and src.status().startswith("following")
    got = sum(len(b) for _, b in src.poll())
    assert got > 0
    now[0] = 19.0
    src.poll()
    assert src.following, "gave up before stale_s"
    now[0] = 21.0
    src.poll()
    assert not src.following and "writer gone" in src.status()
    assert src.finished
    src.close()
