"""``replay``: play back the recorded drive of an earlier session file.

``[excitation.replay]`` keys:

- ``file``: the earlier session file (relative names: against the session file's folder);
- ``dataset = "excitation"`` (default: the recorded model-scale z0, through this session's
  drive law) or ``"ao"`` (the recorded commanded volts, as they were, quantity volts);
- ``start_s``: where in the recording to begin (default 0).

The recording's sample rate must equal this session's and it must hold ``start_s`` plus
the session's duration, unless it is a periodic record (root attribute ``periodic = true``,
as the drive ``rig run`` saves after a TWR control session, ``<session>-twr-drive.h5``): that
is played over and over for as long as the session lasts, ``start_s`` shifting its phase. Samples are read block by block from the file (read-only,
without a lock, so a file another process records is not disturbed). A replay of ``/ao``
carries the earlier session's fades; this session's fades multiply them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from signals.excitations.base import Excitation, SessionContext, read_table, require

WHERE = "excitation.replay"
SCHEMA = {"file": (str, ...), "dataset": (str, "excitation"), "start_s": (float, 0.0)}
DATASETS = {"excitation": "z0_m", "ao": "volts"}


class ReplayExcitation(Excitation):
    kind = "replay"

    def __init__(self, file: str, dataset: str, sample_rate_hz: float, n_samples: int, start_s: float = 0.0):
        import h5py

        require(dataset in DATASETS, WHERE, f"dataset = {dataset!r}: must be one of {', '.join(DATASETS)}")
        require(start_s >= 0, WHERE, f"start_s = {start_s!r}: must be >= 0")
        self.file, self.dataset = str(Path(file).resolve()), dataset
        self.sample_rate_hz, self.n_samples, self.start_s = float(sample_rate_hz), int(n_samples), float(start_s)
        self.offset = int(round(self.start_s * self.sample_rate_hz))
        if not Path(self.file).is_file():
            raise ValueError(f"{self.file}: replay file not found")
        try:
            self._h5 = h5py.File(self.file, "r", locking=False)
        except OSError as exc:
            raise ValueError(f"{self.file}: not a readable HDF5 session file ({exc})") from None
        try:
            ds = self._h5.get(dataset)
            if not isinstance(ds, h5py.Dataset) or ds.ndim != 2 or ds.shape[1] != 2 or ds.dtype.kind != "f":
                raise ValueError(f"{self.file}: no (n, 2) float dataset /{dataset} to replay")
            fs = float(self._h5.attrs.get("sample_rate_hz", np.nan))
            if fs != self.sample_rate_hz:
                raise ValueError(f"{self.file}: recorded at {fs:g} Hz, this session runs at {self.sample_rate_hz:g} Hz"
                                 f" (set [session] sample_rate_hz = {fs:g})")
            have = ds.shape[0]
            self.periodic = bool(self._h5.attrs.get("periodic", False))
            self._period = None
            if self.periodic:  # one period, kept in memory (a TWR record: 16,384 x 2 samples)
                if have < 2:
                    raise ValueError(f"{self.file}: periodic /{dataset} holds {have} samples: need at least 2")
                self._period = np.asarray(ds[:], dtype=float)
            elif self.offset + self.n_samples > have:
                raise ValueError(f"{self.file}: /{dataset} holds {have / fs:.6g} s; the session needs "
                                 f"{self.start_s:g} + {self.n_samples / fs:g} s (shorten duration_s)")
            self._ds = ds
        except Exception:
            self._h5.close()
            raise

    @property
    def quantity(self) -> str:  # type: ignore[override]
        return DATASETS[self.dataset]

    @classmethod
    def from_config(cls, table: dict, ctx: SessionContext) -> "ReplayExcitation":
        t = read_table(table, SCHEMA, WHERE)
        return cls(str(ctx.resolve(t["file"])), t["dataset"], ctx.sample_rate_hz, ctx.n_samples, t["start_s"])

    @classmethod
    def from_description(cls, d: dict) -> "ReplayExcitation":
        return cls(d["file"], d["dataset"], d["sample_rate_hz"], d["n_samples"], d["start_s"])

    def describe(self) -> dict:
        return {"kind": self.kind, "quantity": self.quantity, "file": self.file, "dataset": self.dataset,
                "sample_rate_hz": self.sample_rate_hz, "n_samples": self.n_samples, "start_s": self.start_s,
                "source_attrs": {k: _plain(self._h5.attrs[k]) for k in ("session_name", "seed", "created_utc")
                                 if k in self._h5.attrs}}

    def block(self, start: int, n: int) -> np.ndarray:
        x = np.zeros((n, 2))
        lo, hi = start, min(start + n, self.n_samples)
        if hi > lo and self._period is not None:
            x[:hi - lo] = self._period[(self.offset + np.arange(lo, hi)) % len(self._period)]
        elif hi > lo:
            x[:hi - lo] = self._ds[self.offset + lo:self.offset + hi]
        return x

    def close(self) -> None:
        self._h5.close()

    def label(self) -> str:
        how = "periodic replay" if self.periodic else "replay"
        return f"{how} of /{self.dataset} from {Path(self.file).name}"


def _plain(v):
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return v.item() if hasattr(v, "item") else v
