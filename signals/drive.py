"""From track class and speed to the two shaker drive signals (volts).

Chain (docs/excitation.md): FRA spectrum -> optional high-pass -> seeded profile stream -> z0(t) at
model scale -> front / rear (rear delayed by ``2 l_b / v``) -> drive law -> volts, with
raised-cosine fade-in/out.

- Scale (docs/physics.md): length and velocity scale ``phi``, time scale 1, so frequencies and
  delays are unchanged and displacements are divided by ``phi``.
- Drive laws: ``"force"``: the shaker pushes each bogie with the force the track would apply
  through the primary suspension. Its ``force_law``: ``"base"`` (default) ``2 k_pz z0 + 2 c_pz dz0/dt``,
  base excitation through the primary springs *and* dampers (the model keeps its primary dampers
  to ground, so this is the input it assumes; ``dz0/dt`` is the exact derivative of the
  synthesised profile, :meth:`signals.profile.ProfileStream.block` with ``rate=True``), or
  ``"spring"`` ``2 k_pz z0`` only (the paper's eqs 34 and 37 as printed; the bogie then sees the
  profile low-passed by ``k / (k + i w c)``); ``volts = force / (force constant * amplifier gain)``;
  ``"displacement"``: the shaker in displacement control follows ``z0``,
  ``volts = z0 / metres_per_volt`` (a calibration of the displacement loop).
- High-pass (``highpass_hz > 0``): zero-phase, with the magnitude of a Butterworth
  high-pass of order ``highpass_order``, ``|H|^2 = 1 / (1 + (f_c / f)^(2 n))``. It is applied
  in the frequency domain of every synthesis segment (it multiplies the PSD the stream is
  shaped with), so it is exact and the stream stays block-size independent. ``z0`` (and
  so ``/excitation``) is the *applied*, filtered profile; the unfiltered target is
  :meth:`ExcitationSpec.z0_psd_model`, the applied one :meth:`ExcitationSpec.applied_z0_psd_model`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from signals import fra
from signals.calibration import DRIVE_LAWS, check_force_law, input_per_metre, law_uses_rate
from signals.profile import ProfileStream



@dataclass(frozen=True)
class ExcitationSpec:
    """Everything that defines the excitation of a session (all recorded in the file).

    ``speed_kmh``: full-scale speed; ``bogie_distance_m``: full-scale ``2 l_b``;
    ``force_per_metre_n_per_m``: the force law's ``2 k_pz`` at model scale;
    ``force_law``: "base" (``2 k_pz z0 + 2 c_pz dz0/dt``) or "spring" (``2 k_pz z0``);
    ``damping_per_metre_n_s_per_m``: the base law's ``2 c_pz`` (N s/m) at model scale;
    ``volts_per_newton``: ``1 / (force constant * amplifier gain)``;
    ``metres_per_volt``: displacement-law calibration (0 = not calibrated);
    ``highpass_hz``: 0 = off; ``highpass_order``: Butterworth order of its magnitude;
    ``ramp_s``: raised-cosine fade-in and fade-out length.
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
    force_law: str = "base"
    damping_per_metre_n_s_per_m: float = 0.0
    volts_per_newton: float = 1.0 / 1.3
    highpass_hz: float = 0.0
    highpass_order: int = 4
    metres_per_volt: float = 0.0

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

    @property
    def highest_frequency_hz(self) -> float:
        return self.speed_full_m_per_s / self.min_wavelength_m

    @property
    def volts_per_metre(self) -> float:
        """Drive volts per metre of model-scale z0 (the drive law and calibration)."""
        if self.drive_law == "force":
            return self.force_per_metre_n_per_m * self.volts_per_newton
        if self.drive_law == "displacement":
            if not self.metres_per_volt > 0:
                raise ValueError("drive_law 'displacement' needs a calibration metres_per_volt > 0")
            return 1.0 / self.metres_per_volt
        raise ValueError(f"drive law must be one of {', '.join(DRIVE_LAWS)}, not {self.drive_law!r}")

    def z0_psd_model(self, frequency_hz: np.ndarray) -> np.ndarray:
        """Target one-sided PSD of z0 at model scale (m^2/Hz), unfiltered, shape of ``frequency_hz``."""
        return fra.model_scale_temporal_psd(frequency_hz, self.speed_kmh, self.track_class, self.scale_factor,
                                            self.fra_k, "vertical", self.min_wavelength_m, self.max_wavelength_m)

    def z0_psd_full(self, frequency_hz: np.ndarray) -> np.ndarray:
        """Target temporal PSD at full scale (m^2/Hz) at the full-scale speed, unfiltered."""
        return self.z0_psd_model(frequency_hz) * self.scale_factor**2

    def highpass_power_gain(self, frequency_hz: np.ndarray) -> np.ndarray:
        """``|H(f)|^2`` of the high-pass (ones when off); shape of ``frequency_hz``."""
        f = np.abs(np.asarray(frequency_hz, dtype=float))
        if self.highpass_hz <= 0:
            return np.ones_like(f)
        with np.errstate(divide="ignore", over="ignore"):
            return 1.0 / (1.0 + (self.highpass_hz / f) ** (2 * self.highpass_order))

    def applied_z0_psd_model(self, frequency_hz: np.ndarray) -> np.ndarray:
        """PSD of the applied (high-passed) z0 at model scale, m^2/Hz: what the stream synthesises."""
        return self.z0_psd_model(frequency_hz) * self.highpass_power_gain(frequency_hz)

    def validate(self) -> None:
        """Raise ValueError (one line) for an inconsistent spec."""
        if self.track_class not in fra.A_V:
            raise ValueError(f"track_class must be 1..6, not {self.track_class!r}")
        for name in ("speed_kmh", "fra_k", "scale_factor", "bogie_distance_m", "sample_rate_hz", "duration_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be > 0")
        if self.ramp_s < 0 or 2 * self.ramp_s > self.duration_s:
            raise ValueError(f"ramp_s = {self.ramp_s}: must be >= 0 and at most half of duration_s")
        if self.highpass_hz < 0 or self.highpass_order < 1:
            raise ValueError("highpass_hz must be >= 0 and highpass_order >= 1")
        if self.highpass_hz >= self.sample_rate_hz / 2:
            raise ValueError(f"highpass_hz = {self.highpass_hz}: must be below Nyquist ({self.sample_rate_hz / 2:g} Hz)")
        self.volts_per_metre  # noqa: B018 - checks the drive law and its calibration
        check_force_law(self.force_law, self.damping_per_metre_n_s_per_m)

    @property
    def uses_rate(self) -> bool:
        """The drive needs dz0/dt: the force drive with the base law and a primary damper."""
        return law_uses_rate(self.drive_law, self.force_law, self.damping_per_metre_n_s_per_m)

    @property
    def volts_per_metre_per_second(self) -> float:
        """Drive volts per m/s of dz0/dt (the base law's ``2 c_pz`` term; 0 otherwise)."""
        return self.damping_per_metre_n_s_per_m * self.volts_per_newton if self.uses_rate else 0.0

    def input_per_metre(self, frequency_hz: np.ndarray) -> np.ndarray:
        """Applied quantity per metre of z0 as a complex gain, ``2 k_pz + i w 2 c_pz`` (base law,
        N/m) or ``2 k_pz`` (spring law); shape of ``frequency_hz``."""
        return input_per_metre(self.force_per_metre_n_per_m, self.damping_per_metre_n_s_per_m, self.uses_rate,
                               frequency_hz)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(delay_s=self.delay_s, speed_model_kmh=self.speed_model_m_per_s * 3.6,
                 highpass="off" if self.highpass_hz <= 0 else
                 f"zero-phase, Butterworth order {self.highpass_order} magnitude, applied per synthesis segment",
                 excitation_dataset="applied (high-passed) z0, un-ramped, model scale",
                 ramp_shape="raised cosine")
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


