"""The benchmark's runs on the sweep engine (``snake_mj.sweep.engines``): Dask distributed or its local pool.

``run_on_engine(tasks, engine, workers, progress)`` sends each task to ``runner.run_one`` through
``make_engine(engine, workers)`` (``"auto"``: Dask when ``distributed`` is installed, else the local pool;
``"dask"``, ``"local"``), all at once (a benchmark has a few thousand runs, far below what a Dask scheduler
holds), and returns the results in the order of ``tasks``. A run whose worker died is resubmitted once;
a second loss, or a run's own exception, stops the benchmark with that error (nothing is written then).
"""

from __future__ import annotations

from snake_mj.benchmark.runner import run_one
from snake_mj.sweep.engines import WorkerLost, make_engine

__all__ = ["run_on_engine"]


def run_on_engine(tasks: list[dict], engine: str = "auto", workers: int | None = None, progress=None) -> list[dict]:
    """Run ``tasks`` on the sweep engine (module docstring); ``progress(done, total, result)`` as each
    finishes."""
    eng = make_engine(engine, workers)
    results: list[dict | None] = [None] * len(tasks)
    try:
        pending = eng.completed()
        index, tries = {}, {}
        for i, task in enumerate(tasks):
            f = eng.submit(f"bench-{task['id']}", run_one, task)
            index[f], tries[i] = i, 1
            pending.add(f)
        done = 0
        for f in pending:
            i = index.pop(f)
            try:
                results[i] = eng.result(f)
            except WorkerLost:
                if tries[i] >= 2:
                    raise
                tries[i] += 1
                g = eng.submit(f"bench-{tasks[i]['id']}-retry", run_one, tasks[i])
                index[g] = i
                pending.add(g)
                continue
            done += 1
            if progress is not None:
                progress(done, len(tasks), results[i])
    finally:
        eng.close()
    return results
