"""Every stock path, with the controller in C, with the path in Python, and wholly in Python.

For each stock path (slope, straight, circle, sine; each with its default parameters) the stock
scenario runs from its default initial error for ``path_duration`` (200 s in the full run: the
approach to the path and the steady part), without recording, keeping every 10th sample, in three
forms:

* ``C``: every part in C (``controller_backend="auto"`` gives "native");
* ``path in Python``: the same path as a subclass without its kernel (``userparts.python_form``), so
  the C stack calls its Python ``project``, ``lookahead``, ``point``, ... back every control period
  ("mixed");
* ``Python``: the wholly-Python controller (``controller_backend="python"``).

The cost of a path is the loop's wall time per simulated second; the issue's point 6 holds each path
to at most 1.5x the straight path's, form by form. All twelve rows run interleaved chunk by chunk
(``single.interleaved``), so that the paths of one form are measured under the same load; the chunks
show the cost of the approach and of the steady part. The Python forms are checked against C.
"""

from __future__ import annotations

from snake_mj.controllers.paths import PATHS
from snake_mj.metrics import run_metrics
from snake_mj.scenario import Scenario

from .bare import with_ratio
from .closed_loop import agreement
from .common import CLI_SAMPLE_EVERY, Sizes
from .single import SingleRun, interleaved, summary
from .userparts import python_form

STOCK_PATHS = ("slope", "straight", "circle", "sine")
FORMS = {"C": "auto", "path in Python": "auto", "Python": "python"}
CHUNKS = 20


def _scenario(name: str, form: str, duration: float) -> Scenario:
    path = PATHS[name]()
    if form == "path in Python":
        path = python_form(path)
    return Scenario(duration=duration, path=path)


def measure(sizes: Sizes, bare: dict) -> dict:
    missing = [p for p in STOCK_PATHS if p not in PATHS]
    if missing:
        raise RuntimeError(f"stock paths missing from the registry: {missing}")
    runs = {f"{p} {form}": SingleRun(_scenario(p, form, sizes.path_duration), backend,
                                     sample_every=CLI_SAMPLE_EVERY, keep=True)
            for form, backend in FORMS.items() for p in STOCK_PATHS}
    rounds = {"C": sizes.path_rounds, "path in Python": sizes.path_mixed_rounds, "Python": sizes.path_python_rounds}
    results = interleaved(runs, {k: rounds[k.split(" ", 1)[1]] for k in runs}, CHUNKS)
    rows = {}
    for key, run in runs.items():
        name, form = key.split(" ", 1)
        traj = results[key][-1]["trajectory"]
        metrics = run_metrics(traj, PATHS[name]())
        rows[key] = with_ratio({"path": name, "form": form, "part": run.scenario.path.describe(),
                                **summary(run, results[key]), "time_to_5cm_s": metrics["time_to_5cm"],
                                "last_quarter_max_abs_cross_track_m": metrics["last_quarter_max_abs_cross_track"]},
                               bare)
    for row in rows.values():
        straight = rows[f"straight {row['form']}"]["us_per_control_step_chunk_best"]
        row["ratio_to_straight"] = row["us_per_control_step_chunk_best"] / straight
        cpu_straight = rows[f"straight {row['form']}"]["cpu_us_per_control_step_chunk_best"]
        row["cpu_ratio_to_straight"] = row["cpu_us_per_control_step_chunk_best"] / cpu_straight
    agree = {}
    for p in STOCK_PATHS:
        c = results[f"{p} C"][-1]["trajectory"]
        agree[f"{p}: path in Python vs C"] = agreement(results[f"{p} path in Python"][-1]["trajectory"], c)
        agree[f"{p}: Python vs C"] = agreement(results[f"{p} Python"][-1]["trajectory"], c)
    return {"rows": rows, "agreement": agree, "chunks": CHUNKS}
