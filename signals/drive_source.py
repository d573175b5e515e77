"""The drive source of a session: an excitation kind + the drive law and its calibration +
the session's fades, in one object the session runner streams from.

``DriveSource.block(start, n)`` returns ``(z0 (n, 2) m, volts (n, 2) V)`` - the contract of
:class:`rig.session.SessionRunner` (any object with this ``block`` can stand in its place,
e.g. a closed-loop controller). For an excitation in metres (``quantity == "z0_m"``)
``volts = calibration.metres_to_volts(z0) * envelope`` (plus the damper term
``dz0/dt * volts_per_metre_per_second`` under the base force law, from the kind's
``block_with_rate``); for one in volts (the pre-test, a
replay of ``/ao``) ``volts = x * envelope`` and ``z0 = calibration.volts_to_metres(x)`` (the
model-scale input the drive stands for). ``z0`` is never faded (``/excitation`` records the
un-ramped input). The envelope is the raised-cosine fade-in and fade-out of ``ramp_s``
(:func:`signals.drive.raised_cosine_envelope`).
"""
from __future__ import annotations

import numpy as np

from signals.calibration import DriveCalibration
from signals.drive import raised_cosine_envelope, scan_blocks
from signals.excitations.base import Excitation


class DriveSource:
    """Streams ``(z0, volts)`` blocks of one session; see the module docstring.

    ``excitation``: any :class:`signals.excitations.base.Excitation`; ``calibration``: the
    drive law; ``ramp_s``: fade length (s)."""

    def __init__(self, excitation: Excitation, calibration: DriveCalibration, ramp_s: float):
        calibration.validate()
        self.excitation, self.calibration, self.ramp_s = excitation, calibration, float(ramp_s)
        self.sample_rate_hz = excitation.sample_rate_hz
        self.n_samples = excitation.n_samples
        self.ramp_samples = int(round(self.ramp_s * self.sample_rate_hz))
        self.volts_per_metre = calibration.volts_per_metre

    @property
    def kind(self) -> str:
        return self.excitation.kind

    @property
    def spec(self):
        """The FRA spec (``signals.drive.ExcitationSpec``) of an ``fra`` excitation, else None."""
        return getattr(self.excitation, "spec", None)

    def envelope(self, start: int, n: int) -> np.ndarray:
        return raised_cosine_envelope(np.arange(start, start + n), self.n_samples, self.ramp_samples)

    def block(self, start: int, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        env = self.envelope(start, n_samples)
        if self.excitation.quantity == "volts":
            x = self.excitation.block(start, n_samples)
            return x / self.volts_per_metre, x * env[:, None]
        if self.calibration.uses_rate:  # the base law: springs and dampers of the primary
            x, rate = self.excitation.block_with_rate(start, n_samples)
            return x, (x * self.volts_per_metre + rate * self.calibration.volts_per_metre_per_second) * env[:, None]
        x = self.excitation.block(start, n_samples)
        return x, x * self.volts_per_metre * env[:, None]

    def predicted_z0_csd(self, frequency_hz: np.ndarray) -> np.ndarray | None:
        """Cross-spectral matrix of the two model-scale z0 inputs (n_f, 2, 2) m^2/Hz, or None."""
        s = self.excitation.predicted_csd(frequency_hz)
        if s is None or self.excitation.quantity == "z0_m":
            return s
        return s / self.volts_per_metre**2

    def predicted_force_csd(self, frequency_hz: np.ndarray) -> np.ndarray | None:
        """Cross-spectral matrix of the two bogie input forces (n_f, 2, 2) N^2/Hz, or None."""
        s = self.excitation.predicted_csd(frequency_hz)
        if s is None:
            return None
        if self.excitation.quantity == "z0_m":
            g = np.abs(self.calibration.volts_per_metre_at(frequency_hz)) ** 2
            v2 = s * np.asarray(g)[:, None, None]
        else:
            v2 = s
        return v2 * self.calibration.newton_per_volt**2

    def describe(self) -> dict:
        """The ``excitation_json`` record: the kind's description, the calibration and the fades."""
        d = {**self.excitation.describe(), "calibration": self.calibration.as_dict(), "ramp_s": self.ramp_s,
             "ramp_shape": "raised cosine"}
        d.setdefault("excitation_dataset", "un-ramped model-scale z0")
        return d

    def fresh(self) -> "DriveSource":
        return DriveSource(self.excitation.fresh(), self.calibration, self.ramp_s)

    def scan(self, consumers=(), block_samples: int = 65536) -> dict:
        """Stream the whole session once through a fresh copy (this one is untouched); each
        ``consumer(start, z0, volts)`` sees every block in order. Returns the exact statistics
        ``{"z0_m": {...}, "volts": {...}}`` (rms, peak, crest factor per column)."""
        return scan_blocks(self.fresh().block, self.n_samples, consumers, block_samples)

    def peak_volts(self, block_samples: int = 65536) -> float:
        return float(max(self.scan(block_samples=block_samples)["volts"]["peak"]))
