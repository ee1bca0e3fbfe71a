"""A command's child processes: its pools' workers, and what is left when it returns (see
``snake_mj.command``)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import time

from snake_mj.command.streams import Interrupted

__all__ = ["CHILD_GRACE_S", "children", "end_children", "stop_pool", "task_scope", "worker_init"]

#: seconds a child process has to end after SIGTERM before it is killed (SIGKILL)
CHILD_GRACE_S = 10.0


def children(pid: int | None = None) -> set[int]:
    """The pids of the living processes whose parent is ``pid`` (default: this process), from /proc
    (empty where there is no /proc). Zombies are not counted (they are reaped by ``end_children``)."""
    pid = os.getpid() if pid is None else pid
    out = set()
    try:
        entries = os.listdir("/proc")
    except OSError:
        return out
    for entry in entries:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as fh:
                text = fh.read().decode("ascii", "replace")
        except OSError:
            continue
        fields = text[text.rfind(")") + 2:].split()
        if len(fields) > 1 and fields[0] != "Z" and int(fields[1]) == pid:
            out.add(int(entry))
    return out


def _descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        for child in children(todo.pop()):
            found.append(child)
            todo.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().decode("ascii", "replace").rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _reap(pid: int) -> None:
    with contextlib.suppress(ChildProcessError, OSError):
        os.waitpid(pid, os.WNOHANG)


def end_children(keep: set[int] = frozenset(), grace: float = CHILD_GRACE_S) -> list[int]:
    """End the child processes of this process (and theirs) not in ``keep``: SIGTERM, then SIGKILL for
    those alive after ``grace`` seconds; returns the pids that had to be ended. The multiprocessing
    resource tracker is left to end by itself (``_resource_tracker``)."""
    tracker = _resource_tracker()
    pids = [p for c in sorted(children() - set(keep) - {tracker}) for p in (c, *_descendants(c))]
    for pid in pids:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace
    for sig in (None, signal.SIGKILL):
        while True:
            for pid in pids:
                _reap(pid)
            alive = [p for p in pids if _alive(p)]
            if not alive or sig is not None or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        if not alive:
            break
        for pid in alive:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        for pid in alive:   # SIGKILL cannot be refused: wait (bounded) until the kernel has ended them
            end = time.monotonic() + 5.0
            while _alive(pid) and time.monotonic() < end:
                _reap(pid)
                time.sleep(0.01)
    return pids


def _resource_tracker() -> int | None:
    """The pid of this process's multiprocessing resource tracker, or None. It is not ended here: it ends
    by itself when the last process holding its pipe (this one, once the workers are gone) exits, and
    it must outlive this process's own semaphores (it would unlink them under it)."""
    tracker = getattr(sys.modules.get("multiprocessing.resource_tracker"), "_resource_tracker", None)
    return getattr(tracker, "_pid", None)


_IN_TASK = False
_HELD: list = []     # while a worker sets something up (``task_scope(hold=True)``): the signal, raised after


def _worker_sigterm(signum, frame):
    if not _IN_TASK:
        os._exit(128 + signum)
    if _HELD:
        _HELD[0] = signum
        return
    raise Interrupted(signum)


def worker_init() -> None:
    """The initializer of a pool's worker processes (see the module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_sigterm)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)     # PR_SET_PDEATHSIG
    if os.getppid() == 1:    # the driver died before the request above
        os._exit(1)


@contextlib.contextmanager
def task_scope(hold: bool = False):
    """In a worker (``worker_init``): SIGTERM during this block raises ``Interrupted`` (a run finishes
    its recording); outside it, SIGTERM ends the worker at once. Nested with ``hold=True`` (setting up
    what the run's ``finally`` cleans, e.g. opening a recording): the signal is raised when the inner
    block ends."""
    global _IN_TASK
    if hold:
        _HELD.append(None)
        try:
            yield
        finally:
            signum = _HELD.pop()
        if signum is not None:
            raise Interrupted(signum)
        return
    _IN_TASK = True
    try:
        yield
    finally:
        _IN_TASK = False


def stop_pool(pool, grace: float = CHILD_GRACE_S) -> None:
    """Stop a ``concurrent.futures.ProcessPoolExecutor`` now: its queued tasks cancelled, SIGTERM to its
    workers (a task inside ``task_scope`` then ends as interrupted and returns), each waited for at most
    ``grace`` seconds, then killed."""
    processes = list(getattr(pool, "_processes", None) or {})   # the stdlib has no public list before 3.14
    pool.shutdown(wait=False, cancel_futures=True)   # queued tasks cancelled; each worker exits after its task
    for pid in processes:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace
    while any(_alive(p) for p in processes) and time.monotonic() < deadline:
        time.sleep(0.05)
    for pid in processes:
        if _alive(pid):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
    pool.shutdown(wait=True, cancel_futures=True)