@dataclass
class RunningStats:
    """Streaming rms / peak per column of (n, n_col) blocks (exact, constant memory)."""

    n: int = 0
    sum_sq: np.ndarray | None = None
    peak: np.ndarray | None = None

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=float)
        if self.sum_sq is None:
            self.sum_sq = np.zeros(x.shape[1])
            self.peak = np.zeros(x.shape[1])
        if len(x):
            self.sum_sq += np.sum(x**2, axis=0)
            self.peak = np.maximum(self.peak, np.abs(x).max(axis=0))
            self.n += len(x)

    def as_dict(self) -> dict:
        rms = np.sqrt(self.sum_sq / max(self.n, 1))
        crest = np.divide(self.peak, rms, out=np.full_like(rms, np.nan), where=rms > 0)
        return {"rms": rms.tolist(), "peak": self.peak.tolist(), "crest_factor": crest.tolist(), "n_samples": self.n}


class Excitation:
    """Streams ``(z0 (n, 2) m, volts (n, 2))`` blocks of a session: front, rear.

    ``z0`` is the applied (high-passed if configured), un-ramped model-scale track input;
    ``volts`` the commanded drive ``z0 * volts_per_metre`` (plus ``dz0/dt * volts_per_metre_per_second``
    with the base law), including the fade-in/out envelope.
    """

    def __init__(self, spec: ExcitationSpec):
        spec.validate()
        self.spec = spec
        self.volts_per_metre = spec.volts_per_metre
        self.stream = ProfileStream(spec.applied_z0_psd_model, spec.sample_rate_hz, spec.seed, (0.0, spec.delay_s),
                                    lowest_frequency_hz=spec.lowest_frequency_hz)
        self.ramp_samples = int(round(spec.ramp_s * spec.sample_rate_hz))

    def block(self, start: int, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        env = raised_cosine_envelope(np.arange(start, start + n_samples), self.spec.n_samples, self.ramp_samples)
        if self.spec.uses_rate:
            z0, rate = self.stream.block(start, n_samples, rate=True)
            volts = (z0 * self.volts_per_metre + rate * self.spec.volts_per_metre_per_second) * env[:, None]
        else:
            z0 = self.stream.block(start, n_samples)
            volts = z0 * self.volts_per_metre * env[:, None]
        return z0, volts

    def scan(self, consumers=(), block_samples: int = 65536) -> dict:
        """Stream the whole session once through a fresh copy (this one's position is untouched).

        Each ``consumer(start, z0, volts)`` sees every block in order. Returns the exact
        statistics ``{"z0_m": {...}, "volts": {...}}`` (rms, peak, crest factor per column)."""
        return scan_blocks(Excitation(self.spec).block, self.spec.n_samples, consumers, block_samples)

    def peak_volts(self, block_samples: int = 65536) -> float:
        """Largest |volts| over the whole session (streams once through a fresh copy)."""
        return float(max(self.scan(block_samples=block_samples)["volts"]["peak"]))


def scan_blocks(block, n_samples: int, consumers=(), block_samples: int = 65536) -> dict:
    """Call ``block(start, n) -> (z0, volts)`` over ``n_samples`` in order, feeding every
    ``consumer(start, z0, volts)``; returns the exact statistics ``{"z0_m": {...}, "volts": {...}}``
    (rms, peak, crest factor per column). ``block`` must belong to a fresh, unshared source."""
    z_stats, v_stats = RunningStats(), RunningStats()
    for start in range(0, n_samples, block_samples):
        z0, volts = block(start, min(block_samples, n_samples - start))
        z_stats.add(z0)
        v_stats.add(volts)
        for consumer in consumers:
            consumer(start, z0, volts)
    return {"z0_m": z_stats.as_dict(), "volts": v_stats.as_dict()}
