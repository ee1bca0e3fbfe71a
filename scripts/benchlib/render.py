"""``docs/performance.md`` from the bench's JSON: every number on the page is read from it (or derived
from it, with the arithmetic shown); the explanations are fixed text.

    python scripts/bench.py --render docs/bench.json --doc docs/performance.md

Sections of the page that other benchmarks own (``KEPT``: the "Sweeps" section, from
``scripts/bench_sweep.py`` and ``docs/bench_sweep.json``) are kept as they are in the existing file, after
the rendered part (``write``).
"""

from __future__ import annotations

import math

from .targets import TODAY_COMMIT

CLI = "python -m snake_mj.run"


# ------------------------------------------------------------------------------------------ numbers

def num(x, digits: int = 3) -> str:
    """x with ``digits`` significant digits, as 1.23 · 10⁵ when large; "—" for None."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if x == 0:
        return "0"
    e = math.floor(math.log10(abs(x)))
    if e >= 5 or e <= -3:
        m = x / 10**e
        sup = str(e).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))
        return f"{m:.{digits - 1}f} · 10{sup}"
    return f"{x:.{max(0, digits - 1 - e)}f}"


def fixed(x, places: int = 2) -> str:
    return "—" if x is None else f"{x:.{places}f}"


def best(row: dict, key: str = "us_per_control_step") -> float:
    return row[key]["best"]


def _table(header: list[str], rows: list[list], align: str | None = None) -> str:
    align = align or "l" + "r" * (len(header) - 1)
    marks = ["---:" if a == "r" else "---" for a in align]
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(marks) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


# ------------------------------------------------------------------------------------------ sections

def _header(r: dict, json_name: str) -> str:
    load = r["loadavg"]
    during = [v[0] for k, v in load.items() if k not in ("start", "end")]
    level = r["level"]
    run_cmd = "python scripts/bench.py --json docs/bench.json --doc docs/performance.md"
    if level != "full":
        run_cmd = run_cmd.replace("bench.py", f"bench.py --{level}")
    return f"""# Performance

**Where the numbers come from.** Every measured number on this page comes from
[`docs/{json_name}`]({json_name}), written by one run ({level} sizes) of

```sh
{run_cmd}
```

and the page itself is rendered from that JSON (`scripts/benchlib/render.py`;
`python scripts/bench.py --render docs/bench.json --doc docs/performance.md` renders it again without
measuring). Two kinds of numbers are not measurements of this run: **today** is the committed
`docs/bench.json` of commit {TODAY_COMMIT}, before issue 11 (the bench reads it with `git show`), and numbers
marked **(derived)** are differences or ratios of JSON numbers, with the arithmetic shown.

The machine had {r['cpus']} CPUs (`{r['cpu_model']}`), MuJoCo {r['mujoco']}, numpy {r['numpy']} and Python
{r['python']}; the default friction resolved to `"{r['default_friction_mode']}"`. The run took
{r['wall_s']:.0f} s. The machine is shared with other engineers' work: the 1-minute load average was
{load['start'][0]:.2f} at the start, between {min(during):.2f} and {max(during):.2f} before the sections, and
{load['end'][0]:.2f} at the end (on 2 cores, a load above 2 means that other processes wanted the cores
this benchmark ran on).

