"""Conservation and friction laws the simulated snake must obey (paper Secs. 2-3), through ``simulate``.

Measured (N = 4 unless stated, RK4 at 1 ms, friction evaluated at every stage):
* no friction, open-loop sinusoidal torques, 3 s: CM drift ~1e-9 m, angular momentum about the CM
  constant to ~3e-11 N m s (L ~ 0.03).
* no friction, L = 0, serpenoid gait with offset phi0 = 0.3 (omega = 2 pi): the shape returns after each
  period (to ~4e-5 rad, the zero-order-hold tracking error) while theta_bar turns by -0.0269 rad per
  period (N = 3: -0.0083); the symmetric gait (phi0 = 0) turns by < 1e-5 rad per period: its shape loop
  is mapped onto itself by the mirror symmetry q -> -q, which reverses the rotation, so its geometric
  phase is 0.
* isotropic viscous friction c: p'(t) = p'(0) exp(-c t / m) to ~1e-8 relative, fitted rate within 1e-9.
* paper friction (c_t = 1, c_n = 20), paper gait: 0.0945 m/s toward the head after the first period;
  for omega = 2 pi, alpha in {0.05, 0.1, 0.2}: speed exponent 1.965. Isotropic friction: CM fixed to 4e-11 m.
"""

import math

import mujoco
import numpy as np
import pytest

from snake_mj.controllers import GaitController, Serpenoid
from snake_mj import Plant, SnakeParams, SnakeState, build_model, simulate
from snake_mj.state import link_angles

DT = 1e-3


def angular_momentum(params, heading, q, heading_rate, q_dot):
    """L about the CM: sum_i m (r_i - p) x (v_i - p') + J theta_i' (the CM terms cancel since
    sum (r_i - p) = 0). Link positions from eq. (3), velocities from its time derivative (eq. 4)."""
    theta = link_angles(heading, q)
    theta_dot = link_angles(heading_rate, q_dot)
    l = params.link_half_length
    e = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    e_perp = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    rel = 2 * l * (np.cumsum(e, axis=-2) - e) + l * e
    w = theta_dot[..., None] * e_perp
    rel_dot = 2 * l * (np.cumsum(w, axis=-2) - w) + l * w
    r = rel - rel.mean(axis=-2, keepdims=True)
    v = rel_dot - rel_dot.mean(axis=-2, keepdims=True)
    return (params.link_mass * np.sum(r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0], axis=-1)
            + params.link_inertia * theta_dot.sum(axis=-1))


def trajectory_momentum(params, traj):
    return angular_momentum(params, traj.heading, traj.joint_angles, traj.heading_rate, traj.joint_rates)


def open_loop(t, state):
    """tau_i = 0.05 sin(6 pi / 5 t + (i - 1) 2 pi / 9) N m (a plain callable controller)."""
    n = state.joint_angles.size
    return 0.05 * np.sin(6 * np.pi / 5 * t + np.arange(n) * 2 * np.pi / 9)


def gait_start(params, gait, phi0=0.0, zero_momentum=True, **kw):
    """The snake in the gait's shape at t = 0, q = S(0) + phi0, q' = S'(0), and (by default) with the
    heading rate that makes its angular momentum about the CM zero."""
    S, S_dot, _ = gait(0.0, params.n_joints)
    q = S + phi0
    rate = 0.0
    if zero_momentum:
        L0 = angular_momentum(params, 0.0, q, 0.0, S_dot)
        L1 = angular_momentum(params, 0.0, q, 1.0, S_dot) - L0   # L is linear in theta_bar'
        rate = -L0 / L1
    return SnakeState(joint_angles=q, joint_rates=S_dot, heading_rate=rate, **kw)


def test_angular_momentum_helper_matches_mujoco(rng):
    from tests.conftest import random_state

    for n in (3, 4, 6):
        p = SnakeParams(n_links=n)
        plant = Plant(p, build_model(p))
        s = random_state(rng, n)
        plant.set_state(s)
        mujoco.mj_forward(plant.model, plant.data)
        mujoco.mj_subtreeVel(plant.model, plant.data)
        expect = plant.data.subtree_angmom[plant.idx.bodies[-1], 2]
        got = angular_momentum(p, s.heading, s.joint_angles, s.heading_rate, s.joint_rates)
        assert abs(got - expect) < 1e-12 * max(1.0, abs(expect))


