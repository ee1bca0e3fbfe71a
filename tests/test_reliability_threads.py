"""Issue 10, point 6: concurrent simulations in threads are correct with every friction mode.

MuJoCo's control callback is process-global. Each run opts its own data into the friction it uses
(``snake_mj.native``, ``snake_mj.friction``), so a run in one thread gets exactly what it gets alone. The
runs are made to overlap for sure: each waits at its first progress call until the other has entered its
loop (its friction installed), and the first stays in its loop until the second has finished.
"""

import threading

import mujoco
import numpy as np
import pytest

from snake_mj import native
from snake_mj.model import build_model
from snake_mj.params import SnakeParams
from snake_mj.scenario import Scenario
from tests.waiting import WAIT_S

needs_library = pytest.mark.skipif(not native.available(), reason="native library unavailable")

DURATION = 0.6


def _scenario(friction, **changes):
    return Scenario(duration=DURATION, friction=friction, **changes)


def _overlapping(first, second, **kwargs):
    """Run ``first`` and ``second`` (scenarios) in two threads such that the whole of ``second`` runs while
    ``first`` is inside its loop; returns both trajectories."""
    both_in, second_done = threading.Barrier(2, timeout=WAIT_S), threading.Event()
    out, errors = {}, []

    def progress_first(t, t_end):
        if t == 0.0:
            both_in.wait()
        if t >= t_end:
            second_done.wait(timeout=WAIT_S)

    def progress_second(t, t_end):
        if t == 0.0:
            both_in.wait()

    def work(name, scenario, progress):
        try:
            out[name] = scenario.simulate(progress=progress, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            errors.append(exc)
            both_in.abort()
        finally:
            if name == "second":
                second_done.set()

    threads = [threading.Thread(target=work, args=("first", first, progress_first)),
               threading.Thread(target=work, args=("second", second, progress_second))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=WAIT_S)
    assert not errors, errors
    assert not any(t.is_alive() for t in threads)
    return out["first"], out["second"]


PAIRS = [("native", "held"), ("held", "native"), ("stage", "stage"), ("native", "stage"), ("stage", "native"),
         ("native", "native"), ("actuators", "native"), ("stage", "held")]


@needs_library
@pytest.mark.parametrize("first,second", PAIRS)
def test_concurrent_runs_equal_runs_alone(first, second):
    """Bit for bit: before the per-data opt-in, a held run beside a native one moved by 3.6e-6 m and
    two stage runs failed with "engine error: Python exception raised"."""
    a, b = _scenario(first), _scenario(second, c_n=30.0)     # different robots, too
    alone = [a.simulate(), b.simulate()]
    together = _overlapping(a, b)
    for got, ref in zip(together, alone):
        assert got.status == "completed", got.message
        np.testing.assert_array_equal(got.table, ref.table)
    assert mujoco.get_mjcb_control() is None


@needs_library
def test_a_mixed_controller_beside_a_native_run():
    """A part without a C kernel is called back in Python from inside its run's step."""
    a, b = _scenario("native", heading="paper", regularize=True), _scenario("native")
    alone = [a.simulate(), b.simulate()]
    assert alone[0].controller_backend == "mixed"
    for got, ref in zip(_overlapping(a, b), alone):
        np.testing.assert_array_equal(got.table, ref.table)


@needs_library
def test_a_model_compiled_during_a_stage_run():
    """With MuJoCo's Python callback installed, compiling any model raised "Python exception raised";
    the stage friction now goes through the C callback, which ignores data that did not opt in."""
    stage_in, built = threading.Event(), threading.Event()
    result = {}

    def progress(t, t_end):
        if t == 0.0:
            stage_in.set()
            built.wait(timeout=WAIT_S)

    worker = threading.Thread(target=lambda: result.setdefault(
        "traj", _scenario("stage").simulate(progress=progress)))
    worker.start()
    assert stage_in.wait(timeout=WAIT_S)
    try:
        m = build_model(SnakeParams(n_links=7))          # compiles (runs mj_forward) here, meanwhile
        d = mujoco.MjData(m)
        d.qvel[:] = 1.0
        mujoco.mj_forward(m, d)
        assert not d.xfrc_applied.any()                  # a data that did not opt in gets no friction
    finally:
        built.set()
        worker.join(timeout=WAIT_S)
    assert result["traj"].status == "completed"
    np.testing.assert_array_equal(result["traj"].table, _scenario("stage").simulate().table)


@needs_library
def test_a_data_that_did_not_opt_in_gets_no_native_friction():
    m = build_model(SnakeParams())
    mine, other = mujoco.MjData(m), mujoco.MjData(m)
    for d in (mine, other):
        d.qvel[:] = 0.5
    with native.native_friction(mine):
        mujoco.mj_forward(m, mine)
        mujoco.mj_forward(m, other)
    assert mine.xfrc_applied.any() and not other.xfrc_applied.any()


def test_without_the_library_a_second_stage_run_is_refused(monkeypatch):
    """Without the native library the Python callback cannot serve two runs: refused, with why."""
    monkeypatch.setattr(native, "available", lambda: False)
    from snake_mj.friction import stage_friction
    from snake_mj.plant import Plant

    p = SnakeParams()
    a, b = Plant(p, build_model(p)), Plant(p, build_model(p))
    with stage_friction(a.data, a.friction):
        with pytest.raises(RuntimeError, match="cannot serve two runs"):
            with stage_friction(b.data, b.friction):
                pass
    assert mujoco.get_mjcb_control() is None
