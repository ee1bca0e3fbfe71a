"""Many independent runs on all cores: a process per core, each running the single path.

``sweep(scenarios)`` runs ``Scenario.simulate()`` for every scenario, spread over ``processes`` worker
processes (default: one per CPU), and returns the trajectories in the order given. Each run is the
ordinary single run, so it uses the C controller when the scenario's parts have a C form (as
``python -m snake_mj.run`` does) and equals ``scenario.simulate(...)`` in this process bit for bit
(``tests/test_sweep.py``). On the 2-core development machine two such processes advance the paper's
scenario faster than ``snake_mj.batch`` does on the same cores (``docs/performance.md``, section c), and
unlike the batch a sweep takes every scenario (curved paths, the paper's heading law, Coulomb friction).

    import numpy as np
    from snake_mj.scenario import Scenario
    from snake_mj.sweep import sweep

    grid = [Scenario(initial_error_x=x, duration=60.0) for x in np.linspace(1.0, 5.0, 8)]
    runs = sweep(grid)                        # list of Trajectory, in the order of grid
    print([r.cross_track[-1] for r in runs])

Workers are started with the "spawn" method (a fresh interpreter each: no state inherited from the
caller, same behaviour on every platform), so the first results take the start-up of a Python process
with numpy and MuJoCo, about a second. A run that stops early (controller fault, divergence) is a result
like any other: check ``status``. If a run raises instead, the other runs still complete; ``SweepError``
then carries every result (None where a run raised) and the exceptions by index.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
from collections.abc import Sequence

from snake_mj.params import ParameterError, check_int
from snake_mj.scenario import Scenario

__all__ = ["SweepError", "sweep"]

#: simulate() arguments that cannot cross a process boundary (or make no sense across it)
_LOCAL_ONLY = ("recorder", "progress", "model")


class SweepError(RuntimeError):
    """Some runs raised. ``results[i]`` is run i's Trajectory or None; ``errors`` maps i to its exception."""

    def __init__(self, results: list, errors: dict[int, BaseException]):
        self.results = results
        self.errors = errors
        first = min(errors)
        super().__init__(f"{len(errors)} of {len(results)} runs raised; the first, scenario {first}: "
                         f"{type(errors[first]).__name__}: {errors[first]}")


def _run(scenario: Scenario, kwargs: dict):
    return scenario.simulate(**kwargs)


def sweep(scenarios: Sequence[Scenario], *, processes: int | None = None, sample_every: int = 10,
          **simulate_kwargs) -> list:
    """Run every scenario (``Scenario.simulate``) on ``processes`` worker processes.

    Args:
        scenarios: the runs, ``snake_mj.scenario.Scenario`` objects.
        processes: worker processes (default ``os.cpu_count()``, at most one per scenario); 1 runs them
            one after the other in this process, without workers.
        sample_every: kept samples (``snake_mj.simulate``); default 10, i.e. 100 Hz at 1 kHz control,
            which bounds what travels back from the workers.
        **simulate_kwargs: further ``snake_mj.simulate`` arguments (e.g. ``controller_backend``); not
            ``recorder``, ``progress`` or ``model``, which live in one process.

    Returns:
        The trajectories, in the order of ``scenarios``.

    Raises:
        TypeError: an item is not a Scenario.
        ParameterError: ``processes`` or ``sample_every`` is not a positive integer, or a local-only
            argument was given.
        SweepError: some runs raised (the others' results are in it).
    """
    scenarios = list(scenarios)
    for i, sc in enumerate(scenarios):
        if not isinstance(sc, Scenario):
            raise TypeError(f"scenarios[{i}] must be a snake_mj.scenario.Scenario, got {type(sc).__name__}")
    for name in _LOCAL_ONLY:
        if name in simulate_kwargs:
            raise ParameterError(name, simulate_kwargs[name], "not given to sweep (it cannot reach the "
                                 "worker processes; run scenario.simulate(...) for that)")
    kwargs = dict(simulate_kwargs, sample_every=check_int("sample_every", sample_every, 1))
    processes = check_int("processes", processes if processes is not None else os.cpu_count() or 1, 1)
    results: list = [None] * len(scenarios)
    errors: dict[int, BaseException] = {}
    if processes == 1 or len(scenarios) <= 1:
        for i, sc in enumerate(scenarios):
            try:
                results[i] = _run(sc, kwargs)
            except Exception as exc:  # noqa: BLE001 - reported with its index below
                errors[i] = exc
    else:
        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(min(processes, len(scenarios)),
                                                    mp_context=context) as pool:
            futures = {pool.submit(_run, sc, kwargs): i for i, sc in enumerate(scenarios)}
            try:
                for future in concurrent.futures.as_completed(futures):
                    i = futures[future]
                    try:
                        results[i] = future.result()
                    except Exception as exc:  # noqa: BLE001 - reported with its index below
                        errors[i] = exc
            except KeyboardInterrupt:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    if errors:
        raise SweepError(results, errors)
    return results
