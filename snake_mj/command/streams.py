"""The commands' exit statuses, their errors and their standard streams (see ``snake_mj.command``)."""

from __future__ import annotations

import argparse
import os
import signal
import sys

__all__ = ["EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_STOPPED", "EXIT_USAGE", "ArgumentParser", "Failure",
           "Interrupted", "one_line", "say", "silence", "standard_streams", "stdout_failed"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_STOPPED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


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
