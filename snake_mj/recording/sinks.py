"""Where a recording goes: a file that is never lost, a live viewer, or both.

``RecordingFile(target)`` is how a run writes its ``.rrd`` file:

* it takes a lock on the target (``<target>.lock`` beside it, ``fcntl.flock``): a second run that asks
  for the same target while the first is writing gets ``RecordingBusy`` (the command line exits 2);
* the run writes to a partial sibling, ``<stem>.partial-<pid><suffix>`` (e.g. ``slope.partial-4242.rrd``);
  a file already at the target is not touched;
* ``sync()`` pushes what was written to the disk (``fsync``); the recorder calls it every few seconds of
  wall time, so after SIGKILL or a power cut the partial file holds the run up to a few seconds before
  (``snake_mj.rrd.recover`` turns it into a complete file at the target);
* ``commit()`` renames the partial file onto the target (atomically, ``os.replace``) and drops the lock.
  The recorder commits when it closes, whatever the run's end (completed, stopped, interrupted, or an
  exception).

The lock is released by the operating system when the process dies, so a killed run leaves no stale
lock, only its partial file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import socket
from pathlib import Path

try:
    import fcntl
except ImportError:     # not POSIX: no lock (the partial file and the rename still apply)
    fcntl = None

__all__ = ["PARTIAL_RE", "RecordingBusy", "RecordingFile", "lock_path", "partial_files", "port_open"]


class RecordingBusy(OSError):
    """Another process is writing the same recording."""


#: the name of a partial file: ``<stem>.partial-<pid>[-<n>]<suffix>``
PARTIAL_RE = r"\.partial-(\d+)(?:-\d+)?"


def lock_path(target: Path) -> Path:
    return target.with_name(target.name + ".lock")


def partial_files(target) -> list[Path]:
    """The partial files of earlier runs that wrote to ``target`` and did not end (oldest first)."""
    target = Path(target)
    pattern = re.compile(re.escape(target.stem) + PARTIAL_RE + re.escape(target.suffix) + "$")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        return []
    found = [p for p in parent.iterdir() if pattern.match(p.name) and ".backup" not in p.name]
    return sorted(found, key=lambda p: p.stat().st_mtime)


def partial_pid(path: Path) -> int | None:
    m = re.search(PARTIAL_RE, path.name)
    return int(m.group(1)) if m else None


class RecordingFile:
    """The target of one run's recording: its lock, the partial file written meanwhile, the final rename.

    Args:
        target: the path the recording ends up at (parent folders are created).

    Raises:
        RecordingBusy: another process holds the lock of ``target``.
        OSError: the folder cannot be created or written.
    """

    def __init__(self, target):
        self.target = Path(target)
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self._lock_fd = self._lock()
        try:
            self.partial = self._partial_name()
            self.earlier_partials = [p for p in partial_files(self.target) if p != self.partial]
        except BaseException:
            self._unlock()
            raise
        self.committed = False

    def _lock(self) -> int | None:
        if fcntl is None:
            return None
        path = lock_path(self.target)
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    try:
                        holder = path.read_text().strip() or "?"
                    except OSError:
                        holder = "?"
                    raise RecordingBusy(errno.EBUSY, f"another run (pid {holder}) is writing this "
                                        "recording; wait for it or choose another path",
                                        str(self.target)) from None
                return None          # a file system without flock: go on without the lock
            try:                     # the lock file may have been removed by its last holder meanwhile
                same = os.fstat(fd).st_ino == os.stat(path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                return fd
            os.close(fd)

    def _unlock(self) -> None:
        fd, self._lock_fd = self._lock_fd, None
        if fd is None:
            return
        try:
            os.unlink(lock_path(self.target))    # while still holding it: no other holder can be unlinked
        except OSError:
            pass
        os.close(fd)

    def _partial_name(self) -> Path:
        stem, suffix = self.target.stem, self.target.suffix or ".rrd"
        name = self.target.with_name(f"{stem}.partial-{os.getpid()}{suffix}")
        n = 1
        while name.exists():                 # a partial file of a killed run with the same pid: keep it
            name = self.target.with_name(f"{stem}.partial-{os.getpid()}-{n}{suffix}")
            n += 1
        return name

    def sync(self) -> None:
        """fsync the partial file (what the sink has written reaches the disk)."""
        _fsync(self.partial)

    def commit(self) -> None:
        """Rename the partial file onto the target and release the lock (idempotent)."""
        if self.committed:
            return
        self.committed = True
        try:
            if self.partial.exists():
                self.sync()
                os.replace(self.partial, self.target)
                _fsync(self.target.parent if str(self.target.parent) else ".")
        finally:
            self._unlock()

    def discard(self) -> None:
        """Remove the partial file and release the lock, leaving the target as it was (idempotent): for
        a run that failed before it simulated anything."""
        if self.committed:
            return
        self.committed = True
        try:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.partial)
        finally:
            self._unlock()

    def __repr__(self) -> str:
        return f"RecordingFile(target={str(self.target)!r}, partial={str(self.partial)!r})"


def _fsync(path) -> None:
    """fsync a file, or a folder so that a rename in it survives a power cut (errors are ignored: a
    file system without fsync loses only the guarantee)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def port_open(port: int, timeout_s: float = 0.5) -> bool:
    """Something listens on 127.0.0.1:``port``."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout_s):
            return True
    except OSError:
        return False
