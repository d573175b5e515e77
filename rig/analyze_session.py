"""Offline analysis of session files: spectra, FRFs, model comparison, full-scale comfort.

One pass over the file in large blocks (:class:`rig.session_blocks.BlockReader`, converted in
cache-sized pieces) feeds a Welch cross-spectral accumulator (:mod:`analysis.streaming_spectra`, equal to
``scipy.signal.welch``/``csd`` for the recorded parameters), running moments and the
streamed W_b 5-s rms values (:mod:`analysis.streaming_comfort`); memory does not depend on
the file size. From the CSD matrix of the analysed channels come each channel's PSD, the
single-input H1 FRF and coherence from each drive loopback to each response, and the model
comparison from the *measured* drive: the loopbacks times ``newton_per_volt`` give the force
CSD, and ``ScaleModel.psd_from_forces`` the predicted response PSDs.

``analyze(path, out_dir)`` keeps the one-file contract (``out_dir/summary.json`` + figures);
:func:`analyze_files` adds the exports, the PDF report and the multi-file layout
(``DIR/<stem>/...`` per file + ``DIR/comparison.json``). Outputs are written to a staging
folder and moved into place at the end, ``summary.json`` / ``comparison.json`` last, so a
failure leaves no partial output.
"""
from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis.comfort import weighted_rms_from_psd
from drivers.interfaces import is_loopback, loopback_output
from analysis.scale_model import ScaleModel, ScaleModelOptions
from analysis.spectra import (WelchParams, bogie_base_anti_peaks_hz, mean_abs_db_error, mean_db_error,
                              peak_frequencies)
from analysis.streaming_comfort import StreamingIntervalRms
from analysis.streaming_spectra import (CsdAccumulator, MomentAccumulator, h1_from_csd, multiple_coherence_from_csd,
                                       psd_from_csd)
from rig import session_record
from rig.out_paths import check_out_dir, folder_names, place, write_text_nofollow
from rig.progress import StageProgress
from rig.discrepancy import compare_channel
from rig.session_file import SessionFile, SessionFileError, attr_text as _text, open_session
from rig.session_blocks import DEFAULT_BLOCK_SAMPLES, BlockReader, block_rows

COMPARISON_BAND_HZ = (3.0, 20.0)
PIECE_SAMPLES = 1 << 14  # samples converted and passed on at a time (5 channels: 640 kB, in L2 cache)
PROGRESS_MIN_CHUNKS = 16  # files of fewer blocks (~4 M samples) are read without a progress report
COMFORT_CHANNEL_LOCATION = "carbody_centre_z"
SESSION_KEYS = ("rig_name", "session_name", "backend", "speed_kmh_full_scale", "scale_factor", "track_class", "seed",
                "created_utc", "abort_reason")


@dataclass(frozen=True)
class AnalysisOptions:
    """What to analyse and how. ``channels``: names to analyse (None: all); the drive
    loopbacks are always added (FRFs and the model comparison need them)."""

    welch: WelchParams = WelchParams()
    band_hz: tuple[float, float] = COMPARISON_BAND_HZ
    channels: tuple[str, ...] | None = None
    chunk_samples: int = DEFAULT_BLOCK_SAMPLES  # rows per read (whole HDF5 chunks)
    comfort_interval_s: float = 5.0
    model_file: str | None = None  # --model FILE: compare against this model (rig.model_file)


@dataclass
class SessionResult:
    """Arrays and the summary of one analysed file (arrays: f (n_f,), per-name (n_f,))."""

    summary: dict
    f: np.ndarray
    psd: dict[str, np.ndarray]
    predicted: dict[str, np.ndarray] = field(default_factory=dict)
    frf: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # (resp, drive)
    drive_coherence: dict[str, np.ndarray] = field(default_factory=dict)  # multiple coherence with the drives


def _value(v):
    if isinstance(v, (bytes, str)):
        return _text(v)
    return v.item() if hasattr(v, "item") else v


