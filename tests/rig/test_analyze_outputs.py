"""`rig analyze` on the default session: exports against scipy, UFF read-back, PDF, FRFs, comfort."""
from __future__ import annotations

import json
import re
import shutil
import subprocess

import h5py
import numpy as np
import pytest
import scipy.signal

from analysis.comfort import n_mv_vertical, weighted_rms_from_psd
from analysis.spectra import WelchParams, h1_frf
from rig.exports import read_psd_csv, read_uff


def _run_rig(*args):
    """``python -m rig ARGS`` in a subprocess with the project on PYTHONPATH (for module-scoped fixtures)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "rig", *map(str, args)], env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def analysed(default_session_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("analysed") / "out"
    proc = _run_rig("analyze", default_session_file, "--out", out, "--nperseg", "4096")
    assert proc.returncode == 0, proc.stderr
    return out, json.loads((out / "summary.json").read_text()), proc


def _engineering(path):
    with h5py.File(path, "r") as f:
        ai = f["ai"]
        names = [str(n) for n in ai.attrs["names"]]
        x = np.asarray(ai[:], dtype=float) / np.asarray(ai.attrs["sensitivity_v_per_unit"], dtype=float)
        units = [str(u) for u in ai.attrs["units"]]
        return names, units, x, float(f.attrs["sample_rate_hz"]), float(f.attrs["scale_factor"])


def test_psd_csv_equals_scipy_welch_with_the_recorded_parameters(analysed, default_session_file):
    out, summary, _ = analysed
    w = summary["welch"]
    assert (w["nperseg"], w["noverlap"], w["window"], w["detrend"], w["scaling"]) == (4096, 2048, "hann",
                                                                                       "constant", "density")
    names, units, x, fs, _ = _engineering(default_session_file)
    f_ref, P_ref = scipy.signal.welch(x, fs=fs, axis=0, nperseg=w["nperseg"], noverlap=w["noverlap"],
                                      window=w["window"], detrend=w["detrend"], scaling=w["scaling"])
    f, psd, psd_units = read_psd_csv(out / "psd.csv")
    np.testing.assert_allclose(f, f_ref, rtol=1e-9)
    assert list(psd) == names  # one column per channel, in file order
    for k, name in enumerate(names):
        rel = np.abs(psd[name] - P_ref[:, k]) / np.abs(P_ref[:, k])
        assert rel.max() < 1e-6, name
        assert psd_units[name] == f"({units[k]})^2/Hz"
    header = (out / "psd.csv").read_text().splitlines()[0]
    assert header.startswith("frequency_hz,carbody_centre_z [(m/s^2)^2/Hz]")


def test_uff_files_read_back_with_pyuff_to_the_same_values(analysed):
    out, summary, _ = analysed
    f, psd, _ = read_psd_csv(out / "psd.csv")
    sets = read_uff(out / "psd.uff")
    assert [s["func_type"] for s in sets] == [9] * len(psd)
    for s, (name, p) in zip(sets, psd.items()):
        assert s["id1"].strip() == f"PSD {name}"
        np.testing.assert_allclose(s["x"], f, rtol=1e-5, atol=1e-9)  # UFF stores the abscissa step as E13.5
        np.testing.assert_allclose(s["data"], p, rtol=1e-9)  # the CSV has 10 digits, the UFF 12
    frf_sets = read_uff(out / "frf.uff")
    pairs = list(summary["frf"])
    assert len(frf_sets) == 2 * len(pairs) == 2 * 3 * 2
    names, _, x, fs, _ = _engineering(analysed_file := summary["file"])
    p = WelchParams(4096)
    for k, key in enumerate(pairs):
        frf, coh = frf_sets[2 * k], frf_sets[2 * k + 1]
        assert (frf["func_type"], coh["func_type"]) == (4, 6)
        resp, drive = summary["frf"][key]["response"], summary["frf"][key]["drive"]
        assert frf["rsp_node"] == names.index(resp) + 1 and frf["ref_node"] == names.index(drive) + 1
        # independent reference: scipy-based single-input H1 on the whole record
        _, H_ref, coh_ref = h1_frf(x[:, names.index(drive)], x[:, names.index(resp)], fs, p)
        np.testing.assert_allclose(frf["data"], H_ref, rtol=1e-8, atol=1e-12 * np.abs(H_ref).max())
        np.testing.assert_allclose(coh["data"], coh_ref, rtol=1e-8, atol=1e-10)
    assert analysed_file


def test_pdf_report_has_a_summary_page_and_a_page_per_figure_and_renders(analysed, tmp_path):
    out, summary, _ = analysed
    pdf = out / "report.pdf"
    raw = pdf.read_bytes()
    assert raw.startswith(b"%PDF") and raw.rstrip().endswith(b"%%EOF")
    pages = len(re.findall(rb"/Type\s*/Page[^s]", raw))
    pngs = sorted(out.glob("*.png"))
    assert pages - 1 == len(pngs) == len(summary["figures"]) == 3 + 1 + 3  # summary, PSDs, drives, FRFs
    assert b"FRA class 6, 300 km/h full scale, seed 1" in raw  # the session metadata as document title
    if shutil.which("pdftoppm"):
        subprocess.run(["pdftoppm", "-r", "30", "-png", str(pdf), str(tmp_path / "pg")], check=True, timeout=60)
        rendered = sorted(tmp_path.glob("pg*.png"))
        assert len(rendered) == pages
        assert all(p.stat().st_size > 2000 for p in rendered)
    if shutil.which("pdftotext"):
        text = subprocess.run(["pdftotext", "-f", "2", "-l", "2", str(pdf), "-"], capture_output=True, text=True,
                              check=True, timeout=60).stdout
        assert "FRA class 6" in text and "PSD of carbody_centre_z" in text  # each page titled with the metadata


def test_summary_keeps_the_contract_and_comfort_matches_the_whole_series(analysed, default_session_file):
    out, summary, proc = analysed
    names, units, x, fs, scale = _engineering(default_session_file)
    for k, name in enumerate(names):
        ch = summary["channels"][name]
        assert ch["unit"] == units[k]
        assert ch["rms"] == pytest.approx(np.sqrt(np.mean(x[:, k] ** 2)), rel=1e-10)
        assert isinstance(ch["peak_frequencies_hz"], list)
    cmp = summary["model_comparison"]["carbody_centre_z"]
    # the default rig is unit 7 (not the model): a realistic difference, located by the discrepancy list
    assert cmp["mean_abs_db_error"] < 8.0 and cmp["band_hz"] == [3.0, 20.0] and cmp["discrepancies"]
    assert summary["bogie_base_anti_peaks_hz"][0] == pytest.approx(1 / (2 * summary["bogie_delay_s"]))
    c = summary["comfort_full_scale"]
    assert c["channel"] == "carbody_centre_z"
    k = names.index("carbody_centre_z")
    f_ref, P_ref = scipy.signal.welch(x[:, k] * scale, fs=fs, nperseg=4096)
    assert c["a_w"] == pytest.approx(weighted_rms_from_psd(f_ref, P_ref), rel=1e-9)
    ref = n_mv_vertical(x[:, k] * scale, fs)  # whole-series, FFT weighting
    assert c["n_intervals_5s"] == ref["n_intervals"] == 12
    assert c["N_MVz"] == pytest.approx(ref["N_MVz"], rel=0.01)
    assert "IIR" in c["weighting_filter"]
    assert "model comparison 3-20 Hz" in proc.stdout and "N_MVz" in proc.stdout


def test_chunk_size_does_not_change_the_result(default_session_file):
    from rig.analyze_session import AnalysisOptions, compute
    from rig.session_file import open_session

    with open_session(default_session_file) as sf:
        a = compute(sf, AnalysisOptions(chunk_samples=1 << 17))
        b = compute(sf, AnalysisOptions(chunk_samples=2000))
    for name in a.psd:
        np.testing.assert_allclose(b.psd[name], a.psd[name], rtol=1e-10)
    assert b.summary["comfort_full_scale"]["N_MVz"] == pytest.approx(a.summary["comfort_full_scale"]["N_MVz"],
                                                                     rel=1e-12)


def test_channel_selection_keeps_the_drives(default_session_file, tmp_path):
    from rig.analyze_session import AnalysisOptions, analyze_files

    summary = analyze_files([default_session_file], tmp_path / "sel", AnalysisOptions(channels=("bogie_front_z",)),
                            figures=False, exports=True, report=False)
    assert list(summary["channels"]) == ["bogie_front_z", "drive_front_loopback", "drive_rear_loopback"]
    _, psd, _ = read_psd_csv(tmp_path / "sel" / "psd.csv")
    assert list(psd) == list(summary["channels"])
    assert list(summary["model_comparison"]) == ["bogie_front_z"]
    assert summary["comfort_full_scale"] is None  # the carbody channel was not selected
    assert sorted(summary["frf"]) == ["bogie_front_z/drive_front_loopback", "bogie_front_z/drive_rear_loopback"]
    assert not list((tmp_path / "sel").glob("*.png"))


def test_without_pyuff_the_uff_exports_are_skipped_and_the_summary_page_says_so(default_session_file, tmp_path,
                                                                               monkeypatch):
    """The exports are written while the forked child draws report.pdf: the warning that pyuff
    is missing must still reach the summary page (decided before the pages)."""
    import sys

    from pypdf import PdfReader

    from rig.analyze_session import analyze

    monkeypatch.setitem(sys.modules, "pyuff", None)  # `import pyuff` raises ImportError, as when not installed
    out = tmp_path / "out"
    summary = analyze(default_session_file, out, probe=False)
    warning = "pyuff is not installed: the UFF 58 exports were skipped"
    assert warning in summary["warnings"]
    assert [p.rsplit("/", 1)[-1] for p in summary["exports"]] == ["psd.csv"]
    assert not list(out.glob("*.uff")) and (out / "psd.csv").is_file()
    first_page = " ".join(PdfReader(str(out / "report.pdf")).pages[0].extract_text().split())
    assert "pyuff is not installed" in first_page, first_page[:2000]
