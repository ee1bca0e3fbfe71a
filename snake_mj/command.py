"""The contract every command keeps (``docs/reliability.md``), written once: ``run``, ``benchmark``,
``sweep``, ``reproduce`` and ``rrd`` all end through ``Command.main``.

* Exit status: 0 done; 1 a failure (one line on stderr: ``PROG: error: <cause>``, never a traceback unless
  ``SNAKE_MJ_TRACEBACK=1``); 2 invalid input (``ParameterError``: one line naming the flag or key; the
  commands check their inputs and outputs before they write anything); 3 stopped early (``run``); 128 + the
  signal's number for SIGINT (130), SIGTERM (143) and SIGHUP (129), with one line saying what was kept.
* Signals (``Signals``): the first SIGINT, SIGTERM or SIGHUP raises ``Interrupted`` (a KeyboardInterrupt)
  in the main thread, except inside ``Signals.deferred()`` (writing an output whole), where it is raised
  at the end of the block. A second one says on stderr that the command is still finishing its outputs;
  a third one gives up at once (``os._exit(128 + the first signal)``). A signal ignored when the process
  started (``nohup``) stays ignored.
* Child processes: ``worker_init`` (the initializer of every pool's workers) makes a worker ignore
  SIGINT (Ctrl-C reaches the whole process group: the driver stops its workers itself), turns SIGTERM
  into ``Interrupted`` inside a task (``task_scope``) so that a run in flight finishes its recording,
  and asks the kernel to kill the worker when its driver dies (``PR_SET_PDEATHSIG``, Linux), so that a
  SIGKILL of the driver leaves no worker behind (and then no multiprocessing resource tracker either:
  it ends when the last process holding it does). ``Command.main`` ends every child process the command
  started that is still alive when it returns (``end_children``: SIGTERM, then SIGKILL after
  ``CHILD_GRACE_S``).
* Outputs: ``check_output`` (a file), ``check_output_dir`` (a directory), ``check_distinct`` (no output
  is another output or an input of the same command), ``write_atomic`` (a temporary sibling, flushed,
  renamed: an earlier output survives a failure), ``set_aside`` (a corrupt output of an earlier run is
  moved out of the way and named on stderr, and its work redone).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import dis
import os
import signal
import stat
import sys
import tempfile
import threading
import time
from pathlib import Path

from snake_mj.params import ParameterError

__all__ = ["CHILD_GRACE_S", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_STOPPED", "EXIT_USAGE",
           "STOP_SIGNALS", "ArgumentParser", "Command", "Failure", "Interrupted", "Signals", "check_distinct",
           "check_output", "check_output_dir", "children", "end_children", "in_place", "one_line", "say",
           "set_aside", "stop_pool", "task_scope", "worker_init", "write_atomic"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_STOPPED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: the signals that stop a command cleanly (exit status 128 + the signal's number)
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
#: seconds a child process has to end after SIGTERM before it is killed (SIGKILL)
CHILD_GRACE_S = 10.0


class Interrupted(KeyboardInterrupt):
    """A stop signal (SIGINT, SIGTERM, SIGHUP), raised as Ctrl-C is so that loops that keep what they did
    on KeyboardInterrupt (``snake_mj.simulate``) do so for every signal."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        return 128 + self.signum

    def __reduce__(self):
        return type(self), (self.signum,)


class Failure(Exception):
    """A failure the command explains in one line (exit status 1); the message is the cause."""


def one_line(text: str) -> str:
    return " ".join(str(text).split())


# -- the standard streams ---------------------------------------------------------------------------------
class _Streams:
    #: why stdout could not be written (a write failure of the command), or None
    failed: str | None = None


def say(text: str, stream=None) -> None:
    """Write one line to ``stream`` (default stdout); never raises. A closed pipe (``... | head -1``)
    silences the stream for the rest of the command; any other failure of stdout (``> /dev/full``) is
    remembered (``stdout_failed()``)."""
    stream = sys.stdout if stream is None else stream
    try:
        stream.write(text + "\n")
        stream.flush()
    except BrokenPipeError:
        silence(stream)
    except (OSError, ValueError, AttributeError) as exc:
        if stream is sys.stdout and _Streams.failed is None:
            _Streams.failed = f"stdout: {getattr(exc, 'strerror', None) or exc}"
        silence(stream)


def stdout_failed() -> str | None:
    return _Streams.failed


