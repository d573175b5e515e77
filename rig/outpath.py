"""Output paths that never lose data: no silent overwrite, one writer per session file.

* :func:`refuse_existing_file` / :func:`refuse_existing_results`: an existing ``--out`` (a
  session file, or an output folder that holds earlier results) is refused with one line
  naming the path and ``--overwrite`` (exit 2).
* :class:`WriterLock`: an exclusive lock (``filelock``, released by the kernel when the
  process dies) on ``<file>.lock`` held for the whole session; the holder's pid is kept in
  ``<file>.lock.pid`` so a second writer (or ``rig recover``) is refused naming it. A lock
  file left by a dead process is taken over (its kernel lock is gone with the process).
* :class:`SessionOutput`: with ``--overwrite`` on an existing file the new session is written
  to ``<stem>.new-<pid>.h5`` beside it and renamed over the old file only when the session has
  completed; an aborted or failed session leaves the old file untouched and keeps the new,
  aborted file under its temporary name (docs/hdf5-schema.md, "Overwriting").
"""
from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path

import filelock

from rig.config import ConfigError


class OutputExistsError(ConfigError):
    """The output exists and --overwrite was not given (exit 2)."""


class LockedError(ConfigError):
    """Another live process writes this session file (exit 2)."""


def default_session_name(now: _dt.datetime | None = None, pid: int | None = None) -> str:
    """``session-<date>-<time>-<pid>.h5``: unique also for runs started in the same second."""
    stamp = (now or _dt.datetime.now()).strftime("%Y%m%d-%H%M%S")
    return f"session-{stamp}-{os.getpid() if pid is None else pid}.h5"


def refuse_existing_file(path: Path, overwrite: bool, flag: str = "--out") -> None:
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise OutputExistsError(f"{flag} {path}: already exists; pass --overwrite to replace it "
                                f"(the old file is kept until the new session has completed)")
    if path.is_dir():
        raise OutputExistsError(f"{flag} {path}: is a folder, not a session file")


def refuse_existing_results(folder: Path, overwrite: bool, flag: str = "--out") -> None:
    """An output folder that exists and holds anything is refused unless ``overwrite``."""
    if folder.is_dir() and not overwrite and any(folder.iterdir()):
        raise OutputExistsError(f"{flag} {folder}: holds earlier results; pass --overwrite to replace them "
                                f"(or choose another folder)")


def _pid_alive(pid: int) -> bool:
    try:
        import psutil

        return psutil.pid_exists(pid)
    except ImportError:  # pragma: no cover - psutil is a dependency
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


def lock_paths(path: Path) -> tuple[Path, Path]:
    """(lock file, pid file) of a session file."""
    return path.with_name(path.name + ".lock"), path.with_name(path.name + ".lock.pid")


