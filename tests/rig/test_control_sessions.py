"""Closed-loop control on the simulated rig, through real ``rig run`` processes.

The rig (examples/control-sim-rig.toml) is the independent twin, non-nominal unit 7, with
heavier shaker armatures on stiffer flexures than the twin's defaults: the open-loop drive law
misses the stinger force by up to about 5 dB. Judged against independent references: the twin's
exact linear FRF (its state space, not the identified one), scipy's Welch PSD of the recorded
forces, and the TWR reference record re-aligned sample by sample.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.signal

from control.reference import reference_psd
from control.tolerance import band_error_db
from rig.config import load_config
from rig.control_setup import drive_band_hz, rig_config_hash, volts_limit
from rig.setup import excitation_spec, model_options
from sim_backend.backend import TWIN_LOCATION
from sim_backend.independent_twin import RigHardware, assemble, frequency_response
from sim_backend.rig_units import draw, parse_unit, with_perturbation

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def _env(tmp: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.update(HOME=str(tmp), XDG_CONFIG_HOME=str(tmp / "cfg"), XDG_DATA_HOME=str(tmp / "data"),
               XDG_CACHE_HOME=str(tmp / "cache"), QT_QPA_PLATFORM="offscreen")
    return env


def _start(tmp: Path, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rig", "run", *map(str, args), "--no-plot"], cwd=tmp,
                            env=_env(tmp), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen, timeout: float = 400) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """The two examples, run side by side."""
    tmp = tmp_path_factory.mktemp("control")
    procs = {name: _start(tmp, EXAMPLES / f"control-{name}.toml", "--out", tmp / f"{name}.h5")
             for name in ("random", "twr")}
    done = {name: _finish(p) for name, p in procs.items()}
    return tmp, done


def _true_frf(cfg, f):
    """Drive volts -> stinger forces (n_f, 2, 2) of the twin the session ran (its linear part:
    the same unit, hardware and sensor locations, so the same accelerometer masses)."""
    sim = cfg.backend_options["sim"]
    assert sim["fidelity"] == "independent" and sim["unit"] != "nominal"
    truth = with_perturbation(draw(parse_unit(sim["unit"])), sim.get("perturb"))
    locations = [TWIN_LOCATION.get(c.location, c.location) for c in cfg.channels
                 if not c.location.startswith("loopback:")]
    ss = assemble(truth, RigHardware.from_options(sim.get("hardware")), locations, cfg.amplifier.gain_a_per_v,
                  cfg.shakers.force_constant_n_per_a, traction_rod=model_options(cfg).traction_rod)
    rows = [locations.index("shaker_front_force"), locations.index("shaker_rear_force")]
    return frequency_response(ss.A, ss.B[:, :2], ss.C[rows], ss.D[rows][:, :2], f)


def _open_loop_exact(cfg, spec, lines, band):
    """Third-octave centres and the error (n_bands, 2) dB of the drive law alone through the
    exact plant: ``S_ol = S_ref x volts_per_newton^2`` (the drive law's volts per newton)."""
    ref = reference_psd(lines, spec, drive_band_hz(band, cfg.session.sample_rate_hz))
    H = _true_frf(cfg, lines)
    vpn = spec.volts_per_newton
    S_ol = np.zeros((lines.size, 2, 2), complex)
    S_ol[:, 0, 0] = S_ol[:, 1, 1] = ref * vpn**2
    S_ol[:, 0, 1] = ref * vpn**2 * np.exp(2j * np.pi * lines * spec.delay_s)
    S_ol[:, 1, 0] = np.conj(S_ol[:, 0, 1])
    open_ = np.einsum("fij,fjk,fik->fi", H, S_ol, H.conj()).real
    return band_error_db(lines, open_, np.column_stack([ref, ref]), band)


def test_random_control_within_one_db_where_open_loop_is_not(sessions):
    tmp, done = sessions
    rc, out, err = done["random"]
    assert rc == 0, err
    path = tmp / "random.h5"
    cfg = load_config(None, EXAMPLES / "control-random.toml")
    spec = excitation_spec(cfg)
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "completed"
        g = f["control"]
        fs, n = f.attrs["sample_rate_hz"], int(g.attrs["frame_samples"])
        start = int(g.attrs["evaluation_start_sample"])
        assert start == int(g.attrs["full_level_start_sample"]) + 10 * n // 2  # ten frames after full level
        lines = g["reference/frequency_hz"][()]
        S_dd = g["drive_csd"][()]
        names = list(f["ai"].attrs["names"])
        ai = f["ai"][()]
        ao = f["ao"][()]
        assert float(np.abs(ao).max()) <= volts_limit(cfg)[0]
        assert float(g.attrs["max_abs_drive_v"]) == pytest.approx(float(np.abs(ao).max()), rel=1e-6)
        assert g.attrs["rig_config_sha256"] == rig_config_hash(cfg)
        hist_t, hist_e = g["history/time_s"][()], g["history/error_db"][()]
    band = (2.0, 40.0)
    ref = reference_psd(lines, spec, drive_band_hz(band, fs))
    H = _true_frf(cfg, lines)
    closed = np.einsum("fij,fjk,fik->fi", H, S_dd, H.conj()).real  # the controlled spectrum, exact plant
    _, e_closed = band_error_db(lines, closed, np.column_stack([ref, ref]), band)
    centres, e_open = _open_loop_exact(cfg, spec, lines, band)
    assert len(centres) == 14
    assert np.max(np.abs(e_closed)) < 0.3, e_closed
    assert np.max(np.abs(e_open)) > 3.0, e_open  # the non-nominal unit: open loop is visibly off
    # measured: scipy Welch of the recorded stinger forces from ten frames after full level
    stop = len(ai) - int(cfg.session.ramp_s * fs)
    for k, name in enumerate(("force_front", "force_rear")):
        x = ai[start:stop, names.index(name)] / cfg.channels[names.index(name)].sensitivity_v_per_unit
        fw, p = scipy.signal.welch(x, fs, nperseg=n)
        _, e = band_error_db(fw, p, reference_psd(fw, spec, drive_band_hz(band, fs)), band)
        assert np.all(np.abs(e) <= 1.0), (name, e.ravel())
    at_full = hist_t >= start / fs
    assert at_full.sum() >= 5 and np.all(np.abs(hist_e[at_full]) < 1.0)
    # rig analyze's summary reports the same (its computation, in this process: the CLI costs a minute)
    from rig.analyze_session import compute
    from rig.session_file import open_session

    sf = open_session(path)
    try:
        control = json.loads(json.dumps(compute(sf).summary["control"]))
    finally:
        sf.close()
    assert control["mode"] == "random" and control["band_hz"] == [2.0, 40.0]
    for name in ("force_front", "force_rear"):
        ch = control["channels"][name]
        assert ch["third_octave_centres_hz"][0] == 2.0 and ch["third_octave_centres_hz"][-1] == 40.0
        assert max(abs(e) for e in ch["error_db"]) <= 1.0
        # the open-loop error beside it, predicted through the identified FRF, agrees with the exact plant
        k = ("force_front", "force_rear").index(name)
        np.testing.assert_allclose(ch["open_loop_predicted_error_db"], e_open[:, k], atol=0.2)


def test_twr_reaches_five_percent_within_six_iterations_and_saves_a_replayable_drive(sessions):
    tmp, done = sessions
    rc, out, err = done["twr"]
    assert rc == 0, err
    cfg = load_config(None, EXAMPLES / "control-twr.toml")
    drive_file = tmp / "twr-twr-drive.h5"
    assert f"twr drive: {drive_file}" in out
    with h5py.File(tmp / "twr.h5", "r") as f:
        g = f["control"]
        errs = g["twr/rms_error"][()]
        ref, final = g["twr/reference"][()], g["twr/drive"][()]
        open_loop = g["twr"].attrs["open_loop_predicted_rms_error"]
        start = int(g.attrs["evaluation_start_sample"])
        names = list(f["ai"].attrs["names"])
        ai, ao = f["ai"][()], f["ao"][()]
    assert errs.shape == (7, 2)  # the initial drive and six iterations
    assert np.all(errs[-1] < 0.05) and np.all(open_loop > 0.2)
    assert float(np.abs(ao).max()) <= volts_limit(cfg)[0]
    # independent: the last measured period of the recorded forces against the reference
    N = len(ref)
    cols = [names.index("force_front"), names.index("force_rear")]
    sens = np.array([cfg.channels[c].sensitivity_v_per_unit for c in cols])
    y = ai[start:start + N][:, cols] / sens
    r = ref[np.arange(start, start + N) % N]
    err = np.sqrt(np.mean((r - y) ** 2, axis=0) / np.mean(r**2, axis=0))
    assert np.all(err < 0.05), err
    # the played drive is the final one, and the drive file holds it for replay
    np.testing.assert_allclose(ao[start:start + N], final[np.arange(start, start + N) % N], atol=2e-6)
    with h5py.File(drive_file, "r") as f:
        np.testing.assert_array_equal(f["ao"][()], final)
        assert f.attrs["sample_rate_hz"] == cfg.session.sample_rate_hz and bool(f.attrs["periodic"])


FAULT_SESSION = """
[session]
duration_s = 30.0
seed = 2
ramp_s = 1.0
[controller]
mode = "random"
rig_file = "{rig}"
frf_file = "{frf}"
levels_db = [-6.0, 0.0]
hold_s = [4.0, 10.0]
"""


SYSID_SESSION = """
[session]
duration_s = 40.0
ramp_s = 1.0
[controller]
mode = "random"
rig_file = "{rig}"
sysid_s = 17.0
levels_db = [0.0]
hold_s = [10.0]
"""


@pytest.fixture(scope="module")
def faults(sessions):
    tmp, done = sessions
    assert done["random"][0] == 0
    session = tmp / "reuse.toml"
    session.write_text(FAULT_SESSION.format(rig=EXAMPLES / "control-sim-rig.toml", frf=tmp / "random.h5"))
    cases = {"dead": "dead@12:force_front", "disconnected": "shaker-disconnected@12:shaker_rear",
             "frf": "frf-change@12"}
    procs = {k: _start(tmp, session, "--out", tmp / f"fault-{k}.h5", "--fault", v) for k, v in cases.items()}
    procs["open"] = _start(tmp, "--rig", EXAMPLES / "control-sim-rig.toml", "--duration", "25",
                           "--out", tmp / "open.h5")
    lines_rig = tmp / "tight-lines-rig.toml"  # the same unit with tighter lines: the FRF is still reusable
    lines_rig.write_text((EXAMPLES / "control-sim-rig.toml").read_text().replace(
        "alarm_db = 3.0\nabort_db = 6.0", "alarm_db = 1.5\nabort_db = 3.0\nfrf_change_db = 8.0"))
    assert "abort_db = 3.0" in lines_rig.read_text()
    slow = tmp / "slow.toml"  # a slow error correction, so a +4.5 dB change stays outside the lines
    slow.write_text(FAULT_SESSION.format(rig=lines_rig, frf=tmp / "random.h5") + "gain = 0.1\n")
    procs["lines"] = _start(tmp, slow, "--out", tmp / "fault-lines.h5", "--fault", "frf-change@12")
    sysid = tmp / "sysid.toml"  # identification with a dead control sensor: refused, with the reason
    sysid.write_text(SYSID_SESSION.format(rig=EXAMPLES / "control-sim-rig.toml"))
    procs["sysid"] = _start(tmp, sysid, "--out", tmp / "fault-sysid.h5", "--fault", "dead@4:force_rear")
    return tmp, {k: _finish(p) for k, p in procs.items()}


@pytest.mark.parametrize("case, reason", [
    ("dead", "control channel force_front: no response to the drive"),
    ("disconnected", "control channel force_rear: no response to the drive"),
    ("frf", "control: the FRF changed: force_"),
])
def test_faults_during_control_abort_with_the_reason(faults, case, reason):
    tmp, done = faults
    rc, out, err = done[case]
    assert rc == 1, err
    assert reason in err
    with h5py.File(tmp / f"fault-{case}.h5", "r") as f:
        assert f.attrs["status"] == "aborted"
        assert reason in f.attrs["abort_reason"]
        assert f["control"].attrs["frf_source"].endswith("random.h5")  # the FRF was reused
        assert reason in f["control"].attrs["control_abort_reason"]
        ao = f["ao"][()]
        fs = f.attrs["sample_rate_hz"]
    assert len(ao) < 20 * fs  # aborted soon after the fault at 12 s (abort after 2 s outside)
    assert np.all(ao[-1] == 0.0)  # ramped down to zero
    if case == "dead":
        assert "the control sensor is dead" in err
    if case == "disconnected":
        assert "shaker disconnected" in err


def test_outside_the_abort_line_for_the_configured_time_aborts(faults):
    tmp, done = faults
    rc, out, err = done["lines"]
    assert rc == 1, err
    assert "outside the +-3 dB abort line for 2.0 s" in err and "control channel force_" in err
    with h5py.File(tmp / "fault-lines.h5", "r") as f:
        assert "outside the +-3 dB abort line" in f.attrs["abort_reason"]
        assert np.all(f["ao"][-1] == 0.0)


def test_identification_with_a_dead_sensor_is_refused(faults):
    tmp, done = faults
    rc, out, err = done["sysid"]
    assert rc == 1, err
    assert "control: identification refused: coherence of force_rear is 0.0" in err
    with h5py.File(tmp / "fault-sysid.h5", "r") as f:
        assert f.attrs["status"] == "aborted" and "identification refused" in f.attrs["abort_reason"]
        assert np.all(f["ao"][-1] == 0.0)
        assert len(f["ao"]) < 22 * f.attrs["sample_rate_hz"]  # at the end of the 17 s identification


def test_open_loop_session_reports_its_control_error(faults):
    tmp, done = faults
    assert done["open"][0] == 0, done["open"][2]
    from rig.control_analysis import control_summary
    from rig.session_file import open_session

    sf = open_session(tmp / "open.h5")
    try:
        c = control_summary(sf)
    finally:
        sf.close()
    assert c["mode"] == "open_loop"
    errs = np.array(c["channels"]["force_front"]["error_db"])
    assert len(errs) == 14 and np.max(np.abs(errs)) > 3.0  # the non-nominal unit, uncontrolled
    # and it is the exact plant's open-loop error, within the Welch scatter of a 25 s session
    # (the excitation of the rig's default session is the random example's: class 6, 300 km/h)
    from control.spectra import frame_lines

    cfg = load_config(None, EXAMPLES / "control-random.toml")
    _, e_open = _open_loop_exact(cfg, excitation_spec(cfg), frame_lines(8192, 2000.0), (2.0, 40.0))
    for k, name in enumerate(("force_front", "force_rear")):
        ch = c["channels"][name]
        gap = np.abs(np.array(ch["error_db"]) - e_open[:, k])
        assert np.all(gap <= 3.5 * np.array(ch["estimate_sd_db"]) + 0.2), (name, gap, ch["estimate_sd_db"])


def test_frf_reuse_refused_for_another_rig_configuration(sessions, tmp_path):
    tmp, done = sessions
    assert done["random"][0] == 0
    other = tmp_path / "other.h5"
    shutil.copy(tmp / "random.h5", other)
    with h5py.File(other, "r+") as f:
        f["control/frf"].attrs["rig_config_sha256"] = "0" * 64
    session = tmp_path / "s.toml"
    session.write_text(FAULT_SESSION.format(rig=EXAMPLES / "control-sim-rig.toml", frf=other))
    rc, out, err = _finish(_start(tmp_path, session, "--out", tmp_path / "x.h5"))
    assert rc == 2
    assert err.strip().count("\n") == 0 and "refused: identified on a different rig configuration" in err
    assert not (tmp_path / "x.h5").exists()


def test_frf_reuse_refused_when_stale_or_incoherent(sessions, tmp_path):
    import datetime as dt

    from rig.config import ConfigError
    from rig.control_setup import load_frf
    from control.spectra import frame_lines

    tmp, _ = sessions
    cfg = load_config(None, EXAMPLES / "control-random.toml")
    f = frame_lines(8192, 2000.0)
    ok = load_frf(tmp / "random.h5", cfg, f, (2.0, 40.0))
    assert ok.H.shape == (f.size, 2, 2)
    later = dt.datetime.now(dt.timezone.utc) + dt.timedelta(days=30)
    with pytest.raises(ConfigError, match=r"refused: stale, identified 30\.\d days ago"):
        load_frf(tmp / "random.h5", cfg, f, (2.0, 40.0), now=later)
    bad = tmp_path / "bad.h5"
    shutil.copy(tmp / "random.h5", bad)
    with h5py.File(bad, "r+") as h:
        coh = h["control/frf/coherence"][()]
        coh[80, 0] = 0.3  # 19.5 Hz
        h["control/frf/coherence"][...] = coh
    with pytest.raises(ConfigError, match="refused: incoherent, coherence 0.30"):
        load_frf(bad, cfg, f, (2.0, 40.0))
    with pytest.raises(ConfigError, match="refused: measured with 8192 samples per frame"):
        load_frf(tmp / "random.h5", cfg, frame_lines(4096, 2000.0), (2.0, 40.0))


def test_drive_limits_are_checked_before_output(sessions, tmp_path):
    """A reused FRF whose full-level drive would exceed the limit is refused before any file
    exists; a synthesised block beyond the limit is clipped to it and the session aborted."""
    from rig.control_setup import controlled_drive

    tmp, done = sessions
    assert done["random"][0] == 0
    session = tmp_path / "s.toml"
    session.write_text(FAULT_SESSION.format(rig=EXAMPLES / "control-sim-rig.toml", frf=tmp / "random.h5"))
    cfg = load_config(None, session)
    drive = controlled_drive(cfg, excitation_spec(cfg))
    peak = drive._predicted_peak(drive.S_dd0)
    assert 0 < peak < volts_limit(cfg)[0]
    # the same plan with a limit below that peak: refused when the FRF is adopted, before output
    # (controlled_drive turns this reason into the one-line ConfigError, exit 2)
    import dataclasses

    from rig.control_drive import ControlledDrive

    refused = ControlledDrive(dataclasses.replace(drive.plan, volts_limit=0.9 * peak))
    assert refused.S_dd0 is None
    assert refused.control_reason.startswith(f"control: the full-level drive would need {peak:.3g} V peak")

    class Runner:  # records what the drive asks of the session runner
        aborting = False
        reasons: list = []

        def request_abort(self, reason, kind):
            self.reasons.append((kind, reason))
            self.aborting = True

    runner = Runner()
    drive.attach_runner(runner)
    drive.plan.volts_limit = 0.01
    blocks = [drive.block(s, 200)[1] for s in range(0, 20000, 200)]
    assert max(np.abs(b).max() for b in blocks) <= 0.01
    assert runner.reasons and runner.reasons[0][0] == "control-limit" and "clipped and aborted" in runner.reasons[0][1]


def test_control_panel_shows_reference_lines_control_and_drive_spectra(sessions, tmp_path, qtbot):
    """The live view's control panel (real Qt, offscreen) on a drive fed a plant response."""
    import dataclasses

    from rig.control_setup import controlled_drive
    from rig.gui.control_panel import ControlPanel

    tmp, done = sessions
    session = tmp_path / "s.toml"
    session.write_text(FAULT_SESSION.format(rig=EXAMPLES / "control-sim-rig.toml", frf=tmp / "random.h5"))
    cfg = load_config(None, session)
    drive = controlled_drive(cfg, excitation_spec(cfg))
    plan = drive.plan
    n_ai = len(cfg.channels)
    rng = np.random.default_rng(0)
    for start in range(0, 40_000, 400):  # a plant 2 dB stronger than identified, as force volts
        _, volts = drive.block(start, 400)
        ai = 1e-5 * rng.standard_normal((400, n_ai))
        ai[:, plan.control_columns] = volts * 1.3 * 10 ** (2 / 20) * np.array(
            [cfg.channels[c].sensitivity_v_per_unit for c in plan.control_columns])
        drive.feedback(start, ai)
    panel = ControlPanel(drive)
    qtbot.addWidget(panel)
    panel.refresh()
    snap = drive.snapshot()
    f, ref = panel.curves[(0, "reference")].getData()  # log10 values: the plots are log-log
    assert len(f) > 100
    np.testing.assert_allclose(10 ** f, snap["frequency_hz"][snap["frequency_hz"] > 0], rtol=1e-9)
    np.testing.assert_allclose(10 ** ref, snap["reference"][snap["frequency_hz"] > 0, 0], rtol=1e-9)
    np.testing.assert_allclose(panel.curves[(0, "abort_hi")].getData()[1], ref + 0.6, atol=1e-9)  # +6 dB
    np.testing.assert_allclose(panel.curves[(1, "alarm_lo")].getData()[1],
                               panel.curves[(1, "reference")].getData()[1] - 0.3, atol=1e-9)  # -3 dB
    assert len(panel.curves[(0, "expected")].getData()[1]) == len(f)
    assert np.all(np.isfinite(panel.curves[(0, "drive")].getData()[1]))
    assert len(snap["history"]) >= 5 and "level" in panel.status.text()
    from tests.rig.test_gui_pens import wide_pens
    assert wide_pens(panel) == []  # one-pixel curves: a wide pen holds the interpreter lock while Qt strokes it
    panel.grab().save(str(tmp_path / "panel.png"))
    assert (tmp_path / "panel.png").stat().st_size > 10_000
    assert dataclasses.is_dataclass(plan)


@pytest.mark.parametrize("name", ["random", "twr"])
def test_control_error_read_in_chunks_equals_scipy_welch_of_the_whole_stretch(sessions, name):
    """rig analyze's control error streams the judged stretch; scipy's Welch of the whole
    stretch in memory (and, for TWR, of the reference record tiled over it) gives the same."""
    from rig.control_analysis import control_summary
    from rig.session_file import open_session

    tmp, done = sessions
    assert done[name][0] == 0, done[name][2]
    sf = open_session(tmp / f"{name}.h5")
    try:
        c = control_summary(sf)
        g = sf.h5["control"]
        fs, n = sf.sample_rate_hz, int(g.attrs["frame_samples"])
        start, stop = round(c["judged_from_s"] * fs), round(c["judged_to_s"] * fs)
        ref_record = g["twr/reference"][()] if name == "twr" else None
        cfg = load_config(None, EXAMPLES / f"control-{name}.toml")
        upn = float(g.attrs.get("units_per_newton", 1.0))
        for k, ch in enumerate(c["channels"]):
            x = sf.engineering(ch, start, stop)
            f, p = scipy.signal.welch(x, fs, window="hann", nperseg=n)
            if ref_record is None:
                ref = reference_psd(f, excitation_spec(cfg), drive_band_hz(c["band_hz"], fs), upn)
            else:
                tiled = np.resize(ref_record[:, k], len(x))  # the record repeated from the stretch's start
                _, ref = scipy.signal.welch(tiled, fs, window="hann", nperseg=n)
            _, e = band_error_db(f, p[:, None], ref[:, None], c["band_hz"])
            np.testing.assert_allclose(c["channels"][ch]["error_db"], e[:, 0], rtol=0, atol=1e-9)
    finally:
        sf.close()
