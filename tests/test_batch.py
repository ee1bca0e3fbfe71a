"""The batch (snake_mj.batch), a backend of the one loop: each snake equals its single run.

A snake of a batch runs the same C form of its controller as ``Scenario.simulate()`` does, inside its
step; the single run is the plain path it is checked against, snake by snake, on every stock path, with
and without Coulomb friction, and with a part called back in Python.
"""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from snake_mj.controllers import HeadingLaw, Offset, param
from snake_mj import ParameterError, SnakeState, native, simulate
from snake_mj.scenario import Scenario

pytestmark = pytest.mark.skipif(not native.available(), reason="the batch runs the controllers in C: needs "
                                                               "the native library")

from snake_mj.batch import simulate_batch  # noqa: E402

TOL = 1e-9
ERRORS = [(3.0, 2.0), (-1.0, 0.5), (0.5, -2.0), (2.0, 2.0)]  # initial (p~_x, p~_y) [m]
SIGNALS = ("cm", "heading", "joint_angles", "torques", "phi0", "cross_track", "heading_error", "theta_d",
           "q_ref", "cm_velocity", "heading_rate", "joint_rates", "gamma", "gamma_closest", "sum_beta")


def _paper_scenarios(duration=2.0, **changes):
    return [Scenario(initial_error_x=x, initial_error_y=y, initial_heading=0.4 * k, duration=duration,
                     **changes) for k, (x, y) in enumerate(ERRORS)]


def _assert_same(batch, b, single, names=SIGNALS, tol=TOL):
    assert batch.status[b] == single.status, (batch.status[b], single.status)
    for name in names:
        got, want = getattr(batch, name)[b], getattr(single, name)
        assert got.shape == want.shape, name
        ok = np.isfinite(want)
        assert np.array_equal(ok, np.isfinite(got)), f"snake {b}: {name} NaN pattern differs"
        err = np.abs(got[ok] - want[ok]).max() if ok.any() else 0.0
        assert err < tol, f"snake {b}: {name} differs by {err:.3g}"


@pytest.mark.parametrize("path", ["slope", "circle", "sine"])
@pytest.mark.parametrize("coulomb", [False, True])
def test_batch_equals_single_runs(path, coulomb):
    # measured: the batch and the single runs agree bit for bit (0.0) on every path, Coulomb or not
    changes = dict(path=path, mu_t=0.05, mu_n=0.1) if coulomb else dict(path=path)
    scenarios = _paper_scenarios(duration=1.0, **changes)
    batch = simulate_batch(scenarios, nthread=2)
    assert batch.completed and batch.cm.shape == (4, 1001, 2) and batch.t.shape == (1001,)
    assert np.allclose(batch.t, np.arange(1001) * 1e-3)
    for b, scenario in enumerate(scenarios):
        _assert_same(batch, b, scenario.simulate())
    # the four snakes really are different runs (a batch that mixed up rows would fail above)
    assert np.ptp(batch.cm[:, -1, 0]) > 0.5 and np.ptp(batch.heading[:, -1]) > 0.1
    assert batch.controller_backend == ("native",) * 4


@pytest.mark.parametrize("n", [3, 8])
def test_batch_equals_single_runs_for_other_numbers_of_links(n):
    scenarios = [Scenario(n_links=n, duration=0.3, initial_error_x=x) for x in (3.0, -2.0)]
    batch = simulate_batch(scenarios)
    assert batch.joint_angles.shape == (2, 301, n - 1)
    for b, scenario in enumerate(scenarios):
        _assert_same(batch, b, scenario.simulate())


def test_one_scenario_from_many_initial_states(rng):
    """(Scenario, initial_states): states with joint angles and velocities, as simulate(initial=...)."""
    base = Scenario(duration=0.5)
    states = [SnakeState(cm=rng.uniform(-2, 2, 2), heading=rng.uniform(-math.pi, math.pi),
                         joint_angles=rng.uniform(-0.5, 0.5, 3), cm_velocity=rng.normal(0, 0.05, 2),
                         heading_rate=rng.normal(0, 0.2), joint_rates=rng.normal(0, 0.5, 3))
              for _ in range(3)]
    batch = simulate_batch((base, states))
    for b, state in enumerate(states):
        _assert_same(batch, b, simulate(base.params(), base.make_controller(), 0.5, state))


