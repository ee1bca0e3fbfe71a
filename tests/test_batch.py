"""The batch (snake_mj.batch) against the plain single-run path it vectorises.

The fast paths are checked against the slow ones, one link at a time:
friction="stage" (Python at every RK4 stage) == friction="actuators" (MuJoCo's velocity actuators), and
Scenario.simulate(friction="actuators") == simulate_batch, snake by snake.
"""

import math

import mujoco
import numpy as np
import pytest

from controllers import Lookahead, PathFollowingController, SaturatedHeadingPD
from snake_mj import ParameterError, SnakeParams, SnakeState, build_model, simulate
from snake_mj.batch import dense_mass_matrix, mass_matrix_addresses, simulate_batch
from snake_mj.paths import Slope
from snake_mj.scenario import Scenario

TOL = 1e-9
ERRORS = [(3.0, 2.0), (-1.0, 0.5), (0.5, -2.0), (2.0, 2.0)]  # initial (p~_x, p~_y) [m]


def _paper_scenarios(duration=2.0):
    return [Scenario(initial_error_x=x, initial_error_y=y, initial_heading=0.4 * k, duration=duration)
            for k, (x, y) in enumerate(ERRORS)]


def _single(scenario, friction="actuators", duration=None):
    """The plain path: simulate() with PathFollowingController(Slope(), SaturatedHeadingPD(), Lookahead)."""
    ctrl = PathFollowingController(Slope(scenario.kappa_1, scenario.kappa_2),
                                   SaturatedHeadingPD(scenario.pd_k_p, scenario.pd_k_d, scenario.phi0_max),
                                   gamma_law=Lookahead(scenario.lookahead))
    return simulate(scenario.params(), ctrl, duration or scenario.duration, scenario.initial_state(),
                    scenario.timestep, friction=friction)


def _assert_same(batch, b, single, names=("cm", "heading", "joint_angles"), tol=TOL):
    for name in names:
        got, want = getattr(batch, name)[b], getattr(single, name)
        assert got.shape == want.shape, name
        err = np.abs(got - want).max()
        assert err < tol, f"snake {b}: {name} differs by {err:.3g}"


@pytest.mark.parametrize("n", [4, 8])
def test_sparse_mass_matrix_scatter_equals_mj_fullM(rng, n):
    m = build_model(SnakeParams(n_links=n), friction_actuators=True)
    d = mujoco.MjData(m)
    d.qpos[:] = rng.uniform(-1, 1, m.nq)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    assert np.array_equal(dense_mass_matrix(m, d.M), full)
    assert (mass_matrix_addresses(m) >= 0).all()  # one chain: no structural zeros


def test_native_friction_single_run_equals_stage_friction():
    """The engine's velocity actuators give the same closed-loop run as Python friction at every stage."""
    for scenario in _paper_scenarios()[:2]:
        stage, native = _single(scenario, "stage"), _single(scenario, "actuators")
        assert stage.completed and native.completed
        for name in ("cm", "heading", "joint_angles", "torques"):
            err = np.abs(getattr(stage, name) - getattr(native, name)).max()
            assert err < TOL, f"{name}: stage vs native differ by {err:.3g}"


def test_batch_equals_single_runs_for_four_initial_errors():
    scenarios = _paper_scenarios()
    batch = simulate_batch(scenarios)
    assert batch.completed and batch.cm.shape == (4, 2001, 2) and batch.t.shape == (2001,)
    assert np.allclose(batch.t, np.arange(2001) * 1e-3)
    for b, scenario in enumerate(scenarios):
        single = _single(scenario)
        _assert_same(batch, b, single)
        _assert_same(batch, b, single, ("torques", "phi0", "cross_track", "heading_error", "theta_d",
                                         "q_ref", "cm_velocity", "heading_rate", "joint_rates"), 1e-7)
    # the four snakes really are different runs (a batch that mixed up rows would fail above)
    assert np.ptp(batch.cm[:, -1, 0]) > 0.5 and np.ptp(batch.heading[:, -1]) > 0.1


@pytest.mark.parametrize("n", [3, 8])
def test_batch_equals_single_runs_for_other_numbers_of_links(n):
    scenarios = [Scenario(n_links=n, duration=0.3, initial_error_x=x) for x in (3.0, -2.0)]
    batch = simulate_batch(scenarios)
    assert batch.joint_angles.shape == (2, 301, n - 1)
    for b, scenario in enumerate(scenarios):
        _assert_same(batch, b, _single(scenario))


