"""Progress on stderr: ``ProgressBar`` for one run (``progress(t, duration)`` as ``simulate`` calls it),
``CountBar`` for many (the runs done of a sweep)."""

from __future__ import annotations

import math
import sys
import time

__all__ = ["CountBar", "ProgressBar"]


class ProgressBar:
    """Redraws ``label [#####     ] 42.0%  t = ... s  12.3x real time  ETA 1m05s`` on stderr (the ETA
    at the real-time factor so far).

    Drawn only when ``enabled`` (callers pass ``sys.stderr.isatty()`` and their quiet flag), so logs and
    pipes get no control characters.
    """

    def __init__(self, enabled: bool, label: str = ""):
        self.enabled = enabled
        self.label = f"{label} " if label else ""
        self.start = time.perf_counter()

    def __call__(self, t: float, duration: float) -> None:
        if not self.enabled:
            return
        frac = min(1.0, t / duration)
        wall = time.perf_counter() - self.start
        rtf = t / wall if wall > 0 else math.inf
        bar = "#" * int(30 * frac)
        eta = (duration - t) / rtf if rtf > 0 else math.inf
        self._write(f"\r{self.label}[{bar:<30}] {100 * frac:5.1f}%  t = {t:7.2f} s  {rtf:6.1f}x real time  "
                    f"ETA {_duration(eta) if frac < 1 else '0s'}  ")

    def close(self) -> None:
        if self.enabled:
            self._write("\n")

    def _write(self, text: str) -> None:
        """Write to stderr; a terminal that went away (hangup, closed pipe) turns the bar off, never the
        run."""
        try:
            sys.stderr.write(text)
            sys.stderr.flush()
        except (OSError, ValueError, AttributeError):
            self.enabled = False


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


class CountBar:
    """``label [#####     ] 123/1000 runs  4.56 runs/s  ETA 3m12s`` on stderr: ``bar(done, total)``.

    The rate counts what was done since the first call (a resumed sweep's earlier runs are not this
    session's speed). ``enabled`` redraws one line in place (callers pass ``sys.stderr.isatty()`` and
    their quiet flag); otherwise, with ``log_every`` > 0, a plain line every ``log_every`` seconds and
    one at the end (for logs of batch jobs).
    """

    def __init__(self, enabled: bool, label: str = "", unit: str = "runs", log_every: float = 0.0):
        self.enabled = enabled
        self.label = f"{label} " if label else ""
        self.unit = unit
        self.log_every = log_every
        self.start = None
        self.first = 0
        self.last_log = -math.inf
        self.state = None

    def line(self, done: int, total: int) -> str:
        wall = time.perf_counter() - self.start
        rate = (done - self.first) / wall if wall > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else math.inf
        frac = done / total if total else 1.0
        bar = "#" * int(30 * frac)
        return (f"{self.label}[{bar:<30}] {done}/{total} {self.unit}  {rate:.3g} {self.unit}/s  "
                f"ETA {_duration(eta) if done < total else '0s'}")

    def __call__(self, done: int, total: int) -> None:
        if self.start is None:
            self.start, self.first = time.perf_counter(), done
        self.state = (done, total)
        if self.enabled:
            sys.stderr.write("\r" + self.line(done, total) + "  ")
            sys.stderr.flush()
        elif self.log_every > 0 and time.perf_counter() - self.last_log >= self.log_every:
            self.last_log = time.perf_counter()
            print(self.line(done, total), file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.state is not None:
            sys.stderr.write("\n")
            sys.stderr.flush()
        elif self.log_every > 0 and self.state is not None:
            print(self.line(*self.state), file=sys.stderr, flush=True)
