"""Run the benchmarks: ``python bench/run.py [--quick] [--json OUT] [--only KEY ...]``.

Each entry measures one figure side by side with its named baseline in this run (the
machines are noisy: the ratio is the figure to compare across runs, the absolute value is
context), prints a table (figure, value, baseline, ratio, target) and writes one JSON file:
``{"machine": {...}, "run": {...}, "<key>": {value, unit, baseline, baseline_value, ratio,
target, met, status, notes, details}, ...}``. An entry whose component is not on this branch
yet is reported as ``status = "missing"`` (not a failure); one that raises is reported as
``"error"`` and the exit status is 1. ``--quick`` shrinks every entry (and says so in its
notes) to finish within about a minute on 2 cores. Benchmarks are not tests: a missed
target is reported, never a failure.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import json
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.common import failed, machine  # noqa: E402

# ("module:function", keys it reports), in running order: cheap ones first. Each function
# takes ``quick: bool`` and returns one record per key (bench.common.record / missing).
ENTRIES: list[tuple[str, tuple[str, ...]]] = [
    ("bench.bench_model:run", ("scale_model_prediction_ms",)),
    ("bench.bench_sim:run", ("sim_realtime_factor",)),
    ("bench.bench_session:run", ("session_realtime_factor",)),
    ("bench.bench_scale:run", ("session_16ch_10khz_lost_samples",)),
    ("bench.bench_fullscale:run_point", ("full_scale_point_ms",)),
    ("bench.bench_fullscale:run_reproduce", ("reproduce_quick_s",)),
    ("bench.bench_startup:run", ("run_default_wall_s",)),
    ("bench.bench_analyze:run", ("analyze_mb_per_s", "analyze_peak_rss_mb")),
    ("bench.bench_analyze_limit:run", ("analyze_fft_limit_ratio",)),
    ("bench.bench_longrun:run", ("long_run_rss_growth_pct",)),
    ("bench.bench_gui:run", ("gui_refresh_ms",)),
    ("bench.bench_control:run", ("control_update_ms",)),
]
ALL_KEYS = [k for _, keys in ENTRIES for k in keys]


def run_entries(quick: bool, only: set[str] | None = None, log=sys.stderr) -> dict[str, dict]:
    """Run every entry (or those reporting a key in ``only``); returns {key: record}."""
    results: dict[str, dict] = {}
    for target, keys in ENTRIES:
        if only and not only.intersection(keys):
            continue
        module_name, _, function = target.partition(":")
        log.write(f"bench: {module_name.split('.')[-1]} ({', '.join(keys)}) ...\n")
        log.flush()
        t0 = time.perf_counter()
        try:
            records = getattr(importlib.import_module(module_name), function)(quick=quick)
        except Exception as exc:  # noqa: BLE001 - one failing entry must not stop the others
            tb = traceback.format_exc(limit=3).strip().splitlines()
            records = [failed(k, k, f"{type(exc).__name__}: {exc} [{tb[-2].strip() if len(tb) > 1 else ''}]", quick)
                       for k in keys]
        elapsed = time.perf_counter() - t0
        for rec in records:
            rec["entry_elapsed_s"] = round(elapsed, 3)  # the whole entry (shared by the keys it reports)
            if not only or rec["key"] in only:
                results[rec["key"]] = rec
    return results


def _fmt(value, unit: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        text = f"{value:.4g}" if abs(value) < 1e5 else f"{value:.3e}"
    else:
        text = str(value)
    return f"{text} {unit}".strip()


def table(results: dict[str, dict]) -> str:
    """Plain-text table: figure, value, baseline, ratio, target, met."""
    header = ("figure", "value", "baseline", "ratio", "target", "met")
    rows = []
    for key, r in results.items():
        if r["status"] == "ok":
            met = {True: "yes", False: "NO", None: "-"}[r["met"]]
            base = f"{_fmt(r['baseline_value'], r['baseline_unit'])} ({r['baseline']})"
            rows.append((key, _fmt(r["value"], r["unit"]), base, _fmt(r["ratio"]), r["target"], met))
        else:
            rows.append((key, r["status"], r["notes"][:90], "-", r.get("target") or "-", "-"))
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(header)]
    widths[2] = min(widths[2], 70)
    line = lambda cells: "  ".join(str(c)[:w].ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(row) for row in rows])


def markdown(doc: dict) -> str:
    """The results as a Markdown table (for docs/performance.md)."""
    lines = ["| figure | value | baseline | ratio | target | met | notes |", "|---|---|---|---|---|---|---|"]
    for key in doc["run"]["keys"]:
        r = doc[key]
        if r["status"] != "ok":
            lines.append(f"| `{key}` | {r['status']} | {r['baseline'] or '-'} | - | {r.get('target') or '-'} | - | "
                         f"{r['notes']} |")
            continue
        met = {True: "yes", False: "**no**", None: "-"}[r["met"]]
        lines.append(f"| `{key}` | {_fmt(r['value'], r['unit'])} | {_fmt(r['baseline_value'], r['baseline_unit'])} "
                     f"({r['baseline']}) | {_fmt(r['ratio'])} ({r['ratio_meaning']}) | {r['target']} | {met} | "
                     f"{r['notes']} |")
    m = doc["machine"]
    lines += ["", f"Machine: {m['cpu_count']} CPUs ({m.get('processor', '')}), {m.get('memory_total_mb', '?')} MB, "
              f"{m['platform']}; Python {m['python']}, numpy {m['numpy']}, scipy {m.get('scipy', '?')}, h5py "
              f"{m.get('h5py', '?')} (HDF5 {m.get('hdf5', '?')}); 1-min load average at the end "
              f"{m.get('load_average_1min', '?')}. Run {doc['run']['started_utc']}, {doc['run']['duration_s']:.0f} s"
              f"{', --quick' if doc['run']['quick'] else ''}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench/run.py", description="Benchmarks: figures as ratios against a "
                                "baseline measured in the same run.")
    p.add_argument("--quick", action="store_true", help="small sizes: about a minute on 2 cores")
    p.add_argument("--json", metavar="OUT", default="bench-results.json",
                   help="where to write the results (default: bench-results.json)")
    p.add_argument("--markdown", metavar="FILE", help="also write the table as Markdown (for docs/performance.md)")
    p.add_argument("--from-json", metavar="IN", help="do not run anything: print (and --markdown) the results in IN")
    p.add_argument("--only", nargs="+", metavar="KEY", help=f"run only the entries reporting these keys: "
                   f"{', '.join(ALL_KEYS)}")
    args = p.parse_args(argv)
    only = set(args.only) if args.only else None
    if only and only - set(ALL_KEYS):
        print(f"bench/run.py: --only {sorted(only - set(ALL_KEYS))[0]}: unknown key (known: {', '.join(ALL_KEYS)})",
              file=sys.stderr)
        return 2
    if args.from_json:
        try:
            doc = json.loads(Path(args.from_json).read_text())
            results = {k: doc[k] for k in doc["run"]["keys"]}
        except (OSError, ValueError, KeyError) as exc:
            print(f"bench/run.py: --from-json {args.from_json}: not a benchmark result ({exc})", file=sys.stderr)
            return 2
        print(table(results))
        if args.markdown:
            Path(args.markdown).write_text(markdown(doc))
        return 0
    out = Path(args.json)
    if out.is_dir():
        print(f"bench/run.py: --json {out}: is a directory", file=sys.stderr)
        return 2
    started = _dt.datetime.now(_dt.timezone.utc)
    t0 = time.perf_counter()
    results = run_entries(args.quick, only)
    doc = {"machine": machine(), "run": {"quick": args.quick, "started_utc": started.isoformat(timespec="seconds"),
                                         "duration_s": round(time.perf_counter() - t0, 2),
                                         "command": " ".join(["python", "bench/run.py", *sys.argv[1:]]),
                                         "keys": list(results)}}
    doc.update(results)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2, default=float))
    tmp.replace(out)
    print(table(results))
    if args.markdown:
        Path(args.markdown).write_text(markdown(doc))
    m = doc["machine"]
    print(f"\n{m['cpu_count']} CPUs, {m['platform']}, Python {m['python']}, numpy {m['numpy']}; load "
          f"{m.get('load_average_1min', '?')}; {doc['run']['duration_s']:.1f} s{' (--quick)' if args.quick else ''}; "
          f"JSON: {out}")
    return 1 if any(r["status"] == "error" for r in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
