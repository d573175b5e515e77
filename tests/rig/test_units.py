"""Channel units: a closed list normalised to SI at load (drivers/units.py). A carbody
accelerometer recorded in g gives the same a_w and model error as in m/s^2. Independent real
processes (the two recordings; the refusals) run two at a time (tests/prestart.py)."""
from __future__ import annotations

import json
import re

import h5py
import pytest

from rig_processes import ROOT, run_rig
from drivers import units
from rig.config import default_path
from tests.prestart import Job, Prestarted

G0 = 9.80665


def rig_with_carbody(tmp_path, name: str, unit: str, sensitivity: float, abort_peak: float):
    """The default rig with the carbody channel in ``unit`` (volts per ``unit`` = ``sensitivity``)."""
    text = default_path("sim-rig.toml").read_text()
    block = re.search(r'name = "carbody_centre_z"\n(.*?\n)\n', text, re.S).group(0)
    new = (block.replace('unit = "m/s^2"', f'unit = "{unit}"')
           .replace("sensitivity_v_per_unit = 1.0", f"sensitivity_v_per_unit = {sensitivity!r}")
           .replace("abort_peak_units = 0.9", f"abort_peak_units = {abort_peak!r}"))
    assert new != block
    path = tmp_path / f"{name}.toml"
    assert "\nunit = 7" in text
    path.write_text(text.replace(block, new).replace("\nunit = 7", '\nunit = "nominal"'))  # model-like twin
    return path


def record(tmp_path, rigs: dict) -> list:
    """One session per ``{name: rig TOML}``, the recordings side by side; the files."""
    outs = {name: tmp_path / f"{name}.h5" for name in rigs}
    with Prestarted({name: Job(("run", "--rig", rig, "--duration", "12", "--out", outs[name], "--no-plot"), cwd=ROOT)
                     for name, rig in rigs.items()}) as started:
        for name in rigs:
            assert started[name].returncode == 0, (name, started[name].stderr)
    return list(outs.values())


def test_a_channel_in_g_gives_the_same_a_w_and_model_error_as_in_m_s2(tmp_path):
    # 1 V/g is 1/9.80665 V per m/s^2: the same accelerometer, configured both ways
    f_g, f_si = record(tmp_path, {"g": rig_with_carbody(tmp_path, "g", "g", 1.0, 0.9 / G0),
                                  "si": rig_with_carbody(tmp_path, "si", "m/s^2", 1.0 / G0, 0.9)})
    with h5py.File(f_g, "r") as f:  # the file keeps the unit and sensitivity as configured
        names = [str(x) for x in f["ai"].attrs["names"]]
        i = names.index("carbody_centre_z")
        assert str(f["ai"].attrs["units"][i]) == "g" and f["ai"].attrs["sensitivity_v_per_unit"][i] == 1.0
        volts_g = f["ai"][:, i]
    with h5py.File(f_si, "r") as f:
        assert str(f["ai"].attrs["units"][i]) == "m/s^2"
        volts_si = f["ai"][:, i]
    assert abs(volts_g).max() > 0.005 and (volts_g == volts_si).all()  # the same volts reached the converter
    ana = run_rig("analyze", f_g, f_si, "--out", tmp_path / "a", "--no-figures")  # a comparison of the two
    assert ana.returncode == 0, ana.stderr
    in_g = json.loads((tmp_path / "a" / "g" / "summary.json").read_text())
    in_si = json.loads((tmp_path / "a" / "si" / "summary.json").read_text())
    assert in_g["channels"]["carbody_centre_z"]["unit"] == "m/s^2"  # analysed in SI
    assert in_g["channels"]["carbody_centre_z"]["rms"] == pytest.approx(in_si["channels"]["carbody_centre_z"]["rms"],
                                                                         rel=1e-9)
    a_g, a_si = in_g["comfort_full_scale"]["a_w"], in_si["comfort_full_scale"]["a_w"]
    assert a_g == pytest.approx(a_si, rel=1e-9) and 0.1 < a_si < 10  # full-scale m/s^2, not g
    err_g = in_g["model_comparison"]["carbody_centre_z"]["mean_abs_db_error"]
    err_si = in_si["model_comparison"]["carbody_centre_z"]["mean_abs_db_error"]
    assert err_g == pytest.approx(err_si, abs=1e-9) and err_si < 3.0  # the model agrees (no 20 dB "error")
    rows = {r["folder"]: r for r in json.loads((tmp_path / "a" / "comparison.json").read_text())["sessions"]}
    assert rows["g"]["a_w"] == pytest.approx(rows["si"]["a_w"], rel=1e-9)


