"""The corrupted-file campaign (bench/file_campaign.py) as a test: a fixed, seeded sample of damaged,
hostile and foreign files, derived from sessions recorded with the real CLI, through `rig analyze`
and `rig view --screenshot` in one long-lived child per command (``python -m rig.batch``) under a
memory limit and a per-file timeout; plus the worst cases as separate real processes.
Nothing may end in a traceback, a hang, a crash or a message that does not name the file."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from bench import file_campaign as fc

resource = pytest.importorskip("resource")
SAMPLE_SEED, SAMPLE_N = 2021, 20
HOSTILE = ("external-storage", "external-link", "virtual")


@pytest.fixture(scope="module")
def bases(campaign_bases) -> dict[str, Path]:
    return campaign_bases


@pytest.fixture(scope="module")
def sample(bases, tmp_path_factory) -> list[dict]:
    return fc.make_files(bases, tmp_path_factory.mktemp("campaign-files"), SAMPLE_N, SAMPLE_SEED)


def test_base_files_are_what_they_claim(bases):
    for name, status in (("completed", "completed"), ("aborted", "aborted")):
        with h5py.File(bases[name], "r") as f:
            assert f.attrs["status"] == status
    with pytest.raises(OSError, match="already open for write"):  # the crash file: SWMR writer killed
        h5py.File(bases["crashed"], "r")


def check_outcomes(results: list[dict], command: str) -> dict:
    c = fc.counts(results)
    bad = [(r["outcome"], Path(r["path"]).name, r["detail"], r["stderr"][-400:]) for r in results
           if r["outcome"] not in ("clean error", "analysed")]
    assert not bad, f"{command}: {c}\n" + "\n".join(map(str, bad))
    for r in results:  # never analysable: hostile storage, foreign files, a closed file cut short
        if r["kind"] in HOSTILE + ("foreign",) or (r["kind"] == "truncate" and "crashed" not in r["path"]):
            assert r["outcome"] == "clean error", r
    print(f"\n{command} sample: {json.dumps(c)}")
    return c


def test_sample_through_rig_analyze(sample, tmp_path):
    results = fc.run_batch("analyze", sample, tmp_path, extra=("--no-figures",))
    c = check_outcomes(results, "analyze")
    assert c["tried"] == SAMPLE_N and c["analysed"] >= 1 and c["clean error"] >= SAMPLE_N // 2
    for i, r in enumerate(results):
        out = tmp_path / f"a{i:04d}"
        if r["outcome"] == "analysed":
            summary = json.loads((out / "summary.json").read_text())
            assert summary["n_samples"] > 0 and summary["channels"]
            assert all(np.isfinite(ch["rms"]) for ch in summary["channels"].values())
        else:
            assert not out.exists(), f"partial output for {r['path']}"


def test_sample_through_rig_view_screenshot(sample, tmp_path):
    results = fc.run_batch("view", sample, tmp_path)
    c = check_outcomes(results, "view")
    assert c["analysed"] >= 1
    for i, r in enumerate(results):
        png = tmp_path / f"v{i:04d}.png"
        assert png.exists() == (r["outcome"] == "analysed"), r
        if png.exists():
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def run_limited(args, limit_bytes, timeout_s=fc.TIMEOUT_S, cwd=None):
    return subprocess.run([sys.executable, "-m", "rig", *map(str, args)], cwd=cwd, env=fc.env(), capture_output=True,
                          text=True, timeout=timeout_s, preexec_fn=fc.limit_memory(limit_bytes))


@pytest.mark.parametrize("case", ["external-storage-passwd", "truncated-crash-file"])
def test_worst_cases_in_separate_processes(bases, tmp_path, case):
    path = tmp_path / f"{case}.h5"
    if case == "external-storage-passwd":
        path.write_bytes(bases["completed"].read_bytes())
        fc._external_storage(path, "/etc/passwd", None)
        expect = "external storage in '/etc/passwd'"
    elif case == "truncated-crash-file":
        data = bases["crashed"].read_bytes()  # the data region cut: a SWMR reader of it used to retry forever
        path.write_bytes(data[: len(data) // 2])
        expect = str(path)
    for args, limit in ((["analyze", path, "--out", tmp_path / "a"], fc.MEMORY_LIMIT_ANALYZE),
                        (["view", path, "--screenshot", tmp_path / "v.png", "--after", "0.2"], fc.MEMORY_LIMIT_VIEW)):
        proc = run_limited(args, limit, cwd=tmp_path)  # a hang fails through the timeout
        lines = proc.stderr.strip().splitlines()
        if case == "truncated-crash-file" and proc.returncode == 0:  # what survived the cut is analysable
            assert fc.classify(proc.returncode, proc.stderr, str(path)) == "analysed"
            continue
        assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, (args[0], proc.stderr)
        assert str(path) in lines[0] and expect in lines[0], lines[0]
        assert not (tmp_path / "a").exists() and not (tmp_path / "v.png").exists()


@pytest.mark.parametrize("key,value", [("bogie_delay_s", 0.0), ("bogie_delay_s", -0.2), ("bogie_delay_s", 1e300),
                                       ("sample_rate_hz", 1e-9), ("newton_per_volt", float("nan")),
                                       ("model_json", "[" * 50000 + "]" * 50000)])
def test_non_physical_attributes_refused_before_use(bases, tmp_path, key, value):
    """``bogie_delay_s <= 0`` sent the anti-peak list into an endless loop eating memory; deep JSON
    raised RecursionError."""
    from rig.session_file import SessionFileError, open_session

    path = tmp_path / "s.h5"
    path.write_bytes(bases["completed"].read_bytes())
    with h5py.File(path, "r+") as f:
        f.attrs[key] = value
    with pytest.raises(SessionFileError, match=key) as info:
        open_session(path).close()
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    with h5py.File(path, "r+") as f:  # the same file with the recorded value opens
        f.attrs[key] = h5py.File(bases["completed"], "r").attrs[key]
    open_session(path).close()
