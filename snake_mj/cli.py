"""The ``snake-mj`` console script: one command in front of the project's commands.

    snake-mj run --path slope            # = python -m snake_mj.run --path slope
    snake-mj benchmark --quick --out runs/benchmark
    snake-mj sweep examples/sweeps/speed_alpha_friction.toml --out runs/speed --dry-run
    snake-mj reproduce --quick --out runs/reproduction
    snake-mj rrd verify runs/slope.rrd

Each subcommand hands the rest of the command line to that module's ``main`` unchanged, so its flags,
help, output and exit status are the module's (``snake-mj run --help`` is ``python -m snake_mj.run
--help``). ``python -m snake_mj COMMAND ...`` is the same without the script on PATH.
"""

from __future__ import annotations

import difflib
import importlib
import sys

__all__ = ["COMMANDS", "main"]

#: subcommand -> (module whose ``main(argv)`` runs it, what it does)
COMMANDS = {
    "run": ("snake_mj.run", "run a scenario, write its recording, print a summary"),
    "benchmark": ("snake_mj.benchmark.__main__", "the field's laws x paths x cases, a record and a report"),
    "sweep": ("snake_mj.sweep.__main__", "a TOML sweep spec into a resumable Parquet table"),
    "reproduce": ("snake_mj.reproduce.cli", "the paper claim by claim: runs, figures, verdicts"),
    "rrd": ("snake_mj.rrd", "check (verify) and complete (recover) recordings"),
}
PROG = "snake-mj"


def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [f"usage: {PROG} COMMAND [ARGS ...]   ({PROG} COMMAND --help for a command's flags)", "",
             "commands:"]
    lines += [f"  {name:<{width}}  {what}" for name, (_, what) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``argv`` (default ``sys.argv[1:]``) to a command; returns its exit status (2 for an
    unknown or missing command, with one line saying which commands there are)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage(), file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        close = difflib.get_close_matches(name, COMMANDS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        print(f"{PROG}: error: unknown command {name!r} (one of {', '.join(COMMANDS)}){hint}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    return module.main(rest)


if __name__ == "__main__":
    sys.exit(main())
