"""``rig analyze``: the control error of a session, ``summary.json["control"]``.

``{"mode": "random" | "twr" | "open_loop", "band_hz": [lo, hi], "channels": {name:
{"third_octave_centres_hz": [...], "error_db": [...]}}, ...}``: per one-third octave of the
band, ``10 log10`` of the measured control channel's power over the reference's
(:func:`control.tolerance.band_error_db`). Measured: Welch (Hann, ``frame_samples`` per
segment, 50 % overlap) of the channel over the judged stretch; reference: the PSD of the
force the drive law asks for (random, open loop), or the Welch PSD of the replicated record
(twr). Judged stretch: random, from ten control frames after the full level was reached;
twr, the final drive's measured period onwards; open loop, after the fade-in; all up to the
fade-out. ``estimate_sd_db``: the scatter one expects of a band's estimate from a Gaussian signal
of that bandwidth B over the judged time T, ``10 / ln 10 / sqrt(B T)`` dB (about 0.7 dB at 2 Hz
over 40 s: the lowest bands need long records to be judged to +-1 dB). Open loop: sessions without a controller on a rig whose ``[control]`` names two
channels. ``None`` when no reference can be formed.
"""
from __future__ import annotations

import dataclasses
import json
import tomllib

import numpy as np

from analysis.spectra import WelchParams
from analysis.streaming_spectra import CsdAccumulator, psd_from_csd
from control.reference import reference_psd
from control.tolerance import band_error_db, nominal_centre
from signals.drive import ExcitationSpec


