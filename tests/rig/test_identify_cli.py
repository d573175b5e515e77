"""`rig identify` end to end on the independent simulated rig: sessions recorded by the real CLI on
one rig unit (hidden true parameters, moved further from the nominal model by the twin's
``[backend.sim] perturb`` factors), identified by the real command and scored against
``rig sim truth --rig RIG``; the updated model used by `rig analyze --model`; bad data refused
with exit 2. One shared pair of recorded sessions (120 s with the rod and the two rod-deflection
probes of examples/sim-rig-identify.toml, 40 s without the rod) for the module. Independent real
processes run side by side (the two recordings and `rig sim truth`; the identification and the
joint fit), so the module costs the wall time of the longer of each pair on a 2-core machine."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

from rig.cli import main
from sim_backend.independent_twin import RigHardware
from tests.conftest import ROOT

#: the rig unit, and factors on its drawn truth that put the rod and the primary stiffness outside
#: the tolerances of the nominal model (the unit's own draw already does for the rest). The twin's
#: rod has a nonlinear bush (rod_bush_hardening 0.135 on unit 7): with the rod-deflection probes the
#: fit separates it from the small-amplitude stiffness that `rig sim truth` gives
UNIT = 7
PERTURB = {"traction_rod_k_n_per_m": 1.3, "primary_kz_n_per_m": 0.9}
#: the shakers' suspension (their flexure, the data-sheet value of the twin's hardware)
FLEXURE_N_PER_M = RigHardware().flexure_stiffness_n_per_m
SHAKER_SUSPENSION = f"shaker_suspension_k_n_per_m={FLEXURE_N_PER_M:g}"


def _env(tmp: Path) -> dict:
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                HOME=str(tmp), XDG_CONFIG_HOME=str(tmp / "xdg"), XDG_DATA_HOME=str(tmp / "xdg"),
                QT_QPA_PLATFORM="offscreen")


def _rig(tmp: Path, *args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rig", *map(str, args)], env=_env(tmp), capture_output=True,
                          text=True, timeout=timeout, cwd=tmp)


def _rig_started(tmp: Path, *args) -> subprocess.Popen:
    """``python -m rig ARGS`` started in the background, its stdout and stderr into files (a pipe
    nobody reads yet could fill and stall it); finish it with :func:`_finished`."""
    logs = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
    proc = subprocess.Popen([sys.executable, "-m", "rig", *map(str, args)], env=_env(tmp), stdout=logs[0],
                            stderr=logs[1], text=True, cwd=tmp, stdin=subprocess.DEVNULL)
    proc.logs = logs
    return proc


def _finished(proc: subprocess.Popen, timeout=300) -> subprocess.CompletedProcess:
    """Wait for a process of :func:`_rig_started` (killed if it outlives ``timeout`` s)."""
    try:
        proc.wait(timeout=timeout)
    finally:
        proc.kill()
        proc.wait()
    out, err = (f.seek(0) or f.read() for f in proc.logs)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _rig_toml(folder: Path, rod: bool) -> Path:
    """The rig with the rod: examples/sim-rig-identify.toml (the probes); without: sim-rig.toml."""
    text = (ROOT / "examples" / ("sim-rig-identify.toml" if rod else "sim-rig.toml")).read_text()
    assert f"\nunit = {UNIT} " in text  # the default simulated rig is that unit
    if not rod:
        text = text.replace("traction_rod = true", "traction_rod = false")
    perturb = ", ".join(f"{k} = {v!r}" for k, v in PERTURB.items())
    path = folder / ("rig-rod.toml" if rod else "rig-norod.toml")
    path.write_text(text + f"perturb = {{{perturb}}}\n")
    return path


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> dict:
    """The 120 s identification session (examples/identify.toml) with the rod, 40 s without, and
    the rig's truth as `rig sim truth --rig` prints it (three processes side by side)."""
    tmp = tmp_path_factory.mktemp("identify")
    out = {"tmp": tmp}
    procs = {}
    for rod, extra in ((True, ()), (False, ("--duration", "40"))):
        h5 = tmp / ("rod.h5" if rod else "norod.h5")
        rig_toml = _rig_toml(tmp, rod)
        procs[h5] = _rig_started(tmp, "run", ROOT / "examples" / "identify.toml", "--rig", rig_toml, *extra,
                                 "--out", h5, "--no-plot")
        out["rod" if rod else "norod"] = h5
    truth = _rig_started(tmp, "sim", "truth", "--rig", _rig_toml(tmp, True))
    for h5, p in procs.items():
        proc = _finished(p)
        assert proc.returncode == 0, (h5.name, proc.stderr)
    proc = _finished(truth)
    assert proc.returncode == 0, proc.stderr
    body = json.loads(proc.stdout)
    assert body["unit"] == UNIT and body["perturb"] == PERTURB
    out["truth"] = body["parameters"]
    return out


