"""Waiting on other processes without depending on how fast the machine is.

A test that starts a process waits for an *event* it can observe (a file that grows, a line the process
prints, a port that answers), checking it every few milliseconds, for at most ``WAIT_S`` seconds: long
enough for a machine loaded well past its cores (issue 21, point 5; the default suite is run that way by
``scripts/loaded_tests.sh``), and it never waits longer than the event takes. No test sleeps a fixed
time and hopes that something happened meanwhile.

``SNAKE_MJ_TEST_WAIT_S`` changes the bound (seconds, default 600). The tests that wait this way carry
``pytest.mark.processes``, which gives them a per-test timeout of ``PROCESS_TEST_TIMEOUT_S`` instead of the suite's
300 s.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

#: the longest a test waits for one event of another process (s)
WAIT_S = float(os.environ.get("SNAKE_MJ_TEST_WAIT_S", "600"))
#: pytest-timeout of a test marked ``processes`` (s; tests/conftest.py gives it): a few such waits in a row
PROCESS_TEST_TIMEOUT_S = 3 * WAIT_S


def wait_until(condition: Callable[[], object], what: str, proc=None, timeout: float = WAIT_S,
               poll_s: float = 0.02):
    """``condition()``'s first true value, checked every ``poll_s`` seconds for at most ``timeout``.

    Raises AssertionError naming ``what`` when the bound passes, or as soon as ``proc`` (a
    ``subprocess.Popen``) has ended without the condition holding (with its exit status and its stderr
    when it was piped).
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            value = condition()            # what it did just before it ended counts
            if value:
                return value
            err = ""
            if getattr(proc, "stderr", None) is not None:
                try:
                    err = proc.stderr.read()
                except (OSError, ValueError):
                    pass
            raise AssertionError(f"the process ended (exit {proc.returncode}) before {what}: {err[-3000:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout:.0f} s: {what}")
        time.sleep(poll_s)
