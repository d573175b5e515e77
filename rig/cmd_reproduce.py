"""``rig reproduce [--out DIR] [--quick]``: the paper's traction-rod study.

Writes ``DIR/reproduction.json`` (see :mod:`analysis.reproduce`) and the figures in the
paper's layout (Fig 7, 9, 10, 11) as PNG; progress lines go to stderr; the last line (stdout)
points to the doc section that explains the difference from the paper.
"""
from __future__ import annotations

NAME = "reproduce"
HELP = "Reproduce the paper's traction-rod study; writes reproduction.json and figures."
DEFAULT_OUT = "rig-output/reproduce"


def add_arguments(parser) -> None:
    parser.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default ./{DEFAULT_OUT})")
    parser.add_argument("--overwrite", action="store_true", help="replace earlier results in --out")
    parser.add_argument("--quick", action="store_true", help="coarse grid, short validation runs, 3 sensitivity rows (indicative numbers)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the optimiser and the synthesised track")
    parser.add_argument("--no-figures", action="store_true", help="write reproduction.json only")


def prepare_out_dir(out: str, overwrite: bool = False):
    """Create ``out`` (a directory) or raise UsageError naming it; a folder holding earlier
    results is refused unless ``overwrite`` (rig.outpath)."""
    from pathlib import Path

    from rig.cli import UsageError
    from rig.outpath import refuse_existing_results

    path = Path(out)
    if path.exists() and not path.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    refuse_existing_results(path, overwrite)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot create directory ({exc.strerror})") from None
    return path


def write_json(path, data) -> None:
    """Write JSON atomically (temporary file, then rename): never a half-written file."""
    import json
    import os

    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=1, allow_nan=False)
    os.replace(tmp, path)


def run(args) -> int:
    import sys
    import time

    from analysis.reproduce import run_study

    out = prepare_out_dir(args.out, getattr(args, "overwrite", False))
    t0 = time.perf_counter()

    from rig.progress import is_quiet

    def progress(msg: str) -> None:  # one line per stage on stderr (a log reads as well as a terminal)
        if not is_quiet():
            sys.stderr.write(f"[{time.perf_counter() - t0:6.1f} s] {msg}\n")
            sys.stderr.flush()

    progress(f"reproduce ({'quick' if args.quick else 'full'}) -> {out}")
    result = run_study(quick=args.quick, seed=args.seed, progress=progress)
    write_json(out / "reproduction.json", result)
    progress(f"wrote {out / 'reproduction.json'}")
    if not args.no_figures:
        from analysis.reproduce_figures import FIGURES, write_figures
        from rig.forked import in_two_processes

        # two figures here, three in a forked child (about equal halves of the drawing)
        in_two_processes(lambda: write_figures(result, out, slice(0, 2)),
                         lambda: write_figures(result, out, slice(2, None)), f"figures in {out}")
        for p in (out / name for _fn, name in FIGURES):
            progress(f"wrote {p}")
    h, paper = result["at_300kmh"], result["paper"]
    progress(f"300 km/h, floor centre: a_w {h['a_w_baseline']:.4f} -> {h['a_w_optimal']:.4f} m/s^2 "
             f"(k_t {h['kt_baseline']:.3g} -> {h['kt_optimal']:.3g}), improvement {h['improvement_pct']:.1f} % "
             f"[paper: {paper['a_w_baseline']} -> {paper['a_w_optimal']}, {paper['kt_optimal']:.3g} N/m, "
             f"{paper['improvement_pct']:.0f} %]")
    s = result["sensitivity"]
    progress(f"largest improvement over {len(s['single']) + len(s['combinations'])} variants: "
             f"{s['largest_improvement']['improvement_pct']:.1f} % ({s['largest_improvement']['name']})")
    print(f"Why this differs from the paper: see {result['doc_pointer']}")
    return 0
