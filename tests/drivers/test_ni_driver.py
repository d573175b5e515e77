"""NI-DAQmx backend against the stand-in at the nidaqmx API boundary (tests/drivers/fake_nidaqmx.py)."""
from __future__ import annotations

import time

import fake_nidaqmx as fake
import numpy as np
import pytest
from nidaqmx import constants as c
from nidaqmx.errors import DaqError as NiDaqError

from drivers.interfaces import (BackendSpec, ChannelSpec, DaqError, DaqTimeoutError, DeviceLostError, DriverNotInstalledError,
                                InputOverrunError, OutputUnderrunError)
from drivers.ni import errors as ni_errors
from drivers.ni.backend import create
from drivers.sensors import mv_per_g_to_v_per_m_s2

FS = 2000.0
SENS_V_PER_M_S2 = mv_per_g_to_v_per_m_s2(100.0)            # a 100 mV/g IEPE accelerometer
AO = (ChannelSpec("shaker_front", 0, 10.0), ChannelSpec("shaker_rear", 1, 10.0))
AI = (ChannelSpec("acc", "Dev1/ai3", 5.0, unit="m/s^2", sensitivity_v_per_unit=SENS_V_PER_M_S2, coupling="AC",
                  excitation="iepe"),
      ChannelSpec("loop_rear", 7, 10.0, location="loopback:shaker_rear"),
      ChannelSpec("loop_front", 6, 10.0, location="loopback:shaker_front"),
      ChannelSpec("volts", "ai2", 1.0))


@pytest.fixture(autouse=True)
def fresh_fake():
    fake.reset()
    yield
    fake.reset()


def make(ai=AI, **options):
    return create(BackendSpec("nidaqmx", FS, AO, ai, 0.1, 13.0, options={"api_module": fake.__name__, **options}))


def stream(b, n_blocks, blk=200, drive=None):
    drive = np.zeros((n_blocks * blk, 2)) if drive is None else drive
    b.ao.start()
    b.ao.write(drive[:blk]), b.ao.write(drive[blk:2 * blk])
    b.ai.start()
    out = []
    for i in range(2, n_blocks):
        b.ao.write(drive[i * blk:(i + 1) * blk])
        out.append(b.ai.read(blk))
    out.append(b.ai.read(2 * blk))
    return np.concatenate(out)


def test_code_table_matches_the_issue():
    for code in (-200290, -200621, -200016, -200018):
        assert ni_errors.class_for_code(code) is OutputUnderrunError
    for code in (-200279, -200361, -200010):
        assert ni_errors.class_for_code(code) is InputOverrunError
    for code in (-200284, -200292, -200293):
        assert ni_errors.class_for_code(code) is DaqTimeoutError


def test_driver_not_installed_message():
    fake.reset(installed=False)
    with pytest.raises(DriverNotInstalledError, match="NI-DAQmx driver not installed"):
        make()


def test_synchronized_stream_loopback_is_sample_exact_and_iepe_gives_sensor_volts():
    n = 10 * 200
    t = np.arange(n) / FS
    drive = np.c_[3 * np.sin(2 * np.pi * 17 * t), np.linspace(-1, 1, n)]
    b = make()
    x = stream(b, 10, drive=drive)
    b.close()
    # AO runs on the AI sample clock: the loopback is the drive, sample for sample
    np.testing.assert_array_equal(x[:, 2], drive[:, 0])
    np.testing.assert_array_equal(x[:, 1], drive[:, 1])
    # the IEPE channel: AC coupled (no 12 V bias), excited, volts = m/s^2 * sensitivity
    f, a = fake.tone(3)
    basis = np.c_[np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)]
    coef, *_ = np.linalg.lstsq(basis, x[:, 0], rcond=None)
    assert np.hypot(*coef) == pytest.approx(a, rel=1e-9)
    assert abs(np.mean(x[:, 0])) < 1e-3
    assert fake.STATE.static_ao == {"Dev1/ao0": 0.0, "Dev1/ao1": 0.0}   # stop left 0 V


def test_dc_coupled_iepe_is_refused_by_the_device():
    ai = (ChannelSpec("acc", 0, 5.0, unit="g", sensitivity_v_per_unit=0.1, coupling="DC", excitation="iepe"),)
    b = make(ai=ai)
    with pytest.raises(DaqError, match="-201172"):
        b.ai.start()
    b.close()


