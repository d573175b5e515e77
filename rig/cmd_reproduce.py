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


def figures_beside(result: dict, out, also_here=None) -> None:
    """Write the figures of ``result`` into ``out``, shared between this process and a forked
    child (:func:`rig.forked.in_two_processes`): the child takes them from the first one on,
    this process (after ``also_here()``, e.g. writing the JSON) from the last one back
    (:class:`rig.forked.Claims`), so the two meet wherever the work evens out. Without fork,
    one after the other here. matplotlib is imported before the fork: the child inherits it."""
    from analysis.reproduce_figures import FIGURES
    from rig.forked import Claims, in_two_processes

    also_here = also_here or (lambda: None)
    claims = Claims.if_possible(len(FIGURES))
    if claims is None:
        also_here()
        for fn, name in FIGURES:
            fn(result, out / name)
        return

    def draw(take) -> None:
        while (k := take()) is not None:
            fn, name = FIGURES[k]
            fn(result, out / name)

    in_two_processes(lambda: (also_here(), draw(claims.take_back)), lambda: draw(claims.take_front),
                     f"figures in {out}")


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

    from analysis.reproduce import first_stage, second_sections, second_stage
    from rig.forked_call import ForkedCall

    out = prepare_out_dir(args.out, getattr(args, "overwrite", False))
    t0 = time.perf_counter()

    from rig.progress import is_quiet

    def progress(msg: str) -> None:  # one line per stage on stderr (a log reads as well as a terminal)
        if not is_quiet():
            sys.stderr.write(f"[{time.perf_counter() - t0:6.1f} s] {msg}\n")
            sys.stderr.flush()

    progress(f"reproduce ({'quick' if args.quick else 'full'}) -> {out}")
    # the sections that need nothing of the first stage, in a forked child meanwhile
    with ForkedCall(lambda: second_sections(args.quick, seed=args.seed, progress=progress),
                    "the study's second stage") as second:
        first = first_stage(quick=args.quick, seed=args.seed, progress=progress)
        if not args.no_figures:
            from analysis.reproduce_figures import FIGURES  # matplotlib, while the child still computes
        result = second_stage(first, second.result())

    def write_result() -> None:
        write_json(out / "reproduction.json", result)
        progress(f"wrote {out / 'reproduction.json'}")

    if args.no_figures:
        write_result()
    else:
        figures_beside(result, out, write_result)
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
    from rig.cli import exit_without_teardown

    exit_without_teardown()  # every file is written and closed, the figure child reaped
    return 0
