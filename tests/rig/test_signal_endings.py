"""Every catchable termination of a real `rig run --realtime` on the simulated rig ends like
Ctrl-C: a closed terminal (SIGHUP from the pseudo-terminal's hang-up) and SIGQUIT ramp the
drive to exact zeros, disable the amplifier, leave status and reason in the file and exit 1.
With a slow disk the abort still returns within about a second and the played drive still
ramps (bounded drain). Dead and stuck sensors are found in every state, the fades included."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from signal_endings import (ROOT, SESSION, assert_ramped_to_zero, child_env, read_ending, start_realtime_session,
                            wait_for_samples)

FS = 2000.0


def start(tmp_path, *extra):
    return start_realtime_session(tmp_path, *extra)


def check_signal_ending(out, name: str, kind: str) -> dict:
    end = read_ending(out)
    assert end["status"] == "aborted" and end["reason"] == f"interrupted by {name}", end["reason"]
    (abort_t,) = [t for t, k, d in end["events"] if k == "abort" and d == f"{kind}: interrupted by {name}"]
    assert_ramped_to_zero(end["ao"], abort_t, FS, 0.5)
    amp = [d for _, k, d in end["events"] if k == "amplifier"]
    assert amp == ["disabled (after the ramp-down)"], amp       # confirmed off by the read-back
    assert [k for _, k, _ in end["events"]][-1] == "stop"
    return end


@pytest.mark.parametrize("how", ["hang-up", "SIGQUIT"])
def test_closed_terminal_and_sigquit_end_the_session_like_ctrl_c(tmp_path, how):
    proc, out = start(tmp_path)
    try:
        wait_for_samples(out, int(2 * FS), proc=proc)
        t0 = time.monotonic()
        if how == "hang-up":
            proc.hang_up()                                       # the terminal window is closed
        else:
            proc.send(signal.SIGQUIT)
        code = proc.wait(20.0)
        dt = time.monotonic() - t0
    finally:
        proc.kill()
    assert code == 1, (code, bytes(proc.output)[-2000:])
    assert dt < 1.5, dt                                          # ~0.6 s measured on an idle machine
    name = "SIGHUP" if how == "hang-up" else "SIGQUIT"
    check_signal_ending(out, name, "hangup" if how == "hang-up" else "terminate")
    if how == "SIGQUIT":
        text = bytes(proc.output).decode(errors="replace")
        assert "aborted: interrupted by SIGQUIT" in text and "Traceback" not in text


def run_sim(tmp_path, *args, duration=8.0):
    (tmp_path / "session.toml").write_text(SESSION.replace("duration_s = 30.0", f"duration_s = {duration}")
                                           .replace("ramp_s = 0.5", "ramp_s = 2.0"))
    out = tmp_path / "s.h5"
    proc = subprocess.run([sys.executable, "-m", "rig", "run", tmp_path / "session.toml", "--out", out,
                           "--no-plot", *args], cwd=ROOT, env=child_env({"HOME": str(tmp_path)}),
                          capture_output=True, text=True, timeout=300)
    return proc, read_ending(out)


@pytest.mark.parametrize("channel,abort", [("carbody_centre_z", True), ("drive_rear_loopback", False)])
def test_a_dead_sensor_mid_session_is_found(tmp_path, channel, abort):
    """A broken cable at 4 s: an abort channel (it has abort limits) ends the session, any other
    channel gets a health warning in /events and the session goes on."""
    proc, end = run_sim(tmp_path, "--fault", f"dead@4:{channel}")
    assert "Traceback" not in proc.stderr
    health = [(t, d) for t, k, d in end["events"] if k == "health"]
    if abort:
        assert proc.returncode == 1 and end["status"] == "aborted", proc.stderr
        assert end["reason"].startswith(f"{channel}: dead") and "abort channel" in end["reason"]
        (t_dead,) = [t for t, k, _ in end["events"] if k == "dead"]
        assert_ramped_to_zero(end["ao"], t_dead, FS, 0.5)
    else:
        assert proc.returncode == 0 and end["status"] == "completed", proc.stderr
        assert len(health) == 1 and health[0][1].startswith(f"warning: {channel}: dead"), health
        t_dead = health[0][0]
        # the healthy channels (responses and the other loopback) are never flagged, in any state
        assert not [e for e in end["events"] if e[1] in ("dead", "stuck")]
    assert 4.0 < t_dead < 5.6, t_dead                            # found within ~1 s (two 0.5 s windows)


def test_a_sensor_stuck_during_the_fade_out_aborts(tmp_path):
    """The fade-out of an 8 s session starts at 6 s; a sensor freezing at 6.4 s is still found."""
    proc, end = run_sim(tmp_path, "--fault", "stuck@6.4:bogie_front_z")
    assert proc.returncode == 1 and end["status"] == "aborted", proc.stderr
    assert end["reason"].startswith("bogie_front_z: reading stuck")
    (t_stuck,) = [t for t, k, _ in end["events"] if k == "stuck"]
    assert 6.4 < t_stuck < 7.2


def test_with_a_slow_disk_the_played_drive_still_ramps_to_zero(tmp_path):
    """The bounded drain drops the recorder's backlog, never the ramp: what the simulated card
    played (its scope, ``played_tail``) ends on a smooth fall to exact zeros, and the session
    returns within a second of the abort request."""
    import threading

    import numpy as np

    from rig.cmd_run import with_faults
    from rig.config import load_config
    from rig.runner import prepare, run_prepared

    cfg = with_faults(load_config(None, None, {"session.duration_s": 30.0, "session.ramp_s": 0.5}),
                      ["slow-disk@1"])
    box, t_req = {}, {}

    def hook(runner):
        box["runner"] = runner

        def later():
            while runner.acquired < 4 * FS:
                time.sleep(0.02)
            t_req["t"] = time.monotonic()
            runner.request_abort("stopped by the test", "terminate")

        threading.Thread(target=later, daemon=True).start()

    result = run_prepared(prepare(cfg, tmp_path / "s.h5", realtime=True), runner_hook=hook)
    returned_s = time.monotonic() - t_req["t"]
    runner = box["runner"]
    assert result.status == "aborted" and result.abort_reason == "stopped by the test"
    assert returned_s < 1.5, returned_s                          # ~0.8 s measured on an idle machine
    assert runner.dropped_blocks > 0                             # there was a backlog, and it was dropped
    played = np.concatenate(list(runner.backend.extras["rig"].played_tail))
    assert np.all(played[-20:] == 0.0)
    fall = played[-int(0.6 * FS):, 0]
    assert np.abs(np.diff(fall)).max() < 0.25 * np.abs(fall).max()  # a ramp, not a step
