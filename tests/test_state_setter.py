"""``Plant.set_state`` against MuJoCo's own kinematics of every link (issue 21: the plant's state setter).

A state written in the paper's coordinates must be the state MuJoCo then simulates. The oracle is
MuJoCo's forward kinematics of each link body, not ``Plant.state_arrays`` (which could share a sign error
with the setter): after ``mj_forward``, the links' CoM positions (``xipos``) average to the CM (eq. 5),
their x axes give the link angles theta_i (q_i = theta_i - theta_{i+1}, eq. 1; theta_bar their mean,
eq. 2), and ``mj_objectVelocity`` gives each link's angular velocity (its theta_i') and CoM velocity,
whose means are theta_bar' and p'. A sign in the rate of one link shows as one link turning the wrong way.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from snake_mj import Plant, SnakeParams, SnakeState, build_model  # noqa: E402
from snake_mj.model import link_name  # noqa: E402

_MODELS: dict = {}


def _plant(n: int) -> Plant:
    if n not in _MODELS:
        params = SnakeParams(n_links=n)
        _MODELS[n] = (params, build_model(params))
    return Plant(*_MODELS[n])


@st.composite
def states(draw):
    n = draw(st.integers(2, 9))
    floats = st.floats(-2.0, 2.0)
    return SnakeState(cm=(draw(st.floats(-10, 10)), draw(st.floats(-10, 10))),
                      heading=draw(st.floats(-math.pi, math.pi)),
                      joint_angles=draw(st.lists(st.floats(-1.2, 1.2), min_size=n - 1, max_size=n - 1)),
                      cm_velocity=(draw(floats), draw(floats)), heading_rate=draw(floats),
                      joint_rates=draw(st.lists(floats, min_size=n - 1, max_size=n - 1)))


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(states())
def test_the_state_written_is_the_state_mujoco_simulates(state):
    n = state.n_links
    plant = _plant(n)
    plant.set_state(state)
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    theta, omega, pos, vel = [], [], [], []
    res = np.zeros(6)
    for i in range(1, n + 1):
        b = m.body(link_name(i)).id
        x_axis = d.xmat[b].reshape(3, 3)[:, 0]
        theta.append(math.atan2(x_axis[1], x_axis[0]))
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, res, 0)   # [omega; v at the CoM], world
        omega.append(res[2])
        vel.append(res[3:5].copy())
        pos.append(d.xipos[b][:2].copy())
    theta, omega = np.unwrap(np.array(theta)), np.array(omega)
    q = np.asarray(state.joint_angles)
    qd = np.asarray(state.joint_rates)
    # eq. (1): q_i = theta_i - theta_{i+1} and its rate, link by link
    np.testing.assert_allclose(theta[:-1] - theta[1:], q, atol=1e-12)
    np.testing.assert_allclose(omega[:-1] - omega[1:], qd, atol=1e-12)
    # eq. (2): the heading and its rate are the means
    dh = (np.mean(theta) - state.heading + math.pi) % (2 * math.pi) - math.pi
    assert abs(dh) < 1e-12
    assert np.mean(omega) == pytest.approx(state.heading_rate, abs=1e-12)
    # eq. (5): the CM and its velocity are the means of the links' CoMs
    np.testing.assert_allclose(np.mean(pos, axis=0), state.cm, atol=1e-12)
    np.testing.assert_allclose(np.mean(vel, axis=0), state.cm_velocity, atol=1e-12)
    # and the links' CoM velocities are those of the rigid chain: v_{i+1} - v_i = l (e'(theta_i) +
    # e'(theta_{i+1})) with e'(a) = a' (-sin a, cos a) (r_{i+1} = r_i + l (e(theta_i) + e(theta_{i+1})))
    half = plant.params.link_half_length
    for i in range(n - 1):
        de = [omega[k] * np.array([-math.sin(theta[k]), math.cos(theta[k])]) for k in (i, i + 1)]
        np.testing.assert_allclose(vel[i + 1] - vel[i], half * (de[0] + de[1]), atol=1e-12)
