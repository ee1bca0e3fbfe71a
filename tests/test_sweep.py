"""snake_mj.sweep.sweep: many runs over worker processes (a local pool, or Dask) equal the same runs one by
one in this process."""

import numpy as np
import pytest

from snake_mj import ParameterError, native
from snake_mj.scenario import Scenario
from snake_mj.sweep import SweepError, sweep

GRID = [Scenario(duration=1.0, initial_error_x=x, n_links=n) for x, n in ((3.0, 4), (1.0, 5), (2.0, 4))]


def _same(a, b):
    assert a.status == b.status and a.controller_backend == b.controller_backend
    for field in ("t", "cm", "heading", "joint_angles", "torques", "cross_track"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


@pytest.mark.parametrize("processes", [1, 2])
def test_sweep_equals_the_runs_one_by_one_in_order(processes):
    runs = sweep(GRID, processes=processes)
    assert len(runs) == len(GRID)
    for sc, run in zip(GRID, runs):
        _same(run, sc.simulate(sample_every=10))


def test_sweep_on_a_dask_cluster_equals_the_runs_one_by_one():
    pytest.importorskip("distributed")
    from snake_mj.sweep.engines import DaskEngine

    engine = DaskEngine(workers=2)
    try:
        runs = sweep(GRID, engine=engine)
    finally:
        engine.close()
    for sc, run in zip(GRID, runs):
        _same(run, sc.simulate(sample_every=10))


def test_simulate_arguments_reach_the_workers():
    runs = sweep(GRID[:2], processes=2, sample_every=1, controller_backend="python")
    assert all(r.controller_backend == "python" and len(r) == 1001 for r in runs)


def test_a_run_that_stops_early_is_a_result():
    stops = Scenario(duration=1.0, heading_law="paper")  # the paper's law stops at t = 0
    runs = sweep([stops, GRID[0]], processes=2)
    assert runs[0].status == "controller_fault" and runs[1].completed


@pytest.mark.skipif(not native.available(), reason="needs the native library: the C configuration is what refuses the value")
def test_a_run_that_raises_keeps_the_others():
    # the C form's configuration refuses the filter of zeta_f = 1e308 when the run starts (the scenario's
    # own checks accept it; the command line's preflight refuses it before the outputs)
    bad = Scenario.from_dict({"duration": 1.0, "heading": {"law": "cascaded", "zeta_f": 1e308}})
    with pytest.raises(SweepError) as err:
        sweep([GRID[0], bad], processes=2)
    assert set(err.value.errors) == {1} and "scenario 1" in str(err.value)
    assert isinstance(err.value.errors[1], ValueError) and "refuses its configuration" in str(err.value.errors[1])
    _same(err.value.results[0], GRID[0].simulate(sample_every=10))
    assert err.value.results[1] is None


@pytest.mark.parametrize("kwargs,exc", [
    (dict(scenarios=[GRID[0], "slope"]), TypeError),
    (dict(scenarios=GRID, processes=0), ParameterError),
    (dict(scenarios=GRID, sample_every=0), ParameterError),
    (dict(scenarios=GRID, recorder=object()), ParameterError),
    (dict(scenarios=GRID, progress=print), ParameterError),
])
def test_bad_input_is_refused_before_anything_runs(kwargs, exc):
    with pytest.raises(exc):
        sweep(**kwargs)


def test_errors_survive_the_trip_back_from_a_worker():
    import pickle

    from snake_mj.controllers.heading import HeadingLawSingular
    from snake_mj import ControllerFault

    for exc in (ParameterError("n_links", 1, "an integer >= 2"), ControllerFault("m", t=1.0),
                HeadingLawSingular("s", t=0.0, sum_beta=0.0)):
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is type(exc) and str(back) == str(exc)
        assert getattr(back, "details", None) == getattr(exc, "details", None)
