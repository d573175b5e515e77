"""FRA track-irregularity spectra (Garg & Dukkipati 1984 form), classes 1 to 6.

Spatial one-sided PSDs in SI: ``Omega`` in rad/m, result in m^2/(rad/m).
The formula's own units are cm^2 rad/m for ``A`` and cm^2/(rad/m) for ``S``; the
1e-4 factor converts. ``k`` is the usual factor 0.25 (some authors use 1).
Outside the wavelength band ``[min_wavelength_m, max_wavelength_m]`` the PSD is 0
(default band 1.524-304.8 m, the commonly quoted validity).

Temporal form at speed ``v`` (m/s): ``S_t(f) = 2 pi S(2 pi f / v) / v`` in m^2/Hz. All
amplitudes here are full scale; at model scale (length scale ``phi``, velocity scale
``phi``, time scale 1) the frequency axis is unchanged and the PSD is divided by
``phi^2`` (:func:`model_scale_temporal_psd`).
"""
from __future__ import annotations

import numpy as np

#: critical wavenumber of the vertical and alignment formulas, rad/m (all classes)
OMEGA_C = 0.8245
#: A_v (cm^2 rad/m) by class 1..6
A_V = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}
#: A_a (cm^2 rad/m) by class 1..6
A_A = {1: 3.3634, 2: 1.2107, 3: 0.4128, 4: 0.3027, 5: 0.0762, 6: 0.0339}
#: Omega_s (rad/m), cross-level and gauge
OMEGA_S = {1: 0.6046, 2: 0.9308, 3: 0.8520, 4: 1.1312, 5: 0.8209, 6: 0.4380}
#: b/2 term of the cross-level formula: half the distance between rail centres, m
HALF_RAIL_DISTANCE_M = 0.7175
CM2_TO_M2 = 1e-4
DEFAULT_MIN_WAVELENGTH_M = 1.524
DEFAULT_MAX_WAVELENGTH_M = 304.8


def _check_class(track_class: int) -> None:
    if track_class not in A_V:
        raise ValueError(f"FRA track class must be 1..6, not {track_class!r}")


def _band(omega: np.ndarray, min_wavelength_m: float, max_wavelength_m: float) -> np.ndarray:
    lo, hi = 2 * np.pi / max_wavelength_m, 2 * np.pi / min_wavelength_m
    return (omega >= lo) & (omega <= hi)


