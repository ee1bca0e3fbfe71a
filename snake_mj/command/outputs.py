"""A command's outputs: checked before anything is written, written whole, corrupt ones set aside (see
``snake_mj.command``)."""

from __future__ import annotations

import contextlib
import os
import stat
import sys
import tempfile
import time
from pathlib import Path

from snake_mj.command.streams import one_line, say
from snake_mj.params import ParameterError

__all__ = ["check_distinct", "check_output", "check_output_dir", "in_place", "set_aside", "write_atomic"]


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
