"""Reading session files: validation against the schema and access in engineering units.

Any problem that makes a file unusable raises :class:`SessionFileError` with one line
naming the file and what is wrong (the CLI turns it into exit status 2).
"""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from rig.recorder import FORMAT, read_status
from rig.session_checks import (Refused, check_events, check_root, check_storage_is_internal, check_time_series,
                                positive_list, text_list)

REQUIRED_ROOT = ("format", "format_version", "status", "sample_rate_hz", "scale_factor", "speed_kmh_full_scale",
                 "seed", "config_toml", "backend")  # track_class: only the fra excitation has one
REQUIRED_AI = ("names", "units", "sensitivity_v_per_unit", "locations")
PROBE_TIMEOUT_S = 10.0
PROBE_MEMORY_BYTES = 1024**3  # address-space limit of the probe child
# Walks every object and attribute of the file in a child process: libhdf5 can loop forever or
# crash on corrupt metadata, which no exception handler in this process could catch.
_PROBE = """
import sys, h5py
try:
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (int(sys.argv[2]), int(sys.argv[2])))
except (ImportError, ValueError, OSError):
    pass
try:
    f = h5py.File(sys.argv[1], "r", locking=False)
except Exception as exc:
    if "already open for write" not in str(exc):
        raise
    f = h5py.File(sys.argv[1], "r", libver="latest", swmr=True, locking=False)
def attempt(fn):  # a Python-level error (a bad checksum) must not end the walk: the rest may hang
    try:
        return fn()
    except Exception:
        return None
def walk(obj):
    keys = attempt(lambda: list(obj.attrs.keys())) or []
    for k in keys:
        attempt(lambda: obj.attrs[k])
    if isinstance(obj, h5py.Group):
        for k in attempt(lambda: list(obj.keys())) or []:
            child = attempt(lambda: obj[k])
            if child is not None:
                walk(child)
    elif obj.external or obj.is_virtual:
        pass  # refused by the checks in the parent; never read here (a FIFO would block)
    elif obj.shape and obj.shape[0]:
        if obj.chunks:  # every chunk's index entry: a SWMR reader retries bad metadata checksums
            # one walk of the index (chunk_iter); entry by entry only if that fails or is missing:
            # get_chunk_info(i) costs ~1 ms per entry, minutes for the 10^5 chunks of a 2 GB file
            if attempt(lambda: obj.id.chunk_iter(lambda info: None) or True) is None:
                for i in range(min(attempt(obj.id.get_num_chunks) or 0, 2000000)):
                    attempt(lambda: obj.id.get_chunk_info(i))
        attempt(lambda: obj[:1])
        attempt(lambda: obj[-1:])
walk(f)
"""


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
    file_units: list[str] | None = None  # the units as recorded; ``units`` / ``sensitivity`` are SI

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
        """Samples of one channel in SI engineering units (volts / SI sensitivity), shape (n,)."""
        i = self.channel_index(name)
        stop = self.n_samples if stop is None else stop
        try:
            raw = self.h5["ai"][start:stop, i]
        except (OSError, RuntimeError, ValueError) as exc:  # a chunk fails its Fletcher-32 checksum, ...
            raise SessionFileError(f"{self.path}: corrupt data in /ai ({str(exc).splitlines()[0][:120]})") from None
        return np.asarray(raw, dtype=float) / self.sensitivity[i]

    def iter_chunks(self, columns: list[int] | None = None, chunk_samples: int = 1 << 17, start: int = 0,
                    stop: int | None = None):
        """Yield ``(first, block)`` over the recorded samples ``[start, stop)`` (default: all);
        ``block`` (n, n_cols) float64 in engineering units (volts / sensitivity) of ``columns``
        (default: all /ai columns), ``first`` the index of its first sample.

        Reads ``chunk_samples`` rows at a time (rounded to the dataset's chunking), so memory
        does not depend on the file size. A read failure raises :class:`SessionFileError`."""
        ai = self.h5["ai"]
        cols = list(range(len(self.names))) if columns is None else list(columns)
        rows = max(1, int(chunk_samples))
        if ai.chunks:
            rows = max(ai.chunks[0], rows // ai.chunks[0] * ai.chunks[0])
        sens = self.sensitivity[cols]
        all_cols = cols == list(range(ai.shape[1]))
        end = self.n_samples if stop is None else min(int(stop), self.n_samples)
        for a in range(max(int(start), 0), end, rows):
            b = min(a + rows, end)
            try:
                raw = ai[a:b] if all_cols or len(cols) > 1 else ai[a:b, cols[0]][:, None]
            except Exception as exc:  # noqa: BLE001 - h5py raises OSError/RuntimeError/KeyError on damage
                raise SessionFileError(f"{self.path}: cannot read /ai rows {a}-{b} "
                                       f"({type(exc).__name__}: {str(exc)[:100]})") from None
            block = np.asarray(raw, dtype=float)
            if not all_cols and block.shape[1] != len(cols):
                block = block[:, cols]
            yield a, block / sens

    def json_attr(self, key: str, default=None):
        raw = self.attrs.get(key)
        if raw is None:
            return default
        try:
            return json.loads(raw)
        except (TypeError, ValueError, RecursionError):
            raise SessionFileError(f"{self.path}: attribute {key!r} is not valid JSON") from None

    def close(self) -> None:
        self.h5.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def attr_text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return str(value)


def open_session(path: str | Path, probe: bool = True) -> SessionFile:
    """Open and validate; works on files being recorded (SWMR) and on cut-short files.

    Files are opened with ``locking=False``: a reader holding an HDF5 file lock would make
    the recorder's final re-open (to write ``status``) fail while a session is recorded.
    ``probe=False`` skips the walk of the file in a child process (:func:`probe_file`), for
    a file this process has just recorded and closed itself."""
    p = Path(path)
    if not p.exists():
        raise SessionFileError(f"{p}: file not found")
    if p.is_dir():
        raise SessionFileError(f"{p}: is a directory, not a session file")
    if not p.is_file():
        raise SessionFileError(f"{p}: not a regular file (a device or a pipe is not a session file)")
    if probe:
        probe_file(p)
    h5 = open_h5(p)
    try:
        return _to_si(_validate(p, h5))
    except SessionFileError:
        h5.close()
        raise
    except Exception as exc:  # noqa: BLE001 - corrupt internals surface as many exception types
        h5.close()
        raise SessionFileError(f"{p}: corrupt session file ({type(exc).__name__}: {str(exc)[:120]})") from None


def _to_si(sf: SessionFile) -> SessionFile:
    """Normalise every channel to SI (drivers.units): ``units`` become SI units and
    ``sensitivity`` volts per SI unit, so every reader of ``engineering``/``iter_chunks`` gets SI.
    A channel with an unknown or missing unit makes the file unusable (SessionFileError)."""
    from drivers import units

    si_units, si_sens = [], []
    for name, unit, sens in zip(sf.names, sf.units, sf.sensitivity):
        try:
            si_units.append(units.si_unit(unit))
            si_sens.append(units.si_sensitivity(sens, unit))
        except units.UnknownUnitError as exc:
            raise SessionFileError(f"{sf.path}: /ai channel {name!r}: {exc}") from None
    sf.file_units, sf.units = list(sf.units), si_units
    sf.sensitivity = np.asarray(si_sens, dtype=float)
    return sf


def open_h5(p: Path, swmr_first: bool = False) -> h5py.File:
    """Open read-only without file locking: a closed file plainly (a SWMR reader retries failed
    metadata checksums for a long time), a file being written (or left open by a crash) with
    SWMR. ``swmr_first``: try SWMR first (a follower re-opening a file it knows is being written).
    Raises SessionFileError naming ``p``."""
    modes = [{"libver": "latest", "swmr": True}, {}] if swmr_first else [{}, {"libver": "latest", "swmr": True}]
    try:
        return h5py.File(p, "r", locking=False, **modes[0])
    except (OSError, RuntimeError, ValueError) as exc:  # h5py raises RuntimeError on a damaged superblock
        if not swmr_first and not _open_for_write(exc):
            first = (str(exc).splitlines() or [type(exc).__name__])[0][:120]
            raise SessionFileError(f"{p}: not a readable HDF5 file ({first})") from None
    try:
        return h5py.File(p, "r", locking=False, **modes[1])
    except (OSError, RuntimeError, ValueError) as exc2:
        first = (str(exc2).splitlines() or [type(exc2).__name__])[0][:120]
        raise SessionFileError(f"{p}: not a readable HDF5 file ({first})") from None


def _open_for_write(exc: Exception) -> bool:
    """The error of a plain open of a file that a writer holds (SWMR) or left open (crash)."""
    return "already open for write" in str(exc)


def probe_file(p: Path) -> None:
    """Raise SessionFileError if libhdf5 hangs or crashes walking the file (a Python error in the
    child is left to the checks in this process, which give the precise message)."""
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE, str(p), str(PROBE_MEMORY_BYTES)], capture_output=True,
                             timeout=PROBE_TIMEOUT_S, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise SessionFileError(f"{p}: corrupt session file (the HDF5 library hangs reading it)") from None
    except OSError:
        return  # no child process possible here: read it in-process
    if res.returncode < 0:
        raise SessionFileError(f"{p}: corrupt session file (the HDF5 library crashed reading it, "
                               f"signal {-res.returncode})")