def test_scenarios_may_differ_in_physics_parts_and_gains():
    """Different c_n, mass, gait, joint/heading gains, look-ahead, gamma law and heading law per snake."""
    scenarios = [Scenario(duration=0.5, c_n=10.0, link_mass=0.2),
                 Scenario(duration=0.5, alpha=0.4, omega=2.0, delta=0.5, k_p=300.0, k_d=100.0),
                 Scenario(duration=0.5, pd_k_p=1.2, pd_k_d=0.1, phi0_max=0.3, lookahead=1.5),
                 Scenario(duration=0.5, gamma_law="rate", gamma_rate=0.3, heading_law="zero"),
                 Scenario(duration=0.5, path="straight", initial_error_x=-1.0, initial_error_y=1.0),
                 Scenario(duration=0.5, heading="constant", **{"heading.phi0": 0.2}, mu_n=0.2)]
    batch = simulate_batch(scenarios)
    for b, scenario in enumerate(scenarios):
        _assert_same(batch, b, scenario.simulate())
    assert np.all(batch.phi0[3] == 0.0)   # heading_law = "zero"
    assert np.all(batch.phi0[5] == 0.2)   # a constant offset


@dataclass(frozen=True)
class _HalfPD(HeadingLaw):
    """phi0 = -k theta~, unsaturated: a part without a C kernel (called back in Python)."""

    name = "half_pd_test"
    k: float = param(0.3, "rad/rad", gt=0.0)

    def __call__(self, ctx, mem=None):
        return Offset(-self.k * ctx.heading_error)


def test_a_part_in_python_runs_in_the_batch_as_in_a_single_run():
    scenarios = [Scenario(duration=0.5, heading=_HalfPD(k=k)) for k in (0.2, 0.5)]
    batch = simulate_batch(scenarios, nthread=2)
    assert batch.controller_backend == ("mixed", "mixed")
    for b, scenario in enumerate(scenarios):
        single = scenario.simulate()
        assert single.controller_backend == "mixed"
        _assert_same(batch, b, single)
        _assert_same(batch, b, scenario.simulate(controller_backend="python"))


def test_record_every_and_persistence_do_not_change_the_run():
    scenarios = _paper_scenarios(duration=0.3)
    every = simulate_batch(scenarios)
    sparse = simulate_batch(scenarios, record_every=10, persistent=True, nthread=1)
    assert sparse.t.shape == (31,) and np.allclose(sparse.t, every.t[::10])
    for name in ("cm", "heading", "joint_angles", "torques", "phi0", "cross_track"):
        assert np.array_equal(getattr(sparse, name), getattr(every, name)[:, ::10]), name
    # a period that does not divide the run keeps the last instant too, as simulate(sample_every=...)
    odd = simulate_batch(scenarios[:1], record_every=7)
    assert odd.t.shape == (44,) and odd.t[-1] == pytest.approx(0.3) and odd.t[-2] == pytest.approx(0.294)
    assert np.array_equal(odd.cm[0, :-1], every.cm[0, ::7])
    assert np.array_equal(odd.cm[0, -1], every.cm[0, -1])


def test_a_diverging_snake_stops_alone():
    scenarios = [Scenario(duration=0.2), Scenario(duration=0.2, k_p=1e7, k_d=1e5)]
    batch = simulate_batch(scenarios)
    single = scenarios[1].simulate()
    assert batch.status == ("completed", "diverged") and single.status == "diverged"
    assert "MuJoCo warned" in batch.message[1] or "non-finite" in batch.message[1]
    assert np.isnan(batch.cm[1, -1]).all() and np.isfinite(batch.cm[0]).all()
    _assert_same(batch, 0, scenarios[0].simulate())


def test_the_paper_law_stops_in_the_batch_as_alone():
    batch = simulate_batch([Scenario(duration=0.05), Scenario(duration=0.05, heading_law="paper")])
    assert batch.status == ("completed", "controller_fault")
    assert "sum(beta)" in batch.message[1]


@pytest.mark.parametrize("scenarios,kwargs,name", [
    ([Scenario(n_links=4), Scenario(n_links=5)], {}, "n_links"),
    ([Scenario(timestep=1e-3), Scenario(timestep=5e-4, control_period=1e-3)], {}, "timestep"),
    ([Scenario()], dict(duration=0.0015), "duration"),
    ([Scenario()], dict(duration=0.01, record_every=0), "record_every"),
    ([Scenario(friction="held")], dict(duration=0.01), "friction"),
    ([], {}, "scenarios"),
    ((Scenario(), [1.0]), {}, "initial_states[0]")])
def test_bad_batches_are_refused_by_name(scenarios, kwargs, name):
    with pytest.raises(ParameterError) as err:
        simulate_batch(scenarios, **kwargs)
    assert err.value.name == name


def test_a_trajectory_too_large_for_memory_is_refused_before_running():
    with pytest.raises(ParameterError) as err:
        simulate_batch([Scenario()] * 300)  # 300 snakes x 200 s at 1 kHz
    assert err.value.name == "record_every" and "GiB" in str(err.value)
