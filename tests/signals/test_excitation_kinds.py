"""The excitation kinds against closed forms, and ``fra`` against main's recorded samples."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy import signal

from signals.excitations import registry
from signals.excitations.base import SessionContext

DATA = Path(__file__).parent / "data"
FS = 1000.0


def ctx(duration_s=20.0, **kw) -> SessionContext:
    return SessionContext(sample_rate_hz=FS, duration_s=duration_s, seed=2, ramp_s=1.0, speed_kmh=kw.pop("speed_kmh", 300.0),
                          base_dir=str(kw.pop("base_dir", ".")), **kw)


def test_fra_session_is_bit_identical_to_main(tmp_path, rig_cli):
    """``rig run`` of the reference session: /excitation and /ao equal, bit for bit, the arrays
    recorded by main's code before excitation kinds existed (tests/signals/data/). That code
    drove with the spring-only force law (``force_law = "spring"``); under today's default base
    law the track input /excitation is still the same, bit for bit, and only /ao gains the
    damper term."""
    ref = np.load(DATA / "fra_main_reference.npz")
    spring = tmp_path / "spring.toml"
    spring.write_text((DATA / "fra_reference_session.toml").read_text().replace(
        "[excitation]\n", '[excitation]\nforce_law = "spring"\n'))
    for session, same_ao in ((spring, True), (DATA / "fra_reference_session.toml", False)):
        out = tmp_path / f"{session.stem}.h5"
        proc = rig_cli("run", session, "--out", out, "--no-figures")
        assert proc.returncode == 0, proc.stderr
        with h5py.File(out, "r") as h5:
            assert h5.attrs["excitation_kind"] == "fra" and int(h5.attrs["track_class"]) == 5
            np.testing.assert_array_equal(h5["excitation"][()], ref["excitation"])
            if same_ao:
                np.testing.assert_array_equal(h5["ao"][()], ref["ao"])
            else:
                assert not np.array_equal(h5["ao"][()], ref["ao"])


def test_fra_kind_equals_the_legacy_excitation_for_both_drive_laws():
    from rig.config import load_config
    from rig.setup import excitation_spec, scale_model, session_drive
    from signals.drive import Excitation

    for law, extra in (("force", {}), ("displacement", {"shakers.metres_per_volt": 4e-4})):
        cfg = load_config(overrides={"session.duration_s": 30.0, "excitation.drive_law": law, "session.seed": 9,
                                     "excitation.highpass_hz": 0.4, **extra})
        model = scale_model(cfg)
        legacy, source = Excitation(excitation_spec(cfg, model)), session_drive(cfg, model)
        for start, n in ((0, 7000), (7000, 13000), (20000, 40000)):
            for a, b in zip(legacy.block(start, n), source.block(start, n)):
                np.testing.assert_array_equal(a, b)


def test_random_level_band_and_coherence():
    for coherence in ("independent", "coherent"):
        e = registry.from_config("random", {"band_hz": [5.0, 60.0], "psd_m2_per_hz": 1e-9, "coherence": coherence},
                                 ctx(200.0))
        x = e.block(0, e.n_samples)
        f, p = signal.welch(x[:, 0], FS, nperseg=4096)
        inside = (f > 6) & (f < 59)
        assert np.mean(p[inside]) == pytest.approx(1e-9, rel=0.05)
        assert np.sum(p[(f < 4) | (f > 61)]) < 1e-3 * np.sum(p)
        assert np.std(x, axis=0) == pytest.approx([np.sqrt(55e-9)] * 2, rel=0.05)
        _, coh = signal.coherence(x[:, 0], x[:, 1], FS, nperseg=4096)
        if coherence == "coherent":
            np.testing.assert_array_equal(x[:, 0], x[:, 1])
        else:
            assert np.mean(coh[inside]) < 0.05
    with pytest.raises(ValueError, match="not both"):
        registry.from_config("random", {"rms_m": 1e-4, "psd_m2_per_hz": 1e-9}, ctx())


def test_sweep_instantaneous_frequency_and_phase():
    """Log sweep at 30 octaves/min from 2 Hz: the zero crossings give f(t) = 2 * 2^(t/2); the rear
    plays the same sweep 90 degrees ahead; after end_hz the sine holds end_hz."""
    e = registry.from_config("sweep", {"start_hz": 2.0, "end_hz": 32.0, "rate_oct_per_min": 30.0,
                                       "phase_deg": 90.0, "amplitude_m": 1e-3}, ctx(12.0))
    assert e.sweep_s == pytest.approx(8.0)
    x = e.block(0, e.n_samples)
    t = np.arange(e.n_samples) / FS
    up = np.flatnonzero((x[:-1, 0] < 0) & (x[1:, 0] >= 0))
    tc = t[up] - x[up, 0] / (x[up + 1, 0] - x[up, 0]) / FS      # interpolated up-crossings
    f_meas, t_mid = 1 / np.diff(tc), 0.5 * (tc[1:] + tc[:-1])
    f_true = np.where(t_mid < 8.0, 2.0 * 2 ** (t_mid / 2.0), 32.0)
    sel = np.abs(t_mid - 8.0) > 0.2
    np.testing.assert_allclose(f_meas[sel], f_true[sel], rtol=2e-3)
    assert np.abs(x).max() == pytest.approx(1e-3, rel=1e-4)
    analytic = signal.hilbert(x, axis=0)[2000:-2000]
    lag = np.angle(np.mean(analytic[:, 1] * np.conj(analytic[:, 0])))
    assert np.rad2deg(lag) == pytest.approx(90.0, abs=1.0)
    lin = registry.from_config("sweep", {"mode": "linear", "start_hz": 10.0, "end_hz": 4.0, "rate_hz_per_s": 1.0,
                                         "shakers": "front"}, ctx(8.0))
    assert lin.frequency_hz(np.array([0.0, 3.0, 7.0])).tolist() == [10.0, 7.0, 4.0]
    assert np.all(lin.block(0, 8000)[:, 1] == 0.0)


def test_track_file_resampled_to_speed_with_scale_and_delay(tmp_path):
    """A sinusoidal full-scale profile of wavelength 20 m at 180 km/h (50 m/s): the model input is
    A / phi sin(2 pi 2.5 t + ...) and the rear is the front delayed by 2 l_b / v = 0.35 s."""
    x = np.arange(0.0, 1500.0, 0.05)
    z = 2e-3 * np.sin(2 * np.pi * x / 20.0)
    (tmp_path / "p.csv").write_text("x_m,z_m\n" + "\n".join(f"{a:.4f},{b:.9e}" for a, b in zip(x, z)))
    e = registry.from_config("track_file", {"file": "p.csv", "remove_mean": False},
                             ctx(20.0, speed_kmh=180.0, base_dir=tmp_path))
    assert e.delay_s == pytest.approx(17.5 / 50.0)
    out = e.block(0, e.n_samples)
    t = np.arange(e.n_samples) / FS
    front = 2e-3 / 24.5 * np.sin(2 * np.pi * (17.5 + 50.0 * t) / 20.0)
    rear = 2e-3 / 24.5 * np.sin(2 * np.pi * (50.0 * t) / 20.0)
    np.testing.assert_allclose(out[:, 0], front, atol=2e-3 / 24.5 * 1e-4)   # linear interpolation error
    np.testing.assert_allclose(out[:, 1], rear, atol=2e-3 / 24.5 * 1e-4)
    # HDF5 profile: same samples
    with h5py.File(tmp_path / "p.h5", "w") as h5:
        h5["x_m"], h5["z_m"] = x, z
    e2 = registry.from_config("track_file", {"file": str(tmp_path / "p.h5"), "remove_mean": False},
                              ctx(20.0, speed_kmh=180.0))
    np.testing.assert_allclose(e2.block(0, 5000), out[:5000], rtol=0, atol=1e-12)  # the CSV holds 10 digits


@pytest.mark.parametrize("content, message", [
    ("x_m,z_m\n0,0\n1,abc\n", "line 3"),
    ("a,b\n0,0\n1,1\n", "header"),
    ("x_m,z_m\n0,0\n", "at least two"),
    ("x_m,z_m\n0,0\n2,1\n1,0\n", "increase"),
    ("x_m,z_m\n0,0\n10,1\n", "the profile ends"),
    (b"\xff\xfe\x00bad", "UTF-8"),
])
def test_track_file_bad_files_are_one_line_errors(tmp_path, content, message):
    p = tmp_path / "bad.csv"
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ValueError) as err:
        registry.from_config("track_file", {"file": str(p)}, ctx())
    assert message in str(err.value) and "\n" not in str(err.value) and str(p) in str(err.value)


def test_replay_reads_the_recorded_dataset(tmp_path):
    n = 30000
    rec = np.column_stack([np.arange(n), -np.arange(n)]) * 1e-7
    with h5py.File(tmp_path / "old.h5", "w") as h5:
        h5.attrs["sample_rate_hz"] = FS
        h5["excitation"], h5["ao"] = rec, rec.astype("f4") * 1e4
    e = registry.from_config("replay", {"file": str(tmp_path / "old.h5"), "start_s": 2.0}, ctx(20.0))
    np.testing.assert_array_equal(e.block(100, 50), rec[2100:2150])
    assert e.quantity == "z0_m"
    v = registry.from_config("replay", {"file": str(tmp_path / "old.h5"), "dataset": "ao"}, ctx(20.0))
    assert v.quantity == "volts" and v.block(0, 10).dtype == np.float64
    with pytest.raises(ValueError, match="holds 30 s"):
        registry.from_config("replay", {"file": str(tmp_path / "old.h5"), "start_s": 15.0}, ctx(20.0))
    with pytest.raises(ValueError, match="recorded at 1000 Hz"):
        registry.from_config("replay", {"file": str(tmp_path / "old.h5")},
                             SessionContext(sample_rate_hz=2000.0, duration_s=1.0))


def test_replay_of_a_periodic_record_repeats_it_for_the_whole_session(tmp_path):
    """The file TWR control saves (`/ao` one period, `periodic = true`) plays on for as long as the
    session lasts; start_s shifts the phase; the values are the record's, period after period."""
    period = 1000
    rec = np.column_stack([np.sin(2 * np.pi * np.arange(period) / period), np.arange(period) * 1e-3])
    with h5py.File(tmp_path / "twr-drive.h5", "w") as h5:
        h5.attrs["sample_rate_hz"], h5.attrs["periodic"] = FS, True
        h5["ao"] = rec
    e = registry.from_config("replay", {"file": str(tmp_path / "twr-drive.h5"), "dataset": "ao", "start_s": 0.25},
                             ctx(20.0))  # 20,000 samples: 20 periods from one of 1,000
    whole = np.concatenate([e.block(k, 777) for k in range(0, 20000, 777)])[:20000]
    expected = np.tile(np.roll(rec, -250, axis=0), (20, 1))
    np.testing.assert_array_equal(whole, expected)
    assert "periodic replay" in e.label()
    with h5py.File(tmp_path / "plain.h5", "w") as h5:  # the same record without the flag is too short
        h5.attrs["sample_rate_hz"] = FS
        h5["ao"] = rec
    with pytest.raises(ValueError, match="holds 1 s"):
        registry.from_config("replay", {"file": str(tmp_path / "plain.h5"), "dataset": "ao"}, ctx(20.0))


def test_unknown_kind_names_the_known_ones():
    with pytest.raises(ValueError, match="known: fra, random, sweep, track_file, replay, pretest, sine"):
        registry.kind_class("chirp")
