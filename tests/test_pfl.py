"""Partial feedback linearization (eqs. 17-23) from mj_fullM and the bias forces."""

import mujoco
import numpy as np
import pytest

from snake_mj.controllers.pfl import pfl_terms
from snake_mj import Plant, SnakeParams, SnakeState, build_model
from snake_mj.friction import stage_friction
from tests.conftest import random_state


def _qacc(plant, tau):
    plant.data.ctrl[plant.idx.motors] = tau
    with stage_friction(plant.data, plant.friction):
        mujoco.mj_forward(plant.model, plant.data)
    return plant.data.qacc.copy()


@pytest.mark.parametrize("n", [2, 3, 4, 8])
@pytest.mark.parametrize("friction", [dict(), dict(mu_t=0.3, mu_n=0.5), dict(c_t=0.0, c_n=0.0)])
def test_pfl_is_exact(rng, n, friction):
    """q_a'' = vartheta (eq. 22a) and theta_bar'' = f_N + beta . vartheta (eq. 23b); measured 4.8e-11 and
    2.1e-12 rad/s^2 at most."""
    p = SnakeParams(n_links=n, **friction)
    plant = Plant(p, build_model(p))
    for _ in range(5):
        plant.set_state(random_state(rng, n))
        terms = pfl_terms(plant.dynamics())
        vartheta = rng.normal(scale=5.0, size=n - 1)
        qacc = _qacc(plant, terms.torque(vartheta))
        assert np.abs(qacc[plant.idx.joint_dof] - vartheta).max() < 1e-9
        assert abs(plant.heading_weights @ qacc - (terms.f_n + terms.beta @ vartheta)) < 1e-10


def test_sum_beta_vanishes_in_the_straight_shape():
    """By symmetry sum beta = 0 when straight, so eq. (32) is singular there; beta is not all negative."""
    p = SnakeParams()
    plant = Plant(p, build_model(p))
    plant.set_state(SnakeState.straight(4))
    beta = pfl_terms(plant.dynamics()).beta
    assert abs(beta.sum()) < 1e-12
    assert beta[0] > 0 > beta[-1]


def test_state_round_trip(rng):
    for n in (2, 4, 7):
        p = SnakeParams(n_links=n)
        plant = Plant(p, build_model(p))
        s = random_state(rng, n)
        plant.set_state(s)
        back = plant.state()
        # measured 2.2e-16 at most, here and below
        assert np.abs(back.q() - s.q()).max() < 1e-14
        assert np.abs(back.qdot() - s.qdot()).max() < 1e-14
        mujoco.mj_forward(plant.model, plant.data)
        mujoco.mj_subtreeVel(plant.model, plant.data)
        root = plant.idx.bodies[-1]
        assert np.abs(plant.data.subtree_com[root, :2] - s.cm).max() < 1e-14   # eq. (5)
        assert np.abs(plant.data.subtree_linvel[root, :2] - s.cm_velocity).max() < 1e-14