@pytest.fixture(scope="module")
def joint_fit(sessions):
    """`rig identify` of both sessions together, started in the background (it runs while the
    identification of the rod session and the tests after it do); the joint test waits for it."""
    # every parameter the unit moved is fitted (a subset leaves the others' errors to bias it)
    proc = _rig_started(sessions["tmp"], "identify", sessions["rod"], sessions["norod"], "--fix", SHAKER_SUSPENSION,
                        "--segment-s", "4.096", "--bootstrap", "0", "--out", sessions["tmp"] / "id-joint")
    yield proc
    if proc.poll() is None:  # not waited for (its test deselected): ended with the module
        proc.kill()
        proc.wait()


@pytest.fixture(scope="module")
def identified(sessions, joint_fit) -> dict:
    tmp = sessions["tmp"]
    out = tmp / "id"
    proc = _rig(tmp, "identify", sessions["rod"], "--fix", SHAKER_SUSPENSION, "--bootstrap", "20", "--out", out)
    assert proc.returncode == 0, proc.stderr
    return {"out": out, "json": json.loads((out / "identify.json").read_text()), "proc": proc}


TOLERANCES = {"traction_rod_k_n_per_m": 0.10, "bending_1_hz": 0.01, "bending_2_hz": 0.01, "bending_1_damping": 0.25,
              "bending_2_damping": 0.25, "primary_kz_n_per_m": 0.05}


def test_identify_recovers_the_true_parameters(identified, sessions):
    truth = sessions["truth"]
    est = identified["json"]["estimates"]
    for name, tol in TOLERANCES.items():
        # the nominal model is outside the tolerance: the fit has to move it there
        assert abs(est[name]["nominal"] / truth[name] - 1) > tol
        e = est[name]
        assert e["determined"] is True, (name, e)
        assert abs(e["value"] / truth[name] - 1) < tol, (name, e["value"], truth[name])
        lo, hi = e["ci95"]
        assert lo < e["value"] < hi and e["stderr"] > 0
    # the attachment is a symmetry of this rig (shaker at the bogie centre): not determined
    att = est["rod_attachment"]
    assert att["determined"] is False and att["value"] is None and set(att["cost"]) == {"above", "below"}
    # the rod value is the small-amplitude stiffness, the bush's scale is the twin's, and the
    # equivalent stiffness at the session's deflection is above the small-amplitude one by the bush
    rod, bush, k_eq = (est[n] for n in ("traction_rod_k_n_per_m", "rod_bush_hardening", "traction_rod_k_eq_n_per_m"))
    assert rod["meaning"].startswith("small-amplitude")
    assert bush["determined"] and abs(bush["value"] / truth["rod_bush_hardening"] - 1) < 0.15, bush
    assert k_eq["determined"] and k_eq["derived"] and 1.01 < k_eq["value"] / rod["value"] < 1.3
    assert set(k_eq["per_rod"]) == {"rod:front", "rod:rear"}
    for entry in k_eq["per_rod"].values():
        assert 0.01e-3 < entry["rms_deflection_m"] < 0.2e-3
    corr = identified["json"]["correlation"]
    m = np.array(corr["matrix"], dtype=float)
    assert np.allclose(np.diag(m), 1.0) and np.allclose(m, m.T, equal_nan=True)


