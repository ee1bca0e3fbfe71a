"""``python -m snake_mj.reproduce``: run, compute, write results.json, the figures and the document.

    python -m snake_mj.reproduce --out docs/reproduction --doc docs/reproduction.md   # the committed outputs
    python -m snake_mj.reproduce --out /tmp/repro --quick                            # short runs, for tests

Exit status: 0 done; 2 invalid input or matplotlib missing.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from snake_mj.params import ParameterError
from snake_mj.reproduce.claims import compute_results
from snake_mj.reproduce.figures import FIGURES, plot_all, require_matplotlib
from snake_mj.reproduce.render import render
from snake_mj.reproduce.runs import run_all

__all__ = ["main", "write_doc", "write_results"]


def write_results(res: dict, path: Path) -> None:
    path.write_text(json.dumps(res, indent=1, sort_keys=True, allow_nan=False) + "\n", encoding="utf-8")


def write_doc(res: dict, doc: Path, out: Path) -> None:
    rel = os.path.relpath(out.resolve(), doc.resolve().parent).replace(os.sep, "/")
    doc.write_text(render(res, rel), encoding="utf-8")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m snake_mj.reproduce",
                                description="Reproduce the paper claim by claim: runs, figures, numbers, "
                                            "verdicts, the claims document.",
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="directory for the PNGs, the .rrd recordings and results.json")
    p.add_argument("--doc", metavar="FILE", help="also write the claims document (Markdown) here")
    p.add_argument("--quick", action="store_true", help="short runs (for tests; not the reproduction)")
    p.add_argument("--no-rrd", action="store_true", help="do not write the .rrd recordings")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    out = Path(args.out)
    try:
        require_matplotlib()
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ParameterError("--out", str(out), f"a writable directory ({exc.strerror})") from None
        if not os.access(out, os.W_OK):
            raise ParameterError("--out", str(out), "a writable directory")
        if args.doc and not os.access(Path(args.doc).resolve().parent, os.W_OK):
            raise ParameterError("--doc", args.doc, "a file in an existing, writable directory")
    except ParameterError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    started = time.perf_counter()
    runs = run_all(None if args.no_rrd else out, quick=args.quick)
    sim_wall = time.perf_counter() - started
    res = compute_results(runs, quick=args.quick)
    write_results(res, out / "results.json")
    plot_all(runs, res, out)
    if args.doc:
        write_doc(res, Path(args.doc), out)
    total = time.perf_counter() - started
    for name, (sc, traj) in runs.items():
        print(f"{name:<18} {traj.status:<17} {traj.t[-1]:7.2f} s simulated in {traj.wall_time:6.1f} s")
    print(f"simulation {sim_wall:.1f} s, total {total:.1f} s wall; wrote {out}/results.json, "
          f"{len(FIGURES)} figures" + ("" if args.no_rrd else f", {len(runs)} recordings")
          + (f" and {args.doc}" if args.doc else ""))
    print(verdict_lines(res))
    return 0


#: the terminal's caveat on the verdicts of a --quick run (the document has its own, render.py)
QUICK_CAVEAT = ("quick mode: short runs, not the paper's 200 s; a claim about how a run ends (e.g. the default "
                "law meeting (26)-(27)) may not hold here only because the runs are short. Run without "
                "--quick for the reproduction's verdicts:")


def verdict_lines(res: dict) -> str:
    """The verdicts, one line per claim, under the quick-mode caveat if the runs were short."""
    lines = [QUICK_CAVEAT] if res.get("quick") else []
    lines += [f"  {claim:<18} {verdict}" + (" (quick)" if res.get("quick") else "")
              for claim, verdict in res["verdicts"].items()]
    return "\n".join(lines)
