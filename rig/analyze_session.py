"""Offline analysis of one session file: PSDs, model comparison, full-scale comfort, figures.

``analyze(path, out_dir)`` returns the ``summary.json`` dict (DESIGN.md contract) and
writes it with the figures. The model comparison uses the *measured* drive: the
loopback channels, converted to shaker force with the recorded ``newton_per_volt``, give
the force cross-spectral matrix, and the scale model turns it into the predicted PSD of
each response channel (``ScaleModel.psd_from_forces``). So the comparison does not
depend on how well the output followed the command.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from analysis.comfort import n_mv_vertical, weighted_rms_from_psd
from analysis.scale_model import ScaleModel, ScaleModelOptions
from analysis.spectra import (WelchParams, bogie_base_anti_peaks_hz, csd_matrix, mean_abs_db_error, peak_frequencies,
                              psd)
from rig.session_file import SessionFile, SessionFileError, _text, open_session

COMPARISON_BAND_HZ = (3.0, 20.0)
COMFORT_CHANNEL_LOCATION = "carbody_centre_z"


def _model_from_file(sf: SessionFile) -> ScaleModel:
    described = sf.json_attr("model_json", {}) or {}
    try:
        return ScaleModel(ScaleModelOptions(**described.get("options", {})))
    except (TypeError, ValueError) as exc:
        raise SessionFileError(f"{sf.path}: stored model options are invalid ({exc})") from None


def measured_force_csd(sf: SessionFile, params: WelchParams) -> tuple[np.ndarray, np.ndarray] | None:
    """Force CSD matrix (n_f, 2, 2) from the two loopback channels, or None if absent."""
    ao_names = [_text(x) for x in sf.h5["ao"].attrs.get("names", [])]
    cols = {}
    for i, loc in enumerate(sf.locations):
        if loc.startswith("loopback:") and loc.split(":", 1)[1] in ao_names:
            cols[ao_names.index(loc.split(":", 1)[1])] = sf.names[i]
    if sorted(cols) != [0, 1]:
        return None
    newton_per_volt = float(sf.attrs.get("newton_per_volt", np.nan))
    if not np.isfinite(newton_per_volt):
        return None
    forces = np.column_stack([sf.engineering(cols[0]), sf.engineering(cols[1])]) * newton_per_volt
    return csd_matrix(forces, sf.sample_rate_hz, params)


def analyze(path: str | Path, out_dir: str | Path, params: WelchParams = WelchParams(),
            band_hz: tuple[float, float] = COMPARISON_BAND_HZ, figures: bool = True) -> dict:
    """Analyse one session file; writes ``out_dir/summary.json`` (+ PNGs); returns the summary."""
    with open_session(path) as sf:
        if sf.n_samples < 16:
            raise SessionFileError(f"{sf.path}: only {sf.n_samples} samples recorded: nothing to analyse")
        fs = sf.sample_rate_hz
        p = params.resolved(sf.n_samples)
        response = [i for i, loc in enumerate(sf.locations) if not loc.startswith("loopback:")]
        channels, spectra = {}, {}
        for i, name in enumerate(sf.names):
            x = sf.engineering(name)
            f, pxx = psd(x, fs, p)
            spectra[name] = pxx
            channels[name] = {"unit": sf.units[i], "location": sf.locations[i], "rms": float(np.sqrt(np.mean(x**2))),
                              "peak_frequencies_hz": peak_frequencies(f, pxx)}
        model = _model_from_file(sf)
        delay_s = float(sf.attrs.get("bogie_delay_s", 2 * 8.75 / (float(sf.attrs["speed_kmh_full_scale"]) / 3.6)))
        comparison, predicted = {}, {}
        forces = measured_force_csd(sf, p)
        if forces is not None:
            f_force, S = forces
            names = [sf.names[i] for i in response if sf.locations[i] in model.outputs]
            if names:
                locs = [sf.locations[sf.names.index(n)] for n in names]
                pred = model.psd_from_forces(f_force, S, locs)
                for k, n in enumerate(names):
                    predicted[n] = pred[:, k]
                    comparison[n] = {"band_hz": list(band_hz), "prediction": "scale model from measured drive CSD",
                                     "mean_abs_db_error": mean_abs_db_error(f, spectra[n], pred[:, k], band_hz)}
        comfort = _comfort(sf, f, spectra)
        summary = {
            "file": str(sf.path), "status": sf.status, "cut_short": sf.cut_short, "n_samples": sf.n_samples,
            "duration_s": sf.n_samples / fs, "sample_rate_hz": fs,
            "session": {k: (_text(sf.attrs[k]) if isinstance(sf.attrs[k], (bytes, str)) else sf.attrs[k].item()
                            if hasattr(sf.attrs[k], "item") else sf.attrs[k])
                        for k in ("backend", "speed_kmh_full_scale", "scale_factor", "track_class", "seed")},
            "welch": {**p.as_dict(), "fs_hz": fs, "scaling": "density", "onesided": True},
            "channels": channels, "model_comparison": comparison,
            "model": model.describe(), "bogie_delay_s": delay_s,
            "bogie_base_anti_peaks_hz": bogie_base_anti_peaks_hz(delay_s, 50.0),
            "comfort_full_scale": comfort,
        }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if figures:
        summary["figures"] = _figures(out, summary, f, spectra, predicted)
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2))
    tmp.replace(out / "summary.json")
    return summary


def _comfort(sf: SessionFile, f: np.ndarray, spectra: dict) -> dict | None:
    names = [n for n, loc in zip(sf.names, sf.locations) if loc == COMFORT_CHANNEL_LOCATION]
    if not names:
        return None
    name = names[0]
    scale = float(sf.attrs["scale_factor"])
    accel_full = sf.engineering(name) * scale  # acceleration scale phi, time scale 1
    out = {"channel": name, "scaling": f"accelerations x {scale:g} (time scale 1)", "weighting": "W_b (iso2631)",
           "a_w": weighted_rms_from_psd(f, spectra[name] * scale**2)}
    try:
        nmv = n_mv_vertical(accel_full, sf.sample_rate_hz)
        out.update({"N_MVz": nmv["N_MVz"], "a_zp95": nmv["a_zp95"], "n_intervals_5s": nmv["n_intervals"]})
    except ValueError as exc:
        out.update({"N_MVz": None, "note": str(exc)})
    return out


def _figures(out: Path, summary: dict, f: np.ndarray, spectra: dict, predicted: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for name, pred in predicted.items():
        fig, ax = plt.subplots(figsize=(8, 5))
        sel = (f > 0.5) & (f <= 100)
        ax.loglog(f[sel], spectra[name][sel], label="measured (Welch)", color="C0")
        ax.loglog(f[sel], pred[sel], label="scale model, measured drive", color="C3", lw=1.2)
        for fa in summary["bogie_base_anti_peaks_hz"]:
            ax.axvline(fa, color="0.6", ls=":", lw=0.8)
        band = summary["model_comparison"][name]["band_hz"]
        ax.axvspan(*band, color="C2", alpha=0.06)
        err = summary["model_comparison"][name]["mean_abs_db_error"]
        s = summary["session"]
        ax.set_title(f"{name}: class {s['track_class']}, {s['speed_kmh_full_scale']:g} km/h full scale, "
                     f"seed {s['seed']} — {err:.2f} dB mean |error| {band[0]:g}–{band[1]:g} Hz", fontsize=9)
        ax.set_xlabel("frequency (Hz)")
        unit = summary["channels"][name]["unit"]
        ax.set_ylabel(f"PSD ({unit})²/Hz")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(title="dotted: bogie-base anti-peaks", fontsize=8, title_fontsize=8)
        path = out / f"psd_{name}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))
    return written
