"""Reading session files: validation against the schema and access in engineering units.

Any problem that makes a file unusable raises :class:`SessionFileError` with one line
naming the file and what is wrong (the CLI turns it into exit status 2).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from rig.recorder import FORMAT, read_status

REQUIRED_ROOT = ("format", "format_version", "status", "sample_rate_hz", "scale_factor", "speed_kmh_full_scale",
                 "track_class", "seed", "config_toml", "backend")
REQUIRED_AI = ("names", "units", "sensitivity_v_per_unit", "locations")


class SessionFileError(ValueError):
    pass


@dataclass
class SessionFile:
    """An opened, validated session file. Arrays are read lazily from ``h5``."""

    path: Path
    h5: h5py.File
    status: str
    attrs: dict
    names: list[str]
    units: list[str]
    sensitivity: np.ndarray
    locations: list[str]
    n_samples: int

    @property
    def sample_rate_hz(self) -> float:
        return float(self.attrs["sample_rate_hz"])

    @property
    def cut_short(self) -> bool:
        return self.status != "completed"

    def channel_index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise SessionFileError(f"{self.path}: no channel {name!r} (channels: {', '.join(self.names)})") from None

    def engineering(self, name: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Samples of one channel in engineering units (volts / sensitivity), shape (n,)."""
        i = self.channel_index(name)
        stop = self.n_samples if stop is None else stop
        return np.asarray(self.h5["ai"][start:stop, i], dtype=float) / self.sensitivity[i]

    def iter_chunks(self, columns: list[int] | None = None, chunk_samples: int = 1 << 17):
        """Yield ``(start, block)`` over the recorded samples; ``block`` (n, n_cols) float64 in
        engineering units (volts / sensitivity) of ``columns`` (default: all /ai columns).

        Reads ``chunk_samples`` rows at a time (rounded to the dataset's chunking), so memory
        does not depend on the file size. A read failure raises :class:`SessionFileError`."""
        ai = self.h5["ai"]
        cols = list(range(len(self.names))) if columns is None else list(columns)
        rows = max(1, int(chunk_samples))
        if ai.chunks:
            rows = max(ai.chunks[0], rows // ai.chunks[0] * ai.chunks[0])
        sens = self.sensitivity[cols]
        all_cols = cols == list(range(ai.shape[1]))
        for start in range(0, self.n_samples, rows):
            stop = min(start + rows, self.n_samples)
            try:
                raw = ai[start:stop] if all_cols or len(cols) > 1 else ai[start:stop, cols[0]][:, None]
            except Exception as exc:  # noqa: BLE001 - h5py raises OSError/RuntimeError/KeyError on damage
                raise SessionFileError(f"{self.path}: cannot read /ai rows {start}-{stop} "
                                       f"({type(exc).__name__}: {str(exc)[:100]})") from None
            block = np.asarray(raw, dtype=float)
            if not all_cols and block.shape[1] != len(cols):
                block = block[:, cols]
            yield start, block / sens

    def json_attr(self, key: str, default=None):
        raw = self.attrs.get(key)
        if raw is None:
            return default
        try:
            return json.loads(raw)
        except (TypeError, ValueError):
            raise SessionFileError(f"{self.path}: attribute {key!r} is not valid JSON") from None

    def close(self) -> None:
        self.h5.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return str(value)


def open_session(path: str | Path) -> SessionFile:
    """Open and validate; works on files being recorded (SWMR) and on cut-short files.

    Files are opened with ``locking=False``: a reader holding an HDF5 file lock would make
    the recorder's final re-open (to write ``status``) fail while a session is recorded."""
    p = Path(path)
    if not p.exists():
        raise SessionFileError(f"{p}: file not found")
    if p.is_dir():
        raise SessionFileError(f"{p}: is a directory, not a session file")
    try:
        h5 = h5py.File(p, "r", libver="latest", swmr=True, locking=False)
    except (OSError, RuntimeError, ValueError):
        try:
            h5 = h5py.File(p, "r", locking=False)
        except (OSError, RuntimeError, ValueError) as exc:  # h5py raises RuntimeError on a damaged superblock
            first = (str(exc).splitlines() or [type(exc).__name__])[0][:120]
            raise SessionFileError(f"{p}: not a readable HDF5 file ({first})") from None
    try:
        return _validate(p, h5)
    except SessionFileError:
        h5.close()
        raise
    except Exception as exc:  # noqa: BLE001 - corrupt internals surface as many exception types
        h5.close()
        raise SessionFileError(f"{p}: corrupt session file ({type(exc).__name__}: {str(exc)[:120]})") from None


def _validate(p: Path, h5: h5py.File) -> SessionFile:
    attrs = {k: h5.attrs[k] for k in h5.attrs.keys()}
    if _text(attrs.get("format", "")) != FORMAT:
        raise SessionFileError(f"{p}: not a rig session file (root attribute format != {FORMAT!r})")
    missing = [k for k in REQUIRED_ROOT if k not in attrs]
    if missing:
        raise SessionFileError(f"{p}: missing root attribute {missing[0]!r}")
    for name in ("ai", "ao", "excitation"):
        if name not in h5 or not isinstance(h5[name], h5py.Dataset):
            raise SessionFileError(f"{p}: missing dataset /{name}")
    ai = h5["ai"]
    if ai.ndim != 2:
        raise SessionFileError(f"{p}: /ai must be 2-D (samples, channels), has shape {ai.shape}")
    for key in REQUIRED_AI:
        if key not in ai.attrs:
            raise SessionFileError(f"{p}: /ai is missing attribute {key!r}")
    names = [_text(x) for x in ai.attrs["names"]]
    units = [_text(x) for x in ai.attrs["units"]]
    locations = [_text(x) for x in ai.attrs["locations"]]
    sens = np.asarray(ai.attrs["sensitivity_v_per_unit"], dtype=float)
    if not (len(names) == len(units) == len(locations) == sens.size == ai.shape[1]):
        raise SessionFileError(f"{p}: /ai channel attributes do not match its {ai.shape[1]} columns")
    if np.any(~np.isfinite(sens)) or np.any(sens <= 0):
        raise SessionFileError(f"{p}: /ai sensitivity_v_per_unit must be positive")
    fs = float(attrs["sample_rate_hz"])
    if not np.isfinite(fs) or fs <= 0:
        raise SessionFileError(f"{p}: sample_rate_hz must be positive")
    n = int(min(ai.shape[0], h5["ao"].shape[0], h5["excitation"].shape[0]))
    return SessionFile(p, h5, read_status(h5), attrs, names, units, sens, locations, n)
