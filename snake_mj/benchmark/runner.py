"""Running the benchmark: each run in a worker process, its recording, its record of metrics.

A run is ``Scenario.simulate`` (the C form of the controller inside ``mj_step``, the same loop as any run)
with the samples kept every ``SAMPLE_EVERY`` control periods (100 Hz), a ``snake_mj.recording.Recorder``
writing ``DIR/runs/<id>.rrd`` as the command line writes its recordings (the parameters in
``run/parameters``, the run's log, its status and summary: ``snake_mj.run.log_outcome``), and
``snake_mj.metrics.run_metrics`` for its record. The runs go to a ``concurrent.futures.ProcessPoolExecutor``
with the "spawn" context, one worker per core by default; each returns its record and a thinned trace (CM and cross-track error) for the figures. The workers start with
``snake_mj.command.worker_init``: Ctrl-C and SIGTERM stop the driver, which stops its workers (a run in
flight ends as interrupted with its recording finished); a killed driver takes its workers with it.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from snake_mj import command
from snake_mj.metrics import METRIC_KEYS, run_metrics

__all__ = ["RECORD_KEYS", "SAMPLE_EVERY", "TRACE_EVERY", "run_all", "run_one", "task"]

#: control periods between kept samples (and recorded ones): 100 Hz at 1 kHz control
SAMPLE_EVERY = 10
#: kept samples between two points of the figures' traces (10 Hz)
TRACE_EVERY = 10
#: the keys of a record, in order (the metrics are ``snake_mj.metrics.METRIC_KEYS``)
RECORD_KEYS = ("id", "law", "heading_law", "guidance", "path", "case", "seed", "start_offset", "start_side",
               "start_heading", "start_phase", "initial_cross_track", "status", "message", *METRIC_KEYS,
               "simulated_time", "wall_time", "controller_backend", "recording")


def run_one(task: dict) -> dict:
    """One run: ``task`` = {"id", "law", "path", "case", "scenario" (``Scenario.to_dict()``), "rrd" (a path or
    None)}; returns {"record": ..., "trace": {"t", "cm", "e"}} (plain lists). In a worker, SIGTERM ends the
    run as interrupted, with its recording finished (``snake_mj.command.task_scope``)."""
    with command.task_scope():
        return _run_one(task)


def _run_one(task: dict) -> dict:
    from snake_mj.recording import Recorder
    from snake_mj.run import log_outcome, summarize
    from snake_mj.scenario import Scenario

    scenario = Scenario.from_dict(task["scenario"])
    recorder = None
    try:
        with command.task_scope(hold=True):   # a SIGTERM meanwhile ends the run once the recording is open
            if task["rrd"] is not None:   # written as the command line writes its own: parameters, log, status
                Path(task["rrd"]).parent.mkdir(parents=True, exist_ok=True)
                recorder = Recorder.for_scenario(scenario, save=task["rrd"], geometry_every=10,
                                                 recording_name=task["id"])
                recorder.log_event(f"benchmark run {task['id']}: law {task['law']}, path {task['path']}, case "
                                   f"{task['case']}", "INFO", 0.0)
        with recorder.capture_warnings() if recorder is not None else contextlib.nullcontext():
            traj = scenario.simulate(recorder=recorder, sample_every=SAMPLE_EVERY)
        if recorder is not None:
            log_outcome(recorder, traj, summarize(traj, scenario.duration, scenario.make_path()))
    finally:
        if recorder is not None:
            recorder.close()
    phi0_max = scenario.heading.values().get("phi0_max")
    metrics = run_metrics(traj, scenario.path, phi0_max=phi0_max,
                          weight=params.n_links * params.link_mass * params.gravity)
    start = task.get("start") or {}
    e0 = traj.cross_track[0] if len(traj) else None
    record = {"id": task["id"], "law": task["law"], "heading_law": scenario.heading.name,
              "guidance": scenario.guidance.name, "path": task["path"], "case": task["case"],
              "seed": start.get("seed"), "start_offset": start.get("offset"), "start_side": start.get("side"),
              "start_heading": start.get("heading"), "start_phase": start.get("phase"),
              "initial_cross_track": None if e0 is None else float(e0),
              "status": traj.status, "message": traj.message, **metrics,
              "simulated_time": float(traj.t[-1]) if len(traj) else 0.0, "wall_time": traj.wall_time,
              "controller_backend": traj.controller_backend, "recording": task["rrd_name"]}
    step = slice(None, None, TRACE_EVERY)
    trace = {"t": traj.t[step].tolist(), "cm": traj.cm[step].tolist(), "e": traj.cross_track[step].tolist(),
             "heading": traj.heading[step].tolist()}
    return {"record": record, "trace": trace}


def task(run_id: str, law: str, path: str, case: str, scenario, out: Path, rrd: bool, start=None) -> dict:
    """The task of one run for ``run_one`` (its recording at ``out / runs / <id>.rrd`` if ``rrd``);
    ``start``: the seeded start (``suite.Start``) for the record, or None."""
    name = f"runs/{run_id}.rrd"
    st = None if start is None else {"seed": start.seed, "offset": start.offset, "side": start.side,
                                     "heading": start.heading, "phase": start.phase}
    return {"id": run_id, "law": law, "path": path, "case": case, "scenario": scenario.to_dict(),
            "rrd": str(out / name) if rrd else None, "rrd_name": name if rrd else None, "start": st}


def run_all(tasks: list[dict], workers: int | None = None, progress=None) -> list[dict]:
    """Run the ``tasks`` on ``workers`` processes (default: the CPU count); returns their results in the
    order of ``tasks``. ``progress(done, total, result)`` is called as each run finishes."""
    workers = workers or os.cpu_count() or 1
    results: list[dict | None] = [None] * len(tasks)
    # longest first (the sine and waypoint paths cost more per step), so the pool ends together
    order = sorted(range(len(tasks)), key=lambda i: tasks[i]["path"] not in ("sine", "waypoints"))
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=command.worker_init)
    futures = {}
    try:
        futures = {pool.submit(run_one, tasks[i]): i for i in order}
        done = 0
        for future in as_completed(futures):
            i = futures[future]
            results[i] = future.result()
            done += 1
            if progress is not None:
                progress(done, len(tasks), results[i])
    except KeyboardInterrupt as exc:
        # a signal (snake_mj.command): the runs in flight end as interrupted, their recordings finished
        command.stop_pool(pool)
        for future, i in futures.items():
            if results[i] is None and future.done() and not future.cancelled() and future.exception() is None:
                results[i] = future.result()
        finished = sum(r is not None and r["record"]["status"] != "interrupted" for r in results)
        cut = sum(r is not None and r["record"]["status"] == "interrupted" for r in results)
        exc.kept = (f"{finished} of {len(tasks)} runs had finished" + (f", {cut} were cut short" if cut else "")
                    + "; their recordings are finished; benchmark.json is written only by a whole benchmark "
                    "(an earlier one is left as it was): the same command runs it again")
        exc.results = results
        raise
    except BaseException:
        command.stop_pool(pool)
        raise
    pool.shutdown(wait=True)
    return results

