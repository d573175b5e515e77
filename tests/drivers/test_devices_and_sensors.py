"""`rig devices` / drivers.discovery, and the sensor calibration library."""
from __future__ import annotations

import datetime as dt
import json

import fake_nidaqmx
import numpy as np
import pytest

from drivers.discovery import probe_bmcm, probe_nidaqmx
from drivers.sensors import (G_M_S2, SensorLibraryError, load_sensor_library, mv_per_g_to_v_per_m_s2, over_range,
                             sensor_over_range, v_per_m_s2_to_mv_per_g)
from rig.config import default_path


def test_devices_lists_every_backend_with_reasons(rig_cli, tmp_path, libad4_path, monkeypatch):
    monkeypatch.setenv("LIBAD_STANDIN_SERIALS", "157,158")
    rig = tmp_path / "rig.toml"
    rig.write_text(default_path("sim-rig.toml").read_text() + f'\n[backend.bmcm]\nlibrary_path = "{libad4_path}"\n')
    proc = rig_cli("devices", "--rig", rig, "--json")
    assert proc.returncode == 0, proc.stderr
    status = {s["name"]: s for s in json.loads(proc.stdout)}
    assert set(status) == {"sim", "bmcm", "nidaqmx", "serial"}
    assert status["sim"]["available"]
    assert status["bmcm"]["available"] and len(status["bmcm"]["devices"]) == 2
    assert not status["nidaqmx"]["available"] and "NI-DAQmx driver not installed" in status["nidaqmx"]["reason"]
    proc = rig_cli("devices")                                   # no library anywhere: says why
    assert proc.returncode == 0 and "library_path" in proc.stdout


def test_probes_report_unplugged_cards_and_ni_devices(libad4_path, monkeypatch):
    monkeypatch.setenv("LIBAD_STANDIN_UNPLUGGED", "1")
    s = probe_bmcm(str(libad4_path))
    assert not s.available and "no card answers" in s.reason and "No such device" in s.reason
    fake_nidaqmx.reset()
    s = probe_nidaqmx(fake_nidaqmx.__name__)
    assert s.available and s.devices[0].startswith("Dev1") and "8 AI, 2 AO" in s.devices[0]
    fake_nidaqmx.reset(installed=False)
    assert "NI-DAQmx driver not installed" in probe_nidaqmx(fake_nidaqmx.__name__).reason
    fake_nidaqmx.reset()


def test_sensitivity_conversion():
    assert mv_per_g_to_v_per_m_s2(100.0) == pytest.approx(0.1 / 9.80665)
    assert v_per_m_s2_to_mv_per_g(mv_per_g_to_v_per_m_s2(10.2)) == pytest.approx(10.2)
    assert G_M_S2 == 9.80665


LIBRARY = """
[[sensor]]
serial_number = "YD186-0423"
model = "CA-YD-186"
type = "IEPE"
sensitivity = 10.2
sensitivity_unit = "mV/g"
range_g = 500.0
calibration_date = 2024-03-12

[[sensor]]
serial_number = "DR3001-17"
model = "CA-DR-3001"
type = "charge"
sensitivity = 3.0
sensitivity_unit = "pC/(m/s^2)"
conditioner_mv_per_pc = 10.0
range_m_s2 = 2000.0
calibration_date = 2023-11-02

[[sensor]]
serial_number = "DC-1"
type = "DC"
sensitivity = 0.5
sensitivity_unit = "V/g"
range_g = 2
calibration_date = 2025-01-01
"""


def test_sensor_library_records(tmp_path):
    path = tmp_path / "sensors.toml"
    path.write_text(LIBRARY)
    lib = load_sensor_library(path)
    iepe, charge, dc = lib["YD186-0423"], lib["DR3001-17"], lib["DC-1"]
    assert iepe.type == "IEPE" and iepe.sensitivity_v_per_m_s2 == pytest.approx(0.0102 / 9.80665)
    assert iepe.sensitivity_mv_per_g == pytest.approx(10.2) and iepe.range_m_s2 == pytest.approx(500 * 9.80665)
    assert charge.sensitivity_v_per_m_s2 == pytest.approx(3.0 * 10.0e-3)   # pC/(m/s^2) x mV/pC
    assert dc.sensitivity_v_per_m_s2 == pytest.approx(0.5 / 9.80665)
    assert iepe.age_days(dt.date(2024, 3, 22)) == 10


@pytest.mark.parametrize("edit, key", [("type = \"IEPE\"", "type = \"piezo\""),
                                       ("sensitivity_unit = \"mV/g\"", "sensitivity_unit = \"pC/g\""),
                                       ("range_g = 500.0", "range_g = 500.0\nrange_m_s2 = 5.0"),
                                       ("calibration_date = 2024-03-12", "calibration_date = \"March\""),
                                       ("model = \"CA-YD-186\"", "modle = \"x\"")])
def test_sensor_library_errors_name_file_and_key(tmp_path, edit, key):
    path = tmp_path / "sensors.toml"
    path.write_text(LIBRARY.replace(edit, key, 1))
    with pytest.raises(SensorLibraryError) as info:
        load_sensor_library(path)
    assert str(path) in str(info.value) and "#1" in str(info.value) and "\n" not in str(info.value)


def test_over_range_from_channel_and_sensor_range(tmp_path):
    v = np.zeros((100, 3))
    v[10, 0] = 1.024                   # clipped at full scale of a +/-1.024 V channel
    v[20, 1] = -2.0                    # 2.0 V inside +/-2.048 V
    v[30:33, 2] = 5.12
    assert over_range(v, [1.024, 2.048, 5.12]).tolist() == [1, 0, 3]
    path = tmp_path / "sensors.toml"
    path.write_text(LIBRARY)
    dc = load_sensor_library(path)["DC-1"]                  # 0.5 V/g, range 2 g -> 1.0 V
    x = np.array([[0.9], [1.1], [-1.2]])
    assert sensor_over_range(x, [dc]).tolist() == [2]