@pytest.mark.parametrize("n", [3, 4])
def test_no_friction_cm_fixed_and_momentum_conserved(n):
    """c_t = c_n = 0: internal torques cannot move the CM (N m p'' = sum f_i = 0) nor change L."""
    p = SnakeParams(n_links=n, c_t=0.0, c_n=0.0)
    initial = SnakeState(cm=(0.3, -0.2), heading=0.4, joint_angles=np.linspace(-0.4, 0.5, n - 1),
                         heading_rate=0.7, joint_rates=np.linspace(0.8, -0.6, n - 1))
    traj = simulate(p, open_loop, 3.0, initial)
    assert traj.completed
    assert np.abs(traj.cm - traj.cm[0]).max() < 1e-7
    assert np.abs(traj.cm_velocity).max() < 1e-7
    L = trajectory_momentum(p, traj)
    assert abs(L[0]) > 1e-3                              # a non-trivial momentum
    assert np.abs(L - L[0]).max() < 1e-8 * abs(L[0])
    assert np.ptp(traj.joint_angles, axis=0).min() > 0.05  # and the shape did change


@pytest.mark.parametrize("n,per_cycle", [(3, -0.0083), (4, -0.0269)])
def test_no_friction_shape_cycle_turns_the_heading(n, per_cycle):
    """Sec. 3, reorientation without dissipative forces: with L = 0 a cyclic shape change (gait with offset
    phi0 = 0.3) brings the shape back while theta_bar has turned (the same amount every cycle)."""
    p = SnakeParams(n_links=n, c_t=0.0, c_n=0.0)
    gait = Serpenoid(omega=2 * np.pi)                    # T = 1 s; without friction only the loop matters
    traj = simulate(p, GaitController(gait=gait, phi0=0.3), 2.0, gait_start(p, gait, 0.3))
    assert traj.completed
    k = [0, 1000, 2000]                                   # t = 0, T, 2T
    L = trajectory_momentum(p, traj)
    assert np.abs(L).max() < 1e-11                      # measured 2.2e-13 N m s
    assert np.abs(traj.cm - traj.cm[0]).max() < 5e-9    # measured 7.3e-11 m
    shape_return = max(np.abs(traj.joint_angles[k[1]] - traj.joint_angles[k[0]]).max(),
                       np.abs(traj.joint_angles[k[2]] - traj.joint_angles[k[1]]).max())
    assert shape_return < 1e-4
    turn = np.diff(traj.heading[k])
    assert np.all(np.abs(turn - per_cycle) < 5e-4)
    assert abs(turn[1] - turn[0]) < 1e-5
    assert np.all(np.abs(turn) > 100 * shape_return)


def test_no_friction_symmetric_gait_has_no_net_rotation():
    """Measured: phi0 = 0 gives < 1e-5 rad per cycle. The loop q(t) = alpha sin(omega t + (i-1) delta) is
    mapped onto itself (same orientation, half a period later) by q -> -q, which mirrors the snake and
    reverses the rotation; so the net rotation is minus itself, i.e. 0."""
    p = SnakeParams(c_t=0.0, c_n=0.0)
    gait = Serpenoid(omega=2 * np.pi)
    traj = simulate(p, GaitController(gait=gait), 2.0, gait_start(p, gait))
    assert np.abs(np.diff(traj.heading[[0, 1000, 2000]])).max() < 1e-5


