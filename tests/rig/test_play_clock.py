"""A late input thread must not starve a real-time output, and must not loosen the abort bound.

The play position of the device is estimated from when the input's reads came back
(rig.play_clock). Checked against the closed form of a device that plays from a known start
(the estimate never overstates it), then in real-time sessions on the simulated rig whose input
thread is held up by a burst of work (as a controller update or a redraw of the live view
would): the session completes intact, the output never gets further ahead of the device than
the lead, an abort during the burst still reaches zero drive within ramp_down_max_s of the
request on the device's clock, and an input that stays behind ends the session."""
from __future__ import annotations

import threading
import time

import h5py
import numpy as np
import pytest

from rig.config import load_config
from rig.play_clock import PlayClock
from rig.runner import prepare, run_prepared
from rig.setup import excitation_spec
from signals.drive import Excitation

FS = 2000.0  # the default simulated rig: 0.1 s blocks of 200 samples, a lead of 3 blocks
BLOCK = 200


def test_the_estimate_never_overstates_the_device_and_follows_the_on_time_reads():
    rng = np.random.default_rng(7)
    start_s, fs = 100.0, 10_000.0
    clock = PlayClock(fs, window_s=5.0)
    assert clock.played(start_s + 3.0) == 0 and clock.seconds_until(10, start_s) is None
    acquired, t_s, worst_under = 0, start_s, 0.0
    for k in range(600):
        acquired += 1000
        on_time = start_s + acquired / fs
        late_s = 0.0 if k % 7 != 3 else float(rng.uniform(0.05, 0.6))  # bursts: the input catches up after them
        t_s = max(t_s, on_time + late_s + float(rng.uniform(0, 0.002)))
        clock.note_read(acquired, t_s)
        for now in (t_s, t_s + 0.03, t_s + 0.09):
            truth = (now - start_s) * fs
            est = clock.played(now)
            assert est <= truth + 1e-6, (k, now, est, truth)
            worst_under = max(worst_under, truth - est)
    assert worst_under < 0.003 * fs  # the on-time reads (within 2 ms) set the estimate
    # a device clock 1e-4 slow: the 5 s window keeps the overstatement within 1e-4 x 5 s
    slow = PlayClock(fs, window_s=5.0)
    rate = fs * (1 - 1e-4)
    for k in range(1, 2000):
        a = 1000 * k
        slow.note_read(a, start_s + a / rate)
        now = start_s + a / rate + 0.05
        assert slow.played(now) <= (now - start_s) * rate + 1e-4 * 5.0 * fs + 1
    until = slow.seconds_until(a + 500, now)
    assert slow.played(now + until + 1e-9) >= a + 500 > slow.played(now + until - 1e-3)


def _session(tmp_path, duration_s, stall, abort_after_s=None, overrides=None):
    """A real-time session on the default simulated rig whose input thread runs ``stall(t_s)``
    after every block (``t_s``: session time of the block's end). With ``abort_after_s`` another
    thread requests an abort that long into the first stall. Returns the result, the runner, the
    output's largest lead over the device before any abort (samples), the abort request's sample on the device
    clock, the file and the config."""
    cfg = load_config(None, None, {"session.duration_s": duration_s, "session.ramp_s": 0.5, **(overrides or {})})
    out = tmp_path / "s.h5"
    box = {"lead": 0, "request": None}

    def hook(runner):
        box["runner"] = runner
        sim = runner.backend.extras["rig"]
        write = runner.backend.ao.write

        def write_and_measure(volts):
            write(volts)
            if not runner.aborting:  # an abort ramp may be queued at once: its own bound is checked below
                with sim.cond:
                    box["lead"] = max(box["lead"], sim._unplayed())

        def request():
            box["request"] = (time.monotonic() - sim.t0) * FS
            runner.request_abort("operator abort during the burst", "interrupt")

        def stall_then(pos, volts):
            t_s = (pos + len(volts)) / FS
            if abort_after_s is not None and box["request"] is None and stall(t_s, dry_run=True):
                threading.Timer(abort_after_s, request).start()
            stall(t_s)

        runner.backend.ao.write = write_and_measure
        runner.feedback = stall_then

    result = run_prepared(prepare(cfg, out, realtime=True), runner_hook=hook)
    return result, box["runner"], box["lead"], box["request"], out, cfg