def _text(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def _spec(sf) -> ExcitationSpec:
    raw = json.loads(_text(sf.attrs["excitation_json"]))
    names = {f.name for f in dataclasses.fields(ExcitationSpec)}
    return ExcitationSpec(**{k: v for k, v in raw.items() if k in names})


def _drive_band(band_hz, fs):
    from rig.control_setup import drive_band_hz  # the band the controller drives

    return drive_band_hz(band_hz, fs)


def control_summary(sf) -> dict | None:
    fs = sf.sample_rate_hz
    if "control" in sf.h5:
        g = sf.h5["control"]
        mode = _text(g.attrs["mode"])
        names = [_text(x) for x in g.attrs["channels"]]
        band = [float(x) for x in g.attrs["band_hz"]]
        nperseg = int(g.attrs["frame_samples"])
        start = int(g.attrs["evaluation_start_sample"])
        upn = float(g.attrs.get("units_per_newton", 1.0))
        extra = {"max_abs_drive_v": float(g.attrs["max_abs_drive_v"]), "volts_limit_v": float(g.attrs["volts_limit_v"]),
                 "control_abort_reason": _text(g.attrs["control_abort_reason"])}
        if mode == "twr" and "twr/rms_error" in g:
            extra["twr_rms_error_per_iteration"] = g["twr/rms_error"][()].tolist()
            if "open_loop_predicted_rms_error" in g["twr"].attrs:
                extra["twr_open_loop_predicted_rms_error"] = g["twr"].attrs["open_loop_predicted_rms_error"].tolist()
        twr_ref = g["twr/reference"][()] if mode == "twr" else None
        open_loop = _open_loop_prediction(g, band) if mode == "random" and "frf" in g else {}
    else:
        try:
            cfg = tomllib.loads(_text(sf.attrs["config_toml"]))
        except (KeyError, tomllib.TOMLDecodeError):
            return None
        control = cfg.get("control", {})
        names = list(control.get("channels", []))
        if len(names) != 2 or any(n not in sf.names for n in names):
            return None
        mode, twr_ref = "open_loop", None
        band = [float(x) for x in cfg.get("controller", {}).get("band_hz", [2.0, 40.0])]
        nperseg = int(cfg.get("controller", {}).get("frame_samples", 8192))
        start = int(round(float(cfg.get("session", {}).get("ramp_s", 0.0)) * fs))
        upn = 1.0 if control.get("reference", "force") == "force" else 1.0 / float(
            cfg.get("shakers", {}).get("force_constant_n_per_a", 1.0))
        extra, open_loop = {}, {}
    ramp = int(round(float(json.loads(_text(sf.attrs["excitation_json"])).get("ramp_s", 0.0)) * fs))
    stop = sf.n_samples - (ramp if not sf.cut_short else 0)
    if stop - start < 2 * nperseg:
        return {"mode": mode, "band_hz": band, "channels": {}, "note":
                f"too little data to judge: {max(stop - start, 0) / fs:.1f} s after the convergence point"}
    spec = _spec(sf)
    f, measured, replicated = _judged_psds(sf, names, start, stop, nperseg, twr_ref)
    channels = {}
    for col, name in enumerate(names):
        p = measured[:, col]
        ref = replicated[:, col] if replicated is not None else reference_psd(f, spec, _drive_band(band, fs), upn)
        centres, err = band_error_db(f, p[:, None], ref[:, None], band)
        bandwidth = centres * (10 ** 0.05 - 10 ** -0.05)
        sd_db = 10 / np.log(10) / np.sqrt(bandwidth * (stop - start) / fs)  # a Gaussian signal's band-power scatter
        channels[name] = {"third_octave_centres_hz": [nominal_centre(c) for c in centres],
                          "error_db": [float(e) for e in err[:, 0]],
                          "estimate_sd_db": [float(v) for v in sd_db]}
        if name in open_loop:
            channels[name]["open_loop_predicted_error_db"] = open_loop[name]
    return {"mode": mode, "band_hz": band, "channels": channels, "judged_from_s": start / fs,
            "judged_to_s": stop / fs, **extra}


def _judged_psds(sf, names: list[str], start: int, stop: int, nperseg: int, twr_ref: np.ndarray | None):
    """Welch PSDs (Hann, ``nperseg``, 50 % overlap, constant detrend: ``scipy.signal.welch``'s
    defaults) of the control channels over samples ``[start, stop)``, read in chunks so memory
    does not grow with the session: ``f`` (n_f,), measured (n_f, n_ch) and, for TWR, the
    reference record ``twr_ref`` (n_period, n_ch) repeated over the same stretch (n_f, n_ch),
    else None."""
    cols = [sf.channel_index(n) for n in names]
    m = len(cols)
    acc = CsdAccumulator(2 * m if twr_ref is not None else m, sf.sample_rate_hz,
                         WelchParams(nperseg=nperseg, noverlap=nperseg // 2, window="hann", detrend="constant"))
    for first, block in sf.iter_chunks(cols, start=start, stop=stop):
        if twr_ref is not None:  # the period record, repeated in step with the samples (sample 0 of the stretch = 0)
            k = (np.arange(first, first + len(block)) - start) % len(twr_ref)
            block = np.hstack([block, twr_ref[k]])
        acc.feed(block)
    f, S = acc.result()
    psd = psd_from_csd(S)
    return f, psd[:, :m], (psd[:, m:] if twr_ref is not None else None)


def _open_loop_prediction(g, band) -> dict:
    """Per channel, the third-octave error the drive law alone would give, through the identified
    FRF: ``diag(H S_ol H^H)`` against the reference, ``S_ol = S_ref x volts_per_newton^2``."""
    f, S_ref = g["reference/frequency_hz"][()], g["reference/csd"][()]
    H = g["frf/H"][()]
    upn = float(g.attrs.get("units_per_newton", 1.0))
    vpn = float(g.attrs.get("volts_per_newton", 0.0))
    if not vpn > 0:
        return {}
    S_ol = S_ref * (vpn / upn) ** 2
    pred = np.einsum("fij,fjk,fik->fi", H, S_ol, H.conj()).real
    ref = np.einsum("fii->fi", S_ref).real
    _, err = band_error_db(f, pred, ref, band)
    names = [_text(x) for x in g.attrs["channels"]]
    return {n: [float(e) for e in err[:, i]] for i, n in enumerate(names)}