**Statistic.** Every time is wall-clock. The rows of each section run round by round, interleaved, so
that a transient load hits every row alike, and the tables and the targets use the **best** (the least
disturbed by other work); the JSON also keeps every round and the median. The single runs (the
sections "single runs" and "every stock path") are interleaved more finely: each run is advanced in
equal chunks (`Simulation.advance`), chunk 1 of every row, then chunk 2 of every row, and so on, and
their best is the **chunk-best**: for each chunk the fastest round, summed (each chunk is the same
deterministic piece of work in every round). The best and the median whole run are shown beside it,
and so is the same chunk-best in CPU time of the process (`time.process_time`, which does not count the
time other processes held the core; it includes the recorder's background threads). Bare stepping,
the reference of every ratio, is measured at the start and again at the end of the run, and the best
over both passes is used, so that a quiet moment at the start does not flatter the ratios.

`python scripts/bench.py --quick` runs every section with shorter runs, and `--smoke` at tiny sizes in
seconds; `tests/test_bench.py` runs `--smoke` and checks the JSON's structure and that its numbers are
positive and finite, with no timing assertions.
"""


def _targets(r: dict) -> str:
    rows = [[t["target"], t["source"], f"{num(t['measured'])} ({t['sense']} {num(t['limit'])}); {t['detail']}",
             "**PASS**" if t["pass"] else "**FAIL**",
             f"{num(t['measured_cpu'])}, {'pass' if t['pass_cpu'] else 'fail'}" if "measured_cpu" in t else "—"]
            for t in r["targets"]]
    n_fail = sum(not t["pass"] for t in r["targets"])
    verdict = ("Every target passes." if n_fail == 0 else
               f"{n_fail} of {len(r['targets'])} targets fail; see [the failing targets](#the-failing-targets).")
    return f"""## The targets

The targets of issue 11 (points 4-7), and those of the earlier issue that this one keeps. {verdict} The
verdict is wall-clock (for single runs, the chunk-best). The last column is the same measure from CPU
time, for single runs: a cross-check that does not count the time other processes held the core (it is
not the verdict).

{_table(["target", "source", "measured (wall-clock)", "verdict", "CPU time"], rows, "lllll")}
"""


def _bare(r: dict) -> str:
    b = r["bare"]
    rows = [[f"`{k}`", v["model"], v["loop"], v["friction"], fixed(best(v, "us_per_step")),
             fixed(v["us_per_step"]["median"]), fixed(v["ratio_to_bare"])] for k, v in b.items()]
    ref = best(b["snake4.xml"], "us_per_step")
    cf = best(b["snake4.xml C friction"], "us_per_step")
    return f"""## The reference: bare stepping

`mj_step` (RK4, 1 ms) of `models/snake4.xml`, the paper's robot, from a Python loop: **{ref:.2f} µs per
step**. Every ratio on this page is to this number. "C loop" is `mujoco.batch.Batch(nsim=1).step(nstep=k)`
on one thread; "C callback" is the native friction (`snake_mj.native.native_friction`), which writes the
friction into `xfrc_applied` at each of the four RK4 stages: it adds {cf - ref:.2f} µs per step (derived:
{cf:.2f} − {ref:.2f}). µs per step:

{_table(["row", "model", "loop", "friction", "best", "median", "ratio to bare"], rows, "llllrrr")}
"""


_CLOSED_WHAT = {
    "stock rec": "the stock scenario, all in C, recording",
    "stock": "the same, no recording, every sample kept",
    "mixed user PD rec": "the stock stack with the user's saturated PD in Python, recording",
    "mixed plugin rec": "the same with `examples/plugin_heading.py`'s law, recording",
    "python rec": "the wholly-Python controller, recording",
    "python short": "the wholly-Python controller, no recording, every sample kept (today's row)",
    "N=32 rec": "N = 32, all in C, recording",
    "500 pegs rec": "the stock run among 500 pegs (issue 17: at most 2x stock rec)",
}


def _closed(r: dict) -> str:
    c = r.get("closed_loop")
    if not c:
        return ""
    rows = [[f"`{k}`", _CLOSED_WHAT.get(k, k), v["controller_backend"], f"{v['duration_s']:g}", v["rounds"],
             f"**{fixed(v['us_per_control_step_chunk_best'])}**", fixed(best(v)), fixed(v["us_per_control_step"]["median"]),
             fixed(v["cpu_us_per_control_step_chunk_best"]), f"{v['real_time_factor']:.1f}", f"{v['ratio_to_bare']:.2f}",
             f"`{v['bare_model']}`"] for k, v in c["rows"].items()]
    agree = "\n".join(f"* {k}: max |Δ CM| {num(v['cm_m'])} m, |Δ heading| {num(v['heading_rad'])} rad, "
                      f"|Δ torque| {num(v['torque_nm'])} N m over {v['samples']} samples."
                      for k, v in c["agreement"].items())
    skipped = "".join(f"\n* skipped `{k}`: {why}" for k, why in c.get("skipped", {}).items())
    t = r.get("today_committed", {})
    py = c["rows"].get("python short")
    today = ""
    if py and "unavailable" not in t:
        today = f"""
**The wholly-Python controller against today.** Today ({TODAY_COMMIT}, `{t['row']}`: {t['duration_s']:g} s,
no recording, `sample_every={t['sample_every']}`): {t['us_per_control_step']:.1f} µs per control step,
{t['real_time_factor']:.2f}× real time, {t['ratio_to_bare']:.2f}× its run's bare step ({t['bare_us']:.2f} µs). This
run, the same configuration (`python short`): {py['us_per_control_step_chunk_best']:.1f} µs (chunk-best), {py['real_time_factor']:.2f}× real time,
{py['ratio_to_bare']:.2f}× this run's bare step ({py['bare_us']:.2f} µs); in CPU time
{py['cpu_us_per_control_step_chunk_best']:.1f} µs, {py['cpu_ratio_to_bare']:.2f}× bare stepping's CPU time. {_same(c)}
"""
    return f"""## Single runs

N = 4 and the stock slope scenario unless named: 200 s in the full run from the default initial error,
the slope path, the look-ahead guidance, the saturated PD heading law, the serpenoid gait, the joint law
(29) and PFL (21). "Recording" is a Rerun `Recorder` writing a temporary `.rrd` at 100 Hz
(`sample_every=10`, `geometry_every=4`: what `{CLI}` does at its default `--record-rate`), with
`Recorder.close()` in the time. The time is the loop's (`Trajectory.wall_time`), not the building of
the model and of the C form.

How the controller runs (`snake_mj.sim`, `snake_mj.ccontrol`):

* **native** (all in C, inside `mj_step`): the controller needs M, the bias forces and the friction at
  the state of t_k, and MuJoCo computes exactly these in the first forward pass of the step that starts
  at t_k, just before its control callback, which is the C friction. The loop writes k into
  `data.userdata` before the step; the friction callback's stage hook evaluates the controller there
  (each part's C kernel, `_cparts.c`, composed in `_ccontrol.c`) and writes `data.ctrl`. The torques are
  held over the four RK4 stages; the forward pass is not paid twice.
* **mixed**: the same, but a part without a C kernel (here the user's heading law) is called back in
  Python, through a ctypes hook, once per control period, with its inputs laid out as `snake_mj.signals`
  declares them. The rest of the stack stays in C.
* **python**: the loop converts the state, calls `controller(t, observation)` and writes the torques.

µs per control step: the chunk-best ({c['chunks']} chunks), the best and the median whole run, and the CPU
chunk-best; the real-time factor and the ratio to bare stepping are of the chunk-best:

{_table(["row", "what", "backend", "s", "rounds", "chunk-best", "best run", "median run", "CPU", "real-time factor", "ratio to bare", "bare row"], rows, "lllrrrrrrrrl")}

Agreement (the same law in C, called back in Python, and wholly in Python must give the same run):

{agree}{skipped}
{today}"""


def _same(c: dict) -> str:
    """Whether the wholly-Python run equals the C run (the agreement check), in words."""
    a = c["agreement"].get("python rec vs stock rec")
    if not a or a["cm_m"] is None:
        return ""
    if a["cm_m"] <= 1e-9 and a["heading_rad"] <= 1e-9:
        return f"Its run equals the C stack's to {num(max(a['cm_m'], a['heading_rad']), 2)} (the agreement above)."
    return f"Its run differs from the C stack's by up to {num(a['cm_m'])} m (the agreement above)."


def _today(r: dict) -> str:
    t = r.get("today")
    if not t:
        return ""
    if "skipped" in t:
        return f"**Today's code in the same rounds** was skipped: {t['skipped']}\n"
    rows = [[k, f"{v['duration_s']:g}", fixed(v["today"]["us_per_control_step"]["best"]),
             fixed(v["now"]["us_per_control_step"]["best"]), f"**{v['ratio']:.3f}**",
             ", ".join(fixed(x) for x in v["today"]["us_per_control_step"]["all"]),
             ", ".join(fixed(x) for x in v["now"]["us_per_control_step"]["all"])] for k, v in t["rows"].items()]
    return f"""**Today's code in the same rounds.** A number from another day cannot tell a slower code from a busier
machine, so the bench also extracts commit {t['commit']} (`git archive`), builds its native library in a
temporary directory, and times the same runs with both trees, alternating which goes first, each run a
fresh process ({t['rounds']} rounds; `benchlib.today`): the paper's scenario with the wholly-Python
controller (every sample kept, no recording) and the stock scenario in C (every 10th sample kept).
µs per control step (the loop's `Trajectory.wall_time`), best of the rounds and every round:

{_table(["run", "s", f"{t['commit']}", "now", "now / today", f"{t['commit']}, every round", "now, every round"], rows, "lrrrrll")}

Single calls in the same processes (µs, best of the rounds):

{_table(["call", t['commit'], "now", "now − today (derived)"], [[k, fixed(v), fixed(t['isolated_us']['now'][k]), f"{t['isolated_us']['now'][k] - v:+.2f}"] for k, v in t['isolated_us']['today'].items()])}
"""


def _time(r: dict) -> str:
    p = r.get("profile")
    if not p:
        return ""
    iso = p["isolated_us"]
    rows = [[k, fixed(v)] for k, v in iso.items()]
    derived = []
    step_cf = iso.get("mj_step (snake4.xml, C friction callback)")
    armed = iso.get("mj_step (snake4.xml, C friction callback) with the stock C controller armed inside")
    mixed = iso.get("mj_step (snake4.xml, C friction callback) with the mixed controller (user PD called back) "
                    "armed inside")
    if step_cf and armed:
        derived.append(f"* the stock C controller inside the step: {armed - step_cf:.2f} µs (derived: "
                       f"{armed:.2f} − {step_cf:.2f});")
    if armed and mixed:
        derived.append(f"* calling the user's heading law back from C, once per control period: "
                       f"{mixed - armed:.2f} µs (derived: {mixed:.2f} − {armed:.2f}).")
    profiles = []
    for name, prof in p["cprofile"].items():
        top = [[f"`{x['function']}`", fixed(x["tottime_us_per_control_step"]),
                fixed(x["cumtime_us_per_control_step"]), fixed(x["calls_per_control_step"])]
               for x in prof["top_by_tottime"][:10]]
        profiles.append(f"""**{name}** ({prof['controller_backend']}, {prof['duration_s']:g} s): {prof['us_per_control_step_under_cprofile']:.1f} µs per
control step under cProfile, {prof['us_per_control_step_unprofiled']:.1f} µs without. Top 10 by own time,
µs per control step:

{_table(["function", "tottime", "cumtime", "calls per step"], top)}
""")
    return f"""## Where the time goes

Isolated calls at a moving state of `models/snake4.xml`, each from a Python loop (best of five means;
measured at another moment than the runs above, so compare these rows with each other):

{_table(["call", "µs"], rows)}

{chr(10).join(derived)}

cProfile of the loop of {p['duration_s']:g} s runs from the default initial error (the profiler adds
its own cost to every Python call, so the rows are for comparison with each other):

{chr(10).join(profiles)}"""


def _paths(r: dict) -> str:
    ps = r.get("paths")
    if not ps:
        return ""
    rows = []
    for k, v in ps["rows"].items():
        ch = v["chunk_us_per_control_step"]
        rows.append([v["path"], v["form"], v["controller_backend"], v["rounds"],
                     fixed(v["us_per_control_step_chunk_best"]), fixed(best(v)), f"{v['real_time_factor']:.1f}",
                     f"**{v['ratio_to_straight']:.3f}**", f"{v['cpu_ratio_to_straight']:.3f}", f"{v['ratio_to_bare']:.2f}",
                     fixed(v["time_to_5cm_s"], 1), f"{fixed(ch[0])} / {fixed(ch[-1])}" if ch else "—"])
    agree = "\n".join(f"* {k}: max |Δ CM| {num(v['cm_m'])} m, |Δ heading| {num(v['heading_rad'])} rad."
                      for k, v in ps["agreement"].items())
    d = next(iter(ps["rows"].values()))["duration_s"]
    return f"""## Every stock path

Each stock path with its default parameters, from the default initial error, for {d:g} s: the approach
and the steady part (the time at which the cross-track error enters 5 cm for good is given;
"—" means not within 5 cm at the end). No recording, every 10th sample kept. Three forms:

* **C**: every part in C (native);
* **path in Python**: the same path as a subclass that declares no C kernel, so the C stack calls its
  Python `project`, `lookahead`, `point`, `tangent` back every control period (mixed);
* **Python**: the wholly-Python controller.

The issue (point 6) holds each path's cost per simulated second to at most 1.5× the straight path's,
form by form: the "ratio to straight" column (of the chunk-best; "CPU ratio" is the same in CPU time).
The twelve rows run interleaved, {ps['chunks']} chunks each; the last column is the first and the last
chunk's µs per control step (chunk-best), the approach and the steady part. The sine path's projection is incremental: Newton steps from the last
γ*, accepted when the CM is closer to the path than its reach (0.81 m for the defaults), else a global
search (`controllers.paths.Sine.project`).

{_table(["path", "form", "backend", "rounds", "chunk-best µs per step", "best run", "real-time factor", "ratio to straight", "CPU ratio", "ratio to bare", "time to 5 cm [s]", "first / last chunk µs"], rows, "lllrrrrrrrrr")}

Agreement of the forms (the Python forms against C):

{agree}
"""


def _batch(r: dict) -> str:
    b = r.get("batch")
    if not b:
        return ""
    rows = [[f"`{k}`", num(v["steps_per_s"]), fixed(best(v, "us_per_snake_step"), 3),
             fixed(v["us_per_snake_step"]["median"], 3), fixed(v.get("ratio_to_bare_batch"), 3),
             fixed(v.get("ratio_to_bare_batch_nstep100"), 3)] for k, v in b["rows"].items()]
    B = b["n_sim"]
    sweep = ""
    s = r.get("sweep")
    if s and "skipped" not in s:
        sweep = f"""
**The sweep.** `snake_mj.sweep.sweep` of {s['processes']} stock scenarios of {s['duration_s']:g} s on
{s['processes']} worker processes (`sample_every={s['sample_every']}`), each the ordinary single run
({', '.join(s['controller_backend'])} controller): {num(s['steps_per_s'])} simulated steps per second in
their loops together ({', '.join(num(x) for x in s['per_process_steps_per_s'])}), {fixed(s.get('ratio_to_bare_batch'), 3)}
of bare `Batch` stepping on as many threads; {num(s['steps_per_s_end_to_end'])} per second over the whole
`sweep` call, worker start-up included ({s['sweep_wall_s']:.2f} s).
"""
    elif s:
        sweep = f"\n**The sweep** was skipped: {s['skipped']}\n"
    return f"""## The batch

`snake_mj.batch.simulate_batch` of B = {B} snakes (N = 4) from random CM positions and headings, for
{b['duration_s']:g} s, on 1 and {max(b['threads'])} threads (best of {b['rounds']} interleaved rounds). Each snake's C
controller runs inside its step, evaluated by the C friction callback's stage hook exactly as in a
single run; Python runs once per control period for the whole batch (arming the controllers, reading
the return codes, copying out a row of samples). The reference is bare `mujoco.batch.Batch` stepping
of the model `simulate_batch` steps, with the C friction callback, on the same threads, timed in the
same rounds: `step()` once per control period (the closed loop's call pattern; the target's
reference) and `step(nstep=100)` (the loop wholly in C). The Coulomb rows run the sine and the circle
path with μ_t = 0.05, μ_n = 0.1, against bare stepping of that model.

{_table(["row", "simulated steps/s", "µs per snake-step", "median", "/ bare step() per period", "/ bare step(nstep=100)"], rows)}
{sweep}"""


def _accuracy(r: dict) -> str:
    a = r.get("accuracy")
    if not a:
        return ""
    rows = [[k, f"`{v['resolves_to']}`", num(v["cm_error_m"], 2), num(v["heading_error_rad"], 2)]
            for k, v in a["rows"].items()]
    return f"""## Accuracy

Against {a['reference']}, over {a['duration_s']:g} s: open loop with {a['open_loop_torques']} and the paper's
friction, in every friction mode ("held" holds the friction over each step, first order: it exists to
show that error); and the closed-loop stock scenario, the reference driven by the Python controller
fed the reference model's own M, h and τ_f, MuJoCo running the controller in C, mixed and in Python.
Max |difference| over the run:

{_table(["run", "friction", "CM [m]", "heading [rad]"], rows, "llrr")}
"""


def _failing(r: dict) -> str:
    fails = [t for t in r["targets"] if not t["pass"]]
    if not fails:
        return ""
    lines = [f"* **{t['target']}**: {num(t['measured'])}, limit {t['sense']} {num(t['limit'])}; {t['detail']}."
             for t in fails]
    notes = []
    prof = r.get("profile", {}).get("cprofile", {})
    if any(t["id"].startswith("python") for t in fails) and "Python" in prof:
        top = prof["Python"]["top_by_tottime"][:6]
        notes.append("The wholly-Python controller's loop, top by own time under cProfile (µs per control "
                     "step): " + "; ".join(f"`{x['function']}` {x['tottime_us_per_control_step']:.1f}" for x in top)
                     + ". See [where the time goes](#where-the-time-goes).")
    path_fails = [t for t in fails if t["id"].startswith("path ")]
    if path_fails and "paths" in r:
        for t in path_fails:
            row = r["paths"]["rows"][t["id"][5:]]
            ch = row["chunk_us_per_control_step"]
            notes.append(f"{row['path']} path, {row['form']}: the first chunk of the run (the approach) costs "
                         f"{fixed(ch[0])} µs per control step, the last (steady) {fixed(ch[-1])}; the straight path's "
                         f"are {fixed(r['paths']['rows']['straight ' + row['form']]['chunk_us_per_control_step'][0])} "
                         f"and {fixed(r['paths']['rows']['straight ' + row['form']]['chunk_us_per_control_step'][-1])}.")
        if "sine path in Python" in prof:
            top = prof["sine path in Python"]["top_by_tottime"][:8]
            notes.append("The stock stack with the sine path in Python, from the default initial error, top by own "
                         "time under cProfile (µs per control step): " + "; ".join(
                             f"`{x['function']}` {x['tottime_us_per_control_step']:.1f} "
                             f"({x['calls_per_control_step']:.2f} calls)" for x in top) + ".")
    return "## The failing targets\n\n" + "\n".join(lines) + ("\n\n" + "\n\n".join(notes) if notes else "") + "\n"


#: headings of sections owned by other benchmarks, kept verbatim from the existing page (to its end)
KEPT = ("## Sweeps",)


def kept(text: str) -> str:
    """The part of an existing page from the first ``KEPT`` heading on ("" if none)."""
    lines = text.splitlines(keepends=True)
    for i, line in enumerate(lines):
        if line.rstrip("\n") in KEPT:
            return "".join(lines[i:])
    return ""


def write(path, results: dict, json_name: str = "bench.json") -> None:
    """Write ``page(results)`` to ``path``, followed by the kept sections of the file already there."""
    from pathlib import Path

    path = Path(path)
    rest = kept(path.read_text()) if path.exists() else ""
    text = page(results, json_name)
    path.write_text(text + ("\n" + rest if rest else ""))


def page(results: dict, json_name: str = "bench.json") -> str:
    """The whole markdown page for the bench results ``results``."""
    parts = [_header(results, json_name), _targets(results), _bare(results), _closed(results), _today(results),
             _time(results),
             _paths(results), _batch(results), _accuracy(results), _failing(results)]
    return "\n".join(p for p in parts if p).rstrip() + "\n"
