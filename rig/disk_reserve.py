"""The disk-space guard of the session recorder: a reserve file and the low-space threshold.

A *reserve file* ``<file>.reserve`` of ``reserve_bytes`` really allocated bytes (not a
sparse file) is made beside the session file before recording starts. The recorder asks
:meth:`DiskReserve.crossed` before its writes: the first time the room left for the file
(free space of its file system, and the process's file-size limit) is below half the
reserve, it returns the :class:`DiskFullError` the session must end with. From then on
:meth:`DiskReserve.make_room` gives the reserve's space back in pieces, just before the
writes that need it (the ramp-down and the final status), so that another process filling
the disk - which got "disk full" itself and stopped - does not take it first.
"""
from __future__ import annotations

import errno
import os
from pathlib import Path

try:
    import resource
except ImportError:  # Windows: no file-size limits
    resource = None

DEFAULT_RESERVE_BYTES = 4 * 1024 * 1024
ROOM_PER_WRITE_BYTES = 512 * 1024  # free space wanted before a write (one block of chunks and metadata)


class RecorderError(OSError):
    """Writing the session file failed (disk full, permissions, ...)."""


class DiskFullError(RecorderError):
    """Free space (or the file-size limit) fell below the reserve: the session must end.

    Raised once, by the write that crossed the reserve; that write and the following ones
    (the ramp-down) are still stored in the space of the freed reserve file, so the file
    closes cleanly with its status."""


def headroom_bytes(path: Path, folder: str | None = None) -> float:
    """Bytes the file can still grow: free space of its file system and the process's file-size limit
    (``folder``: ``path``'s folder as a string, if the caller has it at hand)."""
    try:
        st = os.statvfs(folder if folder is not None else path.parent)
        free = float(st.f_bavail) * st.f_frsize
    except OSError:
        free = float("inf")
    if resource is None:
        return free
    try:
        soft, _hard = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY:
            free = min(free, float(soft) - os.path.getsize(path))
    except (OSError, ValueError):
        pass
    return free


def allocate(path: Path, n_bytes: int) -> None:
    """Create ``path`` with ``n_bytes`` of really allocated blocks (not a sparse file)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        if hasattr(os, "posix_fallocate"):
            try:
                os.posix_fallocate(fd, 0, n_bytes)
                return
            except OSError as exc:
                if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, getattr(errno, "ENOTSUP", -1)):
                    raise
        block = b"\0" * (1 << 20)
        left = n_bytes
        while left > 0:
            left -= os.write(fd, block[:min(left, len(block))])
        os.fsync(fd)
    finally:
        os.close(fd)


class DiskReserve:
    """The reserve beside session file ``path``: ``reserve_bytes`` (0 = no guard, every method
    then a no-op). ``low_space``: the threshold has been crossed (once, for good)."""

    def __init__(self, path: Path, reserve_bytes: int):
        self.path = Path(path)
        self.folder = str(self.path.parent)  # where the free space is asked (every data write)
        self.reserve_bytes = max(0, int(reserve_bytes))
        self.reserve_path = self.path.with_name(self.path.name + ".reserve")
        self.left_bytes = self.reserve_bytes
        self.low_space = False

    def allocate(self) -> None:
        """Make the reserve file; :class:`DiskFullError` (not starting) if the space is not there."""
        if not self.reserve_bytes:
            return
        try:
            allocate(self.reserve_path, self.reserve_bytes)
        except OSError as exc:
            self.reserve_path.unlink(missing_ok=True)
            raise DiskFullError(f"{self.path}: cannot reserve {self.reserve_bytes / 1e6:.1f} MB beside the "
                                f"session file ({exc.strerror or exc}): not starting") from None

    def release(self) -> None:
        """Remove the reserve file (its space given back at once)."""
        self.left_bytes = 0
        try:
            self.reserve_path.unlink(missing_ok=True)
        except OSError:
            pass

    def room(self) -> float:
        """Bytes the session file can still grow (:func:`headroom_bytes`)."""
        return headroom_bytes(self.path, self.folder)

    def too_little_to_start(self) -> bool:
        """Less than half the reserve free once the empty file exists: do not start."""
        return bool(self.reserve_bytes) and self.room() < self.reserve_bytes / 2

    def crossed(self, room: float) -> DiskFullError | None:
        """The first time ``room`` (bytes free) is below half the reserve: mark ``low_space`` and
        return the :class:`DiskFullError` to raise; otherwise None."""
        if room >= self.reserve_bytes / 2 or self.low_space:
            return None
        self.low_space = True
        return DiskFullError(f"{self.path}: disk full (less than {self.reserve_bytes / 2e6:.1f} MB left for "
                             f"the file): recording stopped")

    def make_room(self, room: float) -> float:
        """Shrink the reserve file when less than :data:`ROOM_PER_WRITE_BYTES` is free; returns the
        free space (asked again if the reserve shrank)."""
        if room >= ROOM_PER_WRITE_BYTES or not self.left_bytes:
            return room
        self.left_bytes = max(0, self.left_bytes - 2 * ROOM_PER_WRITE_BYTES)
        try:
            if self.left_bytes:
                os.truncate(self.reserve_path, self.left_bytes)
            else:
                self.release()
        except OSError:
            self.left_bytes = 0
        return self.room()
