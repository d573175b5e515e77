"""Identification campaign: sessions on the independent simulated rig, one per rig unit (hidden
true parameters drawn by the unit's seed), identified by the real ``rig identify`` and scored
against ``rig sim truth --rig RIG``.

    python bench/identify_campaign.py [--units 1,2,3,...] [--no-rod-s S] [--no-probes] [--out DIR]

Per unit: the simulated rig for identification (examples/sim-rig-identify.toml: the default
simulated rig, its own shakers, sensor masses, compliant base, nonlinear rod bush, plus a
displacement probe across each rod; ``--no-probes``: examples/sim-rig.toml, without them) with
``unit = N``; a 120 s session (examples/identify.toml) with the rod, identified with the default
parameters (the shaker mass and the primary longitudinal stiffness fitted as nuisance
parameters, the bush hardening with the probes, the shakers' suspension held at their
flexure's data-sheet value, ``--fix``); and a session of ``--no-rod-s`` seconds without the rod
(and without the probes, which need the rod),
identified for ``k_t,bending`` (the rod stiffness must come out undetermined). Scored: rod within 10 %,
bending frequencies within 1 %, their damping within 25 %, primary within 5 %, fit error
3-20 Hz after <= 1 dB where it was above before. Prints one line per unit and the pass
counts; writes ``DIR/campaign.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOLERANCES = {"traction_rod_k_n_per_m": 0.10, "primary_kz_n_per_m": 0.05, "bending_1_hz": 0.01, "bending_2_hz": 0.01,
              "bending_1_damping": 0.25, "bending_2_damping": 0.25}
#: scored as figures, not against a tolerance: the bush's hardening scale and the equivalent stiffness
#: (against the truth's small-amplitude rod stiffness: how far a linear fit would be off)
REPORTED = ("rod_bush_hardening", "traction_rod_k_eq_n_per_m")
#: the shakers' flexure stiffness of the simulated rig ([backend.sim.hardware] flexure_stiffness_n_per_m
#: default), held as the data-sheet value of the model's shaker suspension
FLEXURE_FIX = "shaker_suspension_k_n_per_m=50"


def rig(*args, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), HOME=str(cwd), XDG_CONFIG_HOME=str(cwd / "xdg"),
               XDG_DATA_HOME=str(cwd / "xdg"))
    return subprocess.run([sys.executable, "-m", "rig", *map(str, args)], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=1800)


def rig_toml(folder: Path, unit: int, rod: bool, probes: bool = False) -> Path:
    """examples/sim-rig.toml (``probes``: sim-rig-identify.toml) as unit ``unit``, with or without the rod."""
    source = "sim-rig-identify.toml" if probes else "sim-rig.toml"
    text = (ROOT / "examples" / source).read_text()
    text, n = re.subn(r"(?m)^unit = (\d+|\"nominal\")", f"unit = {unit}", text)
    if n != 1:
        raise SystemExit(f"examples/{source}: no 'unit = ...' line in [backend.sim]")
    if not rod:
        text = text.replace("traction_rod = true", "traction_rod = false")
    path = folder / ("rig.toml" if rod else "rig-norod.toml")
    path.write_text(text)
    return path


def score_unit(unit: int, folder: Path, no_rod_s: float, fix: str, probes: bool = True) -> dict | str:
    """The scored row of one unit, or a line saying what failed."""
    folder.mkdir(parents=True, exist_ok=True)
    rig_path = rig_toml(folder, unit, True, probes)
    p = rig("sim", "truth", "--rig", rig_path, cwd=folder)
    if p.returncode != 0:
        return f"rig sim truth failed: {p.stderr.strip()[-200:]}"
    truth = json.loads(p.stdout)["parameters"]
    h5 = folder / "s.h5"
    h5.unlink(missing_ok=True)
    p = rig("run", ROOT / "examples" / "identify.toml", "--rig", rig_path, "--out", h5, "--no-plot", cwd=folder)
    if p.returncode != 0:
        return f"session failed: {p.stderr.strip()[-200:]}"
    p = rig("identify", h5, *(("--fix", fix) if fix else ()), "--bootstrap", "0", "--out", folder / "id", cwd=folder)
    if p.returncode != 0:
        return f"identify failed: {p.stderr.strip()[-200:]}"
    body = json.loads((folder / "id" / "identify.json").read_text())
    row = {"unit": unit, "truth": truth, "errors": {}, "pass": {}}
    for name, tol in TOLERANCES.items():
        e = body["estimates"][name]
        err = (e["value"] / truth[name] - 1) if e["determined"] else None
        row["errors"][name] = err
        row["pass"][name] = err is not None and abs(err) < tol
    row["nuisance"] = {k: body["estimates"][k]["value"] for k in body["estimates"] if k.startswith("shaker_")}
    row["reported"] = {k: body["estimates"][k]["value"] for k in REPORTED if k in body["estimates"]}
    k_eq = row["reported"].get("traction_rod_k_eq_n_per_m")
    row["k_eq_vs_k_t"] = None if k_eq is None else k_eq / truth["traction_rod_k_n_per_m"] - 1
    row["rod_meaning"] = body["estimates"]["traction_rod_k_n_per_m"].get("meaning")
    fe = body["fit_error_db"]
    row["fit_error_db"] = [fe["before"], fe["after"]]
    row["pass"]["fit_error"] = fe["after"] <= 1.0 or fe["before"] <= 1.0
    if no_rod_s > 0:
        h5n = folder / "norod.h5"
        h5n.unlink(missing_ok=True)
        p = rig("run", ROOT / "examples" / "identify.toml", "--rig", rig_toml(folder, unit, False), "--out", h5n,
                "--duration", no_rod_s, "--no-plot", cwd=folder)
        if p.returncode != 0:
            return f"no-rod session failed: {p.stderr.strip()[-200:]}"
        seg = "16.384" if no_rod_s >= 107 else "2.048"
        p = rig("identify", h5n, "--params", "k_t,bending", "--segment-s", seg, "--bootstrap", "0",
                "--out", folder / "id-norod", cwd=folder)
        if p.returncode != 0:
            return f"no-rod identify failed: {p.stderr.strip()[-200:]}"
        est = json.loads((folder / "id-norod" / "identify.json").read_text())["estimates"]
        rod = est["traction_rod_k_n_per_m"]
        row["pass"]["undetermined_without_rod"] = rod["determined"] is False and rod["value"] is None
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", default="1,2,3,4,5,6,7,8", help="comma-separated unit seeds (default 1..8)")
    ap.add_argument("--no-rod-s", type=float, default=40.0,
                    help="length of the session without the rod (s; 0: skip that check; default 40)")
    ap.add_argument("--fix", default=FLEXURE_FIX,
                    help=f"rig identify --fix (default {FLEXURE_FIX!r}: the shakers' flexure, their data-sheet "
                         "value; '' fits it)")
    ap.add_argument("--no-probes", action="store_true",
                    help="record without the rod-deflection probes (the rod is then the equivalent linear stiffness)")
    ap.add_argument("--out", default="rig-output/identify-campaign")
    args = ap.parse_args()
    out = Path(args.out).resolve()
    units = [int(u) for u in args.units.split(",") if u.strip()]
    rows = []
    for unit in units:
        row = score_unit(unit, out / f"unit{unit}", args.no_rod_s, args.fix, not args.no_probes)
        if isinstance(row, str):
            print(f"unit {unit}: {row}", flush=True)
            continue
        rows.append(row)
        errs = " ".join(f"{k.replace('_n_per_m', '').replace('_n_s_per_m', '')} {100 * v:+.2f}%"
                        if v is not None else f"{k} undetermined" for k, v in row["errors"].items())
        fe = row["fit_error_db"]
        extra = ""
        if "undetermined_without_rod" in row["pass"]:
            extra = "; rod without rod: " + ("undetermined" if row["pass"]["undetermined_without_rod"] else "A NUMBER")
        t = row["truth"]
        bush = row["reported"].get("rod_bush_hardening")
        if bush is not None:
            extra += (f"; bush {bush:.4f} (truth {t['rod_bush_hardening']:.4f}), k_eq vs k_t "
                      f"{100 * row['k_eq_vs_k_t']:+.1f}%")
        print(f"unit {unit} ({t['rod_attachment']}): {errs}; fit error {fe[0]:.2f} -> {fe[1]:.2f} dB{extra}",
              flush=True)
    keys = sorted({k for r in rows for k in r["pass"]}, key=lambda k: (k not in TOLERANCES, k))
    counts = {k: sum(bool(r["pass"].get(k)) for r in rows) for k in keys}
    summary = {"units": units, "fix": args.fix, "probes": not args.no_probes, "scored": len(rows), "passed": counts,
               "tolerances": TOLERANCES,
               "rows": rows}
    out.mkdir(parents=True, exist_ok=True)
    (out / "campaign.json").write_text(json.dumps(summary, indent=1))
    print("passed: " + ", ".join(f"{k} {v}/{len(rows)}" for k, v in counts.items()))
    return 0 if rows and len(rows) == len(units) and all(v == len(rows) for v in counts.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