def _model_from_file(sf: SessionFile, model_file: str | None = None) -> ScaleModel:
    described = sf.json_attr("model_json", {}) or {}
    try:
        options = ScaleModelOptions(**described.get("options", {}))
    except (TypeError, ValueError) as exc:
        raise SessionFileError(f"{sf.path}: stored model options are invalid ({exc})") from None
    if model_file is not None:  # the session's rod flag, the file's parameters
        from rig.model_file import scale_model_from_file

        return scale_model_from_file(model_file, options.traction_rod)
    return ScaleModel(options)


def drive_columns(sf: SessionFile) -> dict[int, int]:
    """{ao index: ai column} of the loopback channels (location ``loopback:<ao name>``)."""
    ao_names = [_text(x) for x in sf.h5["ao"].attrs.get("names", [])]
    cols = {}
    for i, loc in enumerate(sf.locations):
        if loopback_output(loc) in ao_names:
            cols[ao_names.index(loc.split(":", 1)[1])] = i
    return dict(sorted(cols.items()))


def check_inputs(sf: SessionFile, options: AnalysisOptions) -> list[int]:
    """Validate channels and band against the file; returns the analysed /ai columns (sorted)."""
    if sf.n_samples < 16:
        raise SessionFileError(f"{sf.path}: only {sf.n_samples} samples recorded: nothing to analyse")
    if options.channels:
        cols = set()
        for name in options.channels:
            if name not in sf.names:
                raise SessionFileError(f"--channels {name}: no such channel in {sf.path} "
                                       f"(channels: {', '.join(sf.names)})")
            cols.add(sf.names.index(name))
        cols |= set(drive_columns(sf).values())
    else:
        cols = set(range(len(sf.names)))
    lo, hi = options.band_hz
    nyquist = sf.sample_rate_hz / 2
    if not (0 <= lo < hi <= nyquist):
        raise SessionFileError(f"--band {lo:g} {hi:g}: need 0 <= LO < HI <= {nyquist:g} Hz (Nyquist of {sf.path})")
    p = options.welch.resolved(sf.n_samples)
    df = sf.sample_rate_hz / p.nperseg
    if np.floor(hi / df) < np.ceil(lo / df):
        raise SessionFileError(f"--band {lo:g} {hi:g}: contains no frequency bin (resolution {df:.4g} Hz)")
    return sorted(cols)


