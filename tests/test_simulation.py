"""The loop as an object: Simulation keeps the model, the data and the C form between calls."""

import math

import numpy as np
import pytest

from snake_mj.controllers import ConstantOffset, GaitController, PathFollowingController, SaturatedHeadingPD, Serpenoid
from snake_mj.controllers.paths import Sine, Slope
from snake_mj import ParameterError, Simulation, SnakeParams, SnakeState, native, simulate

BACKENDS = ["python"] + (["auto"] if native.available() else [])
START = SnakeState.straight(4, cm=(-3.0, -2.0))


def _controller(kind):
    if kind == "sine":
        return PathFollowingController(Sine(), SaturatedHeadingPD())
    return PathFollowingController(Slope(), SaturatedHeadingPD())


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kind", ["slope", "sine"])
def test_many_advances_equal_one_simulate_bit_for_bit(backend, kind):
    one = simulate(SnakeParams(), _controller(kind), 1.0, START, controller_backend=backend, sample_every=3)
    sim = Simulation(SnakeParams(), _controller(kind), controller_backend=backend, sample_every=3,
                     initial=START)
    pieces = [sim.advance(0.05) for _ in range(20)]
    whole = sim.finish()
    np.testing.assert_array_equal(whole.table, one.table)
    np.testing.assert_array_equal(np.concatenate([p.table for p in pieces] + [whole.table[-1:]]), one.table)
    assert sim.t == pytest.approx(1.0) and sim.k == 1000


@pytest.mark.parametrize("backend", BACKENDS)
def test_reset_starts_again_and_gives_the_same_run(backend):
    sim = Simulation(SnakeParams(), _controller("slope"), controller_backend=backend, initial=START)
    first = (sim.advance(0.3), sim.finish())[1]
    sim.reset(START)
    second = (sim.advance(0.3), sim.finish())[1]
    np.testing.assert_array_equal(first.table, second.table)
    other = SnakeState.straight(4, cm=(1.0, 1.0))
    sim.reset(other)
    assert np.allclose(sim.state.cm, other.cm) and sim.t == 0.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_part_replaced_between_advances_takes_effect_at_once(backend):
    """A step-wise user sets the offset every 50 ms while the stack stays in C: the same as Python."""
    sim = Simulation(SnakeParams(), GaitController(phi0=0.0), controller_backend=backend, sample_every=10)
    rng = np.random.default_rng(3)
    offsets = rng.uniform(-0.3, 0.3, 8)
    for phi0 in offsets:
        sim.set_part("heading", ConstantOffset(phi0=float(phi0)))
        sim.advance(0.05)
    traj = sim.finish()
    assert sim.controller_backend == ("native" if backend == "auto" else "python")
    # each 50 ms block's q_ref carries its offset (q_ref = S + phi0, eq. 28)
    t = traj.t[:-1]
    blocks = np.minimum((t / 0.05 + 1e-9).astype(int), 7)
    S = np.array([Serpenoid()(ti, 3)[0] for ti in t])
    np.testing.assert_allclose(traj.q_ref[:-1] - S, np.repeat(offsets[blocks][:, None], 3, axis=1), atol=1e-12)
    np.testing.assert_allclose(traj.phi0[:-1], offsets[blocks], atol=0)


def test_set_part_gives_the_same_run_in_c_and_in_python():
    if not native.available():
        pytest.skip("needs the native library for the C form")
    runs = {}
    for backend in ("auto", "python"):
        sim = Simulation(SnakeParams(), _controller("slope"), controller_backend=backend, initial=START,
                         sample_every=5)
        sim.advance(0.5)
        sim.set_part("heading", SaturatedHeadingPD(k_p=1.5, phi0_max=0.4))
        sim.advance(0.5)
        sim.set_part("guidance", __import__("snake_mj.controllers", fromlist=["x"]).Lookahead(distance=1.0))
        sim.advance(0.5)
        runs[backend] = sim.finish()
    assert np.abs(runs["auto"].table - runs["python"].table).max() < 1e-9


def test_a_stopped_run_cannot_advance():
    from snake_mj.controllers import PaperHeadingLaw

    sim = Simulation(SnakeParams(), PathFollowingController(Slope(), PaperHeadingLaw()), initial=START)
    part = sim.advance(0.01)
    assert sim.status == "controller_fault" and len(part) == 1
    with pytest.raises(RuntimeError, match="stopped"):
        sim.advance(0.01)


def test_bad_arguments_are_refused():
    sim = Simulation(SnakeParams(), _controller("slope"))
    with pytest.raises(ParameterError):
        sim.advance(0.0015)           # not a whole number of control periods
    with pytest.raises(ParameterError):
        sim.set_part("arm", None)
    with pytest.raises(TypeError):
        Simulation(SnakeParams(), "not a controller")


def test_the_controller_cannot_corrupt_the_recorded_state():
    def vandal(t, state):
        with pytest.raises(ValueError):
            state.joint_angles[:] = 99.0
        return np.zeros(3)

    traj = simulate(SnakeParams(), vandal, 0.01)
    assert np.all(traj.joint_angles == 0.0) and not math.isnan(traj.cm[0, 0])