def vertical_psd(omega_rad_per_m: np.ndarray, track_class: int, k: float = 0.25,
                 min_wavelength_m: float = DEFAULT_MIN_WAVELENGTH_M,
                 max_wavelength_m: float = DEFAULT_MAX_WAVELENGTH_M) -> np.ndarray:
    """Vertical profile ``S_v = k A_v Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))`` in m^2/(rad/m)."""
    _check_class(track_class)
    om = np.asarray(omega_rad_per_m, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = k * A_V[track_class] * OMEGA_C**2 / (om**2 * (om**2 + OMEGA_C**2)) * CM2_TO_M2
    return np.where(_band(om, min_wavelength_m, max_wavelength_m), s, 0.0)


def alignment_psd(omega_rad_per_m: np.ndarray, track_class: int, k: float = 0.25,
                  min_wavelength_m: float = DEFAULT_MIN_WAVELENGTH_M,
                  max_wavelength_m: float = DEFAULT_MAX_WAVELENGTH_M) -> np.ndarray:
    """Alignment ``S_a = k A_a Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))`` in m^2/(rad/m)."""
    _check_class(track_class)
    om = np.asarray(omega_rad_per_m, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = k * A_A[track_class] * OMEGA_C**2 / (om**2 * (om**2 + OMEGA_C**2)) * CM2_TO_M2
    return np.where(_band(om, min_wavelength_m, max_wavelength_m), s, 0.0)


def cross_level_psd(omega_rad_per_m: np.ndarray, track_class: int, k: float = 0.25,
                    min_wavelength_m: float = DEFAULT_MIN_WAVELENGTH_M,
                    max_wavelength_m: float = DEFAULT_MAX_WAVELENGTH_M) -> np.ndarray:
    """Cross-level ``S_c = k A_v Omega_c^2 Omega^2 / ((Omega^2 + Omega_c^2)(Omega^2 + Omega_s^2))``
    in m^2/(rad/m), as a vertical difference between the rails (Garg & Dukkipati form, the
    ``1/b^2`` of the angular form left out)."""
    _check_class(track_class)
    om = np.asarray(omega_rad_per_m, dtype=float)
    oc, os_ = OMEGA_C, OMEGA_S[track_class]
    s = k * A_V[track_class] * oc**2 * om**2 / ((om**2 + oc**2) * (om**2 + os_**2)) * CM2_TO_M2
    return np.where(_band(om, min_wavelength_m, max_wavelength_m), s, 0.0)


def temporal_psd(spatial_psd, frequency_hz: np.ndarray, speed_m_per_s: float, **kwargs) -> np.ndarray:
    """``S_t(f) = 2 pi S(Omega = 2 pi f / v) / v`` in m^2/Hz for a spatial PSD function.

    ``spatial_psd``: one of the functions above (extra ``kwargs`` are passed on).
    """
    if speed_m_per_s <= 0:
        raise ValueError("speed must be positive")
    f = np.asarray(frequency_hz, dtype=float)
    omega = 2 * np.pi * f / speed_m_per_s
    return 2 * np.pi * spatial_psd(omega, **kwargs) / speed_m_per_s


def vertical_temporal_psd(frequency_hz: np.ndarray, speed_m_per_s: float, track_class: int, k: float = 0.25,
                          min_wavelength_m: float = DEFAULT_MIN_WAVELENGTH_M,
                          max_wavelength_m: float = DEFAULT_MAX_WAVELENGTH_M) -> np.ndarray:
    """Temporal vertical-profile PSD (m^2/Hz) at ``speed_m_per_s``, full-scale amplitudes."""
    return temporal_psd(vertical_psd, frequency_hz, speed_m_per_s, track_class=track_class, k=k,
                        min_wavelength_m=min_wavelength_m, max_wavelength_m=max_wavelength_m)


def kmh_to_m_per_s(speed_kmh: float) -> float:
    return speed_kmh / 3.6


def model_speed_kmh(full_scale_speed_kmh: float, scale_factor: float) -> float:
    """Model-scale speed (km/h) for a full-scale speed: ``v / phi`` (300 km/h -> 12.245 km/h at 1:24.5)."""
    return full_scale_speed_kmh / scale_factor


def alignment_temporal_psd(frequency_hz: np.ndarray, speed_m_per_s: float, track_class: int, k: float = 0.25,
                           min_wavelength_m: float = DEFAULT_MIN_WAVELENGTH_M,
                           max_wavelength_m: float = DEFAULT_MAX_WAVELENGTH_M) -> np.ndarray:
    """Temporal alignment PSD (m^2/Hz) at ``speed_m_per_s``, full-scale amplitudes."""
    return temporal_psd(alignment_psd, frequency_hz, speed_m_per_s, track_class=track_class, k=k,
                        min_wavelength_m=min_wavelength_m, max_wavelength_m=max_wavelength_m)


def cross_level_temporal_psd(frequency_hz: np.ndarray, speed_m_per_s: float, track_class: int, k: float = 0.25,
                             min_wavelength_m: float = DEFAULT_MIN_WAVELENGTH_M,
                             max_wavelength_m: float = DEFAULT_MAX_WAVELENGTH_M) -> np.ndarray:
    """Temporal cross-level PSD (m^2/Hz, rail-height difference) at ``speed_m_per_s``, full scale."""
    return temporal_psd(cross_level_psd, frequency_hz, speed_m_per_s, track_class=track_class, k=k,
                        min_wavelength_m=min_wavelength_m, max_wavelength_m=max_wavelength_m)


#: the spatial spectra by name (m^2/(rad/m))
SPATIAL_PSD = {"vertical": vertical_psd, "alignment": alignment_psd, "cross_level": cross_level_psd}


def model_scale_temporal_psd(frequency_hz: np.ndarray, full_scale_speed_kmh: float, track_class: int,
                             scale_factor: float, k: float = 0.25, kind: str = "vertical",
                             min_wavelength_m: float = DEFAULT_MIN_WAVELENGTH_M,
                             max_wavelength_m: float = DEFAULT_MAX_WAVELENGTH_M) -> np.ndarray:
    """Temporal PSD (m^2/Hz) of the model-scale profile: the full-scale temporal PSD at the
    full-scale speed divided by ``scale_factor^2`` (time scale 1: same frequencies).

    ``kind``: "vertical", "alignment" or "cross_level"; shape of ``frequency_hz``."""
    if kind not in SPATIAL_PSD:
        raise ValueError(f"FRA spectrum kind must be one of {', '.join(SPATIAL_PSD)}, not {kind!r}")
    full = temporal_psd(SPATIAL_PSD[kind], frequency_hz, kmh_to_m_per_s(full_scale_speed_kmh),
                        track_class=track_class, k=k, min_wavelength_m=min_wavelength_m,
                        max_wavelength_m=max_wavelength_m)
    return full / scale_factor**2


def spatial_from_temporal(frequency_hz: np.ndarray, temporal_psd_m2_per_hz: np.ndarray,
                          speed_m_per_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`temporal_psd`: (wavenumber rad/m, PSD m^2/(rad/m)), same shapes."""
    f = np.asarray(frequency_hz, dtype=float)
    return 2 * np.pi * f / speed_m_per_s, np.asarray(temporal_psd_m2_per_hz) * speed_m_per_s / (2 * np.pi)


def vertical_variance_m2(track_class: int, k: float = 0.25, min_wavelength_m: float = DEFAULT_MIN_WAVELENGTH_M,
                         max_wavelength_m: float = DEFAULT_MAX_WAVELENGTH_M) -> float:
    """Closed-form integral of :func:`vertical_psd` over the wavelength band (m^2, full scale).

    ``int k A Oc^2 / (O^2 (O^2 + Oc^2)) dO = k A [-1/O - atan(O/Oc)/Oc]`` between the band's
    wavenumbers; the same at every speed (the temporal form only stretches the axis)."""
    _check_class(track_class)
    lo, hi = 2 * np.pi / max_wavelength_m, 2 * np.pi / min_wavelength_m

    def primitive(om: float) -> float:
        return -1.0 / om - np.arctan(om / OMEGA_C) / OMEGA_C

    return float(k * A_V[track_class] * CM2_TO_M2 * (primitive(hi) - primitive(lo)))
