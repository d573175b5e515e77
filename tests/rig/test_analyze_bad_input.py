"""`rig analyze` on bad input: one line naming the file or option, exit 2, no traceback, no output folder."""
from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest


def _assert_refused(proc, out, *fragments):
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for frag in fragments:
        assert frag in lines[0], lines[0]
    assert not out.exists(), "partial output left behind"
    assert not list(out.parent.glob(f".{out.name}.staging-*")), "staging folder left behind"


def test_missing_file(rig_cli, tmp_path):
    out = tmp_path / "out"
    _assert_refused(rig_cli("analyze", tmp_path / "nope.h5", "--out", out), out, "nope.h5", "not found")


def test_foreign_and_corrupt_files(rig_cli, tmp_path):
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["data"] = np.zeros(10)
    garbage = tmp_path / "garbage.h5"
    garbage.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 40)
    out = tmp_path / "out"
    _assert_refused(rig_cli("analyze", foreign, "--out", out), out, "foreign.h5", "not a rig session file")
    _assert_refused(rig_cli("analyze", garbage, "--out", out), out, "garbage.h5")


def test_truncated_dataset_storage_fails_cleanly(default_session_file, rig_cli, tmp_path):
    """A file whose tail was cut off (disk full, copy interrupted): refused during the streaming pass."""
    broken = tmp_path / "cut.h5"
    data = default_session_file.read_bytes()
    broken.write_bytes(data[: int(len(data) * 0.6)])
    out = tmp_path / "out"
    _assert_refused(rig_cli("analyze", broken, "--out", out), out, "cut.h5")


BAD_OPTIONS = [
    (("--channels", "carbody_centre_z", "no_such_channel"), ("--channels no_such_channel", "carbody_centre_z")),
    (("--band", "20", "3"), ("--band 20 3",)),
    (("--band", "3", "5000"), ("--band 3 5000", "Nyquist")),
    (("--nperseg", "4"), ("--nperseg 4",)),
]


@pytest.fixture(scope="module")
def bad_option_results(default_session_file, tmp_path_factory):
    """Every case of BAD_OPTIONS through `rig analyze` in one child process (tests/batch_cli.py);
    the plain `python -m rig analyze` path is checked for the first case by the test below."""
    from tests.batch_cli import run_batch

    work = tmp_path_factory.mktemp("bad-options")
    outs = [work / f"out{i}" for i in range(len(BAD_OPTIONS))]
    argvs = [["analyze", default_session_file, "--out", out, *args] for out, (args, _) in zip(outs, BAD_OPTIONS)]
    return list(zip(run_batch(argvs, work), outs))


class _Proc:  # what _assert_refused reads of a completed process
    def __init__(self, rc: int, stderr: str):
        self.returncode, self.stderr, self.stdout = rc, stderr, ""


@pytest.mark.parametrize("i", range(len(BAD_OPTIONS)), ids=[" ".join(a) for a, _ in BAD_OPTIONS])
def test_bad_options(bad_option_results, i):
    res, out = bad_option_results[i]
    _assert_refused(_Proc(res["rc"], res["stderr"]), out, *BAD_OPTIONS[i][1])


def test_bad_option_through_a_real_process(default_session_file, rig_cli, tmp_path):
    args, fragments = BAD_OPTIONS[0]
    out = tmp_path / "out"
    _assert_refused(rig_cli("analyze", default_session_file, "--out", out, *args), out, *fragments)


def test_one_bad_file_among_several_writes_nothing(default_session_file, rig_cli, tmp_path):
    other = tmp_path / "copy.h5"
    shutil.copy(default_session_file, other)
    out = tmp_path / "multi"
    proc = rig_cli("analyze", default_session_file, other, tmp_path / "missing.h5", "--out", out)
    _assert_refused(proc, out, "missing.h5")
