"""bmcm USB-AD16f driver against the compiled LIBAD4 stand-in (tests/drivers/libad4_standin.c)."""
from __future__ import annotations

import ctypes
import errno
import os
import subprocess
import time

import numpy as np
import pytest

from drivers.bmcm import libad
from drivers.bmcm.backend import create
from drivers.bmcm.scan import grouped_run_to_block
from drivers.interfaces import (BackendSpec, ChannelSpec, DaqError, DeviceLostError, DriverNotInstalledError,
                                InputOverrunError, OutputUnderrunError)

FS = 2000.0
AO = (ChannelSpec("shaker_front", 1, 10.24), ChannelSpec("shaker_rear", 2, 10.24))
AI = (ChannelSpec("acc3", 3, 2.048), ChannelSpec("loop_rear", 16, 10.24, location="loopback:shaker_rear"),
      ChannelSpec("acc1", 1, 1.024), ChannelSpec("loop_front", 15, 10.24, location="loopback:shaker_front"))


def make(libad4_path, **options):
    spec = BackendSpec("bmcm", FS, AO, AI, 0.1, 13.0, options={"library_path": str(libad4_path), **options})
    return create(spec)


def test_struct_sizes_and_offsets_match_the_c_side(standin):
    assert ctypes.sizeof(libad.AdScanChaDesc) == standin.standin_sizeof_scan_cha_desc() == 64
    assert ctypes.sizeof(libad.AdScanDesc) == standin.standin_sizeof_scan_desc() == 96
    assert ctypes.sizeof(libad.AdScanState) == standin.standin_sizeof_scan_state() == 16
    for name, (cls, field) in {"cha_desc.samples_per_run": (libad.AdScanChaDesc, "samples_per_run"),
                               "cha_desc.trg_mode": (libad.AdScanChaDesc, "trg_mode"),
                               "cha_desc.alarm_par": (libad.AdScanChaDesc, "alarm_par"),
                               "scan_desc.ticks_per_run": (libad.AdScanDesc, "ticks_per_run"),
                               "scan_desc.flags": (libad.AdScanDesc, "flags"),
                               "scan_state.posthist": (libad.AdScanState, "posthist")}.items():
        assert getattr(cls, field).offset == standin.standin_offsetof(name.encode()), name


def test_missing_library_is_a_clear_driver_error(tmp_path):
    with pytest.raises(DriverNotInstalledError, match="library_path"):
        libad.load_library(tmp_path / "nope" / "libad4.so")
    other = tmp_path / "libother.so"                # a real shared library that is not LIBAD4
    src = tmp_path / "other.c"
    src.write_text("int ad_open(const char *n) { return -1; }\n")
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(other), str(src)], check=True)
    with pytest.raises(DriverNotInstalledError, match="not LIBAD4"):
        libad.load_library(other)
    garbage = tmp_path / "garbage.so"
    garbage.write_bytes(b"not an ELF file")
    with pytest.raises(DriverNotInstalledError, match="garbage.so"):
        libad.load_library(garbage)


def test_raw_conversion_fixed_points():
    r = 10.24
    raw = libad.volts_to_raw([-r, 0.0, r, 20.0, -20.0], r)
    assert raw.tolist() == [0, 0x80000000, 0xFFFFFFFF, 0xFFFFFFFF, 0]
    v = np.linspace(-r, r * (1 - 2 ** -31), 101)
    assert np.max(np.abs(libad.raw_to_volts(libad.volts_to_raw(v, r), r) - v)) <= 2 * r / 2 ** 32
    assert libad.range_number(1.0) == 0 and libad.range_number(2.048) == 1 and libad.range_number(10.0) == 3
    with pytest.raises(ValueError):
        libad.range_number(11.0)


def test_grouped_run_transposes_by_channel():
    ticks, n = 5, 3
    run = np.array([100 * c + i for c in range(n) for i in range(ticks)], dtype=np.float32)
    block = grouped_run_to_block(run, n, ticks, np.array([2, 0, 1]))
    for i in range(ticks):
        assert block[i].tolist() == [200 + i, i, 100 + i]


