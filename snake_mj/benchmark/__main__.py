"""``python -m snake_mj.benchmark --out DIR``: see ``snake_mj.benchmark``."""

from __future__ import annotations

import argparse
import sys
import time

from snake_mj.benchmark import run_benchmark, write_doc
from snake_mj.params import ParameterError

EXIT_OK, EXIT_USAGE = 0, 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m snake_mj.benchmark",
                                description="The field's path-following laws x paths x cases, on all cores.")
    p.add_argument("--out", required=True, metavar="DIR", help="benchmark.json, the figures, runs/*.rrd")
    p.add_argument("--doc", metavar="FILE", help="also render the report (Markdown) here")
    p.add_argument("--quick", action="store_true", help="a small version for tests (not the benchmark)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the CPU count)")
    p.add_argument("--no-rrd", action="store_true", help="do not write the .rrd recordings")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--suite", choices=("laws", "obstacles"), default="laws",
                   help="laws (default): the path-following laws; obstacles: peg fields x grounds x controllers "
                        "(snake_mj.benchmark.obstacles)")
    p.add_argument("--seeds", type=int, metavar="N", help="obstacles suite: starts per cell (default 20; fewer is a "
                   "reduced run, not the benchmark)")
    return p


def _obstacles(args) -> int:
    from snake_mj.benchmark.obstacles import run_obstacles

    from snake_mj.benchmark.obstacles import write_doc

    data = run_obstacles(args.out, quick=args.quick, workers=args.workers, seeds=args.seeds)
    if args.doc:
        write_doc(data, args.doc)
    if not args.quiet:
        for c in data["cells"]:
            print(f"hex {c['spacing']:g} m {c['ground']:11s} mu {c['mu']:g} {c['controller']:4s}: success "
                  f"{c['success_rate']:.0%}, mean speed {c['mean_speed']:.3f} m/s, jams {c['jam_rate']:.0%}")
        print(f"{data['runs']} runs in {data['wall_time']:.0f} s")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.exit(EXIT_USAGE, f"{parser.prog}: error: --workers = {args.workers} is invalid; accepted: >= 1\n")
    if args.suite == "obstacles":
        return _obstacles(args)
    started = time.perf_counter()

    def progress(done, total, result):
        if not args.quiet:
            r = result["record"]
            e = r["last_quarter_mean_abs_cross_track"]
            print(f"[{done}/{total}] {r['id']}: {r['status']}, last-quarter mean |e| = "
                  + ("n/a" if e is None else f"{e * 1000:.3g} mm")
                  + f" ({time.perf_counter() - started:.0f} s)", flush=True)

    try:
        data = run_benchmark(args.out, quick=args.quick, workers=args.workers, rrd=not args.no_rrd,
                             progress=progress)
    except ParameterError as exc:
        parser.exit(EXIT_USAGE, f"{parser.prog}: error: {exc}\n")
    if args.doc:
        write_doc(data, args.doc, args.out)
    if not args.quiet:
        for name, t in data["targets"].items():
            print(f"target {name}: {t['measured']}: " + {True: "met", False: "not met", None: "not run"}[t["met"]])
        print(f"{data['runs']} runs in {data['wall_time']:.0f} s on {data['workers']} workers")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
