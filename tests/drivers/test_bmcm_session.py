"""`rig run --backend bmcm` against the LIBAD4 stand-in records a session whose /ai loopback
channels match /ao apart from the measured output timing; missed D/A updates of the
software-timed output are events, and too many of them abort the session."""
from __future__ import annotations

import json

import h5py
import numpy as np
from scipy import signal

from rig.config import default_path

FS = 2000.0


def output_lag(recorded: np.ndarray, drive: np.ndarray) -> int:
    """The lag (samples) at which ``recorded[i]`` follows ``drive[i - lag]``: the peak of the
    cross-correlation over every possible lag (the input starts after the output's lead, later
    still on a loaded machine)."""
    x, y = recorded - recorded.mean(), drive - drive.mean()
    return int(np.argmax(signal.correlate(x, y, mode="full", method="fft"))) - (len(y) - 1)


def output_samples(n: int, missed_ranges: list, margin: int) -> np.ndarray:
    """(n,) True for /ao samples the output thread really set (not within ``margin`` of a skip)."""
    ok = np.ones(n, bool)
    for first, count in missed_ranges:
        ok[max(0, first - margin):first + count + margin] = False
    return ok


def match_output(recorded: np.ndarray, drive: np.ndarray, lag: int, slack: int, ok: np.ndarray,
                 tol_v: float = 1e-3, edge: int = 100) -> tuple[float, int]:
    """(fraction, count) of the really-output samples j = i - lag for which ``recorded[i]``
    equals ``drive[j + d]`` (within ``tol_v``) for some |d| <= ``slack``."""
    n = len(drive)
    i = np.arange(edge, len(recorded) - edge)
    j = i - lag
    keep = (j >= 0) & (j < n)
    i, j = i[keep], j[keep]
    keep = ok[j]
    err = np.min([np.abs(recorded[i] - drive[np.clip(j + d, 0, n - 1)]) for d in range(-slack, slack + 1)], axis=0)
    return float(np.mean(err[keep] < tol_v)), int(keep.sum())


def bmcm_rig(tmp_path, libad4_path, extra: str = "") -> "Path":
    rig = tmp_path / "rig.toml"
    rig.write_text(default_path("sim-rig.toml").read_text()
                   + f'\n[backend.bmcm]\nlibrary_path = "{libad4_path}"\nenable_bit = 0\n{extra}')
    return rig


def test_rig_run_on_the_bmcm_stand_in_records_the_applied_drive(rig_cli, tmp_path, libad4_path, monkeypatch):
    monkeypatch.setenv("RIG_STATE_DIR", str(tmp_path / "state"))
    rig = bmcm_rig(tmp_path, libad4_path)
    out = tmp_path / "s.h5"
    # the pre-test gate: no full-level session on hardware before a passing `rig check`
    proc = rig_cli("run", "--rig", rig, "--backend", "bmcm", "--duration", "4", "--out", out, "--no-plot")
    assert proc.returncode == 2 and "rig check" in proc.stderr and not out.exists(), proc.stderr
    # The stand-in's accelerometer inputs are tones, not driven by the shakers, so `rig check` cannot
    # pass on it (it names them dead): record a passing pre-test of this rig as the check would.
    from rig.config import load_config
    from rig.pretest_gate import write_stamp

    write_stamp(load_config(rig, None, {"rig.backend": "bmcm"}), True, [])
    proc = rig_cli("run", "--rig", rig, "--backend", "bmcm", "--duration", "4", "--out", out, "--no-plot")
    assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr, proc.stderr
    with h5py.File(out, "r") as f:
        status, reason = f.attrs["status"], f.attrs["abort_reason"]
        assert f.attrs["backend"] == "bmcm"
        ai, ao = f["ai"][:], f["ao"][:]
        names, ao_names = list(f["ai"].attrs["names"]), list(f["ao"].attrs["names"])
        locations = list(f["ai"].attrs["locations"])
        timing = json.loads(f.attrs["output_timing_json"])
        events = [(k.decode(), d.decode()) for k, d in zip(f["events"]["kind"], f["events"]["detail"])]
    assert timing["updates"] > 0 and 0 < timing["achieved_rate_hz"] <= 2000 * 1.01
    # every second with missed D/A updates is an event in /events
    reported = {d.split(":")[0] for k, d in events if k == "output-timing"}
    for first, count in timing["missed_ranges"]:
        assert f"second {int(first / FS)}" in reported or f"second {int((first + count) / FS)}" in reported
    if status == "completed":
        assert proc.returncode == 0 and ai.shape == (8000, 5) and ao.shape == (8000, 2)
    else:  # a loaded machine missed more than 1 % of the updates in a second (or could not keep up)
        assert proc.returncode == 1 and status == "aborted", proc.stderr
        assert ("output timing" in reason and "D/A updates missed" in reason) or "underrun" in reason, reason
        assert np.all(ao[-1] == 0.0)
    slack = 2 + int(np.ceil(timing["jitter_max_s"] * FS))
    assert slack < 100, timing
    ok = output_samples(len(ao), timing["missed_ranges"], 2)  # the samples the output thread really set ...
    ok[timing["updates"] + timing["missed_updates"]:] = False  # ... before it stopped (an abort, an underrun)
    for k, name in enumerate(ao_names):
        col = locations.index(f"loopback:{name}")
        assert np.ptp(ao[:, k]) > 0.01 or status != "completed"      # there is a drive to compare
        lag = output_lag(ai[:, col], ao[:, k])
        best, n_cmp = max(match_output(ai[:, col], ao[:, k], d, slack, ok) for d in range(lag - 5, lag + 6))
        if status != "completed" and n_cmp < 50:
            continue  # aborted before the input saw what was output: the abort itself is what is checked
        assert n_cmp > (0.5 * len(ai) if status == "completed" else 50), (n_cmp, lag, len(ai), ok.sum(), reason)
        assert best > 0.99, f"{names[col]}: {best:.1%} of the output samples match /ao (lag {lag}) {timing}"


