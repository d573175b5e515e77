"""`rig excitation` and the limit refusal, through the real CLI in subprocesses (all of them
independent: started up front, two at a time, by the module's ``procs`` fixture; tests/prestart.py)."""
import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy import integrate, signal

from signals import fra
from tests.prestart import Prestarted
from rig.config import default_path

SCALE = 24.5
OVER_LIMIT = [("daq", "ao_range_v", "0.5", "V"), ("shakers", "max_stroke_m", "0.0004", "m")]


@pytest.fixture(scope="module")
def procs(tmp_path_factory):
    """Every process of the module, each with its own output folder; ``(started, folders)``."""
    folders = {name: tmp_path_factory.mktemp(name) for name in ("excitation", "highpass", "preview60")}
    jobs = {"preview300": ("excitation", "--duration", "300", "--out", folders["excitation"] / "preview"),
            "highpass": ("excitation", "--duration", "30", "--highpass-hz", "2", "--out", folders["highpass"]),
            "preview60": ("excitation", "--duration", "60", "--out", folders["preview60"])}
    for table, key, value, _ in OVER_LIMIT:
        d = folders[key] = tmp_path_factory.mktemp(f"over-{key}")
        rig = _rig_with(d, table, key, value)
        jobs[f"run {key}"] = ("run", "--rig", rig, "--out", d / "s.h5", "--no-plot")
        jobs[f"excitation {key}"] = ("excitation", "--rig", rig, "--out", d / "preview")
    with Prestarted(jobs) as started:
        yield started, folders


@pytest.fixture(scope="module")
def preview_300s(procs):
    started, folders = procs
    proc = started["preview300"]
    assert proc.returncode == 0, proc.stderr
    return folders["excitation"] / "preview", proc.stdout


def test_third_octave_within_1_db_and_rear_delay(preview_300s):
    out, _ = preview_300s
    with h5py.File(out / "drive.h5", "r") as f:
        assert f.attrs["format"] == "rig-drive"
        z = f["excitation"][...]
        ao = f["ao"][...]
        fs = float(f.attrs["sample_rate_hz"])
    assert z.shape == (600000, 2) and ao.shape == (600000, 2)
    front = z[:, 0]
    nperseg = 2**15
    freq, p = signal.welch(front, fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2, detrend=False)
    v = 300 / 3.6
    for n in range(3, 17):  # nominal one-third-octave bands 2 ... 40 Hz
        centre = 10 ** (n / 10)
        lo, hi = centre * 10 ** (-1 / 20), centre * 10 ** (1 / 20)
        sel = (freq >= lo) & (freq < hi)
        achieved = p[sel].mean()
        # the target band mean by quadrature of the model-scale temporal FRA PSD (k = 0.25)
        tgt, _ = integrate.quad(lambda x: float(fra.vertical_temporal_psd(np.array([x]), v, 6)[0]) / SCALE**2, lo, hi)
        err_db = 10 * np.log10(achieved / (tgt / (hi - lo)))
        assert abs(err_db) < 1.0, (centre, err_db)
    d = 420  # 0.210 s at 2 kHz
    np.testing.assert_allclose(z[d:, 1], z[:-d, 0], rtol=0, atol=1e-9 * np.abs(z).max())
    # /ao is the drive law on /excitation: (2 k_pz z0 + 2 c_pz dz0/dt) / (force constant x gain), the
    # derivative by a 5-point stencil of the 2 kHz samples (error (w h)^4 / 30 < 3e-5 below 55 Hz)
    h = 1 / 2000
    rate = (-z[4:] + 8 * z[3:-1] - 8 * z[1:-3] + z[:-4]) / (12 * h)
    mid = slice(10000, -10000)
    expected = (1339.58 * z[2:-2] + 4 * 3.92e4 / 24.5**3 * rate) / 1.3
    np.testing.assert_allclose(ao[2:-2][mid], expected[mid], rtol=0, atol=2e-3 * np.abs(expected).max())
    assert np.abs(ao[0]).max() == 0 and np.abs(ao[-1]).max() == 0


def test_statistics_and_figure(preview_300s):
    out, stdout = preview_300s
    summary = json.loads((out / "excitation.json").read_text())
    st = summary["statistics"]
    with h5py.File(out / "drive.h5", "r") as f:
        z, ao = f["excitation"][...], f["ao"][...]
    np.testing.assert_allclose(st["z0_model_m"]["rms"], np.sqrt(np.mean(z**2, axis=0)), rtol=1e-9)
    np.testing.assert_allclose(st["volts"]["peak"], np.abs(ao).max(axis=0), rtol=1e-6)  # /ao is float32
    assert st["peak_volts"] == pytest.approx(np.abs(ao).max(), rel=1e-6)
    assert st["ao_range_v"] == 10.24
    assert {r["name"] for r in summary["limits"]} == {"D/A range", "amplifier current", "amplifier output voltage",
                                                       "shaker force", "shaker stroke"}
    assert re.search(r"peak volts [\d.]+ V against the limit 10.24 V", stdout)
    assert "crest factor" in stdout and "no high-pass" in stdout
    png = (out / "excitation_psd.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000


def test_highpass_effect_is_stated(procs):
    started, folders = procs
    tmp_path, proc = folders["highpass"], started["highpass"]
    assert proc.returncode == 0, proc.stderr
    hp = json.loads((tmp_path / "excitation.json").read_text())["highpass"]
    assert hp["attenuation_db"]["at_fc"] == pytest.approx(-3.0103, abs=1e-3)  # Butterworth: half power at f_c
    assert 0 < hp["variance_removed_fraction"] < 1
    assert "high-pass 2 Hz" in proc.stdout and "% of the profile variance" in proc.stdout


def test_preview_matches_the_recorded_session(default_session_file, procs):
    """`rig run` (blocks of 200) and `rig excitation` (blocks of 65536): the same samples."""
    started, folders = procs
    tmp_path, proc = folders["preview60"], started["preview60"]
    assert proc.returncode == 0, proc.stderr
    with h5py.File(tmp_path / "drive.h5", "r") as a, h5py.File(default_session_file, "r") as b:
        assert np.array_equal(a["excitation"][...], b["excitation"][...])
        assert np.array_equal(a["ao"][...], b["ao"][...])


def _rig_with(tmp_path: Path, table: str, key: str, value: str) -> Path:
    text = default_path("sim-rig.toml").read_text()
    new, n = re.subn(rf"(\[{re.escape(table)}\][^\[]*?\n){key} = [^\n]*", rf"\g<1>{key} = {value}", text, count=1)
    assert n == 1
    path = tmp_path / "rig.toml"
    path.write_text(new)
    return path


@pytest.mark.parametrize("table, key, value, unit", OVER_LIMIT)
def test_over_limit_session_is_refused_before_anything_is_written(procs, table, key, value, unit):
    started, folders = procs
    tmp_path = folders[key]
    out = tmp_path / "s.h5"
    proc = started[f"run {key}"]
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    line = lines[0]
    assert f"[{table}] {key}" in line
    assert re.search(rf"peak [\d.e-]+ {unit} > {re.escape(value.rstrip('0'))}[\d]* {unit}", line), line
    assert "track_class" in line
    assert not out.exists() and not list(tmp_path.glob("*.h5*"))
    prev = tmp_path / "preview"
    proc2 = started[f"excitation {key}"]
    assert proc2.returncode == 2 and f"[{table}] {key}" in proc2.stderr
    assert not prev.exists()
