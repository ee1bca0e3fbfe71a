"""A one-line progress bar on stderr for long runs: ``progress(t, duration)`` as ``simulate`` calls it."""

from __future__ import annotations

import math
import sys
import time

__all__ = ["ProgressBar"]


class ProgressBar:
    """Redraws ``label [#####     ] 42.0%  t = ... s  12.3x real time`` on stderr.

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
        sys.stderr.write(f"\r{self.label}[{bar:<30}] {100 * frac:5.1f}%  t = {t:7.2f} s  "
                         f"{rtf:6.1f}x real time")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
