"""Safety-relevant numbers that used to switch a protection off are refused with one line naming
the file, the key and the valid range (exit 2, nothing written); `rig.cli.main` in-process."""
from __future__ import annotations

import pytest

from rig.cli import main
from rig.config import default_path

RIG = default_path("sim-rig.toml").read_text()
SESSION = "[session]\nduration_s = 2.0\nramp_s = 0.2\n"

# (which file, text replaced, replacement, key named, range named)
CASES = {
    "abort peak nan": ("rig", "abort_peak_units = 0.9", "abort_peak_units = nan", "abort_peak_units", "(0, 1e+09]"),
    "abort peak inf": ("rig", "abort_peak_units = 0.9", "abort_peak_units = inf", "abort_peak_units", "(0, 1e+09]"),
    "abort rms nan": ("rig", "abort_peak_units = 1.9", "abort_rms_units = nan", "abort_rms_units", "(0, 1e+09]"),
    "zero load": ("rig", "load_resistance_ohm = 0.5", "load_resistance_ohm = 0.0", "load_resistance_ohm", "(0, 10000] ohm"),
    "negative load": ("rig", "load_resistance_ohm = 0.5", "load_resistance_ohm = -2.0", "load_resistance_ohm", "(0,"),
    "range 1e300": ("rig", "range_v = 2.048", "range_v = 1e300", "range_v", "(0, 20] V"),
    "ao range inf": ("rig", "ao_range_v = 10.24", "ao_range_v = inf", "ao_range_v", "(0, 20] V"),
    "gain nan": ("rig", "gain_a_per_v = 0.1 ", "gain_a_per_v = nan ", "gain_a_per_v", "A/V"),
    "current inf": ("rig", "max_current_a = 15.0", "max_current_a = inf", "max_current_a", "(0, 1000] A"),
    "sensitivity inf": ("rig", "sensitivity_v_per_unit = 1.0", "sensitivity_v_per_unit = inf", "sensitivity_v_per_unit",
                        "V/unit"),
    "ramp down 1000": ("session", "", "ramp_down_max_s = 1000.0\n", "ramp_down_max_s", "(0, 5] s"),
    "input lag 0": ("session", "", "max_input_lag_s = 0.0\n", "max_input_lag_s", "(0, 10] s"),
    "block 2e8": ("session", "", "block_size = 200000000\n", "block_size", "[1, 2000]"),
    "rate 1e-9": ("session", "", "sample_rate_hz = 1e-9\n", "sample_rate_hz", "[100, 200000] Hz"),
    "ramp nan": ("session", "ramp_s = 0.2\n", "ramp_s = nan\n", "ramp_s", "[0, 60] s"),
    "duration inf": ("session", "duration_s = 2.0\n", "duration_s = inf\n", "duration_s", "s"),
    "speed inf": ("session", "", "[excitation]\nspeed_kmh = inf\n", "speed_kmh", "(0, 1000] km/h"),
    "seed 2^64": ("session", "", "seed = 18446744073709551616\n", "seed", "64-bit"),
    "5000 digits": ("session", "", "seed = " + "7" * 5000 + "\n", None, "more than 4300 digits"),
    "deep array": ("session", "", "x = " + "[" * 3000 + "]" * 3000 + "\n", None, "nested too deeply"),
    "sim noise negative": ("rig", "noise_v_rms = 2e-5", "noise_v_rms = -1.0", "noise_v_rms", "[0, 1] V"),
    "sim buffer zero": ("rig", "noise_v_rms = 2e-5", "noise_v_rms = 2e-5\noutput_buffer_s = 0.0", "output_buffer_s",
                        "[0.01, 60] s"),
    "sim bits fractional": ("rig", "noise_v_rms = 2e-5", "noise_v_rms = 2e-5\nresolution_bits = 12.5", "resolution_bits",
                            "an integer in [8, 32]"),
    "bmcm run 0": ("rig", "[backend.sim]", "[backend.bmcm]\nrun_s = 0.0\n\n[backend.sim]", "run_s", "[0.001, 10] s"),
    "ni watchdog inf": ("rig", "[backend.sim]", "[backend.nidaqmx]\nwatchdog_s = inf\n\n[backend.sim]", "watchdog_s",
                        "[0, 10] s"),
    "deep table": ("session", "", "x = " + "{a = " * 40 + "1" + "}" * 40 + "\n", "x.a.a", "nested more than 32"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_value_that_would_switch_safety_off_is_refused(case, tmp_path, capsys):
    which, old, new, key, rng = CASES[case]
    rig, session = RIG, SESSION
    if which == "rig":
        assert old in rig
        rig = rig.replace(old, new, 1)
    else:
        session = session.replace(old, new, 1) if old else session.replace("[session]\n", "[session]\n" + new, 1) \
            if not new.startswith("[") else session + new
    (tmp_path / "rig.toml").write_text(rig)
    (tmp_path / "session.toml").write_text(session)
    out = tmp_path / "out" / "s.h5"
    code = main(["run", str(tmp_path / "session.toml"), "--rig", str(tmp_path / "rig.toml"), "--out", str(out),
                 "--no-plot"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert str(tmp_path / ("rig.toml" if which == "rig" else "session.toml")) in lines[0]
    assert (key is None or key in lines[0]) and rng in lines[0], lines[0]
    assert not out.parent.exists()


def test_the_shipped_configs_are_within_every_range():
    from rig.config import load_config
    from rig.config_limits import check_config

    assert check_config(load_config()) is None
