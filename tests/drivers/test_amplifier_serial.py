"""Serial amplifier driver against a simulated amplifier on a pseudo-terminal."""
from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.amplifier_serial import (AmplifierProtocolError, AmplifierTimeoutError, SerialAmplifier,
                                      SerialProtocol)
from drivers.interfaces import BackendSpec, ChannelSpec
from pty_amplifier import PtyAmplifier

ROOT = Path(__file__).resolve().parents[2]
FAST = SerialProtocol(timeout_s=0.2, retries=1)


@pytest.fixture
def amp_sim():
    sims = []

    def make(mode="normal"):
        sims.append(PtyAmplifier(mode))
        return sims[-1]

    yield make
    for s in sims:
        s.close()


def test_open_identifies_switches_off_and_sets_gain(amp_sim):
    sim = amp_sim()
    sim.output_on = True                                   # left on by someone else
    amp = SerialAmplifier(sim.port, FAST, gain_a_per_v=0.125)
    assert amp.identity == sim.identity
    assert sim.output_on is False and sim.gain == pytest.approx(0.125)
    amp.enable()
    assert sim.output_on and amp.enabled
    amp.disable()
    assert not sim.output_on and not amp.enabled
    amp.close()
    assert sim.log[:2] == ["*IDN?", "OUT OFF"]


def test_silent_amplifier_times_out(amp_sim):
    sim = amp_sim("silent")
    t0 = time.monotonic()
    with pytest.raises(AmplifierTimeoutError, match="no reply"):
        SerialAmplifier(sim.port, FAST)
    assert 0.35 < time.monotonic() - t0 < 2.0              # two attempts of 0.2 s each
    assert sim.log == ["*IDN?", "*IDN?"]


def test_garbled_replies_are_rejected_and_one_is_retried(amp_sim):
    with pytest.raises(AmplifierProtocolError, match="garbled"):
        SerialAmplifier(amp_sim("garbled").port, FAST)
    amp = SerialAmplifier(amp_sim("garble_once").port, FAST)   # retry succeeds
    amp.close()


def test_amplifier_that_stays_on_is_reported(amp_sim):
    sim = amp_sim("stuck_on")
    sim.output_on = True
    with pytest.raises(AmplifierProtocolError, match="still on"):
        SerialAmplifier(sim.port, FAST)


def test_configurable_commands(amp_sim):
    sim = amp_sim()
    proto = SerialProtocol.from_dict({"timeout_s": 0.2, "gain_cmd": "", "identify_reply": r"^SIM-YE587x,\d+$"})
    amp = SerialAmplifier(sim.port, proto)
    assert sim.gain is None and "GAIN" not in " ".join(sim.log)
    amp.close()
    with pytest.raises(ValueError, match="unknown key"):
        SerialProtocol.from_dict({"bogus": 1})
    with pytest.raises(AmplifierProtocolError):
        SerialAmplifier(amp_sim().port, SerialProtocol.from_dict({"timeout_s": 0.2, "identify_reply": "^OTHER$"}))


def test_disable_never_raises_and_drops_the_enable_line(amp_sim):
    sim = amp_sim()
    line = []
    amp = SerialAmplifier(sim.port, FAST, set_enable_line=line.append)
    amp.enable()
    sim.mode = "silent"                                     # the controller stops answering
    amp.disable()
    assert line == [False, True, False] and not amp.enabled and "no reply" in amp.last_disable_error


def test_session_ending_in_an_exception_leaves_the_amplifier_off(amp_sim, libad4_path, standin):
    from drivers.bmcm.backend import create

    sim = amp_sim()
    spec = BackendSpec("bmcm", 2000.0, (ChannelSpec("f", 1), ChannelSpec("r", 2)), (ChannelSpec("a", 1, 1.024),),
                       0.1, 13.0, options={"library_path": str(libad4_path), "enable_bit": 1,
                                           "amplifier": {"port": sim.port, "timeout_s": 0.2}})
    backend = create(spec)
    with pytest.raises(RuntimeError):
        try:
            backend.amplifier.enable()
            assert sim.output_on and standin.standin_dio2(0) == 0b10
            backend.ao.write(np.zeros((100, 2)))
            raise RuntimeError("operator pulled the plug")
        finally:
            backend.close()
    assert not sim.output_on and standin.standin_dio2(0) == 0


@pytest.mark.parametrize("ending", ["raise SystemExit(3)", "raise ValueError('crash')", "pass"])
def test_process_exit_leaves_the_amplifier_off(amp_sim, ending):
    sim = amp_sim()
    script = textwrap.dedent(f"""
        from drivers.amplifier_serial import SerialAmplifier, SerialProtocol
        amp = SerialAmplifier({sim.port!r}, SerialProtocol(timeout_s=0.5))
        amp.enable()
        print("enabled", flush=True)
        {ending}
    """)
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=30,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert "enabled" in proc.stdout, proc.stderr
    assert sim.log.count("OUT ON") == 1 and sim.log[-2:] == ["OUT OFF", "OUT?"] and not sim.output_on