@pytest.mark.parametrize("c", [0.5, 2.0])
def test_isotropic_friction_cm_velocity_decays_exponentially(c):
    """c_t = c_n = c: N m p'' = -c N p', so p'(t) = p'(0) e^{-c t / m} under any joint torques.

    Measured error: ~1e-10 |p'(0)| (c = 0.5: max 7e-11 |p'(0)|). It does not decay with p': the CM velocity
    is a configuration-dependent function of (qpos, qvel), so RK4's O(h^5) error of the joint motion
    leaks in at an absolute level of ~1e-11 m/s."""
    p = SnakeParams(c_t=c, c_n=c)
    v0 = np.array([0.3, -0.2])
    initial = SnakeState(cm=(0.1, 0.2), heading=0.3, joint_angles=[0.2, -0.1, 0.4], cm_velocity=v0,
                         heading_rate=0.5, joint_rates=[0.1, 0.2, -0.3])
    duration = 0.6
    traj = simulate(p, open_loop, duration, initial)
    rate = c / p.link_mass
    decay = np.exp(-rate * traj.t)
    expect = v0 * decay[:, None]
    err = np.linalg.norm(traj.cm_velocity - expect, axis=1)
    assert np.all(err <= 1e-9 * np.linalg.norm(v0) + 1e-6 * np.linalg.norm(expect, axis=1))
    expect_p = np.array([0.1, 0.2]) + v0 / rate * (1 - decay)[:, None]
    assert np.abs(traj.cm - expect_p).max() < 5e-10             # measured 8.1e-12 m (c = 2)
    speed = np.linalg.norm(traj.cm_velocity, axis=1)
    fit = speed > 1e-3 * speed[0]
    slope = np.polyfit(traj.t[fit], np.log(speed[fit]), 1)[0]
    assert abs(-slope / rate - 1) < 1e-7                        # measured 4.9e-9 (c = 2)


def _forward_speed(traj, t0, t1):
    """Mean velocity over [t0, t1] along the mean heading there (toward the head)."""
    k0, k1 = int(round(t0 / DT)), int(round(t1 / DT))
    d = traj.cm[k1] - traj.cm[k0]
    h = traj.heading[k0:k1].mean()
    return d @ np.array([math.cos(h), math.sin(h)]) / (t1 - t0), d @ np.array([-math.sin(h),
                                                                                math.cos(h)]) / (t1 - t0)


def test_anisotropic_friction_speed_grows_as_alpha_squared():
    """c_n > c_t: the gait moves the snake toward its head; for small alpha the speed ~ alpha^2."""
    p = SnakeParams()
    speeds = []
    alphas = (0.05, 0.1, 0.2)
    for a in alphas:
        gait = Serpenoid(alpha=a, omega=2 * np.pi)
        traj = simulate(p, GaitController(gait=gait), 2.0, gait_start(p, gait, zero_momentum=False))
        forward, lateral = _forward_speed(traj, 1.0, 2.0)   # the second period
        assert forward > 0 and abs(lateral) < 1e-5 * forward    # measured 3.4e-7 (alpha = 0.2)
        speeds.append(forward)
    exponent = np.polyfit(np.log(alphas), np.log(speeds), 1)[0]
    assert abs(exponent - 2.0) < 0.2
    assert 1.9 < exponent < 2.0                           # measured 1.965


@pytest.mark.slow
def test_paper_gait_moves_toward_the_head():
    """The paper's gait and friction (Sec. 8): ~0.0945 m/s along the heading, periodic after one period."""
    p = SnakeParams()
    gait = Serpenoid()
    T = 2 * math.pi / gait.omega
    traj = simulate(p, GaitController(gait=gait), 2 * T, gait_start(p, gait, zero_momentum=False))
    forward, lateral = _forward_speed(traj, T, 2 * T)
    assert forward == pytest.approx(0.09454, rel=1e-4)          # measured 0.094545 m/s
    assert abs(lateral) < 1e-10 * forward                       # measured 1.8e-12


def test_isotropic_friction_gait_gives_no_net_displacement():
    """Isotropic friction: the same gait does not propel the snake; from rest the CM stays put, and with an
    initial velocity it moves exactly p'(0) m / c (1 - e^{-c t / m})."""
    c = 5.0
    p = SnakeParams(c_t=c, c_n=c)
    gait = Serpenoid(omega=2 * np.pi)
    traj = simulate(p, GaitController(gait=gait), 2.0, gait_start(p, gait, zero_momentum=False))
    assert np.abs(traj.cm - traj.cm[0]).max() < 2e-9           # measured 3.6e-11 m
    v0 = np.array([0.1, 0.05])
    moving = gait_start(p, gait, zero_momentum=False, cm_velocity=v0)
    traj = simulate(p, GaitController(gait=gait), 2.0, moving)
    expect = v0 * p.link_mass / c * (1 - math.exp(-c / p.link_mass * 2.0))
    assert np.abs(traj.cm[-1] - traj.cm[0] - expect).max() < 2e-9   # measured 3.6e-11 m