def _check_storage(p: Path, ds: h5py.Dataset) -> None:
    """The shape must be backed by stored data: a corrupt shape (2**40 rows) would otherwise be
    read as fill values until memory runs out. One chunk of slack for a file being written."""
    if ds.ndim == 0:
        raise SessionFileError(f"{p}: /{ds.name.lstrip('/')} is a scalar, not a time series")
    if ds.chunks is not None:
        per_chunk_rows = ds.chunks[0]
        chunks_per_row = int(np.prod([-(-s // c) for s, c in zip(ds.shape[1:], ds.chunks[1:])]))
        needed = -(-ds.shape[0] // per_chunk_rows) * chunks_per_row
        stored = ds.id.get_num_chunks()
        ok = needed <= stored + chunks_per_row
    else:
        ok = ds.id.get_storage_size() >= ds.size * ds.dtype.itemsize
    if not ok:
        raise SessionFileError(f"{p}: corrupt session file (/{ds.name.lstrip('/')} claims shape {ds.shape} "
                               f"but holds less data)")


def validate_open_file(p: Path, h5: h5py.File) -> SessionFile:
    """The checks of :mod:`rig.session_checks` (what a session file may contain), then the
    schema; every refusal is one SessionFileError line naming ``p``."""
    try:
        return _validate_schema(p, h5)
    except Refused as exc:
        raise SessionFileError(f"{p}: {exc}") from None


def _validate_schema(p: Path, h5: h5py.File) -> SessionFile:
    attrs = {k: h5.attrs[k] for k in h5.attrs.keys()}
    if _text(attrs.get("format", "")) != FORMAT:
        raise SessionFileError(f"{p}: not a rig session file (root attribute format != {FORMAT!r})")
    missing = [k for k in REQUIRED_ROOT if k not in attrs]
    if missing:
        raise SessionFileError(f"{p}: missing root attribute {missing[0]!r}")
    check_storage_is_internal(h5)
    for name in ("ai", "ao", "excitation"):
        if name not in h5 or not isinstance(h5[name], h5py.Dataset):
            raise SessionFileError(f"{p}: missing dataset /{name}")
        check_time_series(h5, name)
    check_events(h5)
    check_root(attrs)
    ai = h5["ai"]
    for key in REQUIRED_AI:
        if key not in ai.attrs:
            raise SessionFileError(f"{p}: /ai is missing attribute {key!r}")
    n_ch = ai.shape[1]
    names = text_list(ai.attrs["names"], "/ai names", n_ch)
    units = text_list(ai.attrs["units"], "/ai units", n_ch)
    locations = text_list(ai.attrs["locations"], "/ai locations", n_ch)
    sens = positive_list(ai.attrs["sensitivity_v_per_unit"], "/ai sensitivity_v_per_unit", n_ch)
    if "range_v" in ai.attrs:
        positive_list(ai.attrs["range_v"], "/ai range_v", n_ch)
    if len(set(names)) != len(names):
        raise SessionFileError(f"{p}: /ai names are not unique")
    for name in ("ao", "excitation"):
        if "names" in h5[name].attrs:
            text_list(h5[name].attrs["names"], f"/{name} names", h5[name].shape[1])
    for name in ("ai", "ao", "excitation"):
        _check_storage(p, h5[name])
    n = int(min(ai.shape[0], h5["ao"].shape[0], h5["excitation"].shape[0]))
    return SessionFile(p, h5, read_status(h5), attrs, names, units, sens, locations, n)


_text, _validate = attr_text, validate_open_file  # the module's own short names