def test_one_scenario_from_many_initial_states(rng):
    """(Scenario, initial_states): states with joint angles and velocities, as simulate(initial=...)."""
    base = Scenario(duration=0.5)
    states = [SnakeState(cm=rng.uniform(-2, 2, 2), heading=rng.uniform(-math.pi, math.pi),
                         joint_angles=rng.uniform(-0.5, 0.5, 3), cm_velocity=rng.normal(0, 0.05, 2),
                         heading_rate=rng.normal(0, 0.2), joint_rates=rng.normal(0, 0.5, 3))
              for _ in range(3)]
    batch = simulate_batch((base, states))
    for b, state in enumerate(states):
        single = simulate(base.params(), base.make_controller(), 0.5, state, friction="actuators")
        _assert_same(batch, b, single)


def test_scenarios_may_differ_in_physics_gait_gains_and_guidance():
    """Different c_n, mass, gait, joint/heading gains, look-ahead, gamma law and heading law per snake."""
    scenarios = [Scenario(duration=0.5, c_n=10.0, link_mass=0.2),
                 Scenario(duration=0.5, alpha=0.4, omega=2.0, delta=0.5, k_p=300.0, k_d=100.0),
                 Scenario(duration=0.5, pd_k_p=1.2, pd_k_d=0.1, phi0_max=0.3, lookahead=1.5),
                 Scenario(duration=0.5, gamma_law="rate", gamma_rate=0.3, heading_law="zero"),
                 Scenario(duration=0.5, path="straight", initial_error_x=-1.0, initial_error_y=1.0)]
    batch = simulate_batch(scenarios)
    for b, scenario in enumerate(scenarios):
        single = scenario.replace(friction="actuators").simulate()
        _assert_same(batch, b, single, ("cm", "heading", "joint_angles", "phi0", "cross_track"))
    assert np.all(batch.phi0[3] == 0.0)  # heading_law = "zero"


def test_record_every_and_persistence_do_not_change_the_run():
    scenarios = _paper_scenarios(duration=0.3)
    every = simulate_batch(scenarios)
    sparse = simulate_batch(scenarios, record_every=10, persistent=True, nthread=1)
    assert sparse.t.shape == (31,) and np.allclose(sparse.t, every.t[::10])
    for name in ("cm", "heading", "joint_angles", "torques", "phi0", "cross_track"):
        assert np.array_equal(getattr(sparse, name), getattr(every, name)[:, ::10]), name
    # a period that does not divide the run keeps the last instant too, as simulate(sample_every=...)
    # (a batch of another size agrees to rounding only: numpy may sum in another order)
    odd = simulate_batch(scenarios[:1], record_every=7)
    assert odd.t.shape == (44,) and odd.t[-1] == pytest.approx(0.3) and odd.t[-2] == pytest.approx(0.294)
    assert np.abs(odd.cm[0, :-1] - every.cm[0, ::7]).max() < 1e-12
    assert np.abs(odd.cm[0, -1] - every.cm[0, -1]).max() < 1e-12


def test_a_diverging_snake_stops_alone():
    scenarios = [Scenario(duration=0.2), Scenario(duration=0.2, k_p=1e7, k_d=1e5)]
    batch = simulate_batch(scenarios)
    assert batch.status == ("completed", "diverged")
    assert "MuJoCo warned" in batch.message[1] or "non-finite" in batch.message[1]
    assert np.isnan(batch.cm[1, -1]).all() and np.isfinite(batch.cm[0]).all()
    _assert_same(batch, 0, _single(scenarios[0]))


@pytest.mark.parametrize("changes,name", [
    (dict(path="circle"), "path"), (dict(heading_law="paper"), "heading_law"),
    (dict(mu_t=0.1), "mu_t"), (dict(friction="held"), "friction")])
def test_unsupported_scenarios_are_refused_by_name(changes, name):
    with pytest.raises(ParameterError) as err:
        simulate_batch([Scenario(duration=0.01), Scenario(duration=0.01, **changes)])
    assert err.value.name == name


@pytest.mark.parametrize("scenarios,kwargs,name", [
    ([Scenario(n_links=4), Scenario(n_links=5)], {}, "n_links"),
    ([Scenario(timestep=1e-3), Scenario(timestep=5e-4, control_period=1e-3)], {}, "timestep"),
    ([Scenario()], dict(duration=0.0015), "duration"),
    ([Scenario()], dict(duration=0.01, record_every=0), "record_every"),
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
