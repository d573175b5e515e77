"""From track class and speed to the two shaker drive signals (volts).

Chain (DESIGN.md): FRA spectrum -> seeded profile stream -> z0(t) at model scale ->
front / rear (rear delayed by ``2 l_b / v``) -> drive law (force ``2 k_pz z0``) ->
shaker force constant and amplifier gain -> volts, with raised-cosine fade-in/out.

Scale (PHYSICS.md): length and velocity scale ``phi``, time scale 1, so frequencies and
delays are unchanged and displacements are divided by ``phi``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from signals import fra
from signals.profile import ProfileStream


@dataclass(frozen=True)
class ExcitationSpec:
    """Everything that defines the excitation of a session (all recorded in the file).

    ``speed_kmh``: full-scale speed; ``bogie_distance_m``: full-scale ``2 l_b``;
    ``force_per_metre_n_per_m``: the drive law's ``2 k_pz`` at model scale;
    ``volts_per_newton``: ``1 / (force constant * amplifier gain)``.
    """

    track_class: int = 6
    speed_kmh: float = 300.0
    fra_k: float = 0.25
    min_wavelength_m: float = fra.DEFAULT_MIN_WAVELENGTH_M
    max_wavelength_m: float = fra.DEFAULT_MAX_WAVELENGTH_M
    scale_factor: float = 24.5
    bogie_distance_m: float = 17.5
    sample_rate_hz: float = 2000.0
    seed: int = 1
    duration_s: float = 60.0
    ramp_s: float = 2.0
    drive_law: str = "force"
    force_per_metre_n_per_m: float = 1339.0
    volts_per_newton: float = 1.0 / 1.3

    @property
    def speed_full_m_per_s(self) -> float:
        return fra.kmh_to_m_per_s(self.speed_kmh)

    @property
    def speed_model_m_per_s(self) -> float:
        """Model-scale speed: full-scale speed / scale factor (300 km/h -> 3.401 m/s = 12.245 km/h)."""
        return self.speed_full_m_per_s / self.scale_factor

    @property
    def delay_s(self) -> float:
        """Rear-bogie delay ``2 l_b / v`` (identical at both scales)."""
        return self.bogie_distance_m / self.speed_full_m_per_s

    @property
    def n_samples(self) -> int:
        return int(round(self.duration_s * self.sample_rate_hz))

    @property
    def lowest_frequency_hz(self) -> float:
        return self.speed_full_m_per_s / self.max_wavelength_m

    def z0_psd_model(self, frequency_hz: np.ndarray) -> np.ndarray:
        """Target one-sided PSD of z0 at model scale (m^2/Hz), shape of ``frequency_hz``."""
        full = fra.vertical_temporal_psd(frequency_hz, self.speed_full_m_per_s, self.track_class, self.fra_k,
                                         self.min_wavelength_m, self.max_wavelength_m)
        return full / self.scale_factor**2

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(delay_s=self.delay_s, speed_model_kmh=self.speed_model_m_per_s * 3.6)
        return d


def raised_cosine_envelope(index: np.ndarray, n_total: int, ramp_samples: int) -> np.ndarray:
    """Fade-in over the first and fade-out over the last ``ramp_samples`` samples (0..1)."""
    i = np.asarray(index, dtype=float)
    env = np.ones_like(i)
    if ramp_samples > 0:
        up = i < ramp_samples
        env[up] = 0.5 * (1 - np.cos(np.pi * i[up] / ramp_samples))
        down = i >= n_total - ramp_samples
        env[down] = 0.5 * (1 - np.cos(np.pi * (n_total - 1 - i[down]) / ramp_samples))
    env[(i < 0) | (i >= n_total)] = 0.0
    return np.clip(env, 0.0, 1.0)


class Excitation:
    """Streams ``(z0 (n, 2) m, volts (n, 2))`` blocks of a session: front, rear.

    ``z0`` is the un-ramped model-scale track input; ``volts`` the commanded drive,
    including the fade-in/out envelope.
    """

    def __init__(self, spec: ExcitationSpec):
        if spec.drive_law != "force":
            raise ValueError(f"drive law {spec.drive_law!r} is not supported by this excitation")
        self.spec = spec
        self.stream = ProfileStream(spec.z0_psd_model, spec.sample_rate_hz, spec.seed, (0.0, spec.delay_s),
                                    lowest_frequency_hz=spec.lowest_frequency_hz)
        self.ramp_samples = int(round(spec.ramp_s * spec.sample_rate_hz))

    def block(self, start: int, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        z0 = self.stream.block(start, n_samples)
        env = raised_cosine_envelope(np.arange(start, start + n_samples), self.spec.n_samples, self.ramp_samples)
        volts = z0 * (self.spec.force_per_metre_n_per_m * self.spec.volts_per_newton) * env[:, None]
        return z0, volts

    def peak_volts(self, block_samples: int = 65536) -> float:
        """Largest |volts| over the whole session (streams once through a fresh copy)."""
        fresh = Excitation(self.spec)
        peak = 0.0
        for start in range(0, self.spec.n_samples, block_samples):
            _, v = fresh.block(start, min(block_samples, self.spec.n_samples - start))
            peak = max(peak, float(np.abs(v).max(initial=0.0)))
        return peak