def test_open_by_serial_and_index(libad4_path, monkeypatch):
    monkeypatch.setenv("LIBAD_STANDIN_SERIALS", "157,158")
    b = make(libad4_path, device="usbbase:@158")
    assert "usbbase:@158" in b.description
    b.close()
    b = make(libad4_path, device=1)
    assert "usbbase:1" in b.description
    b.close()
    with pytest.raises(DeviceLostError) as info:
        make(libad4_path, serial=999)
    assert "ad_open('usbbase:@999')" in str(info.value) and os.strerror(errno.ENODEV) in str(info.value)


def test_unplugged_at_open(libad4_path, monkeypatch):
    monkeypatch.setenv("LIBAD_STANDIN_UNPLUGGED", "1")
    with pytest.raises(DaqError, match=os.strerror(errno.ENODEV)):
        make(libad4_path)


def test_range_information(libad4_path):
    b = make(libad4_path)
    ranges = {(r["channel"], r["range"]): (r["min_v"], r["max_v"]) for r in b.extras["device_info"]["ranges"]}
    b.close()
    for number, span in libad.AI_RANGES_V.items():
        assert ranges[("AI1", number)] == pytest.approx((-span, span))
    assert ranges[("AO1", 0)] == pytest.approx((-10.24, 10.24))


def _tone_fit(x: np.ndarray, f_hz: float) -> tuple[float, float]:
    """Least-squares amplitude of a sine at f and the rms residual."""
    t = np.arange(len(x)) / FS
    basis = np.c_[np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)]
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return float(np.hypot(*coef)), float(np.sqrt(np.mean((x - basis @ coef) ** 2)))


def test_scan_delivers_each_channels_tone_in_caller_order(libad4_path, standin):
    b = make(libad4_path, run_s=0.03)
    b.ai.start()
    x = b.ai.read(int(FS))                          # 1 s across ~33 runs
    b.close()
    assert b.ai.scan_result == 0
    assert x.shape == (int(FS), 4) and x.dtype == np.float64
    for col, ch in enumerate(AI):
        if ch.location.startswith("loopback"):
            continue
        f, a = ctypes.c_double(), ctypes.c_double()
        standin.standin_tone(ch.hardware_id, ctypes.byref(f), ctypes.byref(a))
        spectrum = np.abs(np.fft.rfft(x[:, col]))
        assert np.fft.rfftfreq(len(x), 1 / FS)[np.argmax(spectrum)] == pytest.approx(f.value, abs=1.0)
        amp, resid = _tone_fit(x[:, col], f.value)     # continuous across run boundaries
        assert amp == pytest.approx(a.value * ch.range_v, rel=1e-3)
        assert resid < 2 * ch.range_v / 65536