def test_missed_output_updates_under_load_abort_the_session(rig_cli, tmp_path, libad4_path, monkeypatch):
    """Injected load: every 100th D/A call of the stand-in takes 4 ms more (8 updates missed per
    100: 7 %); the 1 % default aborts within about a second: ramp-down, exit 1, reason and
    per-second events in the file; `rig analyze` reports the figures and warns."""
    monkeypatch.setenv("LIBAD_STANDIN_OUT_STALL", "4000@100")
    rig = bmcm_rig(tmp_path, libad4_path)
    out = tmp_path / "s.h5"
    proc = rig_cli("run", "--rig", rig, "--backend", "bmcm", "--skip-pretest", "--duration", "10", "--out", out,
                   "--no-plot")
    assert proc.returncode == 1, proc.stderr
    assert "D/A updates missed" in proc.stderr and "Traceback" not in proc.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "aborted"
        reason = f.attrs["abort_reason"]
        ao = f["ao"][:]
        events = [(float(t), k.decode(), d.decode()) for t, k, d in f["events"][:]]
        timing = json.loads(f.attrs["output_timing_json"])
    assert "output timing" in reason and "max_missed_update_share" in reason
    per_second = [e for e in events if e[1] == "output-timing"]
    assert per_second and "missed" in per_second[0][2]
    (abort_t,) = [t for t, k, d in events if k == "abort"]
    assert abort_t <= per_second[0][0] + 1.0                          # aborted as it happened
    assert len(ao) < 10 * FS / 2 and np.all(ao[-1] == 0.0)           # ramped to zero, long before the end
    assert any(k == "amplifier" and "disabled" in d for _, k, d in events)
    assert timing["missed_updates"] / (timing["updates"] + timing["missed_updates"]) > 0.01
    res = rig_cli("analyze", out, "--out", tmp_path / "a", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert "output timing:" in res.stderr and "D/A updates missed" in res.stderr
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["output_timing"]["missed_updates"] == timing["missed_updates"]
    assert summary["output_timing"]["seconds_with_missed_updates"] == len(per_second)


def test_max_missed_update_share_is_a_validated_rig_key(tmp_path, libad4_path):
    """The three bad values through `rig run` in one child process (tests/batch_cli.py); a bad rig
    key through a plain `python -m rig` process: tests/rig/test_bad_config.py::test_bad_rig_channel."""
    from tests.batch_cli import run_batch

    bad_values = ("1.5", "-0.1", "nan")
    argvs, outs = [], []
    for i, bad in enumerate(bad_values):
        d = tmp_path / f"case{i}"
        d.mkdir()
        rig = bmcm_rig(d, libad4_path, f"max_missed_update_share = {bad}\n")
        outs.append(d / "s.h5")
        argvs.append(["run", "--rig", rig, "--backend", "bmcm", "--skip-pretest", "--duration", "5", "--out", outs[-1]])
    for bad, res, out in zip(bad_values, run_batch(argvs, tmp_path), outs):
        assert res["rc"] == 2 and "max_missed_update_share" in res["stderr"], (bad, res["stderr"])
        assert len(res["stderr"].strip().splitlines()) == 1 and not out.exists(), (bad, res["stderr"])