def stream(sf: SessionFile, cols: list[int], options: AnalysisOptions = AnalysisOptions(),
           comfort_idx: int | None = None) -> tuple[CsdAccumulator, MomentAccumulator, StreamingIntervalRms | None]:
    """The one pass over the file: the Welch CSD of ``cols``, their moments and (``comfort_idx``,
    an index into ``cols``) the W_b 5-s rms series; returns the three accumulators."""
    fs = sf.sample_rate_hz
    scale = float(sf.attrs["scale_factor"])
    acc = CsdAccumulator(len(cols), fs, options.welch.resolved(sf.n_samples))
    moments = MomentAccumulator(len(cols))
    interval_rms = StreamingIntervalRms(fs, options.comfort_interval_s) if comfort_idx is not None else None
    n_chunks = -(-sf.n_samples // block_rows(sf, options.chunk_samples))
    reader = BlockReader(sf, cols, options.chunk_samples)  # rows per HDF5 read: whole chunks
    with StageProgress(f"rig analyze {sf.path.name}", n_chunks,
                       quiet=n_chunks < PROGRESS_MIN_CHUNKS) as progress:  # only a large file is worth a bar
        for start in range(0, sf.n_samples, reader.rows):
            n = reader.fetch(start)
            for a in range(0, n, PIECE_SAMPLES):  # pieces that stay in cache through the per-sample passes
                b = min(a + PIECE_SAMPLES, n)
                x = reader.convert(a, b, acc.reserve(b - a))  # (n_cols, b - a) SI units, in the CSD's buffer
                moments.feed_channels(x)
                if interval_rms is not None:
                    interval_rms.feed(x[comfort_idx] * scale)  # acceleration scale phi, time scale 1
                acc.commit(b - a)
                acc.consume(whole_batches=True)  # the FFTs in full batches only
            progress.advance(f"{(start + n) / fs:.0f} s of {sf.n_samples / fs:.0f} s")
    acc.consume()  # the last, partial batch
    return acc, moments, interval_rms


def compute(sf: SessionFile, options: AnalysisOptions = AnalysisOptions()) -> SessionResult:
    """One streaming pass over ``sf``; returns arrays and the summary dict (the summary of docs/analysis.md)."""
    cols = check_inputs(sf, options)
    fs = sf.sample_rate_hz
    p = options.welch.resolved(sf.n_samples)
    names = [sf.names[i] for i in cols]
    comfort_idx = next((k for k, i in enumerate(cols) if sf.locations[i] == COMFORT_CHANNEL_LOCATION), None)
    scale = float(sf.attrs["scale_factor"])
    acc, moments, interval_rms = stream(sf, cols, options, comfort_idx)
    f, S = acc.result()
    P = psd_from_csd(S)
    rms = moments.rms()
    psd_by_name = {n: P[:, k] for k, n in enumerate(names)}
    band_exc = session_record.excitation_band_hz(sf.attrs, fs / 2)
    limits = session_record.channel_limits(sf.attrs)
    channels = {n: {"unit": sf.units[i], "location": sf.locations[i], "rms": float(rms[k]),
                    "mean": float(moments.sum[k] / moments.n), "peak_abs": float(moments.peak_abs[k]),
                    "limits": limits.get(n, {"peak_units": None, "rms_units": None}),
                    "peak_frequencies_hz": peak_frequencies(f, P[:, k], band_exc)}
                for k, (n, i) in enumerate(zip(names, cols))}
    result = SessionResult({}, f, psd_by_name)

    drives = {ao: cols.index(i) for ao, i in drive_columns(sf).items() if i in cols}
    responses = [k for k, i in enumerate(cols) if not is_loopback(sf.locations[i])]
    frf_summary = {}
    if drives:
        for r in responses:
            result.drive_coherence[names[r]] = multiple_coherence_from_csd(S, sorted(drives.values()), r)
    for r in responses:
        for d in drives.values():
            H, coh = h1_from_csd(S, d, r)
            result.frf[(names[r], names[d])] = (H, coh)
            sel = (f >= options.band_hz[0]) & (f <= options.band_hz[1])
            frf_summary[f"{names[r]}/{names[d]}"] = {
                "response": names[r], "drive": names[d], "estimator": "H1 = S_yx / S_xx (single input)",
                "unit": f"({sf.units[cols[r]]})/({sf.units[cols[d]]})",
                "mean_coherence_in_band": float(np.mean(coh[sel])),
                "peak_magnitude_hz": float(f[sel][np.argmax(np.abs(H[sel]))])}

    model = _model_from_file(sf, options.model_file)
    comparison, not_compared = {}, {}
    newton_per_volt = float(sf.attrs.get("newton_per_volt", np.nan))
    warnings = []
    if sorted(drives) == [0, 1] and np.isfinite(newton_per_volt):
        idx = [drives[0], drives[1]]
        force_csd = S[:, idx][:, :, idx] * newton_per_volt**2
        compared = [k for k in responses if sf.locations[cols[k]] in model.outputs]
        if compared:
            # DC excluded: without the traction rod the model has a free rigid-body mode (singular at 0 Hz)
            pred = np.full((f.size, len(compared)), np.nan)
            pos = f > 0
            pred[pos] = model.psd_from_forces(f[pos], force_csd[pos], [sf.locations[cols[k]] for k in compared])
            for j, k in enumerate(compared):
                entry = {"band_hz": [float(x) for x in options.band_hz],
                         "prediction": "scale model from measured drive CSD"}
                try:
                    entry["mean_abs_db_error"] = mean_abs_db_error(f, P[:, k], pred[:, j], options.band_hz)
                    entry["mean_db_error"] = mean_db_error(f, P[:, k], pred[:, j], options.band_hz)
                    result.predicted[names[k]] = pred[:, j]
                    entry.update(compare_channel(f, P[:, k], pred[:, j], options.band_hz))
                except ValueError:  # e.g. bogie x without the traction rod: the model predicts no response
                    not_compared[names[k]] = "the model predicts no response of this channel to the drive in the band"
                    continue
                comparison[names[k]] = entry
    else:
        warnings.append("no model comparison: the file lacks both drive loopbacks or newton_per_volt")

    comfort = None
    if comfort_idx is not None:
        name = names[comfort_idx]
        comfort = {"channel": name, "scaling": f"accelerations x {scale:g} (time scale 1)",
                   "weighting": "W_b (iso2631)", "a_w_from": "Welch PSD x scale^2, integral of |W_b|^2 G df",
                   "a_w": weighted_rms_from_psd(f, P[:, comfort_idx] * scale**2),
                   "N_MVz_from": f"{options.comfort_interval_s:g}-s rms of the weighted series, 95th percentile",
                   "weighting_filter": interval_rms.describe()}
        comfort["full_scale_caveat"] = full_scale_caveat(model)
        try:
            nmv = interval_rms.n_mv()
            comfort.update({"N_MVz": nmv["N_MVz"], "a_zp95": nmv["a_zp95"], "n_intervals_5s": nmv["n_intervals"]})
        except ValueError as exc:
            comfort.update({"N_MVz": None, "note": str(exc)})
    output_timing, timing_warnings = _output_timing(sf)
    warnings += timing_warnings
    if sf.cut_short:
        warnings.insert(0, f"session was cut short (status {sf.status!r}): analysed the "
                           f"{sf.n_samples / fs:.1f} s that were recorded")
    delay_s = float(sf.attrs.get("bogie_delay_s", 2 * 8.75 / (float(sf.attrs["speed_kmh_full_scale"]) / 3.6)))
    result.summary = {
        "file": str(sf.path), "status": sf.status, "cut_short": sf.cut_short, "warnings": warnings,
        "output_timing": output_timing,
        "ai_channel_names": list(sf.names), "n_samples": sf.n_samples, "duration_s": sf.n_samples / fs, "sample_rate_hz": fs,
        "session": {**{k: _value(sf.attrs[k]) for k in SESSION_KEYS if k in sf.attrs},
                    "excitation_kind": session_record.excitation_kind(sf.attrs)},
        "welch": {**p.as_dict(), "fs_hz": fs, "scaling": "density", "onesided": True, "average": "mean",
                  "boundary": None, "padded": False, "n_segments": acc.n_segments,
                  "estimator": "streamed over the file; equals scipy.signal.welch / csd with these parameters"},
        "channels": channels, "frf": frf_summary, "model_comparison": comparison,
        "model_discrepancies": [{"channel": name, **d} for name, entry in comparison.items()
                                for d in entry.get("discrepancies", [])],
        "model_comparison_skipped": not_compared,
        "model": model.describe(), "model_file": options.model_file, "bogie_delay_s": delay_s,
        "bogie_base_anti_peaks_hz": bogie_base_anti_peaks_hz(delay_s, 50.0),
        "comfort_full_scale": comfort,
        "excitation_band_hz": list(band_exc),
        "events": session_record.events(sf.h5),
        "pretest": session_record.pretest(sf.attrs),
    }
    from rig.control_analysis import control_summary  # closed-loop or open-loop control error

    control = control_summary(sf)
    if control is not None:
        result.summary["control"] = control
    return result


def full_scale_caveat(model: ScaleModel) -> str:
    """One sentence: where the rig differs from the full-scale vehicle on the same track."""
    built = model.primary_per_bogie_n_per_m
    similitude = 4 * model.p.k_zp
    if abs(built / similitude - 1) > 0.01:
        primary = (f"its primary suspension is {built:.0f} N/m per bogie ({built / similitude:.1f} times the "
                   f"{similitude:.0f} N/m that similitude gives for the vehicle)")
    else:
        primary = "its primary suspension is the vehicle's scaled by similitude"
    return ("The rig is not the full-scale vehicle on this track: " + primary + " and each shaker drives a bogie "
            "centre (no wheelbase filter), so the full-scale comfort figure shows the rig's phenomena, "
            "not the vehicle's comfort.")


def key_figures(summary: dict) -> dict:
    """One row of the multi-session table."""
    c = summary.get("comfort_full_scale") or {}
    model_opts = summary.get("model", {}).get("options", {})
    row = {"file": summary["file"], "status": summary["status"], "duration_s": summary["duration_s"],
           **{k: summary["session"].get(k) for k in ("track_class", "speed_kmh_full_scale", "seed")},
           "traction_rod": model_opts.get("traction_rod"),
           "comfort_channel": c.get("channel"), "a_w": c.get("a_w"), "N_MVz": c.get("N_MVz")}
    ch = summary["channels"].get(c.get("channel", ""), {})
    row["rms"] = ch.get("rms")
    row["peak_frequencies_hz"] = ch.get("peak_frequencies_hz")
    cmp = summary["model_comparison"].get(c.get("channel", ""), {})
    row["mean_abs_db_error"] = cmp.get("mean_abs_db_error")
    return row


def _write_one(result: SessionResult, folder: Path, figures: bool, exports: bool, report: bool) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    s = result.summary
    write_exports = None
    if exports:
        try:
            import pyuff  # noqa: F401 - a dependency, but keep the analysis usable without it
            uff = True
        except ImportError:  # decided before the pages: the summary page lists the warnings
            s["warnings"].append("pyuff is not installed: the UFF 58 exports were skipped")
            uff = False

        def write_exports():
            from rig.exports import write_psd_csv, write_uff_frf, write_uff_psd

            s["exports"] = [write_psd_csv(folder / "psd.csv", result)]
            if uff:
                s["exports"] += [write_uff_psd(folder / "psd.uff", result), write_uff_frf(folder / "frf.uff", result)]
    if figures or report:
        from rig.report import session_pages, session_title
        from rig.report_pages import write_pages

        # the exports are written here while the forked child starts on report.pdf
        written = write_pages(session_pages(result), folder, s, session_title(s), png=figures,
                              pdf=folder / "report.pdf" if report else None, also_here=write_exports)
        s["figures"] = written["png"]
        if report:
            s["report"] = written["pdf"]
    elif write_exports is not None:
        write_exports()
    (folder / "summary.json").write_text(json.dumps(s, indent=2))


def _staging_dir(out: Path) -> Path:
    anchor = out.parent
    while not anchor.exists():
        anchor = anchor.parent
    return Path(tempfile.mkdtemp(prefix=f".{out.name}.staging-", dir=anchor))


def _commit(stage: Path, out: Path, last: tuple[str, ...] = ("summary.json", "comparison.json")) -> None:
    """Move every staged file to the same place under ``out``; the ``last`` names at the end.
    Nothing is moved if ``out`` or any target in it is a symbolic link (:mod:`rig.out_paths`)."""
    files = sorted((p for p in stage.rglob("*") if p.is_file()), key=lambda p: (p.name in last, len(p.parts)))
    rels = [src.relative_to(stage) for src in files]
    check_out_dir(out, sorted({str(r.parents[len(r.parts) - 2]) for r in rels if len(r.parts) > 1}
                              | {str(r) for r in rels}))
    out.mkdir(parents=True, exist_ok=True)
    check_out_dir(out)
    for src, rel in zip(files, rels):
        place(src, out, rel)


def _rewrite_paths(obj, stage: Path, out: Path):
    if isinstance(obj, str) and obj.startswith(str(stage)):
        return str(out) + obj[len(str(stage)):]
    if isinstance(obj, list):
        return [_rewrite_paths(x, stage, out) for x in obj]
    if isinstance(obj, dict):
        return {k: _rewrite_paths(v, stage, out) for k, v in obj.items()}
    return obj


def _compute_or_refuse(sf: SessionFile, options: AnalysisOptions) -> SessionResult:
    """:func:`compute`, with any failure reading or using what the file holds (h5py raises
    OSError, RuntimeError, KeyError... on damage) as one SessionFileError line naming the file."""
    try:
        return compute(sf, options)
    except SessionFileError:
        raise
    except (OSError, RuntimeError, KeyError, ValueError, TypeError, IndexError, ArithmeticError) as exc:
        first = (str(exc).splitlines() or [""])[0][:120]
        raise SessionFileError(f"{sf.path}: cannot analyse it ({type(exc).__name__}: {first})") from None


def analyze_files(paths: list[str | Path], out_dir: str | Path, options: AnalysisOptions = AnalysisOptions(),
                  figures: bool = True, exports: bool = True, report: bool = True, probe: bool = True) -> dict:
    """Analyse one or more files. One file: ``out_dir/summary.json`` (+ figures, psd.csv,
    psd.uff, frf.uff, report.pdf). Several: ``out_dir/<stem>/...`` per file plus
    ``out_dir/comparison.json``, ``comparison.csv``, overlay figures and ``comparison.pdf``.
    Every file is opened and validated before anything is computed (``probe=False``: files
    this process recorded itself, not walked first in a child, see ``open_session``). Returns
    the summary (one file) or the comparison dict (several)."""
    paths = [Path(p) for p in paths]
    out = Path(out_dir)
    opened = []
    try:
        for p in paths:
            sf = open_session(p, probe=probe)
            opened.append(sf)
            check_inputs(sf, options)
        results = [_compute_or_refuse(sf, options) for sf in opened]
    finally:
        for sf in opened:
            sf.close()
    stage = _staging_dir(out)
    try:
        if len(results) == 1:
            _write_one(results[0], stage, figures, exports, report)
            final = _rewrite_paths(results[0].summary, stage, out)
            write_text_nofollow(stage / "summary.json", json.dumps(final, indent=2))
        else:
            from rig.report import comparison_figures, comparison_title, write_figures

            stems = folder_names(paths)
            for stem, r in zip(stems, results):
                _write_one(r, stage / stem, figures, exports, report)
                write_text_nofollow(stage / stem / "summary.json",
                                    json.dumps(_rewrite_paths(r.summary, stage, out), indent=2))
            rows = [dict(key_figures(r.summary), folder=stem) for stem, r in zip(stems, results)]
            final = {"sessions": rows, "welch": results[0].summary["welch"], "band_hz": list(options.band_hz)}
            _write_comparison_csv(stage / "comparison.csv", rows)
            if figures or report:
                written = write_figures(comparison_figures(results, stems, rows), stage, None, png=figures,
                                        pdf=stage / "comparison.pdf" if report else None,
                                        title=comparison_title(results))
                final["figures"], final["report"] = written["png"], written["pdf"]
            final = _rewrite_paths(final, stage, out)
            write_text_nofollow(stage / "comparison.json", json.dumps(final, indent=2))
        _commit(stage, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return final


def _write_comparison_csv(path: Path, rows: list[dict]) -> None:
    cols = ["folder", "file", "status", "duration_s", "track_class", "speed_kmh_full_scale", "seed", "traction_rod",
            "comfort_channel", "rms", "a_w", "N_MVz", "mean_abs_db_error", "peak_frequencies_hz"]
    lines = [",".join(cols)]
    for r in rows:
        vals = []
        for c in cols:
            v = r.get(c)
            vals.append(" ".join(f"{x:.4f}" for x in v) if isinstance(v, list) else "" if v is None else str(v))
        lines.append(",".join(f'"{v}"' if "," in v else v for v in vals))
    path.write_text("\n".join(lines) + "\n")


def _output_timing(sf: SessionFile) -> tuple[dict | None, list[str]]:
    from rig.output_timing import timing_summary

    try:
        events = sf.h5["events"][:] if "events" in sf.h5 else []
    except Exception:  # noqa: BLE001 - damaged events: the timing figures alone
        events = []
    return timing_summary(sf.attrs, events)


def analyze(path: str | Path, out_dir: str | Path, params: WelchParams = WelchParams(),
            band_hz: tuple[float, float] = COMPARISON_BAND_HZ, figures: bool = True,
            model_file: str | None = None, probe: bool = True) -> dict:
    """One file, as ``rig analyze`` does it: ``out_dir/summary.json`` and, with ``figures``,
    the PNG figures, the exports and ``report.pdf``; returns the summary."""
    return analyze_files([path], out_dir, AnalysisOptions(welch=params, band_hz=tuple(band_hz), model_file=model_file),
                         figures=figures, exports=figures, report=figures, probe=probe)