def silence(stream) -> None:
    """Point ``stream`` at /dev/null (its buffer is dropped), so that later writes and the interpreter's
    final flush do not fail again."""
    try:
        fd = stream.fileno()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def standard_streams() -> None:
    """A closed stdout or stderr (``>&-``) is None in Python: give it /dev/null."""
    for name in ("stdout", "stderr"):
        if getattr(sys, name) is None:
            setattr(sys, name, open(os.devnull, "w"))


def _isatty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError, OSError):
        return False


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its usage and a one-line error on stderr, exit status 2, never a traceback."""

    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


# -- signals ----------------------------------------------------------------------------------------------
_RESUME, _NOP = dis.opmap.get("RESUME"), dis.opmap.get("NOP")


def _opcode(frame) -> int | None:
    try:
        return frame.f_code.co_code[frame.f_lasti]
    except (IndexError, AttributeError):
        return None


def _at_function_entry(frame) -> bool:
    """True if ``frame`` is at its function's first instruction (RESUME)."""
    return _RESUME is not None and frame is not None and _opcode(frame) == _RESUME


class Signals:
    """SIGINT, SIGTERM and SIGHUP stop a command cleanly.

    While ``raising()`` is active (``always=True``: from ``install`` on) the first one raises ``stop``
    (default ``Interrupted``) in the main thread; at any other time it is only remembered. Inside
    ``deferred()`` it is raised when the block ends. A second signal says on stderr that the command is
    still finishing ``finishing``; a third gives up at once (``os._exit``). A signal that was ignored when
    the process started stays ignored.

    The stop is never raised at the first instruction of a function: that function may be a Python
    callback of C code (the Python stage friction, a part without a C kernel, called from inside
    ``mj_step``), where an exception escapes before the callback's own ``try`` and is lost (ctypes only
    prints it). There the stop is raised by a one-shot trace function at the function's first line,
    inside its ``try``, which hands it to the loop."""

    def __init__(self, prog: str = "", finishing: str = "its outputs", stop=None, always: bool = False,
                 early: tuple[int, ...] = (), giving_up: str | None = None):
        self.prog, self.finishing = prog, finishing
        self.giving_up = giving_up or f"{finishing} may be unfinished"
        self.stop = stop or Interrupted
        self.received: int | None = None
        self.count = 0
        self._always = always
        self._raising = self._raised = False
        self._old: dict = {}
        self._early = tuple(early)

    def install(self) -> Signals:
        if threading.current_thread() is not threading.main_thread():
            return self   # called from a thread: the caller's signals are its own business
        for signum in self._early:   # remembered while the modules loaded (python -m)
            self.count += 1
            if self.received is None:
                self.received = signum
        for name in STOP_SIGNALS:
            sig = getattr(signal, name, None)
            if sig is None or signal.getsignal(sig) is signal.SIG_IGN:
                continue
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except (OSError, ValueError):
                pass
        if self._always:
            self._raising = True
            if self.received is not None:
                self._raised = True
                raise self._make()
        return self

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()
        self._raising = False

    @property
    def name(self) -> str | None:
        return signal.Signals(self.received).name if self.received is not None else None

    def _make(self):
        return self.stop(self.received) if self.stop is Interrupted else self.stop(self.name)

    def _handle(self, signum, frame) -> None:
        self.count += 1
        if self.received is None:
            self.received = signum
        if self.count == 2:
            say(f"{self.prog}: {signal.Signals(signum).name}: still finishing {self.finishing}; a third "
                "signal gives up on them", sys.stderr)
        elif self.count >= 3:
            say(f"{self.prog}: {signal.Signals(signum).name}: giving up; {self.giving_up}", sys.stderr)
            os._exit(128 + self.received)
        if self._raising and not self._raised:
            self._raised = True
            if _at_function_entry(frame):
                self._raise_at_next_line(frame)
                return
            raise self._make()

    def _raise_at_next_line(self, frame) -> None:
        stop = self._make()

        def at_line(f, event, arg):
            if event == "line" and _opcode(f) == _NOP:   # a `try:` line: its NOP precedes the try
                return at_line
            f.f_trace = None
            sys.settrace(None)
            raise stop

        sys.settrace(lambda f, event, arg: None)   # tracing on (no other frame is traced)
        frame.f_trace_lines = True
        frame.f_trace = at_line

    @contextlib.contextmanager
    def raising(self):
        if self.received is not None:
            raise self._make()
        self._raising = True
        try:
            yield
        finally:
            self._raising = False

    @contextlib.contextmanager
    def deferred(self):
        """A signal during this block is raised when it ends (an output is then written whole)."""
        was, self._raising = self._raising, False
        try:
            yield
        finally:
            self._raising = was
        if was and self.received is not None and not self._raised:
            self._raised = True
            raise self._make()