BAD_UNITS = ["furlong/fortnight^2", "", "G"]


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    """The `rig run` refusals of the config tests below, started together two at a time;
    ``(started, folders)`` with the keys ``unit <u>`` and ``missing key``."""
    folders, jobs = {}, {}
    for unit in BAD_UNITS:
        d = folders[f"unit {unit}"] = tmp_path_factory.mktemp("bad-unit")
        rig = rig_with_carbody(d, "bad", unit, 1.0, 0.9)
        jobs[f"unit {unit}"] = Job(("run", "--rig", rig, "--duration", "5", "--out", d / "s.h5"), cwd=ROOT)
    d = folders["missing key"] = tmp_path_factory.mktemp("missing-unit")
    (d / "rig.toml").write_text(default_path("sim-rig.toml").read_text().replace('unit = "m/s^2"\n', "", 1))
    jobs["missing key"] = Job(("run", "--rig", d / "rig.toml", "--duration", "5", "--out", d / "s.h5"), cwd=ROOT)
    with Prestarted(jobs) as started:
        yield started, folders


@pytest.mark.parametrize("unit", BAD_UNITS)
def test_an_unknown_or_missing_unit_in_the_config_is_one_line_exit_2(refusals, unit):
    started, folders = refusals
    out = folders[f"unit {unit}"] / "s.h5"
    assert f'unit = "{unit}"' in (out.parent / "bad.toml").read_text()
    proc = started[f"unit {unit}"]
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert "channels[0]" in line and "unit" in line and "m/s^2" in line  # names the key and the known units
    assert not out.exists()


def test_a_missing_unit_key_is_refused(refusals):
    started, folders = refusals
    assert (folders["missing key"] / "rig.toml").read_text() != default_path("sim-rig.toml").read_text()
    proc = started["missing key"]
    assert proc.returncode == 2 and "missing required key 'unit'" in proc.stderr, proc.stderr


def test_an_unknown_unit_in_a_session_file_is_one_line_exit_2(tmp_path, default_session_file):
    import shutil

    bad = tmp_path / "bad.h5"
    shutil.copy(default_session_file, bad)
    with h5py.File(bad, "r+") as f:
        u = [str(x) for x in f["ai"].attrs["units"]]
        u[1] = "parsec"
        f["ai"].attrs["units"] = u
    proc = run_rig("analyze", bad, "--out", tmp_path / "a", "--no-figures")
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert str(bad) in line and "'parsec'" in line and "bogie_front_x" in line
    assert not (tmp_path / "a").exists()


def test_the_unit_table_against_its_definitions():
    assert units.si_sensitivity(1.0, "g") == pytest.approx(1 / 9.80665, rel=1e-15)  # CGPM standard gravity
    assert units.si_sensitivity(100e-3, "mV") == pytest.approx(100.0)  # 100 mV per mV is 100 V per V
    assert units.si_sensitivity(2.0, "mm") == pytest.approx(2000.0)  # 2 V/mm = 2000 V/m
    assert units.si_sensitivity(5.0, "kN") == pytest.approx(5e-3)
    assert units.si_unit("um") == "m" and units.si_unit("mm/s^2") == "m/s^2"
    for good in units.UNITS:
        assert units.lookup(good).to_si > 0
    with pytest.raises(units.UnknownUnitError, match="unknown unit"):
        units.lookup("m/s/s")
