"""``rig identify FILE.h5 [FILE.h5 ...]``: fit the scale model's parameters to recorded sessions.

Reads the measured FRFs (drive loopbacks x ``newton_per_volt`` = the shaker forces, to every
accelerometer on a model output; :mod:`rig.identify_data`), fits the parameters jointly over
all files for each rod attachment (:mod:`analysis.identify`), and writes into ``--out DIR``
(default ``<first file>-identify``), all or nothing:

- ``identify.json``: ``estimates`` (``value``, ``stderr``, ``ci95``, ``determined`` per parameter;
  ``value`` null where the data cannot tell), ``correlation``, ``fit_error_db``
  (``before``/``after``), ``fit``, ``full_scale`` (the consequence at full scale) and ``model_file``;
- ``model.toml``: the updated model for ``--model FILE`` (:mod:`rig.model_file`); a linear model:
  with the bush identified its rod is the equivalent linear stiffness at the session's measured
  rod deflection (``traction_rod_k_eq_n_per_m``), the small-amplitude value in a comment;
- ``frf_<session>_<channel>.png``: measured FRFs with the model before and after.

Exit status 2 with one line for bad input: a file that is too short, incoherent, saturated or
lacks the needed channels, an unknown parameter, a bad band.
"""
from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

NAME = "identify"
HELP = "Identify the scale model's parameters from recorded sessions (model updating)."
DEFAULT_BAND_HZ = (2.0, 25.0)
DEFAULT_SEGMENT_S = 16.384


def add_arguments(p) -> None:
    from analysis.identify.parameters import DEFAULT_PARAMS

    p.add_argument("files", nargs="+", metavar="FILE.h5", help="session file(s), fitted jointly (with and without "
                                                              "the rod, say)")
    p.add_argument("--params", default=",".join(DEFAULT_PARAMS),
                   help="parameters to fit, comma-separated: short names (k_t, primary_kz, primary_cz, primary_kx, "
                        "secondary_kz, "
                        "secondary_cz, bending, damping, carbody_mass, bogie_mass, shaker) or full names "
                        f"(default {','.join(DEFAULT_PARAMS)})")
    p.add_argument("--fix", default="", metavar="NAME=VALUE,...",
                   help="parameters held at known values (e.g. shaker_suspension_k_n_per_m=200)")
    p.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=DEFAULT_BAND_HZ,
                   help=f"fitted band in Hz (default {DEFAULT_BAND_HZ[0]:g} {DEFAULT_BAND_HZ[1]:g})")
    p.add_argument("--bending-modes", type=int, metavar="N", default=15,
                   help="carbody bending modes of the fitted model (default 15, as the rig's carbody shows; "
                        "the model before updating is the one recorded in the files)")
    p.add_argument("--segment-s", type=float, default=DEFAULT_SEGMENT_S, metavar="S",
                   help=f"Welch segment length (default {DEFAULT_SEGMENT_S:g} s: 0.061 Hz, finer than the second "
                        "bending mode's half-power width)")
    p.add_argument("--bootstrap", type=int, default=30, metavar="N",
                   help="bootstrap replicates over Welch segments (default 30; 0: Jacobian only)")
    p.add_argument("--attachment", choices=["both", "above", "below"], default="both",
                   help="rod attachment alternatives to fit (default both, compared)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument("--speed-kmh", type=float, default=300.0, help="full-scale speed of the a_w consequence (default 300)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: <first file>-identify)")