def _once(at_s, hold_s):
    """A burst of ``hold_s`` seconds after the first block that ends at or after ``at_s``."""
    done = []

    def stall(t_s, dry_run=False):
        if t_s >= at_s and not done:
            if dry_run:
                return True
            done.append(t_s)
            time.sleep(hold_s)
        return False
    return stall


def test_a_burst_of_work_in_the_input_thread_longer_than_the_lead_does_not_starve_the_device(tmp_path):
    result, runner, lead, _, out, cfg = _session(tmp_path, 2.5, _once(1.2, 0.6))  # lead: 0.3 s
    assert result.status == "completed", result.abort_reason
    assert runner.max_input_lag_seen > 0.4 * FS  # the input really fell behind the device
    assert lead <= runner.lead_samples + BLOCK  # and the output stayed within its lead of the device
    planned = Excitation(excitation_spec(cfg)).block(0, cfg.n_samples)[1]
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "completed" and f["ao"].shape[0] == cfg.n_samples
        np.testing.assert_allclose(f["ao"][:], planned, rtol=1e-6, atol=1e-7)


def test_an_abort_while_the_input_is_late_still_reaches_zero_within_the_ramp_budget(tmp_path):
    result, runner, lead, request, out, cfg = _session(tmp_path, 3.0, _once(1.2, 0.6), abort_after_s=0.3)
    assert result.status == "aborted" and result.abort_kind == "interrupt"
    assert request is not None and 1.2 * FS < request
    with h5py.File(out, "r") as f:
        ao = f["ao"][:]
    moving = np.flatnonzero(np.any(ao != 0.0, axis=1))
    zero_from = int(moving[-1]) + 1  # the device plays /ao sample k at k / fs after its start
    assert zero_from - request <= int(cfg.session.ramp_down_max_s * FS) + 1, (zero_from, request)
    assert np.all(ao[zero_from:] == 0.0) and zero_from < cfg.n_samples
    sim = runner.backend.extras["rig"]
    assert np.all(np.concatenate(list(sim.played_tail))[-1] == 0.0) and not sim.amplifier_enabled


@pytest.mark.parametrize("limit_s", [None, 0.6])
def test_an_input_that_stays_behind_ends_the_session(tmp_path, limit_s):
    def stall(t_s, dry_run=False):
        if t_s >= 1.0 and not dry_run:
            time.sleep(0.17)  # 0.17 s of work per 0.1 s block: the input falls 0.07 s further behind each block
    overrides = {} if limit_s is None else {"session.max_input_lag_s": limit_s}
    result, runner, lead, _, out, cfg = _session(tmp_path, 5.0, stall, overrides=overrides)
    assert result.status == "aborted" and result.abort_kind == "input-lag", result.abort_reason
    limit = 1.0 if limit_s is None else limit_s  # the default of [session] max_input_lag_s
    assert "behind the device" in result.abort_reason and f"limit is {limit:g} s" in result.abort_reason
    lag_s = float(result.abort_reason.split("input: ")[1].split(" s behind")[0])
    assert limit < lag_s < limit + 0.3  # ended at the first block past the limit
    assert lead <= runner.lead_samples + BLOCK
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "aborted" and "behind the device" in f.attrs["abort_reason"]
        assert np.all(f["ao"][-1] == 0.0)
    assert not runner.backend.extras["rig"].amplifier_enabled


def test_on_the_virtual_clock_the_lead_still_counts_from_the_reads(tmp_path):
    cfg = load_config(None, None, {"session.duration_s": 1.0, "session.ramp_s": 0.25})
    box = {}
    result = run_prepared(prepare(cfg, tmp_path / "v.h5"), runner_hook=lambda r: box.setdefault("r", r))
    assert result.status == "completed" and box["r"].clock is None and box["r"].max_input_lag_seen == 0
