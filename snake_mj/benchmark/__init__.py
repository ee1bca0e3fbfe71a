"""The field's path-following laws compared on one benchmark: laws x paths x cases x seeded starts.

    python -m snake_mj.benchmark --out DIR [--doc docs/benchmark.md] [--quick] [--seeds K] [--duration S]
                                 [--engine pool|auto|local|dask] [--workers N] [--no-rrd]

runs every law of ``suite.LAWS`` on every path of ``suite.PATHS`` under every case of ``suite.CASES``
(nominal, an incline across the path, a friction mismatch, a torque limit, Coulomb friction with another
anisotropy ratio), each from ``suite.SEEDS`` seeded starts drawn the same way for every law and case
(``suite.start``), on all cores (``--engine pool``: ``runner``'s process pool, the default; ``auto``,
``local``, ``dask``: the sweep engine, ``dispatch``), plus a few diagnostic runs (``targets``). It writes

* ``DIR/records.parquet``: one row per run (``runner.RECORD_KEYS``: the law, the parts, path, case, the
  seeded start, status, the metrics of ``snake_mj.metrics.run_metrics``, the recording);
* ``DIR/benchmark.json``: the cells (``cells.cells``: per law, path and case the success rate and the
  median, quartiles and maximum of each metric over the seeds), the targets evaluated from them, the
  averaged-model constants, the diagnostics, the wall time;
* ``DIR/runs/<id>.rrd``: the recording of each run (``--no-rrd``: none);
* ``DIR/<path>.png``: per path, the CM trails of all laws from the first start and the median and
  quartile band of |e|(t) over the starts (nominal case), and ``DIR/straight-incline.png``;
* with ``--doc FILE``, the Markdown report ``report.render`` makes from ``benchmark.json``, with links to
  the figures relative to FILE (``python -m snake_mj.benchmark.rerender DIR FILE`` renders it again from
  ``DIR/records.parquet`` without repeating the runs).

``--quick`` runs a small version (three laws, two paths, two cases, two starts, 10 s) for the tests; its
targets are not judged. Exit status: 0 done (whatever the targets say: they are measurements); 2 invalid
input or matplotlib missing.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from snake_mj import command
from snake_mj.controllers.averaged import averaged_model
from snake_mj.benchmark import cells, figures, report, runner, suite, targets
from snake_mj.scenario import Scenario

__all__ = ["FORMAT", "run_benchmark"]

#: version of benchmark.json's layout
FORMAT = 2
#: the engines of ``run_benchmark``: "pool" (``runner.run_all``) or one of the sweep engine's
ENGINES = ("pool", "auto", "local", "dask")


def run_benchmark(out, quick: bool = False, workers: int | None = None, rrd: bool = True, progress=None,
                  seeds: int | None = None, duration: float | None = None, engine: str = "pool") -> dict:
    """Run the benchmark (or its quick version) into ``out``; returns the contents of ``benchmark.json``.
    ``seeds``, ``duration``: override the number of seeded starts and the simulated time of each run
    (a reduced benchmark: the report says so); ``engine``: one of ``ENGINES``."""
    from snake_mj.params import ParameterError

    if engine not in ENGINES:
        raise ParameterError("engine", engine, "one of " + ", ".join(ENGINES))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures.require_matplotlib()
    runs = suite.plan(quick, seeds, duration)
    tasks = [runner.task(r.id, r.law.name, r.path, r.case.name, r.scenario, out, rrd, r.start) for r in runs]
    diag = targets.diagnostic_runs(quick)
    tasks += [runner.task(i, "diagnostic", keys["path"], "nominal", Scenario(**keys), out, rrd)
              for i, _, keys in diag]
    started = time.perf_counter()
    if engine == "pool":
        results = runner.run_all(tasks, workers, progress)
    else:
        from snake_mj.benchmark.dispatch import run_on_engine

        results = run_on_engine(tasks, engine, workers, progress)
    wall = time.perf_counter() - started
    records = [r["record"] for r in results[:len(runs)]]
    duration = runs[0].scenario.duration
    n_seeds = len({r.start.seed for r in runs})
    reach = {p.name: suite.first_turn_end(Scenario(**p.keys).path) for p in suite.PATHS if p.must_reach}
    table = cells.cells(records, suite.SUCCESS_TIME, reach)
    cells.write_table(records, out / "records.parquet")
    base = Scenario()
    model = averaged_model(base.controller_params(), base.gait)
    diagnostics = {"offsets": [], "gait_mean_model": _gait_mean_model(base), "sensitivity": []}
    for (run_id, kind, keys), res in zip(diag, results[len(runs):]):
        if kind == "offset":
            rate, speed = targets.offset_turn(res["trace"])
            phi0 = keys["heading.phi0"]
            diagnostics["offsets"].append({"id": run_id, "phi0": phi0, "turn_rate": rate, "speed": speed,
                                           "predicted_turn_rate": model.turn_gain * model.speed * phi0,
                                           "predicted_speed": model.speed})
        elif kind == "gait_mean":
            diagnostics["cascaded_gait_mean"] = res["record"]
        elif kind == "plain":
            diagnostics["cascaded_plain"] = res["record"]
        else:
            diagnostics["sensitivity"].append({"distance": keys["guidance.distance"],
                                               "k_theta": keys["heading.k_theta"], **res["record"]})
    data = {
        "format": FORMAT, "quick": quick, "duration": duration, "seeds": n_seeds,
        "reduced": not quick and (n_seeds < suite.SEEDS or duration < suite.DURATION),
        "success_time": suite.SUCCESS_TIME, "reach": reach, "saturation_limit": cells.SATURATION_LIMIT,
        "engine": engine, "workers": workers or os.cpu_count(),
        "wall_time": wall, "runs": len(tasks), "law_runs": len(records),
        "laws": {law.name: {"title": law.title, "keys": law.keys, "sources": law.sources,
                            "parts": _parts(law)}
                 for law in suite.LAWS if any(r.law.name == law.name for r in runs)},
        "cases": {c.name: c.title for c in suite.CASES if any(r.case.name == c.name for r in runs)},
        "paths": {p.name: Scenario(**p.keys).path.describe() for p in suite.PATHS
                  if any(r.path == p.name for r in runs)},
        "averaged_model": {k: getattr(model, k) for k in ("lambda_1", "lambda_2", "speed", "turn_gain", "c_p",
                                                          "X", "Y", "period")},
        "targets": targets.evaluate_targets(table, quick),
        "diagnostics": diagnostics,
        "cells": table,
    }
    command.write_atomic(out / "benchmark.json", json.dumps(data, indent=1, default=float) + "\n")
    by_id = {r["record"]["id"]: r for r in results}
    for path in dict.fromkeys(r.path for r in runs):
        scenario = next(r.scenario for r in runs if r.path == path)
        for case in ("nominal", "incline"):
            traces: dict[str, list] = {}
            for r in runs:
                if r.path == path and r.case.name == case:
                    traces.setdefault(r.law.name, []).append(by_id[r.id]["trace"])
            if traces and (case == "nominal" or path == "straight"):
                name = path if case == "nominal" else f"{path}-{case}"
                figures.path_figure(f"{path} ({case})", scenario.path_polyline(), traces, out / f"{name}.png")
    return data


def _gait_mean_model(base: Scenario) -> dict:
    """For N = 4 and 10: the amplitude of the mean of the joints' serpenoid angles relative to the gait's,
    and the averaged model's speed with and without the gait's mean (``cascaded_gait_mean``)."""
    from snake_mj.controllers.cascaded import MeanFree

    out = {}
    for n in (4, 10):
        robot = base.replace(n_links=n).controller_params()
        delta = base.gait.delta
        mean = abs(sum(complex(math.cos(k * delta), math.sin(k * delta)) for k in range(n - 1))) / (n - 1)
        out[str(n)] = {"mean_amplitude": mean, "speed": averaged_model(robot, base.gait).speed,
                       "speed_mean_free": averaged_model(robot, MeanFree(base.gait)).speed}
    return out


def _parts(law) -> dict:
    """The heading and guidance parts of a law: {"heading": {"name", "values"}, "guidance": ...}, with all
    their parameters (the defaults unless the law sets them)."""
    s = Scenario(**law.keys)
    return {kind: {"name": getattr(s, kind).name, "values": getattr(s, kind).values()}
            for kind in ("heading", "guidance")}


def write_doc(data: dict, doc, out) -> Path:
    """Render the report of ``data`` into ``doc``, linking the figures in ``out`` relative to it."""
    doc, out = Path(doc), Path(out)
    rel = os.path.relpath(out, doc.parent)
    doc.parent.mkdir(parents=True, exist_ok=True)
    command.write_atomic(doc, report.render(data, rel))
    return doc
