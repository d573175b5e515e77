"""`rig reproduce --quick` as a real subprocess: output contract and self-consistency."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _rig(*args, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "rig", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("repro")
    proc = _rig("reproduce", "--quick", cwd=cwd)
    return cwd, proc


def test_quick_run_writes_json_and_figures_in_default_dir(quick_run):
    cwd, proc = quick_run
    assert proc.returncode == 0, proc.stderr
    out = cwd / "rig-output" / "reproduce"
    for name in ("reproduction.json", "fig7_psd_300kmh.png", "fig9_ride_index_vs_kt.png",
                 "fig10_baseline_vs_optimum.png", "fig11_centre_vs_wall.png", "no_yaw_rod_force_psd.png"):
        assert (out / name).stat().st_size > 1000
    assert "sweep 300 km/h" in proc.stderr and "improvement" in proc.stderr
    assert not list(out.glob("*.tmp"))


def test_reproduction_json_is_consistent_with_its_grid(quick_run):
    cwd, _ = quick_run
    r = json.loads((cwd / "rig-output" / "reproduce" / "reproduction.json").read_text())
    assert r["assumptions"]["options"]["yaw_damper"] == "series"
    assert {"rod_reading", "fra_k", "weighting_variant", "n_bending_modes", "design_variable"} <= set(
        r["assumptions"]["options"])
    g = r["grid"]
    a = np.array(g["a_w"])
    assert a.shape == (len(g["speeds_kmh"]), len(g["values"]), len(g["stations"]))
    i, k = g["speeds_kmh"].index(300.0), g["stations"].index("centre")
    h = r["at_300kmh"]
    j = int(np.flatnonzero(np.isclose(g["values"], 5.77e6))[0])
    assert h["kt_baseline"] == pytest.approx(5.77e6)
    assert h["a_w_baseline"] == a[i, j, k]
    assert h["a_w_optimal"] <= a[i, :, k].min()
    assert h["improvement_pct"] == pytest.approx(100 * (h["a_w_baseline"] - h["a_w_optimal"]) / h["a_w_baseline"])
    assert r["paper"]["a_w_baseline"] == 0.7166 and r["paper"]["improvement_pct"] == 41.0
    v = r["time_domain_validation"]
    for s in ("centre", "front_bogie"):
        assert abs(v["a_w_difference_pct"][s]) < 5
    assert r["nonlinear_rod"]["converged"]  # its speed is a benchmark (bench key reproduce_quick_s), not a test


def test_out_that_is_a_file_is_bad_input(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    proc = _rig("reproduce", "--quick", "--out", str(f), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--out" in proc.stderr and "Traceback" not in proc.stderr


def test_model_full_writes_json_and_rejects_bad_speed(tmp_path):
    proc = _rig("model", "full", "--speed-kmh", "250", "--out", str(tmp_path / "m"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((tmp_path / "m" / "model.json").read_text())
    assert m["speed_kmh"] == 250 and m["assumptions"]["options"]["yaw_damper"] == "series"
    assert m["table1_rod_equivalent_linearisation"]["converged"]
    assert (tmp_path / "m" / "model_full.png").stat().st_size > 1000
    hyst = _rig("model", "full", "--primary-damping", "hysteretic", "--attachment-side", "below",
                "--out", str(tmp_path / "h"), cwd=tmp_path)
    assert hyst.returncode == 0, hyst.stderr
    o = json.loads((tmp_path / "h" / "model.json").read_text())["assumptions"]["options"]
    assert o["primary_x_damping"] == "hysteretic" and o["attachment_side"] == "below"
    bad = _rig("model", "full", "--speed-kmh", "0", "--out", str(tmp_path / "n"), cwd=tmp_path)
    assert bad.returncode == 2 and "--speed-kmh" in bad.stderr and "Traceback" not in bad.stderr


def test_quick_run_points_to_the_doc_and_its_result_renders_every_doc_block(quick_run):
    from analysis.reproduce_doc import RENDERERS, doc_blocks, update_doc

    cwd, proc = quick_run
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("Why this differs from the paper: see docs/reproduction.md")
    section = last.split("section '")[1].rstrip("'")
    doc = (ROOT / "docs" / "reproduction.md").read_text()
    assert f"## {section}" in doc
    r = json.loads((cwd / "rig-output" / "reproduce" / "reproduction.json").read_text())
    assert r["n_mvz_5min"]["n_intervals"] == 60
    assert set(r["sensitivity"]["single"]) >= {"defaults", "attach_below"}
    rendered = doc_blocks(update_doc(doc, r))
    assert set(rendered) == set(RENDERERS)
    assert f"{r['at_300kmh']['a_w_baseline']:.4f}" in rendered["headline"]


def _without_elapsed(x):
    if isinstance(x, dict):
        return {k: _without_elapsed(v) for k, v in x.items() if k != "elapsed_s"}
    if isinstance(x, list):
        return [_without_elapsed(v) for v in x]
    return x


def test_the_forked_command_writes_what_the_study_computes_in_one_process(quick_run):
    """`rig reproduce` computes the second stage in a forked child and draws the figures in two
    processes; every number it writes equals run_study's in this one process (elapsed times aside)."""
    from analysis.reproduce import run_study

    cwd, _ = quick_run
    written = json.loads((cwd / "rig-output" / "reproduce" / "reproduction.json").read_text())
    here = json.loads(json.dumps(run_study(quick=True), allow_nan=False))
    assert _without_elapsed(written) == _without_elapsed(here)
