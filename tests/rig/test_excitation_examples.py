"""Every example session of examples/excitation-*.toml runs end to end on the simulated rig
(`rig run FILE --duration S`) and its file is analysed by `rig analyze` (real processes; the
random session first, which the replay plays back, then the other three side by side)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
KINDS = {"random": "random", "sweep": "sweep", "track-file": "track_file", "replay": "replay"}


def test_each_kind_runs_and_is_analysed(tmp_path, rig_cli):
    from tests.prestart import Job, Prestarted

    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    assert {p.stem.removeprefix("excitation-") for p in (ROOT / "examples").glob("excitation-*.toml")} == set(KINDS)
    outs = {stem: tmp_path / "rig-output" / f"{'random' if kind == 'random' else stem}.h5"
            for stem, kind in KINDS.items()}
    argv = {stem: ("run", tmp_path / "examples" / f"excitation-{stem}.toml", "--duration",
                   "12" if kind == "random" else "6", "--out", outs[stem], "--no-plot") for stem, kind in KINDS.items()}
    done = {"random": rig_cli(*argv["random"], cwd=tmp_path)}  # first: replay plays its recording back
    with Prestarted({stem: Job(argv[stem], cwd=tmp_path) for stem in KINDS if stem != "random"}) as started:
        done.update({stem: started[stem] for stem in KINDS if stem != "random"})  # the others side by side
    files = []
    for stem, kind in KINDS.items():
        out, proc = outs[stem], done[stem]
        assert proc.returncode == 0, (stem, proc.stdout + proc.stderr)
        with h5py.File(out, "r") as h5:
            assert h5.attrs["status"] == "completed" and h5.attrs["excitation_kind"] == kind
            assert json.loads(h5.attrs["excitation_json"])["kind"] == kind
            ao, z0 = h5["ao"][()], h5["excitation"][()]
            assert np.abs(ao).max() > 0 and ao[0].tolist() == [0.0, 0.0] and ao[-1].tolist() == [0.0, 0.0]
        files.append(out)
    with h5py.File(files[0], "r") as src, h5py.File(files[-1], "r") as rep:  # replay: the recorded z0 from 5 s
        np.testing.assert_array_equal(rep["excitation"][()], src["excitation"][10000:10000 + rep["excitation"].shape[0]])
    proc = rig_cli("analyze", *files, "--out", tmp_path / "analysis", "--no-figures", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for f in files:
        summary = json.loads((tmp_path / "analysis" / f.stem / "summary.json").read_text())
        assert summary["status"] == "completed" and summary["model_comparison"], f
