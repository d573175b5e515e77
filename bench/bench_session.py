"""[session_realtime_factor] ``rig run`` end to end on the simulated rig.

In process, as ``rig run`` does it: :func:`rig.config.load_config` (packaged defaults,
duration overridden), :func:`rig.runner.prepare` and :func:`rig.runner.run_prepared` to a
temporary file — excitation synthesis, the twin (virtual clock), safety checks, the HDF5
recorder (SWMR, its queued rows flushed every 0.5 s of wall time) and the live bus, drained at 30 Hz by a consumer
thread as a viewer would. Value: recorded rig seconds per wall second of the whole thing
(config, ``prepare`` with its drive-limit pass over the excitation, ``run_prepared``). On the
virtual clock the session moves the process's threads, the viewer's included, to one core while
it runs (:mod:`rig.thread_affinity`); the bare simulation below runs on one thread, on any core.

Baseline, same run: the excitation and the twin alone (``Excitation.block`` + the simulated
backend's own plant, ``SimRig.plant.step_block``: for the default rig the independent twin with
its rod hardening, :class:`sim_backend.twin_plant.TwinPlant`, over the same samples and block
size, one thread, no file, BLAS on one thread as in a session); the ratio session / baseline is
the share of the bare simulation speed the whole session keeps. Until issue 20 the baseline was
the overlay model's linear :class:`sim_backend.plant.ZohPlant` (not what the default rig runs); its
figure is still reported (``details.bare_model_zoh_rtf``).
One untimed 5 s session first loads the modules (start-up is ``run_default_wall_s``'s figure).
Details: the session's process CPU seconds and their ratio to the bare simulation's (``cpu_ratio``, less
sensitive to the machine's load than the wall-clock ratio), the recorder's flushes, and per-block CPU of each
stage (:mod:`bench.stage_timing`) in a further, instrumented session.
Full mode also times the CLI (``python -m rig run --no-plot``) in a subprocess,
start-up included, for context.
"""
from __future__ import annotations

import sys
import tempfile
import threading
import time
from pathlib import Path

from bench.common import child_env, met, record, run_measured

KEY = "session_realtime_factor"
FIGURE = "rig run end to end on the simulated rig (excitation, twin, recording, live bus)"
TARGET = 50.0


def _bare_sim_s(cfg, plant_kind: str = "backend", cpu: list | None = None) -> float:
    """Wall seconds for the excitation + plant alone over the session's samples (BLAS on one
    thread; ``cpu``: the process CPU seconds are appended to it). ``plant_kind``: "backend" (the simulated rig's own plant) or "model-zoh" (the overlay
    model's linear ZohPlant, the baseline before issue 20)."""
    from rig.blas import one_blas_thread
    from rig.setup import backend_spec, excitation_spec, newton_per_volt, scale_model
    from signals.drive import Excitation
    from sim_backend.backend import create, model_state_space
    from sim_backend.plant import ZohPlant

    model = scale_model(cfg)
    excitation = Excitation(excitation_spec(cfg, model))
    if plant_kind == "backend":
        backend = create(backend_spec(cfg, model=model))
        plant = backend.extras["rig"].plant
    else:
        plant = ZohPlant(*model_state_space(model, [c.location for c in cfg.response_channels], newton_per_volt(cfg)),
                         1.0 / cfg.session.sample_rate_hz)
    block = cfg.session.block_size
    with one_blas_thread():
        t0, c0 = time.perf_counter(), time.process_time()
        for start in range(0, cfg.n_samples, block):
            _, volts = excitation.block(start, min(block, cfg.n_samples - start))
            plant.step_block(volts)
        if cpu is not None:
            cpu.append(time.process_time() - c0)
        return time.perf_counter() - t0


def session_once(duration_s: float, out: Path, times=None) -> dict:
    """One in-process session; returns wall time, status and live-bus statistics.
    ``times``: a :class:`bench.stage_timing.StageTimes` to time the stages in (slower)."""
    import psutil

    from rig.config import load_config
    from rig.runner import prepare, run_prepared

    hook = None
    if times is not None:
        from bench.stage_timing import instrument

        hook = lambda runner: instrument(runner, times)  # noqa: E731
    cpu0 = psutil.Process().cpu_times()

    t0 = time.perf_counter()  # end to end: config, preparation (incl. the drive-limit pass) and the session
    cfg = load_config(None, None, {"session.duration_s": float(duration_s)})
    prepared = prepare(cfg, out)
    t_prepared = time.perf_counter()
    stop = threading.Event()
    drained = [0]

    def viewer() -> None:
        while not stop.wait(1 / 30):
            drained[0] += len(prepared.live_bus.drain())

    thread = threading.Thread(target=viewer, daemon=True)
    thread.start()
    try:
        result = run_prepared(prepared, progress=False, runner_hook=hook)
    finally:
        wall = time.perf_counter() - t0
        stop.set()
        thread.join(1.0)
    cpu1 = psutil.Process().cpu_times()
    return {"wall_s": wall, "prepare_s": t_prepared - t0, "status": result.status, "abort_reason": result.abort_reason,
            "n_samples": result.n_samples, "rig_s": result.n_samples / cfg.session.sample_rate_hz,
            "bus_blocks_drained": drained[0], "bus_blocks_dropped": prepared.live_bus.dropped,
            "file_mb": out.stat().st_size / 1e6, "cfg": cfg, "flushes": getattr(result.recorder, "n_flushes", None),
            "cpu_s": (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)}


