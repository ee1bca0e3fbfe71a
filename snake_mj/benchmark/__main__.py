"""``python -m snake_mj.benchmark --out DIR``: see ``snake_mj.benchmark``.

Exit status (``snake_mj.command``, docs/reliability.md): 0 done (whatever the targets say); 1 a failure
(one line); 2 invalid input (``--out``, ``--doc``, ``--workers``, matplotlib missing: nothing written);
130, 143, 129 stopped by SIGINT, SIGTERM, SIGHUP (the workers stopped, the runs in flight finished as
interrupted with their recordings; ``benchmark.json`` is written only by a whole benchmark, so the same
command runs it again).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from snake_mj import command

EXIT_OK, EXIT_USAGE = command.EXIT_OK, command.EXIT_USAGE
PROG = "python -m snake_mj.benchmark"


def _parser() -> command.ArgumentParser:
    p = command.ArgumentParser(prog=PROG,
                               description="The field's path-following laws x paths x cases, on all cores.")
    p.add_argument("--out", required=True, metavar="DIR", help="benchmark.json, the figures, runs/*.rrd")
    p.add_argument("--doc", metavar="FILE", help="also render the report (Markdown) here (not a file the "
                                                 "benchmark writes in DIR)")
    p.add_argument("--quick", action="store_true", help="a small version for tests (not the benchmark)")
    p.add_argument("--seeds", type=int, metavar="K", help="seeded starts per cell (default: 20; fewer: a reduced "
                   "benchmark, and the report says so)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated time of each run [s] (default: 200)")
    p.add_argument("--engine", default="pool", choices=("pool", "auto", "local", "dask"),
                   help="pool: this module's process pool (default); auto, local, dask: the sweep engine")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the CPU count; at "
                                                            "most snake_mj.limits.WORKERS_PER_CORE_MAX per core)")
    p.add_argument("--no-rrd", action="store_true", help="do not write the .rrd recordings")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--suite", choices=("laws", "obstacles"), default="laws",
                   help="laws (default): the path-following laws; obstacles: peg fields x grounds x controllers "
                        "(snake_mj.benchmark.obstacles; --seeds is its starts per cell)")
    return p


def _obstacles(args, out: Path) -> int:
    from snake_mj.benchmark.obstacles import run_obstacles, write_doc

    data = run_obstacles(out, quick=args.quick, workers=args.workers, seeds=args.seeds)
    if args.doc:
        write_doc(data, args.doc)
    if not args.quiet:
        for c in data["cells"]:
            command.say(f"hex {c['spacing']:g} m {c['ground']:11s} mu {c['mu']:g} {c['controller']:4s}: success "
                        f"{c['success_rate']:.0%}, mean speed {c['mean_speed']:.3f} m/s, jams {c['jam_rate']:.0%}")
        command.say(f"{data['runs']} runs in {data['wall_time']:.0f} s")
    return EXIT_OK


def _written_by_the_benchmark(rel: Path) -> bool:
    """True for a path (relative to --out) the benchmark writes: benchmark.json, records.parquet, a figure,
    runs/..."""
    return rel.parts[:1] == ("runs",) or (len(rel.parts) == 1 and (rel.name == "benchmark.json"
                                                                  or rel.suffix in (".png", ".parquet")))


def _checked(args):
    """The inputs and outputs, checked before anything is written (ParameterError otherwise)."""
    from snake_mj import limits
    from snake_mj.benchmark.figures import require_matplotlib

    from snake_mj.params import check_int, check_positive

    if args.workers is not None:
        limits.check_workers(args.workers)
    if args.seeds is not None:
        check_int("--seeds", args.seeds, 1)
    if args.duration is not None:
        check_positive("--duration", args.duration)
    require_matplotlib()
    out = Path(args.out)
    if args.doc:   # distinct first: checking --doc creates its directory
        command.check_distinct({"--doc": Path(args.doc)},
                               within={"--out": (out, _written_by_the_benchmark)})
        command.check_output(args.doc, "--doc")
    command.check_output_dir(out, "--out")
    for name in ("benchmark.json", "runs"):
        if (out / name).exists() and (out / name).is_dir() == (name == "benchmark.json"):
            from snake_mj.params import ParameterError

            raise ParameterError("--out", str(out), f"a directory whose {name} is a "
                                 f"{'file' if name == 'benchmark.json' else 'directory'}")
    return out


def _body(argv, signals) -> int:
    args = _parser().parse_args(argv)
    out = _checked(args)
    if args.suite == "obstacles":
        return _obstacles(args, out)
    from snake_mj.benchmark import run_benchmark, write_doc

    started = time.perf_counter()

    def progress(done, total, result):
        if not args.quiet:
            r = result["record"]
            e = r["last_quarter_mean_abs_cross_track"]
            command.say(f"[{done}/{total}] {r['id']}: {r['status']}, last-quarter mean |e| = "
                        + ("n/a" if e is None else f"{e * 1000:.3g} mm")
                        + f" ({time.perf_counter() - started:.0f} s)")

    data = run_benchmark(out, quick=args.quick, workers=args.workers, rrd=not args.no_rrd, progress=progress,
                         seeds=args.seeds, duration=args.duration, engine=args.engine)
    if args.doc:
        with signals.deferred():
            write_doc(data, args.doc, out)
    if not args.quiet:
        for name, t in data["targets"].items():
            verdict = ("not judged (quick version)" if data["quick"] else
                       f"{t['measured']}: " + {True: "met", False: "not met", None: "not run"}[t["met"]])
            command.say(f"target {name}: {verdict}")
        command.say(f"{data['runs']} runs in {data['wall_time']:.0f} s on {data['workers']} workers")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    return command.Command(PROG, "the benchmark's outputs").main(_body, argv)


if __name__ == "__main__":
    sys.exit(main())
