"""The stop signals of a command (see ``snake_mj.command``)."""

from __future__ import annotations

import contextlib
import dis
import os
import signal
import sys
import threading

from snake_mj.command.streams import Interrupted, say

__all__ = ["STOP_SIGNALS", "Signals"]

#: the signals that stop a command cleanly (exit status 128 + the signal's number)
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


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
