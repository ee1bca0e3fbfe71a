"""The stepping batch (issue 16.3): B snakes with per-snake reset, set_part and observe, advanced together,
each equal bit for bit to its own Simulation."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from snake_mj.controllers import ConstantOffset, HeadingLaw, Offset, SaturatedHeadingPD, param
from snake_mj.controllers.paths import Circle
from snake_mj import ParameterError, SnakeState, native
from snake_mj.scenario import Scenario

pytestmark = pytest.mark.skipif(not native.available(),
                                reason="needs the native library (the batch runs the controllers in C)")

from snake_mj.batch import SimulationBatch  # noqa: E402


def _scenarios():
    return [Scenario(initial_error_x=2.0, initial_error_y=1.0, initial_heading=0.3),
            Scenario(path="circle", initial_error_x=-1.0, initial_error_y=0.5, c_n=5.0),
            Scenario(path="sine", guidance="ilos", heading="cascaded", mu_t=0.05, mu_n=0.1)]


def _assert_instant_equal(a, b):
    np.testing.assert_array_equal(a.row, b.row)
    assert a.k == b.k and a.fault == b.fault
    for name in ("theta_d", "theta_d_dot", "theta_d_ddot", "heading_error", "cross_track", "gamma_closest"):
        x, y = getattr(a, name), getattr(b, name)
        assert x == y or (math.isnan(x) and math.isnan(y)), name
    for x, y in zip(a.gait, b.gait):
        np.testing.assert_array_equal(x, y)


def test_each_snake_equals_its_own_simulation_bit_for_bit(rng):
    scenarios = _scenarios()
    sims = [s.simulation() for s in scenarios]
    with SimulationBatch(scenarios, nthread=2) as batch:
        assert batch.controller_backend == ("native",) * 3
        for step in range(6):
            seen = batch.observe()
            for i, sim in enumerate(sims):
                _assert_instant_equal(seen[i], sim.observe())
            rows = batch.advance(0.05, record_every=4)
            for i, sim in enumerate(sims):
                np.testing.assert_array_equal(rows[i], sim.advance(0.05).table[::4])
            if step == 1:   # a new heading law's parameters on snake 0 (in place) and another kernel on 2
                part = SaturatedHeadingPD(k_p=float(rng.uniform(0.5, 2.0)))
                batch.set_part(0, "heading", part)
                sims[0].set_part("heading", part)
                batch.set_part(2, "heading", ConstantOffset(phi0=0.1))
                sims[2].set_part("heading", ConstantOffset(phi0=0.1))
            if step == 3:   # snake 1 starts again, at another time and state
                state = SnakeState.straight(4, cm=(0.5, -0.2), heading=-0.4)
                batch.reset(1, state, t0=1.25)
                sims[1].reset(state, t0=1.25)
        assert list(batch.k) == [sim.k for sim in sims] and batch.status == ("completed",) * 3
        last = batch.evaluate()
        for i, sim in enumerate(sims):
            np.testing.assert_array_equal(last[i], sim.finish().table[-1])


def test_observing_the_batch_changes_nothing():
    a, b = SimulationBatch(_scenarios()), SimulationBatch(_scenarios())
    for _ in range(3):
        a.observe()
        np.testing.assert_array_equal(a.advance(0.03), b.advance(0.03))
    np.testing.assert_array_equal(a.evaluate(), b.evaluate())


def test_a_reset_with_another_scenario_and_a_phase():
    scenarios = _scenarios()
    other = Scenario(path="circle", c_t=2.0, c_n=20.0, link_mass=0.2)
    batch = SimulationBatch(scenarios)
    batch.advance(0.02, record_every=0)
    batch.reset(1, scenario=other, phase=1.0)
    sim = other.simulation()
    sim.reset(other.initial_state(), phase=1.0)
    assert batch.k[1] == sim.k > 0
    np.testing.assert_array_equal(batch.advance(0.04)[1], sim.advance(0.04).table)
    with pytest.raises(ParameterError) as err:
        batch.reset(0, scenario=Scenario(n_links=5))
    assert err.value.name == "n_links"


def test_a_stopped_snake_stays_stopped_until_reset():
    scenarios = [Scenario(), Scenario(k_p=1e7, k_d=1e5)]
    batch = SimulationBatch(scenarios)
    rows = batch.advance(0.2)
    assert batch.status == ("completed", "diverged") and np.isnan(rows[1, -1]).all()
    assert batch.observe()[1].fault.startswith("diverged")
    assert batch.advance(0.01)[1].size and np.isnan(batch.advance(0.01)[1]).all()
    batch.reset(1, scenario=Scenario())
    assert batch.status == ("completed", "completed")
    np.testing.assert_array_equal(batch.advance(0.01)[1], Scenario().simulation().advance(0.01).table)


def test_bad_per_snake_calls_are_refused():
    batch = SimulationBatch(_scenarios())
    with pytest.raises(ParameterError):
        batch.reset(3)
    with pytest.raises(TypeError):
        batch.set_part(0, "heading", Circle())
    with pytest.raises(ParameterError):
        batch.advance(0.0015)
    with pytest.raises(ParameterError):
        batch.reset(0, t0=0.0005)


@dataclass(frozen=True)
class _Half(HeadingLaw):
    """phi0 = -k theta~: a part without a C kernel (called back in Python from the batch's threads)."""

    name = "half_stepping_batch_test"
    k: float = param(0.3, "rad/rad", gt=0.0)

    def __call__(self, ctx, mem=None):
        return Offset(-self.k * ctx.heading_error)


def test_parts_in_python_observe_and_step_as_in_their_own_simulations():
    scenarios = [Scenario(heading=_Half(k=k), initial_error_x=1.0 + k) for k in (0.2, 0.5)]
    batch, sims = SimulationBatch(scenarios, nthread=2), [s.simulation() for s in scenarios]
    assert batch.controller_backend == ("mixed", "mixed")
    for _ in range(3):
        for mine, own in zip(batch.observe(), sims):
            _assert_instant_equal(mine, own.observe())
        rows = batch.advance(0.02)
        for i, sim in enumerate(sims):
            np.testing.assert_array_equal(rows[i], sim.advance(0.02).table)
        batch.set_part(0, "heading", _Half(k=0.9))       # in place: the callback reads the new part
        sims[0].set_part("heading", _Half(k=0.9))


_GATE: dict = {}


@dataclass(frozen=True)
class _Waiting(HeadingLaw):
    """phi0 = 0, but the first call waits until the test lets it go (called back in Python)."""

    name = "waiting_stepping_batch_test"

    def __call__(self, ctx, mem=None):
        if not _GATE["entered"].is_set():
            _GATE["entered"].set()
            assert _GATE["release"].wait(60)
        return Offset(0.0)


def test_a_second_thread_is_refused_at_once_by_the_batch():
    import threading

    _GATE.update(entered=threading.Event(), release=threading.Event())
    batch = SimulationBatch([Scenario(heading=_Waiting()), Scenario()], nthread=1)
    twin = SimulationBatch([Scenario(heading=_Waiting()), Scenario()], nthread=1)
    out = {}
    first = threading.Thread(target=lambda: out.update(rows=batch.advance(0.02)))
    first.start()
    assert _GATE["entered"].wait(60)
    errors = []
    for call in (lambda: batch.advance(0.01), batch.observe, batch.evaluate, lambda: batch.reset(1),
                 lambda: batch.set_part(1, "heading", ConstantOffset())):
        try:
            call()
        except RuntimeError as exc:
            errors.append(str(exc))
    _GATE["release"].set()
    first.join(60)
    assert len(errors) == 5 and all("in use by another call" in e for e in errors)
    np.testing.assert_array_equal(out["rows"], twin.advance(0.02))
