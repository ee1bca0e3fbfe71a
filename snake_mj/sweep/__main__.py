"""Command line: run the runs of a sweep spec into a Parquet table; rerun to resume.

    python -m snake_mj.sweep SPEC.toml --out OUT                 # embedded Dask cluster, one worker per core
    python -m snake_mj.sweep SPEC.toml --out OUT --workers 8
    python -m snake_mj.sweep SPEC.toml --out OUT --scheduler tcp://HOST:8786   # or DASK_SCHEDULER_ADDRESS
    python -m snake_mj.sweep SPEC.toml --out OUT --dry-run       # check the spec, print the plan

Exit status (``snake_mj.command``, docs/reliability.md): 0 every run of the spec has its row in OUT/runs;
1 the sweep failed (a worker with other code; what finished is kept); 2 invalid input (the spec, a plan
beyond the limits of ``snake_mj.limits``, OUT, --workers, a --scheduler that does not answer as Dask;
nothing ran, nothing written); 130, 143, 129 interrupted by SIGINT, SIGTERM, SIGHUP (what finished is
kept, no worker left; the same command resumes). A corrupt ``part-*.parquet`` of an earlier session is
moved to OUT/corrupt/, named on stderr, and its runs are run again.
"""

from __future__ import annotations

import argparse
import sys

from snake_mj import command

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
PROG = "python -m snake_mj.sweep"


class Terminated(command.Interrupted):
    """SIGTERM, handled as Ctrl-C is (the driver stops and keeps what finished)."""

    def __init__(self, signum: int = 15):
        super().__init__(signum)


def _parser() -> command.ArgumentParser:
    # usage and a one-line message on stderr, exit status 2 (EXIT_USAGE)
    p = command.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                               formatter_class=argparse.RawDescriptionHelpFormatter,
                               epilog="See docs/sweeps.md and docs/reliability.md (the limits).")
    p.add_argument("spec", metavar="SPEC.toml",
                   help="the sweep spec ([sweep], [base], [grid], [zip], [random])")
    p.add_argument("--out", required=True, metavar="OUT",
                   help="output directory (rerun with the same one to resume)")
    p.add_argument("--workers", type=int,
                   help="worker processes of the embedded cluster (default: one per core; at most "
                        "snake_mj.limits.WORKERS_PER_CORE_MAX per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask cluster, tcp://HOST:PORT (default: $DASK_SCHEDULER_ADDRESS, else "
                        "an embedded one); it must answer as Dask within snake_mj.limits.SCHEDULER_TIMEOUT_S")
    p.add_argument("--engine", choices=("auto", "dask", "local"), default="auto",
                   help="auto (default): Dask if installed, else a local process pool")
    p.add_argument("--chunk-size", type=int, help="runs per task (default: the spec's, else about four "
                                                  "chunks per worker, at most 64)")
    p.add_argument("--dry-run", action="store_true", help="check the spec and print the plan; run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    return p


def _body(argv, signals) -> int:
    from snake_mj import limits
    from snake_mj.params import ParameterError, check_int
    from snake_mj.progress import CountBar
    from snake_mj.sweep.driver import SweepFailed, run_sweep
    from snake_mj.sweep.spec import load_spec

    args = _parser().parse_args(argv)
    try:
        if args.chunk_size is not None:
            check_int("--chunk-size", args.chunk_size, 1)
        if args.workers is not None:
            limits.check_workers(args.workers)
        command.check_distinct({"--out": args.out}, {"SPEC.toml": args.spec})
        spec = load_spec(args.spec)
    except ParameterError as exc:
        raise ParameterError(exc.name, exc.value, f"{exc.accepted} (in {args.spec})"
                             if exc.name not in ("--workers", "--chunk-size", "--out") else exc.accepted) from None
    for note in spec.notes:     # one line each (e.g. runs where the friction ratio lets the snake not move)
        command.say(f"{PROG}: note: {note}", sys.stderr)
    if args.dry_run:
        command.say(_plan(spec))
        return EXIT_OK

    progress = CountBar(enabled=command._isatty(sys.stderr) and not args.quiet, label="sweep",
                        log_every=0.0 if args.quiet else 60.0)
    try:
        try:
            summary = run_sweep(spec, args.out, engine=args.engine, workers=args.workers,
                                scheduler=args.scheduler, chunk_size=args.chunk_size, progress=progress,
                                warn=lambda text: command.say(f"{PROG}: warning: {text}", sys.stderr))
        finally:
            progress.close()
    except KeyboardInterrupt as exc:
        summary = getattr(exc, "summary", None)
        if summary is not None and not args.quiet:
            command.say(summary.text())
        exc.kept = f"what finished is in {args.out}; the same command resumes"
        raise
    except (SweepFailed, ConnectionError) as exc:
        summary = getattr(exc, "summary", None)
        if summary is not None and not args.quiet:
            command.say(summary.text())
        raise command.Failure(str(exc)) from None
    if not args.quiet:
        command.say(summary.text())
    return EXIT_OK if summary.done == summary.planned else EXIT_FAILED


def main(argv: list[str] | None = None) -> int:
    return command.Command(PROG, "the sweep's outputs").main(_body, argv)


def _plan(spec) -> str:
    lines = [f"{len(spec.runs)} runs" + (f" ({spec.duplicates} duplicates dropped)" if spec.duplicates else "")
             + f", code {spec.code}, plan {spec.digest()}"]
    for i, (axis, kind) in enumerate(zip(spec.axes, spec.axis_types)):
        values = list(dict.fromkeys(r.values[i] for r in spec.runs))     # in the spec's order
        shown = ", ".join(map(repr, values[:6])) + (", ..." if len(values) > 6 else "")
        lines.append(f"  {axis} ({kind}, {len(values)} values): {shown}")
    lines.append(f"  options: {spec.options()}, trajectory_every {spec.trajectory_every}, "
                 f"chunk_size {spec.chunk_size or 'auto'}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