# -- child processes --------------------------------------------------------------------------------------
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


# -- outputs ----------------------------------------------------------------------------------------------
def in_place(path: Path) -> bool:
    """True for a stream or device, written in place (never a temporary sibling renamed onto it): an
    existing file that is not a regular one, or a path through /proc (/dev/stdout, /dev/fd/N)."""
    text = str(path)
    try:
        link = os.readlink(text)
    except OSError:
        link = ""
    if text.startswith(("/proc/", "/dev/fd/")) or link.startswith("/proc/"):
        return True
    try:
        return not stat.S_ISREG(os.stat(text).st_mode)
    except OSError:
        return False


def _probe_dir(parent: Path) -> None:
    parent.mkdir(parents=True, exist_ok=True)
    fd, probe = tempfile.mkstemp(dir=parent, prefix=".snake_mj-probe-")
    os.close(fd)
    os.unlink(probe)


def check_output(path, what: str, devices: bool = False) -> Path:
    """ParameterError unless ``path`` can be written: its directory exists or can be made and takes a
    new file (tried, not guessed from permissions: root passes those), its name fits the file system,
    and it is a regular file or absent (or, with ``devices``, a character device or FIFO such as
    /dev/stdout, written in place). Creates the missing directories; returns the path."""
    path = Path(path)

    def refuse(why: str):
        raise ParameterError(what, str(path), f"a writable file path ({why})")

    parent = path.parent if str(path.parent) else Path(".")
    try:
        name_max = os.pathconf(parent if parent.exists() else "/", "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    if len(os.fsencode(path.name)) > name_max:
        refuse(f"the file name has {len(os.fsencode(path.name))} bytes, more than the {name_max} the file "
               "system allows")
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        refuse(exc.strerror)
    if mode is not None and stat.S_ISDIR(mode):
        refuse("it is a directory")
    if in_place(path):
        if not devices:
            refuse("not a regular file: a character device, FIFO or /dev/stdout is not accepted here")
        if mode is None:
            refuse("no such device or stream")
        try:
            with open(path, "ab"):
                pass
        except OSError as exc:
            refuse(exc.strerror or str(exc))
        return path
    try:
        _probe_dir(parent)
        if mode is not None:
            with open(path, "ab"):   # appends nothing: the file is not changed
                pass
    except OSError as exc:
        refuse(exc.strerror or str(exc))
    return path


def check_output_dir(path, what: str = "--out") -> Path:
    """ParameterError unless ``path`` is a directory that exists or can be made and takes new files
    (tried); creates it; returns the path."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ParameterError(what, str(path), "a directory (it is a file)")
    try:
        _probe_dir(path)
    except OSError as exc:
        raise ParameterError(what, str(path), f"a writable directory ({exc.strerror or exc})") from None
    return path


def _identity(path: Path):
    try:
        st = path.stat()
        return ("inode", st.st_dev, st.st_ino)
    except OSError:
        return ("path", os.path.realpath(path))


def check_distinct(outputs: dict, inputs: dict | None = None, within: dict | None = None) -> None:
    """ParameterError if two outputs are one file, an output is an input, or an output lies where the
    command writes its own files: ``outputs`` and ``inputs`` map a flag to a path (or None);
    ``within`` maps a flag to ``(directory, is_mine)``, ``is_mine(relative_path)`` saying whether the
    command writes that path inside the directory it names."""
    seen: dict = {}
    for what, path in (inputs or {}).items():
        if path is not None:
            seen[_identity(Path(path))] = (what, "input")
    for what, path in outputs.items():
        if path is None:
            continue
        path = Path(path)
        key = _identity(path)
        if key in seen and not (key[0] == "inode" and stat.S_ISCHR(path.stat().st_mode)):
            other, kind = seen[key]
            raise ParameterError(what, str(path), f"a file other than the {other} file (it would be "
                                 "overwritten)" if kind == "input" else f"a file other than the one of "
                                 f"{other} (both would be written to one file)")
        seen[key] = (what, "output")
        for flag, (folder, is_mine) in (within or {}).items():
            if flag == what:
                continue
            try:
                rel = Path(os.path.realpath(path)).relative_to(os.path.realpath(folder))
            except ValueError:
                continue
            if is_mine(rel):
                raise ParameterError(what, str(path), f"a file the command does not write itself ({flag} "
                                     f"{folder} holds its {rel.as_posix()})")


def write_atomic(path, data: bytes | str) -> Path:
    """Write ``data`` to ``path``: to a temporary sibling, flushed to disk, then renamed onto it (through a
    symlink, onto its file: the link stays; an earlier file survives a failure); in place for a stream or
    device (``in_place``). OSError on failure (the temporary file removed)."""
    path = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if in_place(path):
        with open(path, "wb") as fh:
            fh.write(raw)
        return path
    target = Path(os.path.realpath(path))
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):
        dfd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    return path


def set_aside(path, folder, why: str, prog: str = "", quiet: bool = False) -> Path:
    """Move the corrupt output ``path`` of an earlier run into ``folder`` (created) under a name that
    says when, and say so in one line on stderr (unless ``quiet``: the caller says it); returns the new path. The command then redoes what
    the file held."""
    path, folder = Path(path), Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%S")
    target = folder / f"{path.name}.corrupt-{stamp}"
    n = 1
    while target.exists():
        n += 1
        target = folder / f"{path.name}.corrupt-{stamp}-{n}"
    os.replace(path, target)
    if not quiet:
            say(f"{prog + ': ' if prog else ''}warning: {path} is corrupt ({one_line(why)}); moved to {target}, and "
            "its work is redone", sys.stderr)
    return target


# -- the command ------------------------------------------------------------------------------------------
class Command:
    """One command's entry: ``Command(prog).main(body, argv)`` runs ``body(argv, signals)`` under the
    contract of the module docstring and returns its exit status.

    ``body`` returns an exit status, or raises: ``ParameterError`` (exit 2, one line; raised as
    ``SystemExit(2)`` after the cleanup, as argparse does for its own usage errors), ``Interrupted``
    (128 + the signal; the line says ``kept``, the text the body attached to the exception as
    ``exc.kept``, default "what finished is kept"), ``Failure`` or ``OSError`` (exit 1, one line), or
    any other exception (exit 1, one line with its type; ``SNAKE_MJ_TRACEBACK=1`` re-raises it).
    ``SystemExit`` (argparse's usage errors, ``--help``) passes through with its status."""

    def __init__(self, prog: str, finishing: str = "its outputs"):
        self.prog, self.finishing = prog, finishing

    def error(self, text: str) -> None:
        say(f"{self.prog}: error: {text}", sys.stderr)

    def main(self, body, argv=None, early: tuple[int, ...] = ()) -> int:
        standard_streams()
        _Streams.failed = None
        before = children()
        signals = Signals(self.prog, self.finishing, always=True, early=early)
        code, usage = EXIT_FAILED, None
        try:
            signals.install()
            code = body(argv, signals)
        except ParameterError as exc:
            self.error(one_line(str(exc)))
            code = usage = EXIT_USAGE
        except KeyboardInterrupt as exc:
            signum = getattr(exc, "signum", None) or signals.received or signal.SIGINT
            kept = getattr(exc, "kept", None) or "what finished is kept"
            say(f"{self.prog}: interrupted by {signal.Signals(signum).name}; {kept}", sys.stderr)
            code = 128 + signum
        except (Failure, OSError) as exc:
            cause = str(exc) if isinstance(exc, Failure) else \
                (f"{exc.filename}: {exc.strerror}" if getattr(exc, "filename", None) and exc.strerror else str(exc))
            self.error(one_line(cause))
            code = EXIT_FAILED
        except Exception as exc:  # noqa: BLE001 - a bug: one line, not a traceback (unless asked for)
            if os.environ.get("SNAKE_MJ_TRACEBACK"):
                raise
            self.error(f"{type(exc).__name__}: {one_line(str(exc))} (an internal error; SNAKE_MJ_TRACEBACK=1 "
                       "shows the traceback)")
            code = EXIT_FAILED
        finally:
            signals.restore()
            end_children(keep=before)
        if usage is not None:
            raise SystemExit(usage)        # as argparse does for its own usage errors
        if _Streams.failed is not None and code == EXIT_OK:
            self.error(f"writing to {_Streams.failed}")
            code = EXIT_FAILED
        if signals.received is not None and code == EXIT_OK:
            code = 128 + signals.received   # a signal while the last output was written: it was finished
        return code
