"""The simulation loop: the joint law's exponential decay (eq. 30), the API, faults, determinism."""

import math

import numpy as np
import pytest

from snake_mj.controllers import GaitController, JointGains, Serpenoid
from snake_mj import ControllerFault, ParameterError, SnakeParams, SnakeState, simulate


def test_joint_errors_decay_as_eq30_predicts():
    """q~'' + k_d q~' + k_p q~ = 0 (eq. 30): the tracking error follows the closed-form solution."""
    gains = JointGains(k_p=500.0, k_d=200.0)
    ctrl = GaitController(gait=Serpenoid(alpha=0.3), joint_gains=gains)
    traj = simulate(SnakeParams(), ctrl, 3.0, SnakeState.straight(4), 1e-3)
    err = traj.q_ref - traj.joint_angles
    s1, s2 = np.roots([1.0, gains.k_d, gains.k_p])
    _, e_dot0, _ = ctrl.gait(0.0, 3)  # q~'(0) = q_ref'(0) - 0
    c = np.linalg.solve([[1.0, 1.0], [s1, s2]], np.vstack([err[0], e_dot0]))
    predicted = np.outer(np.exp(s1 * traj.t), c[0]) + np.outer(np.exp(s2 * traj.t), c[1])
    # zero-order hold over 1 ms is the only difference from eq. (30)
    assert np.abs(err - predicted).max() < 2e-3 * np.abs(err[0]).max()
    assert np.abs(err[-1]).max() < np.abs(err[0]).max() * math.exp(-2.5 * 3.0) * 2


def test_simulate_with_a_plain_callable_and_shapes():
    p = SnakeParams(n_links=3)
    traj = simulate(p, lambda t, s: 0.01 * np.array([math.sin(t), math.cos(t)]), 0.05,
                    SnakeState.straight(3))
    assert traj.completed and len(traj) == 51
    assert traj.cm.shape == (51, 2) and traj.joint_angles.shape == (51, 2)
    assert traj.link_angles.shape == (51, 3) and traj.torques.shape == (51, 2)
    assert np.allclose(traj.link_angles.mean(axis=1), traj.heading)
    assert np.isnan(traj.cross_track).all()  # a plain callable defines no guidance signals


def test_determinism():
    ctrl = lambda t, s: 0.05 * np.sin(2 * t + np.arange(3))  # noqa: E731
    a = simulate(SnakeParams(), ctrl, 0.5)
    b = simulate(SnakeParams(), ctrl, 0.5)
    for name in ("cm", "heading", "joint_angles", "torques"):
        assert np.array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("kwargs,name", [
    (dict(duration=0.0), "duration"), (dict(duration=-1.0), "duration"),
    (dict(duration=float("nan")), "duration"), (dict(timestep=0.0), "timestep"),
    (dict(duration=0.0015), "duration"), (dict(control_period=0.0015), "control_period"),
    (dict(friction="magic"), "friction"), (dict(integrator="leapfrog"), "integrator")])
def test_bad_simulation_arguments(kwargs, name):
    args = dict(duration=0.01)
    args.update(kwargs)
    with pytest.raises(ParameterError) as err:
        simulate(SnakeParams(), lambda t, s: np.zeros(3), **args)
    assert err.value.name == name


def test_wrong_initial_state_size():
    with pytest.raises(ParameterError, match="joint angles"):
        simulate(SnakeParams(n_links=4), lambda t, s: np.zeros(3), 0.01, SnakeState.straight(5))


def test_controller_fault_stops_cleanly_and_keeps_the_data():
    def ctrl(t, s):
        if t >= 0.0205:
            raise ControllerFault("no can do", x=1.5)
        return np.zeros(3)

    traj = simulate(SnakeParams(), ctrl, 1.0)
    assert traj.status == "controller_fault"
    assert "no can do" in traj.message and traj.details["x"] == 1.5
    assert len(traj) == 22 and np.isnan(traj.torques[-1]).all()


def test_non_finite_torque_stops_the_run():
    traj = simulate(SnakeParams(), lambda t, s: np.full(3, np.nan if t > 0.01 else 0.0), 1.0)
    assert traj.status == "controller_fault" and len(traj) == 12


def test_divergence_stops_the_run():
    """A wildly large torque makes the state non-finite; the run stops instead of resetting."""
    traj = simulate(SnakeParams(), lambda t, s: np.full(3, 1e300), 1.0)
    assert traj.status == "diverged"
    assert np.isfinite(traj.cm).all() and len(traj) < 1001


def test_controller_can_ask_for_dynamics():
    """state.dynamics() describes the state the controller is called with: its PFL terms (eqs. 21-22)
    equal those of the independent reference model at that state, at every call."""
    from snake_mj.controllers.pfl import pfl_terms
    from snake_mj.reference import ReferenceModel

    p = SnakeParams()
    ref = ReferenceModel(p)
    seen = []

    def ctrl(t, s):
        seen.append((s.q(), s.qdot(), pfl_terms(s.dynamics())))
        return np.array([0.3, -0.2, 0.1])

    initial = SnakeState(cm=(0.2, -0.1), heading=0.5, joint_angles=[0.3, -0.4, 0.2], cm_velocity=(0.1, 0.05),
                         heading_rate=0.4, joint_rates=[1.0, -0.5, 0.8])
    simulate(p, ctrl, 0.002, initial)
    assert len(seen) == 3 and np.abs(seen[2][0] - seen[0][0]).min() > 0      # the state moved
    vartheta = np.array([1.0, -2.0, 0.5])
    for q, qd, terms in seen:
        f_n, beta = ref.pfl_terms(q, qd)
        # measured: 1.6e-15 (f_N, relative), 1.2e-15 (beta), 2.3e-15 N m (torque)
        assert abs(terms.f_n - f_n) < 1e-13 * max(1.0, abs(f_n)) and np.abs(terms.beta - beta).max() < 1e-13
        assert np.abs(terms.torque(vartheta) - ref.pfl_torque(q, qd, vartheta)).max() < 1e-13


def test_keyboard_interrupt_keeps_the_data():
    def ctrl(t, s):
        if t > 0.0095:
            raise KeyboardInterrupt
        return np.zeros(3)

    traj = simulate(SnakeParams(), ctrl, 1.0)
    assert traj.status == "interrupted" and len(traj) == 10