class Progress:
    """A rich progress bar on a terminal, else one line per stage on stderr."""

    def __init__(self):
        self.tty = sys.stderr.isatty()
        self.t0 = time.monotonic()
        self.last = None
        self.bar = None
        if self.tty:
            from rich.progress import Progress as RichProgress

            self.bar = RichProgress(transient=True)
            self.bar.start()
            self.task = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self.bar is not None:
            if stage != self.last:
                if self.task is not None:
                    self.bar.remove_task(self.task)
                self.task = self.bar.add_task(stage, total=max(total, 1))
            self.bar.update(self.task, completed=done)
        elif stage != self.last:
            print(f"identify: {stage} ... ({time.monotonic() - self.t0:.1f} s)", file=sys.stderr, flush=True)
        self.last = stage

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _parse_fix(text: str) -> dict:
    from analysis.identify.parameters import ALL_NAMES
    from rig.cli import UsageError

    out = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq or name not in ALL_NAMES:
            raise UsageError(f"--fix {item!r}: expected NAME=VALUE with NAME one of {', '.join(ALL_NAMES)}")
        try:
            v = float(value)
        except ValueError:
            raise UsageError(f"--fix {item!r}: {value!r} is not a number") from None
        if not v > 0 or v == float("inf"):
            raise UsageError(f"--fix {item!r}: the value must be a finite number > 0")
        out[name] = v
    return out


def _check_args(args):
    import math

    from analysis.identify.parameters import expand
    from rig.cli import UsageError

    try:
        names = expand(args.params)
    except ValueError as exc:
        raise UsageError(f"--params: {exc}") from None
    fixed = _parse_fix(args.fix)
    names = tuple(n for n in names if n not in fixed)
    if not names:
        raise UsageError("--params: every parameter is fixed by --fix; nothing to fit")
    lo, hi = args.band
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise UsageError(f"--band {lo:g} {hi:g}: need 0 < LO < HI")
    if args.bending_modes is not None and not 2 <= args.bending_modes <= 20:
        raise UsageError(f"--bending-modes {args.bending_modes}: must be 2..20")
    if not 1.0 <= args.segment_s <= 60.0:
        raise UsageError(f"--segment-s {args.segment_s:g}: must be 1..60 s")
    if not 0 <= args.bootstrap <= 1000:
        raise UsageError(f"--bootstrap {args.bootstrap}: must be 0..1000")
    if not args.speed_kmh > 0:
        raise UsageError(f"--speed-kmh {args.speed_kmh:g}: must be > 0")
    out = Path(args.out) if args.out else Path(Path(args.files[0]).with_suffix("").as_posix() + "-identify")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    return names, fixed, out


def run(args) -> int:
    names, fixed, out = _check_args(args)
    from dataclasses import replace

    from rig.cli import UsageError
    from rig.identify_data import IdentifyDataError, load

    progress = Progress()
    try:
        datasets = []
        for i, path in enumerate(args.files):
            try:
                d = load(path, tuple(args.band), args.segment_s)
            except IdentifyDataError as exc:
                raise UsageError(str(exc)) from None
            d.recorded_options = d.model_options
            if args.bending_modes is not None:
                d.model_options = replace(d.model_options, n_bending_modes=args.bending_modes)
            if any(x.name == d.name for x in datasets):
                d.name = f"{d.name}-{i + 1}"
            datasets.append(d)
        base = datasets[0].model_options
        for d in datasets[1:]:
            if replace(d.model_options, traction_rod=True) != replace(base, traction_rod=True):
                raise UsageError(f"{args.files[datasets.index(d)]}: recorded with other model options than "
                                 f"{args.files[0]} (only the rod may differ in a joint fit)")
        result = _identify(args, datasets, names, fixed, out, progress)
    finally:
        progress.close()
    est = result["estimates"]
    for name, e in est.items():
        if name == "traction_rod_k_eq_n_per_m" and e["determined"]:
            print(f"{name:30s} {e['value']:.5g} +- {e['stderr']:.2g}  (derived: at the session's rod deflection)")
            continue
        if name == "rod_attachment":
            text = e["value"] if e["determined"] else f"undetermined ({e.get('reason', '')})"
        elif e["determined"]:
            text = f"{e['value']:.5g} +- {e['stderr']:.2g}  (95 %: {e['ci95'][0]:.5g} .. {e['ci95'][1]:.5g})"
        else:
            text = f"undetermined ({e.get('reason', '')})"
        print(f"{name:30s} {text}")
    fe = result["fit_error_db"]

    def db(v):
        return "n/a (no coherent bins)" if v is None else f"{v:.2f} dB"

    print(f"fit error {fe['band_hz'][0]:g}-{fe['band_hz'][1]:g} Hz: before {db(fe['before'])}, after {db(fe['after'])}")
    if est.get("traction_rod_k_n_per_m", {}).get("meaning", "").startswith("equivalent"):
        print("note: traction_rod_k_n_per_m is the equivalent linear stiffness at the session's amplitude "
              "(no rod deflections to fit the bush apart)")
    fs = result["full_scale"]
    print(f"full scale, {fs['speed_kmh']:g} km/h: a_w {fs['a_w_nominal_m_s2']:.4f} -> {fs['a_w_identified_m_s2']:.4f} m/s^2")
    print(f"identify: {out / 'identify.json'}")
    print(f"model file: {out / 'model.toml'}")
    return 0