def run(quick: bool = False) -> list[dict]:
    duration_s, repeats = (20.0, 1) if quick else (120.0, 2)
    with tempfile.TemporaryDirectory(prefix="bench-session-") as tmp:
        session_once(5.0, Path(tmp) / "warm.h5")  # loads the modules: not part of the figure
        best = None
        for i in range(repeats):
            res = session_once(duration_s, Path(tmp) / f"s{i}.h5")
            if res["status"] != "completed":
                raise RuntimeError(f"session aborted: {res['abort_reason']}")
            if best is None or res["wall_s"] < best["wall_s"]:
                best = res
        bare_cpu: list[float] = []
        bare_s = min(_bare_sim_s(best["cfg"], cpu=bare_cpu) for _ in range(repeats))
        bare_model_s = _bare_sim_s(best["cfg"], "model-zoh")
        from bench.stage_timing import StageTimes

        times = StageTimes()
        timed = session_once(min(duration_s, 20.0), Path(tmp) / "timed.h5", times)
        n_blocks = -(-timed["n_samples"] // best["cfg"].session.block_size)
        cli = None
        if not quick:
            cli = run_measured([sys.executable, "-m", "rig", "run", "--duration", str(duration_s), "--no-plot",
                                "--out", str(Path(tmp) / "cli.h5")], env=child_env(), timeout_s=600)
    rtf = best["rig_s"] / best["wall_s"]
    bare_rtf = best["rig_s"] / bare_s
    notes = (f"{duration_s:g} s session at {best['cfg'].session.sample_rate_hz:g} Hz, block "
             f"{best['cfg'].session.block_size}, {best['wall_s']:.2f} s wall of which prepare {best['prepare_s']:.2f} s; "
             f"best of {repeats}; {best['file_mb']:.1f} MB written; live bus drained "
             f"{best['bus_blocks_drained']} blocks, dropped {best['bus_blocks_dropped']}")
    extra = {"duration_s": duration_s, "wall_s": best["wall_s"], "prepare_s": best["prepare_s"],
             "file_mb": best["file_mb"],
             "bus_blocks_drained": best["bus_blocks_drained"], "bus_blocks_dropped": best["bus_blocks_dropped"],
             "session_cpu_s": best["cpu_s"], "bare_sim_cpu_s": min(bare_cpu),
             "cpu_ratio": min(bare_cpu) / best["cpu_s"], "recorder_flushes": best["flushes"], "bare_sim_s": bare_s,
             "bare_model_zoh_rtf": best["rig_s"] / bare_model_s,
             "ratio_to_model_zoh_baseline": (best["rig_s"] / best["wall_s"]) / (best["rig_s"] / bare_model_s),
             "stages_per_block": times.per_block_ms(n_blocks),
             "machinery_cpu_ms_per_block": 1e3 * times.machinery_cpu_s() / n_blocks}
    if cli is not None:
        extra.update(cli_wall_s=cli["wall_s"], cli_returncode=cli["returncode"], cli_peak_rss_mb=cli["peak_rss_mb"])
        notes += f"; CLI subprocess (start-up included): {cli['wall_s']:.2f} s wall, {duration_s / cli['wall_s']:.0f}x"
    if quick:
        notes += "; --quick: 20 s session"
    notes += (f"; CPU seconds: session {best['cpu_s']:.2f}, bare {min(bare_cpu):.2f} (ratio "
              f"{extra['cpu_ratio']:.2f}, less sensitive to the machine's load); machinery {extra['machinery_cpu_ms_per_block']:.2f} ms CPU per "
              f"block; {best['flushes']} flushes; vs the overlay model's ZohPlant baseline (before issue 20) "
              f"{extra['ratio_to_model_zoh_baseline']:.2f}")
    return [record(KEY, FIGURE, rtf, "rig s / wall s", "excitation + the backend's twin plant alone (same samples, one thread)",
                   bare_rtf, "rig s / wall s", rtf / bare_rtf, "session / bare simulation", f">= {TARGET:g}",
                   met(rtf, ">=", TARGET), notes, quick, **extra)]
