"""``python -m snake_mj.reproduce``: run, compute, write results.json, the figures and the document.

    python -m snake_mj.reproduce --out docs/reproduction --doc docs/reproduction.md   # the committed outputs
    python -m snake_mj.reproduce --out /tmp/repro --quick                            # short runs, for tests

Exit status (``snake_mj.command``, docs/reliability.md): 0 done; 1 a failure (one line); 2 invalid input
(``--out``, ``--doc``, matplotlib missing: nothing written); 130, 143, 129 stopped by SIGINT, SIGTERM,
SIGHUP (the run in flight ends with its recording finished; results.json, the figures and the document
are written only by a whole reproduction, so the same command runs it again).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from snake_mj import command
from snake_mj.reproduce.claims import compute_results
from snake_mj.reproduce.figures import FIGURES, plot_all, require_matplotlib
from snake_mj.reproduce.render import render
from snake_mj.reproduce.runs import FULL as SCENARIO_NAMES
from snake_mj.reproduce.runs import run_all

__all__ = ["main", "write_doc", "write_results"]

PROG = "python -m snake_mj.reproduce"


def write_results(res: dict, path: Path) -> None:
    command.write_atomic(path, json.dumps(res, indent=1, sort_keys=True, allow_nan=False) + "\n")


def write_doc(res: dict, doc: Path, out: Path) -> None:
    rel = os.path.relpath(out.resolve(), doc.resolve().parent).replace(os.sep, "/")
    command.write_atomic(doc, render(res, rel))


def _parser() -> command.ArgumentParser:
    p = command.ArgumentParser(prog=PROG,
                               description="Reproduce the paper claim by claim: runs, figures, numbers, "
                                           "verdicts, the claims document.",
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="directory for the PNGs, the .rrd recordings and results.json")
    p.add_argument("--doc", metavar="FILE", help="also write the claims document (Markdown) here (not a file "
                                                 "the reproduction writes in DIR)")
    p.add_argument("--quick", action="store_true", help="short runs (for tests; not the reproduction)")
    p.add_argument("--no-rrd", action="store_true", help="do not write the .rrd recordings")
    return p


def _written_by_the_reproduction(rel: Path) -> bool:
    return len(rel.parts) == 1 and (rel.name == "results.json" or rel.name in FIGURES or rel.suffix == ".rrd")


def _body(argv, signals) -> int:
    args = _parser().parse_args(argv)
    out = Path(args.out)
    require_matplotlib()
    if args.doc:   # distinct first: checking --doc creates its directory
        command.check_distinct({"--doc": Path(args.doc)}, within={"--out": (out, _written_by_the_reproduction)})
        command.check_output(args.doc, "--doc")
    command.check_output_dir(out, "--out")
    started = time.perf_counter()
    try:
        runs = run_all(None if args.no_rrd else out, quick=args.quick)
    except KeyboardInterrupt as exc:
        done = getattr(exc, "runs", {})
        exc.kept = (f"{len(done)} of {len(SCENARIO_NAMES)} runs were simulated" + ("" if args.no_rrd else
                    ", their recordings finished") + "; results.json, the figures and the document are written "
                    "only by a whole reproduction (earlier ones are left as they were): the same command runs "
                    "it again")
        raise
    sim_wall = time.perf_counter() - started
    res = compute_results(runs, quick=args.quick)
    with signals.deferred():
        write_results(res, out / "results.json")
    plot_all(runs, res, out)
    if args.doc:
        with signals.deferred():
            write_doc(res, Path(args.doc), out)
    total = time.perf_counter() - started
    for name, (sc, traj) in runs.items():
        command.say(f"{name:<18} {traj.status:<17} {traj.t[-1]:7.2f} s simulated in {traj.wall_time:6.1f} s")
    command.say(f"simulation {sim_wall:.1f} s, total {total:.1f} s wall; wrote {out}/results.json, "
                f"{len(FIGURES)} figures" + ("" if args.no_rrd else f", {len(runs)} recordings")
                + (f" and {args.doc}" if args.doc else ""))
    command.say(verdict_lines(res))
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


def main(argv: list[str] | None = None) -> int:
    return command.Command(PROG, "the reproduction's outputs").main(_body, argv)