def _identify(args, datasets, names, fixed, out: Path, progress) -> dict:
    from analysis.identify import parameters as P
    from analysis.identify.estimate import identify
    from analysis.identify.fullscale import consequence
    from rig.cli import UsageError
    from rig.identify_figures import overlay
    from rig.model_file import model_file_text

    attachments = P.ATTACHMENTS if args.attachment == "both" else (args.attachment,)
    if not any(d.traction_rod for d in datasets):
        attachments = attachments[:1]  # without the rod the attachment cannot matter
    res = identify(datasets, names, attachments, fixed, args.bootstrap, args.seed, progress)
    body = res["json"]
    progress("full-scale consequence", 0, 1)
    est = body["estimates"]
    identified = {n: e["value"] for n, e in est.items() if e.get("determined") and n in P.NAMES + P.ROD_NAMES}
    if "traction_rod_k_eq_n_per_m" in est and "rod_bush_hardening" in fixed:
        identified["rod_bush_hardening"] = fixed["rod_bush_hardening"]
    if body["estimates"]["rod_attachment"]["determined"]:
        identified["rod_attachment"] = body["estimates"]["rod_attachment"]["value"]
    body["full_scale"] = consequence(identified, res["nominal"], datasets[0].model_options.length_scale,
                                     args.speed_kmh)
    notes = {n: "not fitted: nominal value" for n in P.NAMES if n not in names and n not in fixed}
    notes.update({n: "held fixed (--fix)" for n in fixed})
    notes.update({n: "not determined by the data: nominal value kept" for n, e in body["estimates"].items()
                  if n != "rod_attachment" and not e["determined"]})
    if not body["estimates"]["rod_attachment"]["determined"]:
        notes["rod_attachment"] = "not determined by the data (the alternatives fit equally well)"
    values = {k: v for k, v in res["values"].items() if k in P.ALL_NAMES or k == "rod_attachment"}
    k_eq = est.get("traction_rod_k_eq_n_per_m", {})
    if k_eq.get("determined"):  # the linear model file: the rod as it behaves at the session's amplitude
        values["traction_rod_k_n_per_m"] = k_eq["value"]
        notes["traction_rod_k_n_per_m"] = (f"equivalent linear stiffness at the identification session's rod deflection; "
                                           f"small-amplitude {est['traction_rod_k_n_per_m']['value']:.5g} N/m with "
                                           f"rod_bush_hardening {identified.get('rod_bush_hardening', 0.0):.4g} "
                                           "(identify.json)")
    text = model_file_text(datasets[0].model_options, values, [str(Path(f).resolve()) for f in args.files], notes)
    body["model_file"] = "model.toml"
    body["files"] = [str(f) for f in args.files]
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".identify-", dir=out.parent))
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    try:
        progress("figures", 0, 1)
        body["figures"] = overlay(res["fit"].problem, res["nominal"], res["values"], stage)
        (stage / "model.toml").write_text(text)
        (stage / "identify.json").write_text(json.dumps(body, indent=1, default=_json_default))
        out.mkdir(parents=True, exist_ok=True)
        for item in sorted(stage.iterdir(), key=lambda p: p.name == "identify.json"):  # identify.json last
            item.replace(out / item.name)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return body


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)
