"""The HDF5 session recorder (schema in docs/hdf5-schema.md).

Crash safety follows the SWMR recipe: the file is created in the oldest format SWMR
allows (:data:`LIBVER`, HDF5 1.10, so that HDF5 1.10/1.12/1.14 tools, MATLAB and HDFView
read it), every dataset, dimension scale and attribute is created, SWMR is switched on,
then the blocks are written by resize + write (every chunk carries a Fletcher-32
checksum, so corrupt data is detected on reading): they are queued in memory and written, one
resize + write per dataset, and the file flushed, on a wall-clock basis:
after a data write once ``flush_interval_s`` (:data:`FLUSH_INTERVAL_S`, 0.5 s) has passed since
the last flush or :data:`UNFLUSHED_MAX_BYTES` are waiting (so the disk reserve below still covers
what one flush puts on disk), before a dataset would hold more than one chunk of rows beyond what
is on disk (a failed write then leaves its shape at most one chunk past its stored data, as one
block did when every block was flushed), after every event, and at the end (``flush_interval_s = 0``: after every write).
A reader can open the file while it is
written (``h5py.File(path, "r", libver="latest", swmr=True)``) and sees it as of the last flush;
after a crash (even SIGKILL) it holds every flushed block, so at most the last flush interval is
lost, and ``status = "recording"`` (``rig recover`` makes it a plain file again).
:meth:`SessionRecorder.close` leaves SWMR mode and writes the final ``status`` and
``abort_reason``.

Disk space (:mod:`rig.disk_reserve`): a *reserve file* ``<file>.reserve`` of ``reserve_bytes``
is allocated beside the session file at the start. When the free space falls below half the
reserve (another process filled the disk, or the file-size limit is near) the write that
noticed it raises :class:`DiskFullError` once (the session aborts); the reserve file then gives
its space back in pieces, just before the ramp-down writes and the final status need it. Once a
data write has been dropped no later data write is made, so a file never has a hole: it ends
where it is contiguous (``n_samples_recorded``).
"""
from __future__ import annotations

import datetime as _dt
import json
import re
import time
from pathlib import Path

import h5py
import numpy as np

# the errors are the recorder's too: ``from rig.recorder import DiskFullError, RecorderError``
from rig.disk_reserve import DEFAULT_RESERVE_BYTES, ROOM_PER_WRITE_BYTES, DiskFullError, DiskReserve, RecorderError

FORMAT = "rig-session"
FORMAT_VERSION = 2  # 2: HDF5 1.10 format, dimension scales, NaN fill (docs/hdf5-schema.md)
LIBVER = ("v110", "v110")  # the lowest format SWMR allows; HDF5 1.10 readers open it
EVENT_DTYPE = np.dtype([("time_s", "f8"), ("kind", "S16"), ("detail", "S240")])


FLUSH_INTERVAL_S = 0.5  # wall seconds between flushes of the data writes (crash loss at most this)
UNFLUSHED_MAX_BYTES = ROOM_PER_WRITE_BYTES // 2  # flush sooner than FLUSH_INTERVAL_S past this much data
_POISONED: list = []  # h5py files whose write failed: never touched again (closing them can crash libhdf5)


def _hdf5_cause(exc: Exception) -> str:
    """One line from a libhdf5 error: the OS error message if there is one."""
    text = str(exc)
    m = re.search(r"errno = (\d+), error message = '([^']*)'", text)
    if m:
        return f"{m.group(2)} (errno {m.group(1)})"
    return text.splitlines()[0][:160] if text else type(exc).__name__


def _facts(ds: h5py.Dataset) -> tuple[str, int, int, tuple, bool]:
    """``(name, rows per chunk (0: contiguous), bytes per value, shape of one row, numbers (not records))``."""
    return ds.name, ds.chunks[0] if ds.chunks else 0, ds.dtype.itemsize, tuple(ds.shape[1:]), ds.dtype.fields is None


