"""One conformance suite for every backend (simulated rig, bmcm stand-in, NI stand-in), written
against the drivers.interfaces API only. None of these tests is skipped for any backend."""
from __future__ import annotations

import dataclasses
import time

import fake_nidaqmx
import numpy as np
import pytest

from drivers.interfaces import Backend, DaqError, OutputUnderrunError
from drivers.registry import open_backend
from rig.config import load_config
from rig.setup import backend_spec

BACKENDS = ["sim", "bmcm", "nidaqmx"]
BLOCK = 200


@pytest.fixture(params=BACKENDS)
def make_backend(request, libad4_path):
    """make(realtime=False) -> an opened Backend of the parametrized kind, from the default rig
    config (3 accelerometers, 2 loopback channels), adapted to the backend's channel naming."""
    name = request.param
    opened: list[Backend] = []
    fake_nidaqmx.reset()

    def make(realtime: bool = False) -> Backend:
        spec = backend_spec(load_config(), realtime=realtime)
        if name == "bmcm":
            spec = dataclasses.replace(spec, name="bmcm", options={"library_path": str(libad4_path)})
        elif name == "nidaqmx":
            ni_ids = {1: 0, 2: 1, 3: 2, 15: 6, 16: 7}                   # stand-in wiring: ao0->ai6, ao1->ai7
            ai = tuple(dataclasses.replace(c, hardware_id=ni_ids[c.hardware_id], range_v=min(c.range_v, 10.0))
                       for c in spec.ai_channels)
            ao = tuple(dataclasses.replace(c, hardware_id=c.hardware_id - 1, range_v=10.0) for c in spec.ao_channels)
            spec = dataclasses.replace(spec, name="nidaqmx", ai_channels=ai, ao_channels=ao,
                                       options={"api_module": fake_nidaqmx.__name__})
        backend = open_backend(spec)
        opened.append(backend)
        backend.spec = spec
        return backend

    yield make
    for b in opened:
        b.close()


def drive_signal(n: int, fs: float) -> np.ndarray:
    t = np.arange(n) / fs
    return np.c_[0.5 * np.sin(2 * np.pi * 7.0 * t), 0.3 * np.sin(2 * np.pi * 13.0 * t + 1.0)]


def timing_match(recorded: np.ndarray, drive: np.ndarray, lag: int, slack: int = 2, tol_v: float = 1e-3) -> float:
    """Fraction of samples i where ``recorded[i]`` equals ``drive[j]`` (within ``tol_v``, a few
    LSB) for some j within ``slack`` samples of ``i - lag``."""
    n, edge = len(recorded), 100
    i = np.arange(edge, n - edge)
    err = np.min([np.abs(recorded[i] - drive[np.clip(i - lag + d, 0, n - 1)]) for d in range(-slack, slack + 1)], axis=0)
    return float(np.mean(err < tol_v))


def stream(b: Backend, drive: np.ndarray) -> np.ndarray:
    """The session runner's order: amplifier, AO start, two blocks pre-filled, AI start, then
    one block written per block read."""
    fs = b.spec.sample_rate_hz
    b.ao.configure(fs, b.spec.ao_channels)
    b.ai.configure(fs, b.spec.ai_channels)
    b.ao.start()
    b.ao.write(drive[:BLOCK])
    b.ao.write(drive[BLOCK:2 * BLOCK])
    b.ai.start()
    out, n_blocks = [], len(drive) // BLOCK
    for i in range(2, n_blocks):
        b.ao.write(drive[i * BLOCK:(i + 1) * BLOCK])
        out.append(b.ai.read(BLOCK))
    out.append(b.ai.read(2 * BLOCK))
    return np.concatenate(out)


def test_capabilities_name_the_channels(make_backend):
    b = make_backend()
    assert b.ai.capabilities().channels == tuple(c.name for c in b.spec.ai_channels)
    assert b.ao.capabilities().channels == tuple(c.name for c in b.spec.ao_channels)
    assert b.ai.capabilities().hardware_timed is True
    assert all(r > 0 for r in b.ai.capabilities().ranges_v)
    assert isinstance(b.ao.timing_report(), dict)


def test_stream_returns_volts_in_channel_order_with_the_drive_on_the_loopbacks(make_backend):
    b = make_backend()
    fs = b.spec.sample_rate_hz
    drive = drive_signal(12 * BLOCK, fs)
    x = stream(b, drive)
    timing = b.ao.timing_report()
    # software-timed outputs: allow the measured worst lateness (plus a skipped update)
    slack = 2 + int(np.ceil((timing.get("jitter_max_s", 0.0) + timing.get("max_update_gap_s", 0.0)) * fs))
    assert slack < 0.05 * fs, f"output timing too poor to compare: {timing}"
    assert x.shape == (len(drive), len(b.spec.ai_channels)) and x.dtype == np.float64
    assert np.all(np.isfinite(x))
    names = [c.location for c in b.spec.ai_channels]
    for k, ao in enumerate(c.name for c in b.spec.ao_channels):
        col = names.index(f"loopback:{ao}")
        lb = x[:, col]
        # the record is the drive apart from the output timing: a global lag (software-timed
        # outputs start before the scan) plus a few samples of jitter / skipped updates
        best = max(timing_match(lb, drive[:, k], lag, slack) for lag in range(-60, 61))
        assert best > 0.99, f"loopback of {ao}: best match {best:.1%}"
        assert max(timing_match(lb, drive[:, 1 - k], lag, slack) for lag in range(-60, 61)) < 0.5   # not the other output


def test_stop_and_close_never_raise_and_are_idempotent(make_backend):
    b = make_backend()
    b.ao.stop(), b.ai.stop()                              # before start
    stream(b, drive_signal(4 * BLOCK, b.spec.sample_rate_hz))
    for action in (b.ao.stop, b.ai.stop, b.ao.stop, b.ai.stop, b.ao.close, b.ai.close, b.ao.close, b.ai.close):
        action()
    b.close()


def test_amplifier_enable_and_close_disables(make_backend):
    b = make_backend()
    assert not b.amplifier.enabled
    b.amplifier.enable()
    assert b.amplifier.enabled
    b.close()
    assert not b.amplifier.enabled
    b.amplifier.disable()                                 # again: never raises


def test_bad_block_shape_is_rejected(make_backend):
    b = make_backend()
    b.ao.configure(b.spec.sample_rate_hz, b.spec.ao_channels)
    b.ao.start()
    with pytest.raises((ValueError, DaqError)):
        b.ao.write(np.zeros((10, len(b.spec.ao_channels) + 1)))


def test_output_running_dry_is_an_underrun(make_backend):
    b = make_backend(realtime=True)
    stream(b, drive_signal(4 * BLOCK, b.spec.sample_rate_hz))
    time.sleep(0.5)                                       # the application stops writing
    with pytest.raises(OutputUnderrunError):
        for _ in range(5):
            b.ai.read(BLOCK, timeout_s=1.0)
            b.ao.write(np.zeros((BLOCK, len(b.spec.ao_channels))))


def test_manual_amplifier_disable_never_raises():
    """disable() runs in finally blocks: a failing enable line must not raise, and the state is off."""
    from drivers.interfaces import ManualAmplifier

    calls = []

    def line(on):
        calls.append(on)
        if not on:
            raise OSError("line driver gone")

    amp = ManualAmplifier(0.1, line)
    amp.enable()
    assert amp.enabled
    amp.disable()
    assert not amp.enabled and calls == [True, False] and "line driver gone" in amp.last_error
