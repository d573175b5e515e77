"""Measured FRF data for ``rig identify`` from a session file, and the checks that refuse bad data.

From one file: the response channels whose locations are scale-model outputs, the two drive
loopbacks times the file's ``newton_per_volt`` (the measured shaker forces, N), the rod flag
and model options the session was recorded with; the Welch segments' FFTs in the band
(:func:`analysis.identify.spectra.segment_spectra`). Refused with one line
(:class:`IdentifyDataError`, exit status 2): a file without the two loopbacks, the force
calibration or a model-output channel; too short (fewer than :data:`MIN_SEGMENTS` Welch
segments); a saturated channel (more than :data:`MAX_CLIPPED_FRACTION` of its samples at
the range); incoherent (no response channel reaches :data:`MIN_MEAN_COHERENCE` mean
coherence with the front force in the band).

Rod-deflection channels (locations ``rod_front_deflection``, ``rod_rear_deflection``: a
displacement probe across each rod, unit m) on a session with the rods make the bush's
hardening identifiable: each deflection (about its session mean: the probe's zero is not
trusted, the rig applies no steady rod force) gives the deflection moments (the equivalent
stiffness per unit hardening ``c = E[h(d) d] / E[d^2]``) and the input ``h(d) - c d``, the bush's
distortion (:func:`analysis.identify.rod_law.hardening_force`; :mod:`analysis.identify.fit`). Both rods are needed; with one or none ``rod_note`` says why there are
no rod inputs and the fitted rod stiffness is the equivalent linear one at the session's amplitude.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.identify.fit import FrfData
from analysis.identify.rod_law import DeflectionMoments, hardening_force
from analysis.identify.spectra import segment_spectra
from analysis.scale_model import ScaleModel, ScaleModelOptions
from drivers.interfaces import is_loopback
from rig.analyze_session import drive_columns
from rig.session_file import SessionFileError, open_session

MIN_SEGMENTS = 12
MAX_CLIPPED_FRACTION = 1e-4
MIN_MEAN_COHERENCE = 0.3
#: above this mean coherence between the two forces only the front force is used as reference
COHERENT_FORCES = 0.9
#: the rod-deflection locations (a displacement probe across each rod), front then rear
ROD_LOCATIONS = ("rod_front_deflection", "rod_rear_deflection")


class IdentifyDataError(ValueError):
    """The file cannot be used for identification; the message is one line naming it."""


def load(path: str | Path, band_hz: tuple[float, float], segment_s: float = 16.384) -> FrfData:
    """The :class:`FrfData` of one session file; raises :class:`IdentifyDataError`."""
    try:
        sf = open_session(path)
    except SessionFileError as exc:
        raise IdentifyDataError(str(exc)) from None
    try:
        return _load(sf, band_hz, segment_s)
    except SessionFileError as exc:
        raise IdentifyDataError(str(exc)) from None
    finally:
        sf.close()


def _load(sf, band_hz, segment_s) -> FrfData:
    p = sf.path
    fs = sf.sample_rate_hz
    drives = drive_columns(sf)
    if sorted(drives) != [0, 1]:
        raise IdentifyDataError(f"{p}: missing channels: identification needs both drive loopbacks "
                                f"(a channel recording each output), found {len(drives)}")
    npv = float(sf.attrs.get("newton_per_volt", np.nan))
    if not (np.isfinite(npv) and npv > 0):
        raise IdentifyDataError(f"{p}: missing root attribute newton_per_volt (the force calibration)")
    described = sf.json_attr("model_json", {}) or {}
    try:
        options = ScaleModelOptions(**described.get("options", {}))
    except (TypeError, ValueError) as exc:
        raise IdentifyDataError(f"{p}: stored model options are invalid ({exc})") from None
    outputs = ScaleModel(options).outputs
    resp = [i for i, loc in enumerate(sf.locations)
            if not is_loopback(loc) and (loc in outputs or loc.startswith("carbody_z@"))]
    if not resp:
        raise IdentifyDataError(f"{p}: missing channels: no accelerometer on a model output "
                                f"(locations: {', '.join(sf.locations)})")
    lo, hi = band_hz
    if not 0 < lo < hi <= fs / 2:
        raise IdentifyDataError(f"--band {lo:g} {hi:g}: need 0 < LO < HI <= {fs / 2:g} Hz (Nyquist of {p})")
    nperseg = int(round(segment_s * fs))
    need = (MIN_SEGMENTS + 1) * nperseg // 2
    if sf.n_samples < need:
        raise IdentifyDataError(f"{p}: too short: {sf.n_samples / fs:.1f} s recorded, identification needs at "
                                f"least {need / fs:.1f} s ({MIN_SEGMENTS} Welch segments of {segment_s:g} s)")
    probes = [sf.locations.index(loc) if loc in sf.locations else None for loc in ROD_LOCATIONS]
    rod_inputs = bool(options.traction_rod) and None not in probes
    if not options.traction_rod:
        rod_note = "session without the rods"
    elif rod_inputs:
        for c in probes:
            if sf.units[c] != "m":
                raise IdentifyDataError(f"{p}: channel {sf.names[c]!r} on {sf.locations[c]} must be a "
                                        f"displacement (m, mm, ...), not {sf.file_units[c] if sf.file_units else sf.units[c]!r}")
        rod_note = ""
    else:
        have = [loc for loc, c in zip(ROD_LOCATIONS, probes) if c is not None]
        rod_note = (f"only {have[0]} recorded (the bush needs both rods' deflections)" if have
                    else "no rod-deflection channels (" + ", ".join(ROD_LOCATIONS) + ")")
    cols = resp + [drives[0], drives[1]] + (probes if rod_inputs else [])
    try:
        raw = np.asarray(sf.h5["ai"][: sf.n_samples, :], dtype=float)[:, cols]
    except (OSError, RuntimeError, ValueError) as exc:  # a chunk failing its checksum, ...
        raise IdentifyDataError(f"{p}: corrupt data in /ai ({str(exc).splitlines()[0][:120]})") from None
    bad = [sf.names[c] for k, c in enumerate(cols) if not np.all(np.isfinite(raw[:, k]))]
    if bad:
        raise IdentifyDataError(f"{p}: channel {bad[0]!r} has non-finite samples (NaN or inf)")
    ranges = np.asarray(sf.h5["ai"].attrs.get("range_v", np.full(len(sf.names), np.inf)), dtype=float)
    for k, c in enumerate(cols):
        clipped = np.mean(np.abs(raw[:, k]) >= 0.999 * ranges[c]) if np.isfinite(ranges[c]) else 0.0
        if clipped > MAX_CLIPPED_FRACTION:
            raise IdentifyDataError(f"{p}: saturated: channel {sf.names[c]!r} is at its {ranges[c]:g} V range in "
                                    f"{100 * clipped:.2f} % of the samples")
    x = raw / sf.sensitivity[cols]
    no = len(resp)
    x[:, no:no + 2] *= npv  # loopback volts -> newtons on the bogies
    moments = ()
    if rod_inputs:
        d = x[:, no + 2:] - x[:, no + 2:].mean(axis=0)
        scale = options.length_scale
        moments = tuple(DeflectionMoments.of(d[:, i], scale) for i in range(2))
        c = np.array([m.hardening_per_scale_n_per_m for m in moments])
        x[:, no + 2:] = hardening_force(d, scale) - c * d  # the bush's distortion h(d) - c d, N
    f, X = segment_spectra(x, fs, nperseg, band_hz)
    if f.size < 4:
        raise IdentifyDataError(f"--band {lo:g} {hi:g}: fewer than 4 frequency bins at {fs / nperseg:.3g} Hz resolution")
    data = FrfData(name=p.stem, f=f, X=X, outputs=[sf.locations[i] for i in resp],
                   traction_rod=bool(options.traction_rod), nperseg=nperseg, references=(0, 1, 2, 3)[:len(cols) - no],
                   model_options=options, rod_inputs=rod_inputs, rod_moments=moments, rod_note=rod_note)
    _, coh, Sxx = data.measured()
    force_coh = np.abs(Sxx[:, 0, 1]) ** 2 / (Sxx[:, 0, 0].real * Sxx[:, 1, 1].real)
    if np.nanmean(force_coh) > COHERENT_FORCES:  # the rear force adds nothing: the front (and rods) only
        data.references = (0, 2, 3) if rod_inputs else (0,)
        coh = coh[:, :, [0, 2, 3] if rod_inputs else [0]]
    best = float(np.nanmax(np.nanmean(coh[:, :, 0], axis=0)))
    if not best >= MIN_MEAN_COHERENCE:
        raise IdentifyDataError(f"{p}: incoherent: the best response channel has mean coherence {best:.2f} with "
                                f"the front force in {lo:g}-{hi:g} Hz (need {MIN_MEAN_COHERENCE})")
    return data
