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
    return p


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.exit(EXIT_USAGE, f"{parser.prog}: error: --workers = {args.workers} is invalid; accepted: >= 1\n")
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
            print(f"target {name}: " + (f"not evaluated: {t['measured']}" if t["met"] is None else
                                        f"{t['measured']}: " + ("met" if t["met"] else "not met")))
        print(f"{data['runs']} runs in {data['wall_time']:.0f} s on {data['workers']} workers")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
