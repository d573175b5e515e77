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

#: samples synthesised at once for the small blocks of a session (:meth:`DriveSource.block`):
#: 2 s at 2 kHz; a few hundred kB of drive held, whatever the session's length
READ_AHEAD_SAMPLES = 4096
#: a drive-limit pass (:meth:`DriveSource.scan`) over at most this many samples keeps the drive it
#: synthesised for the session (2^18: 131 s at 2 kHz, 8 MB of z0 and volts)
KEEP_SCAN_SAMPLES = 1 << 18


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
        self._ahead: tuple[int, np.ndarray, np.ndarray] | None = None  # (start, z0, volts) read ahead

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
        """``(z0 (n, 2) m, volts (n, 2) V)`` of samples ``start .. start + n - 1`` (new arrays).

        Small blocks inside the session are cut from a read-ahead span of
        :data:`READ_AHEAD_SAMPLES` synthesised at once: the samples are the same (every kind is
        block-size independent, bit for bit, and the drive law and the fades act sample by
        sample), the fixed cost of one synthesis is paid once per span instead of once per block; after
        a :meth:`scan` of a short session they are cut from the drive the scan kept."""
        ahead = self._ahead
        if n_samples <= 0 or ahead is None or not ahead[0] <= start <= start + n_samples <= ahead[0] + len(ahead[1]):
            if not 0 < n_samples < READ_AHEAD_SAMPLES or start < 0 or start + n_samples > self.n_samples:
                return self._synthesise(start, n_samples)
            span = min(READ_AHEAD_SAMPLES, self.n_samples - start)
            ahead = self._ahead = (start, *self._synthesise(start, span))
        i = start - ahead[0]
        return ahead[1][i:i + n_samples].copy(), ahead[2][i:i + n_samples].copy()

    def _synthesise(self, start: int, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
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
        """Stream the whole session once through a fresh copy (this one's samples are untouched); each
        ``consumer(start, z0, volts)`` sees every block in order. Returns the exact statistics
        ``{"z0_m": {...}, "volts": {...}}`` (rms, peak, crest factor per column).

        A session of at most :data:`KEEP_SCAN_SAMPLES` keeps what the pass synthesised: this source's
        :meth:`block` then cuts its blocks from it (the same samples, bit for bit: the fresh copy
        is the description round trip) instead of synthesising the drive a second time."""
        keep = 0 < self.n_samples <= KEEP_SCAN_SAMPLES
        if keep:
            z_all, v_all = np.empty((self.n_samples, 2)), np.empty((self.n_samples, 2))

            def kept(start: int, z0: np.ndarray, volts: np.ndarray) -> None:
                z_all[start:start + len(z0)], v_all[start:start + len(volts)] = z0, volts

            consumers = (kept, *consumers)
        stats = scan_blocks(self.fresh().block, self.n_samples, consumers, block_samples)
        if keep:
            self._ahead = (0, z_all, v_all)
        return stats

    def peak_volts(self, block_samples: int = 65536) -> float:
        return float(max(self.scan(block_samples=block_samples)["volts"]["peak"]))
