"""Time from each catchable signal to the exit of a real `rig run --realtime` (simulated rig):
``python bench/signal_endings.py [--repeat 3]``.

For SIGINT, SIGTERM, SIGQUIT and a closed terminal (SIGHUP from the pseudo-terminal's
hang-up), ``--repeat`` sessions each: the wall time from the signal to the process's exit,
the exit status, the file's status and reason, and the abort ramp (from the abort request
to the last commanded sample, which is exactly 0 V). ``--slow-disk`` adds SIGTERM during a
slow-disk fault (0.2 s per write). Prints JSON.
"""
from __future__ import annotations

import argparse
import json
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "tests"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

def one(how: str, extra: list[str]) -> dict:
    from signal_endings import read_ending, start_realtime_session, wait_for_samples

    with tempfile.TemporaryDirectory() as d:
        proc, out = start_realtime_session(Path(d), *extra)
        try:
            wait_for_samples(out, 4000, proc=proc)
            if extra:
                time.sleep(2.5)  # let the slow disk build a backlog
            t0 = time.monotonic()
            if how == "hang-up":
                proc.hang_up()
            else:
                proc.send(getattr(signal, how))
            code = proc.wait(60.0)
            dt = time.monotonic() - t0
        finally:
            proc.kill()
        end = read_ending(out)
        aborts = [t for t, k, _ in end["events"] if k == "abort"]
        ramp_s = (len(end["ao"]) / 2000.0 - aborts[0]) if aborts else None
        return {"exit_s": round(dt, 3), "code": code, "status": end["status"], "reason": end["reason"],
                "ramp_s": round(ramp_s, 3) if ramp_s is not None else None,
                "last_zero": bool((end["ao"][-20:] == 0).all())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--slow-disk", action="store_true")
    args = ap.parse_args(argv)
    cases = [("SIGINT", []), ("SIGTERM", []), ("SIGQUIT", []), ("hang-up", [])]
    if args.slow_disk:
        cases.append(("SIGTERM", ["--fault", "slow-disk@2"]))
    report = {}
    for how, extra in cases:
        runs = [one(how, extra) for _ in range(args.repeat)]
        exits = [r["exit_s"] for r in runs]
        report[how + (" + slow disk" if extra else "")] = {
            "exit_s_median": statistics.median(exits), "exit_s_max": max(exits),
            "ramp_s": [r["ramp_s"] for r in runs], "codes": [r["code"] for r in runs],
            "status": sorted({r["status"] for r in runs}), "reasons": sorted({r["reason"] for r in runs}),
            "ends_on_zero": all(r["last_zero"] for r in runs)}
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
