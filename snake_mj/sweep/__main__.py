"""Command line: run the runs of a sweep spec into a Parquet table; rerun to resume.

    python -m snake_mj.sweep SPEC.toml --out OUT                 # embedded Dask cluster, one worker per core
    python -m snake_mj.sweep SPEC.toml --out OUT --workers 8
    python -m snake_mj.sweep SPEC.toml --out OUT --scheduler tcp://HOST:8786   # or DASK_SCHEDULER_ADDRESS
    python -m snake_mj.sweep SPEC.toml --out OUT --dry-run       # check the spec, print the plan

Exit status: 0 every run of the spec has its row in OUT/runs; 1 the sweep failed (no scheduler, a
worker with other code; what finished is kept); 2 invalid input (the spec, OUT; nothing ran); 130
interrupted by Ctrl-C, 143 by SIGTERM (what finished is kept; the same command resumes).
"""

from __future__ import annotations

import argparse
import signal
import sys

from snake_mj.params import ParameterError

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is (the driver stops and keeps what finished)."""

    signal_name = "SIGTERM"


def _on_sigterm(signum, frame):
    raise Terminated()


def _parser() -> argparse.ArgumentParser:
    # argparse's own error(): usage and a one-line message on stderr, exit status 2 (EXIT_USAGE)
    p = argparse.ArgumentParser(prog="python -m snake_mj.sweep", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="See docs/sweeps.md.")
    p.add_argument("spec", metavar="SPEC.toml",
                   help="the sweep spec ([sweep], [base], [grid], [zip], [random])")
    p.add_argument("--out", required=True, metavar="OUT",
                   help="output directory (rerun with the same one to resume)")
    p.add_argument("--workers", type=int,
                   help="worker processes of the embedded cluster (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask cluster, tcp://HOST:PORT (default: $DASK_SCHEDULER_ADDRESS, else "
                        "an embedded one)")
    p.add_argument("--engine", choices=("auto", "dask", "local"), default="auto",
                   help="auto (default): Dask if installed, else a local process pool")
    p.add_argument("--chunk-size", type=int, help="runs per task (default: the spec's, else about four "
                                                  "chunks per worker, at most 64)")
    p.add_argument("--dry-run", action="store_true", help="check the spec and print the plan; run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    return p


def main(argv: list[str] | None = None) -> int:
    from snake_mj.params import check_int
    from snake_mj.progress import CountBar
    from snake_mj.sweep.driver import SweepFailed, run_sweep
    from snake_mj.sweep.spec import load_spec

    parser = _parser()
    args = parser.parse_args(argv)
    try:
        spec = load_spec(args.spec)
        if args.chunk_size is not None:
            check_int("--chunk-size", args.chunk_size, 1)
        if args.workers is not None:
            check_int("--workers", args.workers, 1)
    except ParameterError as exc:
        parser.exit(EXIT_USAGE, f"{parser.prog}: error: {args.spec}: {exc}\n")
    for note in spec.notes:     # one line each (e.g. runs where the friction ratio lets the snake not move)
        print(f"{parser.prog}: note: {note}", file=sys.stderr)
    if args.dry_run:
        print(_plan(spec))
        return EXIT_OK

    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    progress = CountBar(enabled=sys.stderr.isatty() and not args.quiet, label="sweep",
                        log_every=0.0 if args.quiet else 60.0)
    try:
        try:
            summary = run_sweep(spec, args.out, engine=args.engine, workers=args.workers,
                                scheduler=args.scheduler, chunk_size=args.chunk_size, progress=progress)
        finally:
            progress.close()
    except ParameterError as exc:
        parser.exit(EXIT_USAGE, f"{parser.prog}: error: {exc}\n")
    except KeyboardInterrupt as exc:
        summary = getattr(exc, "summary", None)
        if summary is not None and not args.quiet:
            print(summary.text())
        print(f"{parser.prog}: interrupted ({getattr(exc, 'signal_name', 'SIGINT')}); what finished is in "
              f"{args.out}; the same command resumes", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
    except (SweepFailed, ConnectionError, OSError) as exc:
        summary = getattr(exc, "summary", None)
        if summary is not None and not args.quiet:
            print(summary.text())
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        signal.signal(signal.SIGTERM, previous)
    if not args.quiet:
        print(summary.text())
    return EXIT_OK if summary.done == summary.planned else EXIT_FAILED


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
