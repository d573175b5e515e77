"""``rig analyze FILE.h5 [--out DIR]``: summary.json and figures for a recorded session."""
from __future__ import annotations

import sys
from pathlib import Path

NAME = "analyze"
HELP = "Analyse a recorded session: PSDs, model comparison, full-scale comfort, figures."


def add_arguments(p) -> None:
    p.add_argument("file", help="session file (.h5)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: <file>-analysis)")
    p.add_argument("--nperseg", type=int, default=8192, help="Welch segment length in samples (default 8192)")
    p.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=(3.0, 20.0),
                   help="model-comparison band in Hz (default 3 20)")


def run(args) -> int:
    from analysis.spectra import WelchParams
    from rig.analyze_session import analyze
    from rig.cli import UsageError
    from rig.session_file import SessionFileError

    if args.nperseg < 16:
        raise UsageError(f"--nperseg {args.nperseg}: must be at least 16")
    lo, hi = args.band
    if not 0 <= lo < hi:
        raise UsageError(f"--band {lo:g} {hi:g}: need 0 <= LO < HI")
    out = Path(args.out) if args.out else Path(Path(args.file).with_suffix("").as_posix() + "-analysis")
    try:
        summary = analyze(args.file, out, WelchParams(nperseg=args.nperseg), (lo, hi))
    except SessionFileError as exc:
        raise UsageError(str(exc)) from None
    if summary["cut_short"]:
        print(f"warning: {args.file} was cut short (status {summary['status']!r}): analysed "
              f"{summary['duration_s']:.1f} s that were recorded", file=sys.stderr)
    for name, ch in summary["channels"].items():
        peaks = ", ".join(f"{p:.2f}" for p in ch["peak_frequencies_hz"])
        print(f"{name:24s} rms {ch['rms']:.4g} {ch['unit']:6s} peaks {peaks} Hz")
    for name, cmp in summary["model_comparison"].items():
        print(f"{name:24s} model comparison {cmp['band_hz'][0]:g}-{cmp['band_hz'][1]:g} Hz: "
              f"mean |error| {cmp['mean_abs_db_error']:.2f} dB")
    c = summary.get("comfort_full_scale")
    if c:
        nmv = f"{c['N_MVz']:.3f}" if c.get("N_MVz") is not None else "n/a"
        print(f"full-scale comfort ({c['channel']}): a_w = {c['a_w']:.4f} m/s^2, N_MVz = {nmv}")
    print(f"summary: {out / 'summary.json'}")
    return 0