class SessionRecorder:
    """Writes one session file; ``attrs``: root attributes (docs/hdf5-schema.md), ``ai_meta``:
    per-channel arrays ``names``, ``units``, ``sensitivity_v_per_unit``, ``locations`` (+ extras).

    ``reserve_bytes``: the space kept for the ramp-down and the final status, held by the
    reserve file (0 = no guard); ``io_hook(start_sample)``: called before every data write
    (the simulated slow disk); ``flush_interval_s``: wall seconds between flushes of the data
    writes (0 = flush every write; see the module docstring). After a failed write the file is
    never touched again (``poisoned``); the final status then goes to the side file
    ``<file>.status.txt``."""

    def __init__(self, path: str | Path, attrs: dict, ai_meta: dict, ao_names: list[str],
                 chunk_samples: int = 2000, reserve_bytes: int = DEFAULT_RESERVE_BYTES, io_hook=None,
                 flush_interval_s: float = FLUSH_INTERVAL_S):
        self.path = Path(path)
        self._facts: dict[int, tuple] = {}  # id(dataset) -> _Facts.of(dataset)
        self.flush_interval_s = max(0.0, float(flush_interval_s))
        self.n_flushes = 0  # flushes of the file after data writes or events (for the benchmarks)
        self._last_flush = time.monotonic()
        self._unflushed_bytes = 0
        self._waiting_rows: dict[str, int] = {}  # rows queued since the last flush, per dataset
        self._pending: dict[str, tuple] = {}  # dataset name -> (dataset, first row, [arrays]) not yet written
        self._length: dict[str, int] = {}  # rows of each time series, queued ones included
        self._stored: dict[str, int] = {}  # rows each dataset has in the file (its shape)
        self.reserve = DiskReserve(self.path, reserve_bytes)
        self.reserve_bytes = self.reserve.reserve_bytes
        self.io_hook = io_hook
        self.closed = False
        self.poisoned = False
        self.dropped_writes = 0
        self._pending_full: DiskFullError | None = None
        self.close_error = ""
        self.fs = float(attrs.get("sample_rate_hz", 1.0)) or 1.0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecorderError(f"{self.path}: cannot create session file: {exc}") from None
        self.reserve.allocate()
        try:
            self.f = h5py.File(self.path, "w", libver=LIBVER)
        except (OSError, ValueError) as exc:
            self.reserve.release()
            raise RecorderError(f"{self.path}: cannot create session file: {exc}") from None
        try:
            self._create(attrs, ai_meta, ao_names, chunk_samples)
        except Exception as exc:  # noqa: BLE001 - no half-written file is left behind
            try:
                self.f.close()
            finally:
                self.path.unlink(missing_ok=True)
                self.reserve.release()
            raise RecorderError(f"{self.path}: cannot create session file: {type(exc).__name__}: {exc}") from None
        if self.reserve.too_little_to_start():
            self.f.close()
            self.path.unlink(missing_ok=True)
            self.reserve.release()
            raise DiskFullError(f"{self.path}: less than {self.reserve_bytes / 1e6:.1f} MB free: not starting")

    def _create(self, attrs: dict, ai_meta: dict, ao_names: list[str], chunk_samples: int) -> None:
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

        def series(name, width, dtype):
            return f.create_dataset(name, (0, width), maxshape=(None, width), dtype=dtype, chunks=(chunk, width),
                                    fletcher32=True, fillvalue=np.nan)

        self.ai = series("ai", n_ai, "f4")
        for key, value in ai_meta.items():
            self.ai.attrs[key] = value
        self.ao = series("ao", len(ao_names), "f4")
        self.ao.attrs["names"] = ao_names
        self.ao.attrs["units"] = ["V"] * len(ao_names)
        self.exc = series("excitation", 2, "f8")
        self.exc.attrs["names"] = ["front", "rear"]
        self.exc.attrs["units"] = ["m", "m"]
        self.events = f.create_dataset("events", (0,), maxshape=(None,), dtype=EVENT_DTYPE, chunks=(64,),
                                       fletcher32=True)
        # Dimension scales (netCDF-4 style coordinates): time, channel names, bogie, event number
        self.time = f.create_dataset("time", (0,), maxshape=(None,), dtype="f8", chunks=(chunk,), fletcher32=True)
        self.time.attrs["units"] = "s"
        self.time.attrs["long_name"] = "time since the start of the session (sample index / sample_rate_hz)"
        labels = h5py.string_dtype()
        coords = {"ai_channel": [str(x) for x in ai_meta["names"]], "ao_channel": [str(x) for x in ao_names],
                  "bogie": ["front", "rear"]}
        scales = {name: f.create_dataset(name, data=np.array(values, dtype=object), dtype=labels)
                  for name, values in coords.items()}
        self.event_index = f.create_dataset("event", (0,), maxshape=(None,), dtype="i8", chunks=(64,))
        for name, ds in (("time", self.time), ("event", self.event_index), *scales.items()):
            ds.make_scale(name)
        for ds, second in ((self.ai, "ai_channel"), (self.ao, "ao_channel"), (self.exc, "bogie")):
            ds.dims[0].attach_scale(self.time)
            ds.dims[0].label = "time"
            ds.dims[1].attach_scale(scales[second])
            ds.dims[1].label = second
        self.events.dims[0].attach_scale(self.event_index)
        self.events.dims[0].label = "event"
        # each dataset's name, rows per chunk and bytes per value, asked of h5py once (every block uses them)
        self._facts = {id(ds): _facts(ds) for ds in (self.ai, self.ao, self.exc, self.time, self.events,
                                                      self.event_index)}
        f.flush()
        f.swmr_mode = True

    @property
    def low_space(self) -> bool:
        """The free space has fallen below half the reserve (the session is ending)."""
        return self.reserve.low_space

    def _guard(self) -> bool:
        """Check the free space before a data write; False: drop it (and every later one).

        The first time less than half the reserve is free, :class:`DiskFullError` is raised
        (after this write is stored). From then on the reserve file gives its space back
        piece by piece, just before the writes that need it (:meth:`DiskReserve.make_room`)."""
        if self.poisoned or self.closed or self.dropped_writes:
            self.dropped_writes += bool(self.dropped_writes)
            return False
        if not self.reserve_bytes:
            return True
        room = self.reserve.room()
        crossed = self.reserve.crossed(room)
        room = self.reserve.make_room(room)
        if crossed is not None:
            raise crossed
        if room < ROOM_PER_WRITE_BYTES / 2:  # the reserve is used up too (the file-size limit, ...)
            self.dropped_writes += 1
            return False
        return True

    def _facts_of(self, ds: h5py.Dataset) -> tuple[str, int, int, tuple, bool]:
        """:func:`_facts` of one of the file's datasets (asked of h5py once)."""
        facts = self._facts.get(id(ds))
        return facts if facts is not None else _facts(ds)

    def _append(self, ds: h5py.Dataset, start: int, data: np.ndarray) -> None:
        """Queue rows ``start..`` of a time series; written to the file (one resize + write per
        dataset) by the next :meth:`flush`, which comes before the queue holds more than one chunk."""
        name, chunk_rows, itemsize, _, _ = self._facts_of(ds)
        waiting = self._waiting_rows.get(name, 0)
        pending = self._pending.get(name)
        if pending is not None and start != pending[1] + waiting:  # not contiguous: write the queue out
            self._write_out(name)
        if waiting and chunk_rows and waiting + len(data) > chunk_rows:
            self.flush()  # at most one chunk of rows beyond what is on disk (a failed write loses no more)
            waiting = 0
        pending = self._pending.setdefault(name, (ds, int(start), []))
        pending[2].append(np.asarray(data))
        self._length[name] = max(self._length.get(name, 0), int(start) + len(data))
        self._unflushed_bytes += int(np.size(data)) * itemsize
        self._waiting_rows[name] = self._waiting_rows.get(name, 0) + len(data)

    def _write_out(self, name: str | None = None) -> None:
        """Write the queued rows of one dataset (all: ``None``) to the file: resize + write."""
        for key in ([name] if name is not None else list(self._pending)):
            ds, start, parts = self._pending.pop(key)
            self._waiting_rows.pop(key, None)
            self._put_now(ds, start, parts[0] if len(parts) == 1 else np.concatenate(parts))

    def _put_now(self, ds: h5py.Dataset, start: int, data: np.ndarray) -> None:
        end = start + len(data)
        name, _, _, row_shape, numeric = self._facts_of(ds)
        try:
            if end > self._stored.get(name, 0):
                ds.id.set_extent((end, *row_shape))  # ds.resize(end, axis=0) without its checks
                self._stored[name] = end
            if numeric:  # numbers: the rows straight to libhdf5, which converts them to the
                data = np.ascontiguousarray(data)  # dataset's type as ``ds[start:end] = data`` has it do
                space = ds.id.get_space()
                space.select_hyperslab((start,) + (0,) * (data.ndim - 1), data.shape)
                ds.id.write(h5py.h5s.create_simple(data.shape), space, data)
            else:
                ds[start:end] = data
        except Exception as exc:  # noqa: BLE001 - libhdf5 raises RuntimeError/OSError/ValueError on a failed write
            self._fail(exc)

    def n_rows(self) -> int:
        """Samples in both /ai and /ao (what the session recorded), the queued rows written out
        first (0 after a failed write)."""
        if self.poisoned:
            return 0
        try:
            self._write_out()
        except RecorderError:
            return 0
        return int(min(self.ai.shape[0], self.ao.shape[0]))

    def _fail(self, exc: Exception) -> None:
        self.poisoned = True
        _POISONED.append(self.f)
        self.reserve.release()
        raise RecorderError(f"{self.path}: write failed: {_hdf5_cause(exc)}") from None

    def flush(self, force: bool = True) -> None:
        """Write the queued rows out and flush the file (every dataset's data and metadata) to the
        OS; ``force=False``: only if ``flush_interval_s`` has passed since the last flush (or
        :data:`UNFLUSHED_MAX_BYTES` are queued)."""
        now = time.monotonic()
        if (not force and now - self._last_flush < self.flush_interval_s
                and self._unflushed_bytes < UNFLUSHED_MAX_BYTES):
            return
        self._space_before_flush()
        self._write_out()
        try:
            self.f.flush()
        except Exception as exc:  # noqa: BLE001 - a deferred write may fail here (disk full, ...)
            self._fail(exc)
        self._last_flush = now
        self._unflushed_bytes = 0
        self._waiting_rows.clear()
        self.n_flushes += 1

    def _space_before_flush(self) -> None:
        """The free space is checked when a block is queued, but the disk can fill before the
        queue is written: check again just before, with the same threshold; crossing it frees
        reserve room for this write and the ramp-down, and the next data write raises
        :class:`DiskFullError` (the session aborts with "disk full")."""
        if not self.reserve_bytes or self.poisoned or self.closed or self.dropped_writes:
            return
        room = self.reserve.room()
        self._pending_full = self._pending_full or self.reserve.crossed(room)
        if self.low_space:
            self.reserve.make_room(room)

    def _write(self, pairs: list, start: int) -> None:
        if self.io_hook is not None:
            self.io_hook(start)
        crossed = None
        try:
            ok = self._guard()
        except DiskFullError as exc:
            ok, crossed = True, exc
        if ok:
            for ds, data in pairs:
                self._append(ds, start, data)
            end = start + len(pairs[0][1])
            t0 = self._length.get(self._facts_of(self.time)[0], 0)
            if end > t0:
                self._append(self.time, t0, np.arange(t0, end) / self.fs)
            self.flush(force=False)
        crossed = crossed or self._pending_full
        self._pending_full = None
        if crossed is not None:
            raise crossed

    def write_input(self, start: int, volts: np.ndarray) -> None:
        """Write AI volts (n, n_ai) at sample ``start``; flushed within ``flush_interval_s``."""
        self._write([(self.ai, volts)], start)

    def write_output(self, start: int, volts: np.ndarray, z0_m: np.ndarray) -> None:
        """Write commanded AO volts (n, n_ao) and excitation z0 (n, 2) at sample ``start``; flushed
        within ``flush_interval_s``."""
        self._write([(self.ao, volts), (self.exc, z0_m)], start)

    def event(self, time_s: float, kind: str, detail: str = "") -> None:
        rec = np.array([(time_s, kind.encode()[:16], detail.encode("utf-8")[:240])], dtype=EVENT_DTYPE)
        if self.poisoned or self.closed:
            return
        if self.reserve_bytes and not self.low_space:  # the disk may fill between data writes too
            try:
                self._guard()
            except DiskFullError as exc:
                self._pending_full = exc  # raised by the next data write (the session aborts)
        k = self.events.shape[0]
        self._put_now(self.events, k, rec)
        self._put_now(self.event_index, k, np.array([k]))
        self.flush()  # events are rare and tell why a session ended: on disk at once

    def truncate(self, n_samples: int) -> None:
        """Shorten /ai, /ao, /excitation and /time to at most ``n_samples``."""
        if self.poisoned:
            return
        self.flush()
        for ds in (self.ai, self.ao, self.exc, self.time):
            if ds.shape[0] > n_samples:
                ds.resize(n_samples, axis=0)
            self._stored[ds.name] = min(self._stored.get(ds.name, 0), int(n_samples))
            self._length[ds.name] = min(self._length.get(ds.name, 0), int(n_samples))
        self.flush()

    def close(self, status: str, abort_reason: str = "", extra_attrs: dict | None = None) -> None:
        """Leave SWMR mode, then reopen to set the final status; never raises.

        If that fails (or a write failed before), ``close_error`` tells why and the status and
        reason are written to ``<file>.status.txt`` instead (the file keeps ``status = "recording"``
        until ``rig recover``)."""
        if self.closed:
            return
        self.closed = True
        self.reserve.release()  # its space is for the final status
        if not self.poisoned:
            try:
                self._write_out()
                self.f.flush()
                self.f.close()
                with h5py.File(self.path, "r+", libver=LIBVER) as f:
                    f.attrs["status"] = status
                    f.attrs["abort_reason"] = abort_reason
                    for key, value in (extra_attrs or {}).items():
                        f.attrs[key] = value if not isinstance(value, dict) else json.dumps(value)
                return
            except Exception as exc:  # noqa: BLE001
                self.close_error = f"cannot write the final status: {str(exc).splitlines()[0][:160]}"
        else:
            self.close_error = "a write failed: the file holds the blocks flushed before it"
        try:
            side = self.path.with_name(self.path.name + ".status.txt")
            side.write_text(f"status = {status}\nabort_reason = {abort_reason}\nnote = {self.close_error}\n")
        except OSError:
            pass


def read_status(f: h5py.File) -> str:
    """The session status attribute as text ("recording", "completed", "aborted")."""
    value = f.attrs.get("status", b"")
    if isinstance(value, bytes):
        value = value.decode("ascii", "replace")
    return str(value).strip()