def test_loopback_records_the_software_timed_output(libad4_path, standin):
    b = make(libad4_path)
    n = int(2.5 * FS)
    t = np.arange(n) / FS
    drive = np.c_[2.0 * np.sin(2 * np.pi * 13 * t), 1.0 * np.sign(np.sin(2 * np.pi * 4 * t))]
    blk = 200
    b.ao.write(drive[:blk]), b.ao.write(drive[blk:2 * blk])
    b.ao.start(), b.ai.start()
    got = []
    for i in range(2, n // blk):
        b.ao.write(drive[i * blk:(i + 1) * blk])
        got.append(b.ai.read(blk))
    got.append(b.ai.read(2 * blk))
    b.close()
    report = b.ao.timing_report()                   # final: the output thread has ended
    x = np.concatenate(got)
    loop = x[:, [3, 1]]                              # loop_front, loop_rear
    # the output started when the first sample was queued, the scan a moment later
    from test_conformance import timing_match

    slack = 2 + int(np.ceil((report["jitter_max_s"] + report["max_update_gap_s"]) * FS))
    assert slack < 0.05 * FS, report
    for k in range(2):
        best = max(timing_match(loop[:n, k], drive[:, k], lag, slack) for lag in range(-60, 61))
        assert best > 0.99, f"only {best:.1%} of loopback samples match the drive apart from the timing {report}"
    # the report counts what the library saw: every update is one ad_discrete_outv call
    calls = standin.standin_ao_calls(0)             # + the DIO2 clear at open, 0 V at stop
    ours = report["updates"] + report["underrun_ramp_updates"]   # the queue ran dry after the last block
    assert ours <= calls <= ours + 4
    span = report["updates"] / report["achieved_rate_hz"]
    assert 0.5 * FS < report["achieved_rate_hz"] <= FS * 1.01 and span == pytest.approx(n / FS, rel=0.3)
    assert report["updates"] + report["missed_updates"] >= 0.95 * n
    assert 0 <= report["jitter_rms_s"] < 1e-3
    # stop left 0 V on both outputs and the amplifier line low
    assert standin.standin_ao_value(0, 1) == 0.0 and standin.standin_ao_value(0, 2) == 0.0


def test_amplifier_enable_is_a_dio2_bit_and_close_clears_it(libad4_path, standin):
    b = make(libad4_path, enable_bit=2)
    assert standin.standin_dio2(0) == 0
    b.amplifier.enable()
    assert standin.standin_dio2(0) == 0b100 and b.amplifier.enabled
    b.close()
    assert standin.standin_dio2(0) == 0 and not b.amplifier.enabled


def test_injected_overrun_raises_with_stop_scan_result(libad4_path, standin):
    b = make(libad4_path)
    b.ai.start()
    b.ai.read(200)
    standin.standin_inject(b"overrun", 0)
    with pytest.raises(InputOverrunError) as info:
        for _ in range(20):
            b.ai.read(200, timeout_s=2.0)
    b.close()
    msg = str(info.value)
    assert "ad_get_next_run_f" in msg and os.strerror(errno.ENOBUFS) in msg
    assert b.ai.scan_result == errno.ENOBUFS


def test_application_too_slow_is_an_overrun(libad4_path):
    b = make(libad4_path, max_buffer_s=0.2)
    b.ai.start()
    time.sleep(0.5)
    with pytest.raises(InputOverrunError, match="behind"):
        b.ai.read(2000)
    b.close()


def test_unplugged_device_is_lost_everywhere_and_close_survives(libad4_path, standin):
    b = make(libad4_path)
    b.ao.write(np.zeros((4000, 2)))
    b.ao.start(), b.ai.start()
    b.ai.read(100)
    standin.standin_inject(b"unplug", 0)
    with pytest.raises(DeviceLostError):
        b.ai.read(2000)
    with pytest.raises(DeviceLostError, match="ad_discrete_outv"):
        for _ in range(50):
            b.ao.write(np.zeros((10, 2)))
            time.sleep(0.01)
    b.close()
    b.close()


def test_bad_handle_names_the_call_and_os_text(libad4_path, standin):
    b = make(libad4_path)
    standin.standin_inject(b"bad_handle", 0)
    with pytest.raises(libad.LibadError) as info:
        b.amplifier.enable()
    assert "ad_discrete_out(DIO2" in str(info.value) and os.strerror(errno.EBADF) in str(info.value)
    assert info.value.code == errno.EBADF
    b.close()


def test_underrun_ramps_to_zero_and_raises(libad4_path, standin):
    b = make(libad4_path, underrun_ramp_s=0.02)
    b.ao.write(np.full((100, 2), 3.0))
    b.ao.start()
    time.sleep(0.3)
    assert standin.standin_ao_value(0, 1) == pytest.approx(0.0, abs=1e-3)
    with pytest.raises(OutputUnderrunError):
        b.ao.write(np.zeros((10, 2)))
    b.close()


def test_rate_the_clock_cannot_make_is_refused(libad4_path):
    spec = BackendSpec("bmcm", 3000.0, AO, AI, 0.1, 13.0, options={"library_path": str(libad4_path)})
    with pytest.raises(DaqError, match="3003"):
        create(spec)


def test_bad_channel_and_range_inputs(libad4_path):
    b = make(libad4_path)
    with pytest.raises(ValueError):
        b.ai.configure(FS, (ChannelSpec("x", 17, 1.0),))
    with pytest.raises(ValueError):
        b.ao.write(np.zeros((10, 3)))
    with pytest.raises(ValueError):
        b.ao.write(np.full((10, 2), 11.0))
    b.close()