def test_identify_outputs_and_fit_error(identified):
    body, out = identified["json"], identified["out"]
    fe = body["fit_error_db"]
    assert fe["before"] > 1.0 and fe["after"] <= 1.0, fe
    for name in body["figures"]:
        assert (out / name).stat().st_size > 10_000
    assert len(body["figures"]) == 5  # one per accelerometer and rod-deflection probe of the rig
    model = tomllib.loads((out / "model.toml").read_text())
    assert model["format"] == "rig-model"
    # a linear model: the rod as it behaves at the session's deflection
    assert model["parameters"]["traction_rod_k_n_per_m"] == body["estimates"]["traction_rod_k_eq_n_per_m"]["value"]
    assert model["rig"]["shaker_suspension_k_n_per_m"] == FLEXURE_N_PER_M
    fs = body["full_scale"]
    # the identified rod maps back by similitude: 24.5^3 times the scale value
    assert fs["parameters"]["traction_rod_k_n_per_m"]["full_scale"] == pytest.approx(
        body["estimates"]["traction_rod_k_n_per_m"]["value"] * 24.5**3, rel=2e-3)
    assert 0.2 < fs["a_w_nominal_m_s2"] < 2 and 0.2 < fs["a_w_identified_m_s2"] < 2
    # full scale: the small-amplitude rod plus the identified bush, linearised at the full-scale deflection
    assert fs["rod_bush_hardening"] == body["estimates"]["rod_bush_hardening"]["value"]
    for side in ("front", "rear"):
        assert fs["rods"][side]["k_eq_n_per_m"] > fs["parameters"]["traction_rod_k_n_per_m"]["full_scale"]
    assert "identify: fit" in identified["proc"].stderr  # a line per stage when not on a terminal


def test_updated_model_used_by_analyze(identified, sessions):
    tmp = sessions["tmp"]
    runs = {}
    assert main(["analyze", str(sessions["rod"]), "--no-figures", "--out", str(tmp / "an-before")]) == 0
    proc = _rig(tmp, "analyze", sessions["rod"], "--no-figures", "--out", tmp / "an-after",
                "--model", identified["out"] / "model.toml")  # the real process
    assert proc.returncode == 0, proc.stderr
    for label in ("before", "after"):
        runs[label] = json.loads((tmp / f"an-{label}" / "summary.json").read_text())
    before, after = (runs[k]["model_comparison"] for k in ("before", "after"))
    # the accelerometers: the rod-deflection probes see the bush's distortion too (power no linear
    # model file predicts; rod_front_deflection 1.1 dB after), judged in rig identify's fit instead
    worse_before = [ch for ch in before if before[ch]["mean_abs_db_error"] > 1.0 and "deflection" not in ch]
    assert worse_before, before
    for ch in worse_before:
        assert after[ch]["mean_abs_db_error"] <= 1.0, (ch, before[ch], after[ch])
    assert runs["after"]["model_file"].endswith("model.toml")
    assert main(["model", "scaled", "--model", str(identified["out"] / "model.toml"), "--out", str(tmp / "ms"),
                 "--n-freq", "256"]) == 0
    modes = json.loads((tmp / "ms" / "model.json").read_text())["assumptions"]["bending_mode_frequencies_hz"]
    assert modes[0] == pytest.approx(identified["json"]["estimates"]["bending_1_hz"]["value"])


def test_rod_stiffness_undetermined_without_the_rod(sessions):
    tmp = sessions["tmp"]
    out = tmp / "id-norod"
    assert main(["identify", str(sessions["norod"]), "--params", "k_t,bending", "--segment-s", "2.048",
                 "--bootstrap", "0", "--out", str(out)]) == 0
    est = json.loads((out / "identify.json").read_text())["estimates"]
    truth = sessions["truth"]
    assert est["traction_rod_k_n_per_m"]["determined"] is False
    assert est["traction_rod_k_n_per_m"]["value"] is None and est["traction_rod_k_n_per_m"]["stderr"] is None
    assert est["bending_1_hz"]["determined"] is True
    assert abs(est["bending_1_hz"]["value"] / truth["bending_1_hz"] - 1) < 0.01


def _copy_with(src: Path, dst: Path, edit) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst


def _cut(f, n):
    for name in ("ai", "ao", "excitation"):
        f[name].resize(n, axis=0)


