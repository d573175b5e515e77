"""The HDF5 session recorder (schema in docs/hdf5-schema.md and DESIGN.md).

Crash safety follows the SWMR recipe: the file is created with ``libver="latest"``,
every dataset and attribute is created, SWMR is switched on, then every block is
written by resize + write + flush. A reader can open the file while it is written
(``h5py.File(path, "r", libver="latest", swmr=True)``); after a crash it holds every
flushed block and ``status = "recording"``. :meth:`SessionRecorder.close` leaves SWMR
mode and writes the final ``status`` and ``abort_reason``.
"""
from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

import h5py
import numpy as np

FORMAT = "rig-session"
FORMAT_VERSION = 1
EVENT_DTYPE = np.dtype([("time_s", "f8"), ("kind", "S16"), ("detail", "S240")])


class RecorderError(OSError):
    """Writing the session file failed (disk full, permissions, ...)."""


class SessionRecorder:
    """Writes one session file; ``attrs``: root attributes (DESIGN.md), ``ai_meta``: per-channel
    arrays ``names``, ``units``, ``sensitivity_v_per_unit``, ``locations`` (+ extras)."""

    def __init__(self, path: str | Path, attrs: dict, ai_meta: dict, ao_names: list[str],
                 chunk_samples: int = 2000):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.f = h5py.File(self.path, "w", libver="latest")
        except OSError as exc:
            raise RecorderError(f"{self.path}: cannot create session file: {exc}") from None
        f = self.f
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["status"] = "recording"
        f.attrs["abort_reason"] = ""
        f.attrs["created_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        for key, value in attrs.items():
            f.attrs[key] = value if not isinstance(value, dict) else json.dumps(value)
        n_ai = len(ai_meta["names"])
        chunk = max(1, int(chunk_samples))
        self.ai = f.create_dataset("ai", (0, n_ai), maxshape=(None, n_ai), dtype="f4", chunks=(chunk, n_ai))
        for key, value in ai_meta.items():
            self.ai.attrs[key] = value
        self.ao = f.create_dataset("ao", (0, len(ao_names)), maxshape=(None, len(ao_names)), dtype="f4",
                                   chunks=(chunk, len(ao_names)))
        self.ao.attrs["names"] = ao_names
        self.ao.attrs["units"] = ["V"] * len(ao_names)
        self.exc = f.create_dataset("excitation", (0, 2), maxshape=(None, 2), dtype="f8", chunks=(chunk, 2))
        self.exc.attrs["names"] = ["front", "rear"]
        self.exc.attrs["units"] = ["m", "m"]
        self.events = f.create_dataset("events", (0,), maxshape=(None,), dtype=EVENT_DTYPE, chunks=(64,))
        f.swmr_mode = True
        self.closed = False

    def _append(self, ds: h5py.Dataset, start: int, data: np.ndarray) -> None:
        end = start + len(data)
        if end > ds.shape[0]:
            ds.resize(end, axis=0)
        ds[start:end] = data
        ds.flush()

    def write_input(self, start: int, volts: np.ndarray) -> None:
        """Write AI volts (n, n_ai) at sample ``start``; flushed."""
        try:
            self._append(self.ai, start, volts)
        except (OSError, ValueError) as exc:
            raise RecorderError(f"{self.path}: write failed: {exc}") from None

    def write_output(self, start: int, volts: np.ndarray, z0_m: np.ndarray) -> None:
        """Write commanded AO volts (n, n_ao) and excitation z0 (n, 2) at sample ``start``; flushed."""
        try:
            self._append(self.ao, start, volts)
            self._append(self.exc, start, z0_m)
        except (OSError, ValueError) as exc:
            raise RecorderError(f"{self.path}: write failed: {exc}") from None

    def event(self, time_s: float, kind: str, detail: str = "") -> None:
        rec = np.array([(time_s, kind.encode()[:16], detail.encode("utf-8")[:240])], dtype=EVENT_DTYPE)
        try:
            self._append(self.events, self.events.shape[0], rec)
        except (OSError, ValueError) as exc:
            raise RecorderError(f"{self.path}: event write failed: {exc}") from None

    def truncate(self, n_samples: int) -> None:
        """Make /ai, /ao and /excitation exactly ``n_samples`` long (the common recorded length)."""
        for ds in (self.ai, self.ao, self.exc):
            if ds.shape[0] != n_samples:
                ds.resize(n_samples, axis=0)
                ds.flush()

    def close(self, status: str, abort_reason: str = "", extra_attrs: dict | None = None) -> None:
        """Close SWMR mode, then reopen to set the final status; never raises twice."""
        if self.closed:
            return
        self.closed = True
        try:
            self.f.flush()
        finally:
            self.f.close()
        with h5py.File(self.path, "r+", libver="latest") as f:
            f.attrs["status"] = status
            f.attrs["abort_reason"] = abort_reason
            for key, value in (extra_attrs or {}).items():
                f.attrs[key] = value if not isinstance(value, dict) else json.dumps(value)


def read_status(f: h5py.File) -> str:
    """The session status attribute as text ("recording", "completed", "aborted")."""
    value = f.attrs.get("status", b"")
    if isinstance(value, bytes):
        value = value.decode("ascii", "replace")
    return str(value).strip()