def test_enable_line_is_the_amplifier_enable_and_close_clears_it():
    b = make(enable_line="Dev1/port0/line2")
    b.amplifier.enable()
    assert fake.STATE.do_lines["Dev1/port0/line2"] is True
    b.close()
    assert fake.STATE.do_lines["Dev1/port0/line2"] is False


def test_injected_overrun_and_underrun_map_to_project_errors():
    fake.inject("overrun", 0.2)
    b = make()
    with pytest.raises(InputOverrunError, match="-200361"):
        stream(b, 20)
    b.close()
    fake.reset()
    fake.inject("underrun", 0.2)
    b = make()
    with pytest.raises(OutputUnderrunError, match="-200621"):
        stream(b, 20)
    b.close()


def test_application_too_slow_is_an_overrun():
    b = make(ai_buffer_s=0.2)
    b.ao.start(), b.ao.write(np.zeros((200, 2))), b.ao.write(np.zeros((200, 2)))
    b.ai.start()
    time.sleep(0.4)
    with pytest.raises(InputOverrunError, match="-200279"):
        b.ai.read(100)
    b.close()


def test_output_running_dry_is_an_underrun():
    b = make()
    stream(b, 4)
    time.sleep(0.2)
    with pytest.raises(OutputUnderrunError, match="-200290"):
        b.ao.write(np.zeros((200, 2)))
    b.close()


def test_timeouts_on_read_and_on_a_full_output_buffer():
    b = make(ao_buffer_s=0.2, write_timeout_s=0.2)
    b.ao.start()
    b.ao.write(np.zeros((200, 2)))
    with pytest.raises(DaqTimeoutError, match="-200292"):  # AI clock not running: AO buffer cannot drain
        b.ao.write(np.zeros((300, 2)))
    b.ao.write(np.zeros((200, 2)))
    b.ai.start()
    with pytest.raises(DaqTimeoutError, match="-200284"):
        b.ai.read(2000, timeout_s=0.1)
    b.close()


def test_device_removed_is_device_lost_and_close_survives():
    fake.inject("device_lost", 0.1)
    b = make()
    with pytest.raises(DeviceLostError, match="-200045"):
        stream(b, 20)
    b.close()
    b.close()


# --- the stand-in enforces the boundary like the real library -----------------------
def test_stand_in_enforces_call_order_and_types():
    t = fake.Task()
    with pytest.raises(NiDaqError) as info:
        t.timing.cfg_samp_clk_timing(1000.0)
    assert info.value.error_code == -200478
    t.ao_channels.add_ao_voltage_chan("Dev1/ao0")
    with pytest.raises(TypeError):
        t.timing.cfg_samp_clk_timing(1000.0, sample_mode="continuous")
    t.timing.cfg_samp_clk_timing(1000.0, sample_mode=c.AcquisitionType.CONTINUOUS, samps_per_chan=1000)
    with pytest.raises(NiDaqError) as info:
        t.start()
    assert info.value.error_code == -200462                        # no data before start
    w = fake.stream_writers.AnalogMultiChannelWriter(t.out_stream)
    with pytest.raises(TypeError):
        w.write_many_sample(np.zeros((1, 10), dtype=np.float32))
    with pytest.raises(TypeError):
        w.write_many_sample(np.zeros((1, 20))[:, ::2])             # not C-contiguous
    w.write_many_sample(np.zeros((1, 10)))
    t.start()
    with pytest.raises(NiDaqError) as info:
        t.ao_channels.add_ao_voltage_chan("Dev1/ao1")
    assert info.value.error_code == -200479
    t2 = fake.Task()
    t2.ao_channels.add_ao_voltage_chan("Dev1/ao0")
    t2.timing.cfg_samp_clk_timing(1000.0, sample_mode=c.AcquisitionType.CONTINUOUS, samps_per_chan=100)
    fake.stream_writers.AnalogMultiChannelWriter(t2.out_stream).write_many_sample(np.zeros((1, 10)))
    with pytest.raises(NiDaqError) as info:
        t2.start()
    assert info.value.error_code == -50103                          # channel reserved
    t.close()
    with pytest.raises(NiDaqError) as info:
        t.start()
    assert info.value.error_code == -200088
    with pytest.raises(NiDaqError) as info:
        fake.Task().ai_channels.add_ai_voltage_chan("Dev1/ai99")
    assert info.value.error_code == -200170