def read_holder(path: Path) -> int | None:
    """The pid recorded by the (last) writer of ``path``, or None."""
    try:
        return int(lock_paths(path)[1].read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def dead_writer(path: str | Path) -> int | None:
    """The pid of ``path``'s last writer if it left its pid file and is no longer running, else None.

    Reads the pid file only and never takes the lock (for readers such as the viewer, which must
    not get in a starting writer's way). A pid reused by another process counts as running."""
    pid = read_holder(Path(path))
    return pid if pid is not None and pid != os.getpid() and not _pid_alive(pid) else None


class WriterLock:
    """Exclusive writer lock of one session file (see the module docstring).

    ``acquire`` raises :class:`LockedError` naming the holder's pid; ``stale_pid`` is the pid of
    a dead writer whose lock was taken over (None if there was none)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.lock_file, self.pid_file = lock_paths(self.path)
        self._lock = filelock.FileLock(str(self.lock_file), timeout=0)
        self.stale_pid: int | None = None
        self.held = False

    def acquire(self) -> "WriterLock":
        self.lock_file.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._lock.acquire(timeout=0)
        except filelock.Timeout:
            holder = read_holder(self.path)
            who = f"process {holder}" if holder is not None else "another process"
            raise LockedError(f"{self.path}: being written by {who} (lock {self.lock_file.name}); "
                              f"wait for it to finish or choose another --out") from None
        previous = read_holder(self.path)
        if previous is not None and previous != os.getpid() and not _pid_alive(previous):
            self.stale_pid = previous
        tmp = self.pid_file.with_name(self.pid_file.name + f".{os.getpid()}")
        tmp.write_text(f"{os.getpid()}\n")
        tmp.replace(self.pid_file)
        self.held = True
        return self

    def release(self) -> None:
        """Remove the pid and lock files (while still holding the lock), then unlock."""
        if not self.held:
            return
        self.held = False
        for p in (self.pid_file, self.lock_file):
            try:
                p.unlink(missing_ok=True)
            except OSError:
                pass
        try:
            self._lock.release(force=True)
        except Exception:  # noqa: BLE001 - unlocking never stops the shutdown
            pass

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def is_locked(path: str | Path) -> int | None:
    """The pid of a live writer holding ``path``'s lock, -1 if held by an unknown process, else None."""
    lock = WriterLock(path)
    if not lock.lock_file.exists():
        return None
    try:
        lock._lock.acquire(timeout=0)
    except filelock.Timeout:
        holder = read_holder(Path(path))
        return holder if holder is not None else -1
    except OSError:
        return None
    lock._lock.release(force=True)
    return None


class SessionOutput:
    """Where one ``rig run`` writes: locks ``final`` (and the temporary file), decides the
    path the recorder writes (``write_path``) and moves it into place at the end."""

    def __init__(self, final: str | Path, overwrite: bool = False):
        self.final = Path(final)
        holder = is_locked(self.final)  # a live writer first: its pid says more than "exists"
        if holder is not None:
            who = f"process {holder}" if holder > 0 else "another process"
            raise LockedError(f"{self.final}: being written by {who} (lock {self.final.name}.lock); "
                              f"wait for it to finish or choose another --out")
        refuse_existing_file(self.final, overwrite)
        self.replacing = self.final.exists()
        self.write_path = (self.final.with_name(f"{self.final.stem}.new-{os.getpid()}{self.final.suffix}")
                           if self.replacing else self.final)
        self._new_dirs = [d for d in self.final.parents if not d.exists()]  # innermost first
        self._locks = [WriterLock(self.final)]
        if self.write_path != self.final:
            self._locks.append(WriterLock(self.write_path))

    @property
    def stale_pid(self) -> int | None:
        return self._locks[0].stale_pid

    def acquire(self) -> "SessionOutput":
        for lock in self._locks:
            try:
                lock.acquire()
            except LockedError:
                self.release()
                raise
        if not self.replacing and self.final.exists():  # appeared between the check and the lock
            self.release()
            raise OutputExistsError(f"--out {self.final}: already exists; pass --overwrite to replace it")
        return self

    def finish(self, status: str) -> tuple[Path, str]:
        """Put the file in place; returns (path of the new session file, one line for the user or "")."""
        if not self.replacing:
            return self.final, ""
        if status == "completed" and self.write_path.exists():
            os.replace(self.write_path, self.final)
            side = self.write_path.with_name(self.write_path.name + ".status.txt")
            if side.exists():
                os.replace(side, self.final.with_name(self.final.name + ".status.txt"))
            return self.final, f"replaced {self.final} (--overwrite)"
        if not self.write_path.exists():
            return self.final, f"{self.final} left unchanged (the new session did not start)"
        return self.write_path, (f"{self.final} left unchanged (the new session did not complete); "
                                 f"the new, {status} session is in {self.write_path}")

    def release(self) -> None:
        """Drop the locks; folders this run created and left empty (a session refused after the
        lock, e.g. by the backend's options) are removed again: no half-made output."""
        for lock in reversed(self._locks):
            lock.release()
        for d in self._new_dirs:
            try:
                d.rmdir()  # only if empty
            except OSError:
                break
