"""The contract every command keeps (``docs/reliability.md``), written once: ``benchmark``, ``sweep``,
``reproduce`` and ``rrd`` end through ``Command.main``; ``run`` builds its own loop from the same pieces
(``streams``: exit statuses, errors, one-line output; ``signals``; ``children``: pools' workers and what
is left; ``outputs``: checks, atomic writes, corrupt files set aside).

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

import os
import signal
import sys

from snake_mj.command import streams
from snake_mj.command.children import (CHILD_GRACE_S, children, end_children, stop_pool, task_scope,
                                       worker_init)
from snake_mj.command.outputs import (check_distinct, check_output, check_output_dir, in_place, set_aside,
                                      write_atomic)
from snake_mj.command.signals import STOP_SIGNALS, Signals
from snake_mj.command.streams import (EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_STOPPED, EXIT_USAGE,
                                      ArgumentParser, Failure, Interrupted, _isatty, _Streams, one_line, say,
                                      silence, standard_streams, stdout_failed)
from snake_mj.params import ParameterError

__all__ = ["CHILD_GRACE_S", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_STOPPED", "EXIT_USAGE",
           "STOP_SIGNALS", "ArgumentParser", "Command", "Failure", "Interrupted", "Signals", "check_distinct",
           "check_output", "check_output_dir", "children", "end_children", "in_place", "one_line", "say",
           "set_aside", "silence", "standard_streams", "stdout_failed", "stop_pool", "streams", "task_scope",
           "worker_init", "write_atomic"]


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
