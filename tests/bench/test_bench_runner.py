"""The benchmark runner works and its entries measure what they claim (never their speed)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bench import bench_longrun, bench_model, bench_sim  # noqa: E402
from bench.common import child_env, run_measured  # noqa: E402
from bench.gen_session import generate  # noqa: E402

RECORD_FIELDS = {"key", "figure", "status", "value", "unit", "baseline", "baseline_value", "ratio", "target", "met",
                 "notes", "quick", "details"}


def _run(*args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), *map(str, args)], env=child_env(),
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_runner_quick_subset_writes_json_with_baselines_and_targets(tmp_path):
    out = tmp_path / "out.json"
    keys = ["scale_model_prediction_ms", "full_scale_point_ms"]  # cheap ones
    proc = _run("--quick", "--json", out, "--only", *keys)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert set(doc) == {"machine", "run", *keys}
    for field in ("cpu_count", "platform", "python", "numpy"):
        assert doc["machine"][field], field
    assert doc["machine"]["numpy"] == np.__version__
    assert doc["run"]["quick"] is True and doc["run"]["keys"] == keys
    for key in keys:
        rec = doc[key]
        assert RECORD_FIELDS <= set(rec), key
        assert rec["key"] == key and rec["status"] in ("ok", "missing")
        assert rec["baseline"] and rec["target"], key  # every entry names its baseline and its target
    model = doc["scale_model_prediction_ms"]
    assert model["status"] == "ok"
    assert model["value"] > 0 and model["baseline_value"] > 0
    assert model["ratio"] == pytest.approx(model["baseline_value"] / model["value"])
    assert model["details"]["n_dof"] == 12 and model["details"]["n_frequencies"] == 4096
    point = doc["full_scale_point_ms"]
    if point["status"] == "ok":  # the baseline (loop solve) gives the same a_w as the measured path
        assert "relative difference" in point["notes"] and point["details"]["a_w"] > 0
    # the table names every key
    for key in keys:
        assert key in proc.stdout
    # re-rendering the JSON as Markdown (for docs/performance.md) without running anything
    md = tmp_path / "t.md"
    again = _run("--from-json", out, "--markdown", md, timeout=60)
    assert again.returncode == 0, again.stderr
    text = md.read_text()
    assert all(f"`{key}`" in text for key in keys) and doc["machine"]["numpy"] in text


def test_runner_rejects_unknown_key_with_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "out.json"
    proc = _run("--quick", "--json", out, "--only", "no_such_figure", timeout=60)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "no_such_figure" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_model_baseline_loop_equals_batched_prediction():
    """The baseline computes the same prediction as the measured path (independent loop)."""
    from analysis.scale_model import ScaleModel
    from signals.drive import ExcitationSpec

    model = ScaleModel()
    spec = ExcitationSpec(force_per_metre_n_per_m=model.force_per_metre)
    f = np.linspace(0.5, 120.0, 97)
    z0 = spec.z0_psd_model(f)
    ref = bench_model.loop_prediction(model, f, z0, spec.delay_s)
    fast = bench_model.prediction_callable(model, f, z0, spec.delay_s)()
    # relative to each output's own scale (some outputs nearly cancel at some frequencies)
    assert np.all(np.abs(fast - ref) <= 1e-9 * np.abs(ref).max(axis=0))
    assert np.all(np.abs(fast - ref) <= 1e-6 * np.abs(ref) + 1e-12 * np.abs(ref).max(axis=0))


def test_sim_baseline_lsim_blocks_equals_zoh_blocks_and_single_lsim():
    """ZohPlant and the block-wise lsim baseline simulate the same system; both equal one lsim call."""
    import scipy.signal

    cfg, volts, ss, _ = bench_sim._setup(5.0)
    fs, block = cfg.session.sample_rate_hz, cfg.session.block_size
    y_zoh = bench_sim.zoh_blocks(ss, volts, fs, block)
    y_lsim = bench_sim.lsim_blocks(ss, volts, fs, 173)  # a block size that does not divide the length
    _, y_one, _ = scipy.signal.lsim(scipy.signal.StateSpace(*ss), volts, np.arange(len(volts)) / fs, interp=False)
    scale = np.max(np.abs(y_one))
    assert scale > 0
    assert np.max(np.abs(y_lsim - y_one)) / scale < 1e-9
    assert np.max(np.abs(y_zoh - y_one)) / scale < 1e-8


def test_run_measured_reports_the_childs_own_peak_rss():
    ballast = np.ones(30_000_000)  # make this (the parent) process large: 240 MB resident
    big = run_measured([sys.executable, "-c", "import numpy as np, time; a = np.ones(40_000_000); time.sleep(0.2); "
                        "print(a.sum())"])
    small = run_measured([sys.executable, "-c", "print(1)"])
    assert big["returncode"] == 0 and small["returncode"] == 0
    assert big["stdout"].strip() == "40000000.0"
    assert big["peak_rss_mb"] > 320  # 40e6 float64 = 320 MB resident
    assert small["peak_rss_mb"] < 100  # neither the parent's size nor an earlier, larger child counts
    assert ballast.sum() == 30_000_000
    failing = run_measured([sys.executable, "-c", "import sys; sys.exit(3)"])
    assert failing["returncode"] == 3


def test_long_run_growth_from_trace():
    # RSS 100 MB flat until 20 %, then a linear rise to 130 MB at 100 %
    trace = [(p, p, 100.0 if p < 0.2 else 100.0 + 30.0 * (p - 0.2) / 0.8) for p in np.linspace(0, 0.999, 1000)]
    g = bench_longrun.growth_from_trace(trace)
    assert g["reference_rss_mb"] == pytest.approx(100.0)
    assert g["end_rss_mb"] == pytest.approx(100.0 + 30.0 * (0.975 - 0.2) / 0.8, abs=0.1)
    assert g["growth_pct"] == pytest.approx(g["end_rss_mb"] - 100.0, abs=1e-9)


def test_generated_session_is_valid_and_starts_with_the_real_session(tmp_path):
    from rig.session_file import open_session
    from signals.drive import Excitation, ExcitationSpec

    path = tmp_path / "g.h5"
    facts = generate(path, size_mb=3.0, base_s=10.0)
    assert facts["size_mb"] == pytest.approx(path.stat().st_size / 1e6)
    assert 2.0 < facts["size_mb"] < 4.5
    with open_session(path) as sf:
        assert sf.status == "completed" and sf.n_samples == facts["n_samples"] > 10 * 2000
        assert sf.h5["ao"].shape[0] == sf.h5["excitation"].shape[0] == sf.n_samples
        spec = ExcitationSpec(**{k: v for k, v in sf.json_attr("excitation_json").items()
                                 if k in ExcitationSpec.__dataclass_fields__})
        n_base = int(facts["base_segment_s"] * sf.sample_rate_hz)
        z0, volts = Excitation(spec).block(0, n_base)
        np.testing.assert_allclose(sf.h5["excitation"][:n_base], z0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(sf.h5["ao"][:n_base], volts, rtol=1e-6, atol=1e-7)
        # the loopback channels record the drive
        loop = [i for i, loc in enumerate(sf.locations) if loc.startswith("loopback:")]
        assert len(loop) == 2
        ai = sf.h5["ai"][:n_base]
        assert np.max(np.abs(ai[:, loop] - volts)) < 1e-3
        assert np.all(np.isfinite(sf.h5["ai"][...]))
    with h5py.File(path, "r") as f:
        assert f.attrs["generator"] == "bench/gen_session.py"


def test_entry_of_an_absent_component_is_missing_not_an_error(monkeypatch):
    from bench import bench_fullscale, bench_gui

    monkeypatch.setattr(bench_fullscale, "POINT_FUNCTION", "analysis.no_such_module:comfort_point")
    rec = bench_fullscale.full_scale_point(quick=True)
    assert rec["status"] == "missing" and rec["value"] is None and rec["ratio"] is None
    assert "analysis.no_such_module" in rec["notes"] and rec["baseline"] and rec["target"]
    monkeypatch.setattr(bench_gui, "MEASURE_FUNCTION", "rig.no_such_live_view:measure")
    (gui,) = bench_gui.run(quick=True)
    assert gui["status"] == "missing" and gui["value"] is None
