"""`rig analyze --out`: outputs stay inside the output folder whatever the input files are called,
and nothing is written through a symbolic link (real processes, a real recorded session). The
module's processes are independent: the ``procs`` fixture lays out each test's folder and starts
them all up front, two at a time (tests/prestart.py)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from rig.out_paths import OutputPathError, folder_names, write_text_nofollow
from tests.prestart import Job, Prestarted

INPUT_NAMES = ["a.h5", "...h5", ".h5", "a b;$(x).h5"]

@pytest.fixture(scope="module")
def session_file(campaign_bases) -> Path:
    return campaign_bases["completed"]


@pytest.fixture(scope="module")
def procs(session_file, tmp_path_factory):
    """Each test's folder (``folders[test]``) laid out as the test describes, and its processes
    started; ``(started, folders)``."""
    folders = {name: tmp_path_factory.mktemp(name) for name in ("names", "out-link", "links-inside")}
    d = folders["names"]  # input names that look like paths
    (d / "in").mkdir()
    for n in INPUT_NAMES:
        shutil.copy(session_file, d / "in" / n)
    (d / "work").mkdir()
    d = folders["out-link"]  # --out a symbolic link, to a folder and dangling
    (d / "target").mkdir()
    (d / "link").symlink_to(d / "target", target_is_directory=True)
    (d / "dangling").symlink_to(d / "elsewhere")
    d = folders["links-inside"]  # symbolic links inside --out
    (d / "victim.txt").write_text("user data")
    (d / "out").mkdir()
    (d / "out" / "summary.json").symlink_to(d / "victim.txt")
    (d / "victim-dir").mkdir()
    (d / "multi").mkdir()
    (d / "multi" / "completed-2").symlink_to(d / "victim-dir", target_is_directory=True)
    names, link, inside = folders["names"], folders["out-link"], folders["links-inside"]
    jobs = {"names": Job(("analyze", *[names / "in" / n for n in INPUT_NAMES], "--out", names / "work" / "D",
                          "--no-figures"), cwd=names / "work"),
            "out link": ("analyze", session_file, "--out", link / "link", "--no-figures"),
            "out dangling": ("analyze", session_file, "--out", link / "dangling", "--no-figures"),
            # --overwrite: the folder's earlier results may be replaced, but never through a symbolic link
            "inside one": ("analyze", session_file, "--out", inside / "out", "--no-figures", "--overwrite"),
            "inside multi": ("analyze", session_file, session_file, "--out", inside / "multi", "--no-figures",
                             "--overwrite")}
    with Prestarted(jobs) as started:
        yield started, folders


def refused(proc, *fragments):
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for frag in fragments:
        assert frag in lines[0], lines[0]


def tree(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def test_input_names_cannot_lead_outputs_out_of_the_folder(procs):
    started, folders = procs
    names, inputs, work = INPUT_NAMES, folders["names"] / "in", folders["names"] / "work"
    out = work / "D"
    proc = started["names"]
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in work.iterdir()) == ["D"], "something was written beside --out"
    assert sorted(p.name for p in inputs.iterdir()) == sorted(names), "something was written beside the inputs"
    comparison = json.loads((out / "comparison.json").read_text())
    folders = [row["folder"] for row in comparison["sessions"]]
    assert folders == folder_names([Path(n) for n in names]) == ["a", "session-2", "h5", "a_b___x_"]
    for folder in folders:
        assert (out / folder / "summary.json").is_file()
        assert (out / folder).resolve().parent == out.resolve()


def test_folder_names_are_safe_and_unique():
    names = folder_names([Path(p) for p in ["x/../..h5", "A.h5", "a.h5", "a-2.h5", "/", "é.h5", "x" * 300 + ".h5"]])
    assert len(set(n.lower() for n in names)) == len(names)
    for n in names:
        assert n and not n.startswith(".") and "/" not in n and len(n) <= 110 and n.isascii()


def test_out_that_is_a_symlink_is_refused(procs):
    started, folders = procs
    tmp_path = folders["out-link"]
    target, link = tmp_path / "target", tmp_path / "link"
    refused(started["out link"], str(link), "symbolic link")
    refused(started["out dangling"], "symbolic link")
    assert list(target.iterdir()) == [] and not (tmp_path / "elsewhere").exists()
    assert not list(tmp_path.glob(".*staging*"))


def test_symlinks_inside_out_are_not_followed(procs):
    started, folders = procs
    tmp_path = folders["links-inside"]
    victim, out = tmp_path / "victim.txt", tmp_path / "out"
    # --overwrite: the folder's earlier results may be replaced, but never through a symbolic link
    refused(started["inside one"], "summary.json", "symbolic link")
    assert victim.read_text() == "user data"
    assert tree(out) == {"summary.json"}, "partial output left behind"

    victim_dir, multi = tmp_path / "victim-dir", tmp_path / "multi"
    refused(started["inside multi"], "completed-2", "symbolic link")
    assert list(victim_dir.iterdir()) == []
    assert tree(multi) == {"completed-2"}


def test_write_text_nofollow(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("keep")
    (tmp_path / "link").symlink_to(victim)
    with pytest.raises(OutputPathError, match="symbolic link"):
        write_text_nofollow(tmp_path / "link", "overwritten")
    assert victim.read_text() == "keep"
    write_text_nofollow(tmp_path / "new.json", "{}")
    assert (tmp_path / "new.json").read_text() == "{}"