def test_bad_data_refused_with_one_line(sessions, capsys):
    tmp = sessions["tmp"]
    src = sessions["norod"]
    rng = np.random.default_rng(3)

    def saturate(f):
        col = list(f["ai"].attrs["names"]).index("carbody_centre_z")
        data = f["ai"][:, col]
        data[::50] = f["ai"].attrs["range_v"][col]
        f["ai"][:, col] = data

    def incoherent(f):
        for col, loc in enumerate(f["ai"].attrs["locations"]):
            if not str(loc).startswith("loopback:"):
                f["ai"][:, col] = 1e-3 * rng.standard_normal(f["ai"].shape[0])

    def no_loopback(f):
        f["ai"].attrs["locations"] = [("elsewhere" if str(x).startswith("loopback:") else x)
                                      for x in f["ai"].attrs["locations"]]

    cases = {"too short": lambda f: _cut(f, 10_000), "saturated": saturate, "incoherent": incoherent,
             "missing channels": no_loopback}
    for word, edit in cases.items():
        path = _copy_with(src, tmp / f"bad-{word.replace(' ', '-')}.h5", edit)
        capsys.readouterr()
        status = main(["identify", str(path), "--params", "bending", "--segment-s", "2.048", "--bootstrap", "0",
                       "--out", str(tmp / f"out-{word}")])
        err = capsys.readouterr().err
        assert status == 2, (word, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and word in lines[0] and path.name in lines[0], (word, err)
        assert not (tmp / f"out-{word}").exists()


def test_live_view_predicts_with_the_model_file(identified, sessions):
    """`rig view/run --model FILE`: the view's model is the file's, with the session's rod flag."""
    from rig.cmd_view import with_model_file
    from rig.gui.view_state import SessionMeta
    from rig.session_file import open_session

    with open_session(sessions["norod"]) as sf:
        meta = with_model_file(SessionMeta.from_file(sf), str(identified["out"] / "model.toml"))
    assert meta.model.options.traction_rod is False
    k_eq = identified["json"]["estimates"]["traction_rod_k_eq_n_per_m"]["value"]
    assert meta.model.k_t_n_per_m == pytest.approx(k_eq)
    assert meta.model.mode_frequencies_hz[0] == pytest.approx(identified["json"]["estimates"]["bending_1_hz"]["value"])


def test_joint_fit_of_sessions_with_and_without_the_rod(sessions, joint_fit):
    out = sessions["tmp"] / "id-joint"
    proc = _finished(joint_fit)
    assert proc.returncode == 0, proc.stderr
    body = json.loads((out / "identify.json").read_text())
    truth = sessions["truth"]
    assert [s["traction_rod"] for s in body["fit"]["sessions"]] == [True, False]
    est = body["estimates"]
    assert est["traction_rod_k_n_per_m"]["determined"]
    assert abs(est["traction_rod_k_n_per_m"]["value"] / truth["traction_rod_k_n_per_m"] - 1) < 0.10
    assert abs(est["bending_1_hz"]["value"] / truth["bending_1_hz"] - 1) < 0.01
    assert set(est["rod_attachment"]["cost"]) == {"above", "below"}
    assert any(name.startswith("frf_norod") for name in body["figures"])


def test_without_the_probes_the_rod_is_the_equivalent_stiffness(sessions):
    """The same session with its rod-deflection channels moved off the rods (locations renamed): the
    rod value is named the equivalent linear stiffness, the bush is not fitted, no k_eq is derived."""
    tmp = sessions["tmp"]

    def unprobe(f):
        f["ai"].attrs["locations"] = [("unused_" + str(x) if "deflection" in str(x) else x)
                                      for x in f["ai"].attrs["locations"]]

    path = _copy_with(sessions["rod"], tmp / "rod-noprobes.h5", unprobe)
    out = tmp / "id-noprobes"
    assert main(["identify", str(path), "--fix", SHAKER_SUSPENSION, "--bootstrap", "0", "--attachment", "above",
                 "--out", str(out)]) == 0
    est = json.loads((out / "identify.json").read_text())["estimates"]
    rod = est["traction_rod_k_n_per_m"]
    assert rod["determined"] and rod["meaning"].startswith("equivalent linear stiffness")
    assert "no rod-deflection channels" in rod["meaning"]
    assert est["rod_bush_hardening"]["determined"] is False and est["rod_bush_hardening"]["value"] is None
    assert "traction_rod_k_eq_n_per_m" not in est
    # the equivalent stiffness is above the small-amplitude truth by about the bush's share
    assert 1.0 < rod["value"] / sessions["truth"]["traction_rod_k_n_per_m"] < 1.15


def test_a_rod_probe_that_is_not_a_displacement_is_refused(sessions, capsys):
    tmp = sessions["tmp"]

    def volts(f):
        locs = [str(x) for x in f["ai"].attrs["locations"]]
        units = [str(x) for x in f["ai"].attrs["units"]]
        units[locs.index("rod_rear_deflection")] = "V"
        f["ai"].attrs["units"] = units

    path = _copy_with(sessions["rod"], tmp / "rod-probe-volts.h5", volts)
    capsys.readouterr()
    status = main(["identify", str(path), "--bootstrap", "0", "--out", str(tmp / "out-probe-volts")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(lines) == 1, lines
    assert path.name in lines[0] and "rod_rear_deflection" in lines[0] and "displacement" in lines[0]
    assert not (tmp / "out-probe-volts").exists()
