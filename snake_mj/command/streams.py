"""The commands' exit statuses, their errors and their standard streams (see ``snake_mj.command``)."""

from __future__ import annotations

import argparse
import difflib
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
    """argparse whose errors are one line on stderr, exit status 2, never a traceback (no 40-line usage):
    the message, a "did you mean" for a mistyped flag, and where the full list is."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}{self._suggestion(message)} "
                              f"({self.prog} --help lists every flag)\n")

    def _suggestion(self, message: str) -> str:
        if not message.startswith("unrecognized arguments:"):
            return ""
        flags = [o for action in self._actions for o in action.option_strings if o.startswith("--")]
        hints = []
        for word in message.split(":", 1)[1].split():
            close = difflib.get_close_matches(word.split("=", 1)[0], flags, n=1, cutoff=0.6)
            if word.startswith("-") and close:
                hints.append(f"{close[0]} (for {word})")
        if len(hints) == 1:
            hints = [hints[0].split(" (for ")[0]]
        return f"; did you mean {' and '.join(hints)}?" if hints else ""
