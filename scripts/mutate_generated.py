"""Generated mutants (issue 21, point 1): cosmic-ray over the Python modules, a mechanical generator over
the C kernels, one command that writes the score per module, the survivors and the equivalent mutants into
docs/testing.md.

Unlike ``scripts/mutate.py`` (a hand-written list of realistic bugs), nobody picks these mutants:

* **Python**: cosmic-ray (``pip install 'cosmic-ray>=8.9,<9'``; not a dependency of the project) applies
  its core operators at every site of each module: every arithmetic operator replaced by the others of
  ``+ - * /``, every comparison by the others, unary operators, every number, ``True``/``False``,
  ``and``/``or``, ``break``/``continue``, loops that run zero times. Bitwise, shift, floor-division,
  modulo and power replacements, variable insertion/replacement, decorator removal and exception
  replacement are left out (``EXCLUDED_OPERATORS``: on floats they only raise a TypeError, which any test
  kills, and they would triple the run).
* **C**: ``c_mutants`` generates, at every code line of ``snake_mj/_cparts.c``, ``_ccontrol.c`` and
  ``_cfriction.c`` (comments, preprocessor lines and string literals skipped), one mutant per site of
  each class: a comparison turned into its strict/non-strict twin and into its negation (``<`` ->
  ``<=``, ``>=``; ``==`` <-> ``!=``), a binary ``+``/``-`` swapped, a unary minus dropped, a numeric
  constant changed (0 <-> 1, others times 2, an integer + 1), an index ``[k]`` -> ``[k + 1]``. A mutant the
  compiler refuses is *broken*, not counted.

Each module's mutants run against the tests that hold that module (``SELECTION``; the fast ones, ``-x``,
120 s per mutant), in a scratch copy of the repository (its tracked files as in the work tree; the C
library rebuilt for every C mutant). A mutant is *killed* when the selection fails or times out,
*survived* when it passes. Mutants judged equivalent (no behaviour can tell them from the original) are
listed in ``docs/mutation_equivalent.json`` with a reason each, by their id, and left out of the score.

    python scripts/mutate_generated.py                           # everything (hours: see docs/testing.md)
    python scripts/mutate_generated.py --modules controllers/pfl.py --write-doc
    python scripts/mutate_generated.py --c-only --sample 200 --seed 1
    python scripts/mutate_generated.py --list --modules snake_mj/_cparts.c   # the mutants, not run
    python scripts/mutate_generated.py --modules controllers/pfl.py --only @pfl.json  # its survivors again

``--write-doc`` replaces the section between the markers ``<!-- generated-mutants:begin -->`` and
``<!-- generated-mutants:end -->`` of docs/testing.md with the results (per module: mutants, killed,
survived, equivalent, broken, score = killed / (killed + survived) and the issue's target), and
``--json FILE`` writes them all. Not part of CI: the whole run is long.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import sqlite3
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
from mutate import build, make_scratch  # noqa: E402 - the scratch copy and the build of scripts/mutate.py

DOC = ROOT / "docs" / "testing.md"
EQUIVALENT = ROOT / "docs" / "mutation_equivalent.json"
BEGIN, END = "<!-- generated-mutants:begin -->", "<!-- generated-mutants:end -->"

EXCLUDED_OPERATORS = [r"core/ReplaceBinaryOperator_.*_(BitOr|BitAnd|BitXor|LShift|RShift|FloorDiv|Mod|Pow)",
                      r"core/ReplaceBinaryOperator_(BitOr|BitAnd|BitXor|LShift|RShift|FloorDiv|Mod|Pow)_.*",
                      r"core/VariableInserter", r"core/VariableReplacer", r"core/RemoveDecorator",
                      r"core/ExceptionReplacer"]

FAST = "-m 'not slow' -x -q -p no:cacheprovider -o addopts=''"
_PATHS = "tests/test_paths.py tests/test_properties_geometry.py tests/test_guidance_geometry.py"
_LAWS = "tests/test_equations.py tests/test_laws.py tests/test_properties_kernels.py tests/test_ccontrol.py"
_PLANT = "tests/test_model.py tests/test_state_setter.py tests/test_simulation.py tests/test_sim.py"
#: module -> the tests that hold it (pytest arguments after FAST), and the issue's target score
SELECTION = {
    "controllers/paths.py": (_PATHS + " tests/test_properties_kernels.py", 0.9),
    "controllers/waypoints.py": ("tests/test_waypoints.py " + _PATHS + " tests/test_properties_kernels.py", 0.9),
    "controllers/guidance.py": ("tests/test_guidance_geometry.py " + _LAWS, 0.9),
    "controllers/los.py": (_LAWS + " tests/test_guidance_geometry.py", 0.9),
    "controllers/heading.py": (_LAWS, 0.9),
    "controllers/cascaded.py": (_LAWS, 0.9),
    "controllers/averaged.py": ("tests/test_laws.py tests/test_equations.py", 0.9),
    "controllers/gait.py": (_LAWS, 0.9),
    "controllers/pfl.py": ("tests/test_pfl.py tests/test_pfl_inverse.py tests/test_equations.py", 0.9),
    "controllers/path_following.py": (_LAWS, 0.9),
    "controllers/parts.py": ("tests/test_registry.py tests/test_equations.py", 0.9),
    "snake_mj/metrics.py": ("tests/test_oracles.py tests/test_benchmark.py tests/test_cli.py", 0.9),
    "snake_mj/benchmark/targets.py": ("tests/test_oracles.py tests/test_benchmark.py", 0.9),
    "snake_mj/sweep/store.py": ("tests/test_sweep_table.py tests/test_sweep.py", 0.9),
    "snake_mj/recording/text.py": ("tests/test_recording.py tests/test_outputs.py tests/test_cli.py", 0.9),
    "snake_mj/plant.py": (_PLANT + " tests/test_symmetry.py", 0.8),
    "snake_mj/friction.py": ("tests/test_friction.py tests/test_physics_laws.py tests/test_accuracy.py", 0.8),
    "snake_mj/state.py": (_PLANT, 0.8),
    "snake_mj/sim.py": (_PLANT + " tests/test_equations.py", 0.8),
    "snake_mj/trajectory.py": ("tests/test_simulation.py tests/test_outputs.py", 0.8),
    "snake_mj/ccontrol.py": ("tests/test_ccontrol.py tests/test_properties_kernels.py", 0.8),
    "snake_mj/run.py": ("tests/test_cli.py tests/test_reliability_cli.py", 0.8),
    "snake_mj/rrd.py": ("tests/test_recording.py tests/test_outputs.py", 0.8),
    "snake_mj/_cparts.c": (_LAWS + " tests/test_waypoints.py tests/test_guidance_geometry.py", 0.9),
    "snake_mj/_ccontrol.c": (_LAWS + " tests/test_native.py", 0.8),
    "snake_mj/_cfriction.c": ("tests/test_native.py tests/test_friction.py tests/test_physics_laws.py", 0.8),
}
C_SOURCES = [m for m in SELECTION if m.endswith(".c")]


@dataclass(frozen=True)
class Result:
    id: str            # "<module>:<line>:<operator>:<occurrence>"
    module: str
    line: int
    what: str          # the operator, or "old -> new"
    outcome: str       # killed, survived, equivalent, broken, timeout (counted as killed)
    seconds: float = 0.0


# -- C: the mechanical generator ---------------------------------------------------------------------------
_COMPARE = {"<=": ["<", ">"], ">=": [">", "<"], "<": ["<=", ">="], ">": [">=", "<="], "==": ["!="], "!=": ["=="]}
_TOKEN = re.compile(r"(?P<cmp><=|>=|==|!=|(?<![<>\-])[<>](?![<>=]))|(?P<num>(?<![\w.])\d+\.?\d*(?:[eE][-+]?\d+)?"
                    r"(?![\w.]))|(?P<idx>\[(?P<inner>[^\[\]]+)\])|(?P<bin>(?<=[\w)\]] )[+-](?= [\w(]))|"
                    r"(?P<neg>(?<=[(,=?:] )-(?=[\w(])|(?<=\()-(?=[\w(])|(?<=return )-(?=[\w(]))")


def _code_lines(text: str):
    """(line number, code) of the lines inside function bodies that carry code: comments, preprocessor
    lines and string literals blanked, so that no mutant lands in them."""
    depth, in_block = 0, False
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw
        if in_block:
            if "*/" not in line:
                continue
            line, in_block = line.split("*/", 1)[1], False
        line = re.sub(r"/\*.*?\*/", "", line)
        if "/*" in line:
            line, in_block = line.split("/*", 1)[0], True
        line = line.split("//", 1)[0]
        line = re.sub(r'"(\\.|[^"\\])*"', lambda m: " " * len(m.group(0)), line)
        if line.lstrip().startswith("#"):
            continue
        inside = depth > 0
        depth += line.count("{") - line.count("}")
        if inside and line.strip():
            yield no, line


def _replacements(m: re.Match) -> list[str]:
    if m.group("cmp"):
        return _COMPARE[m.group("cmp")]
    if m.group("num"):
        s = m.group("num")
        v = float(s)
        if "." in s or "e" in s.lower():
            return ["1.0" if v == 0 else ("0.0" if v == 1 else repr(2 * v))]
        return ["1" if v == 0 else ("0" if v == 1 else str(int(v) + 1))]
    if m.group("idx"):
        inner = m.group("inner").strip()
        return [f"[{inner} + 1]"] if inner else []
    if m.group("bin"):
        return ["-" if m.group("bin") == "+" else "+"]
    if m.group("neg"):
        return [""]
    return []


def c_mutants(module: str, text: str | None = None) -> list[tuple[str, int, int, int, str, str]]:
    """(id, line, start, end, old, new) of every generated mutant of a C source (``text``: its text
    instead of the file's)."""
    text = (ROOT / module).read_text() if text is None else text
    out = []
    for no, line in _code_lines(text):
        for m in _TOKEN.finditer(line):
            kind = next(k for k in ("cmp", "num", "idx", "bin", "neg") if m.group(k) is not None)
            for k, new in enumerate(_replacements(m)):
                out.append((f"{module}:{no}:{kind}:{m.start()}:{k}", no, m.start(), m.end(), m.group(0), new))
    return out


def _apply_c(scratch: Path, module: str, line: int, start: int, end: int, new: str) -> str:
    f = scratch / module
    original = f.read_text()
    lines = original.splitlines(keepends=True)
    lines[line - 1] = lines[line - 1][:start] + new + lines[line - 1][end:]
    f.write_text("".join(lines))
    return original


def _pytest(scratch: Path, select: str, timeout: float) -> tuple[str, float]:
    cmd = f"{sys.executable} -m pytest {FAST} {select}"
    env = dict(os.environ, PYTHONPATH=str(scratch), PYTHONDONTWRITEBYTECODE="1")
    start = time.monotonic()
    try:
        r = subprocess.run(cmd, shell=True, cwd=scratch, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.monotonic() - start
    return ("survived" if r.returncode == 0 else "killed"), time.monotonic() - start


def _baseline(scratch: Path, module: str, timeout: float) -> None:
    """The unmutated selection must pass, else every mutant would count as killed."""
    outcome, took = _pytest(scratch, SELECTION[module][0], 3 * timeout)
    if outcome != "survived":
        raise SystemExit(f"{module}: the unmutated selection ({SELECTION[module][0]}) fails ({outcome}); "
                         "fix it (or --select another) before counting mutants")
    print(f"  baseline passes in {took:.0f} s", flush=True)


def run_c(scratch: Path, module: str, mutants, timeout: float, equivalent: dict) -> list[Result]:
    select = SELECTION[module][0]
    _baseline(scratch, module, timeout)
    out = []
    for mid, line, start, end, old, new in mutants:
        what = f"{old.strip()} -> {new.strip() or '(removed)'}"
        if mid in equivalent:
            out.append(Result(mid, module, line, what, "equivalent"))
            continue
        original = _apply_c(scratch, module, line, start, end, new)
        try:
            if not build(scratch):
                out.append(Result(mid, module, line, what, "broken"))
                continue
            outcome, took = _pytest(scratch, select, timeout)
            out.append(Result(mid, module, line, what, outcome, round(took, 1)))
        finally:
            (scratch / module).write_text(original)
        print(f"  {out[-1].outcome:9s} {mid} {what}", flush=True)
    if not build(scratch):
        raise SystemExit(f"the unmutated {module} no longer builds in {scratch}")
    return out


# -- Python: cosmic-ray --------------------------------------------------------------------------------------
def _cr_config(scratch: Path, module: str, timeout: float) -> Path:
    select = SELECTION[module][0]
    cfg = scratch / f".cr-{module.replace('/', '_')}.toml"
    excluded = ", ".join(json.dumps(e) for e in EXCLUDED_OPERATORS)
    cfg.write_text(f"""[cosmic-ray]
module-path = {json.dumps(module)}
timeout = {timeout}
excluded-modules = []
test-command = {json.dumps(f"{sys.executable} -m pytest {FAST} {select}")}

[cosmic-ray.distributor]
name = "local"

[cosmic-ray.filters.operators-filter]
exclude-operators = [{excluded}]
""")
    return cfg


def python_mutants(scratch: Path, module: str, timeout: float) -> Path:
    """The cosmic-ray session of ``module`` (initialized and filtered, not run)."""
    cfg = _cr_config(scratch, module, timeout)
    session = cfg.with_suffix(".sqlite")
    session.unlink(missing_ok=True)
    bindir = Path(sys.executable).parent
    env = dict(os.environ, PYTHONPATH=str(scratch))
    subprocess.run([str(bindir / "cosmic-ray"), "init", str(cfg), str(session)], cwd=scratch, env=env, check=True)
    subprocess.run([str(bindir / "cr-filter-operators"), str(session), str(cfg)], cwd=scratch, env=env, check=True)
    return session


def _session_rows(session: Path):
    """(job_id, line, operator, occurrence, test_outcome or None, worker_outcome or None) from the
    cosmic-ray session database."""
    con = sqlite3.connect(session)
    try:
        rows = con.execute("""
            SELECT m.job_id, m.start_pos_row, m.operator_name, m.occurrence, r.test_outcome, r.worker_outcome
            FROM mutation_specs m LEFT JOIN work_results r ON r.job_id = m.job_id""").fetchall()
    finally:
        con.close()
    return rows


def run_python(scratch: Path, module: str, timeout: float, equivalent: dict, sample: int | None,
               rng: random.Random, only: set | None = None) -> list[Result]:
    _baseline(scratch, module, timeout)
    session = python_mutants(scratch, module, timeout)
    rows = [r for r in _session_rows(session) if r[5] is None]     # pending: not filtered out
    if only is not None:
        keep = {r[0] for r in rows if f"{module}:{r[1]}:{r[2].removeprefix('core/')}:{r[3]}" in only}
    elif sample is not None and len(rows) > sample:
        keep = {r[0] for r in rng.sample(rows, sample)}
    else:
        keep = None
    if keep is not None:                                # mark the others as done: skipped
        con = sqlite3.connect(session)
        con.executemany("INSERT OR REPLACE INTO work_results (job_id, worker_outcome, output, test_outcome, diff)"
                        " VALUES (?, 'SKIPPED', 'not drawn', 'SURVIVED', '')",
                        [(r[0],) for r in rows if r[0] not in keep])
        con.commit()
        con.close()
    bindir = Path(sys.executable).parent
    env = dict(os.environ, PYTHONPATH=str(scratch), PYTHONDONTWRITEBYTECODE="1")
    subprocess.run([str(bindir / "cosmic-ray"), "exec", str(_cr_config(scratch, module, timeout)), str(session)],
                   cwd=scratch, env=env, check=True)
    out = []
    for job, line, op, occ, test, worker in _session_rows(session):
        mid = f"{module}:{line}:{op.removeprefix('core/')}:{occ}"
        worker = (worker or "").upper()
        test = (test or "").upper()
        if worker == "SKIPPED":
            if mid in equivalent:
                out.append(Result(mid, module, line, op, "equivalent"))
            continue                     # filtered out, or not drawn
        if mid in equivalent:
            outcome = "equivalent"
        elif worker in ("ABNORMAL",):
            outcome = "timeout"
        elif test == "KILLED":
            outcome = "killed"
        elif test == "INCOMPETENT" or worker == "EXCEPTION":
            outcome = "broken"
        else:
            outcome = "survived"
        out.append(Result(mid, module, line, op.removeprefix("core/"), outcome))
    return out


# -- the report ---------------------------------------------------------------------------------------------
def summarize(results: list[Result], equivalent: dict) -> str:
    lines = ["| module | mutants | killed (timeouts) | survived | equivalent | broken | score | target |",
             "|---|---|---|---|---|---|---|---|"]
    by = {}
    for r in results:
        by.setdefault(r.module, []).append(r)
    for module in SELECTION:
        rs = by.get(module)
        if not rs:
            continue
        n = {k: sum(r.outcome == k for r in rs) for k in ("killed", "timeout", "survived", "equivalent", "broken")}
        killed = n["killed"] + n["timeout"]
        counted = killed + n["survived"]
        score = f"{100 * killed / counted:.1f} %" if counted else "-"
        lines.append(f"| `{module}` | {len(rs)} | {killed} ({n['timeout']}) | {n['survived']} | {n['equivalent']} "
                     f"| {n['broken']} | {score} | {100 * SELECTION[module][1]:.0f} % |")
    survivors = [r for r in results if r.outcome == "survived"]
    lines += ["", f"Survivors ({len(survivors)}):", ""]
    lines += [f"* `{r.id}` ({r.what})" for r in survivors] or ["* none"]
    eq = [r for r in results if r.outcome == "equivalent"]
    lines += ["", f"Judged equivalent ({len(eq)}, reasons in `docs/mutation_equivalent.json`):", ""]
    lines += [f"* `{r.id}` ({r.what}): {equivalent[r.id]}" for r in eq] or ["* none"]
    return "\n".join(lines)


def write_doc(text: str, command: str) -> None:
    doc = DOC.read_text()
    block = f"{BEGIN}\nGenerated by `{command}` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.\n\n{text}\n{END}"
    if BEGIN in doc and END in doc:
        doc = doc[:doc.index(BEGIN)] + block + doc[doc.index(END) + len(END):]
    else:
        doc = doc.rstrip() + "\n\n" + block + "\n"
    DOC.write_text(doc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modules", help="comma-separated modules of SELECTION (default: all)")
    ap.add_argument("--python-only", action="store_true")
    ap.add_argument("--c-only", action="store_true")
    ap.add_argument("--list", action="store_true", help="list the C mutants (and count the Python ones); run none")
    ap.add_argument("--sample", type=int, help="at most this many mutants per module, drawn at random")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", help="comma-separated mutant ids (as in the results), or @FILE of a --json's "
                                   "survivors: run these only")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per mutant's selection")
    ap.add_argument("--select", help="pytest arguments instead of each module's SELECTION (e.g. a quick check)")
    ap.add_argument("--json", type=Path, help="write every result here")
    ap.add_argument("--write-doc", action="store_true", help="write the summary into docs/testing.md")
    ap.add_argument("--keep", action="store_true", help="keep the scratch copy")
    ap.add_argument("--report", type=Path, nargs="+", metavar="JSON",
                    help="run nothing: summarize the results of earlier --json files (a later file's result of a "
                         "mutant replaces an earlier one's, e.g. a rerun with --only), and with --write-doc write them")
    args = ap.parse_args(argv)
    if args.report:
        equivalent = json.loads(EQUIVALENT.read_text()) if EQUIVALENT.exists() else {}
        by_id = {}                    # a later file's result of a mutant replaces an earlier one's (--only)
        for f in args.report:
            for r in json.loads(f.read_text()):
                by_id[r["id"]] = Result(**r)
        # the judgments as they are now: a mutant judged equivalent since its run counts as equivalent
        results = [Result(**{**asdict(r), "outcome": "equivalent"}) if r.id in equivalent else r
                   for r in by_id.values()]
        text = summarize(results, equivalent)
        print(text)
        if args.write_doc:
            write_doc(text, "python scripts/mutate_generated.py " + " ".join(argv if argv is not None else sys.argv[1:]))
        return 0
    modules = args.modules.split(",") if args.modules else list(SELECTION)
    unknown = [m for m in modules if m not in SELECTION]
    if unknown:
        ap.error(f"--modules: not in SELECTION: {', '.join(unknown)}")
    if args.python_only:
        modules = [m for m in modules if not m.endswith(".c")]
    if args.c_only:
        modules = [m for m in modules if m.endswith(".c")]
    if shutil.which("cosmic-ray", path=str(Path(sys.executable).parent)) is None and \
            any(not m.endswith(".c") for m in modules):
        raise SystemExit("cosmic-ray is not installed: pip install 'cosmic-ray>=8.9,<9'")
    if args.select:
        for m in modules:
            SELECTION[m] = (args.select, SELECTION[m][1])
    equivalent = json.loads(EQUIVALENT.read_text()) if EQUIVALENT.exists() else {}
    rng = random.Random(args.seed)
    only = None
    if args.only:
        if args.only.startswith("@"):
            only = {r["id"] for r in json.loads(Path(args.only[1:]).read_text()) if r["outcome"] == "survived"}
        else:
            only = set(args.only.split(","))
    if args.list:
        for m in modules:
            if m.endswith(".c"):
                for mid, line, _, _, old, new in c_mutants(m):
                    print(f"{mid}\t{old.strip()} -> {new.strip() or '(removed)'}")
        return 0
    scratch = make_scratch(ROOT)
    print(f"scratch copy: {scratch}", flush=True)
    results: list[Result] = []
    try:
        for m in modules:
            print(f"{m}:", flush=True)
            if m.endswith(".c"):
                ms = c_mutants(m)
                if only is not None:
                    ms = [x for x in ms if x[0] in only]
                elif args.sample is not None and len(ms) > args.sample:
                    ms = sorted(rng.sample(ms, args.sample), key=lambda x: (x[1], x[2]))
                results += run_c(scratch, m, ms, args.timeout, equivalent)
            else:
                results += run_python(scratch, m, args.timeout, equivalent, args.sample, rng, only)
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)
    text = summarize(results, equivalent)
    print(text)
    if args.json:
        args.json.write_text(json.dumps([asdict(r) for r in results], indent=1))
    if args.write_doc:
        write_doc(text, "python scripts/mutate_generated.py " + " ".join(argv if argv is not None else sys.argv[1:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
