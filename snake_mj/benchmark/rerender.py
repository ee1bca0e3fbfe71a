"""``python -m snake_mj.benchmark.rerender DIR DOC``: the report of the benchmark in DIR rendered again from
its records (``report.rerender``: the cells and targets recomputed from ``DIR/records.parquet``), without
repeating the runs."""

from __future__ import annotations

import sys

from snake_mj.benchmark.report import rerender


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m snake_mj.benchmark.rerender DIR DOC  (DIR: a benchmark's --out directory)",
              file=sys.stderr)
        return 2
    rerender(argv[0], argv[1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
