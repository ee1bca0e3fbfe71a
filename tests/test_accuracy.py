"""MuJoCo against the independent Lagrangian model (snake_mj.reference), same held torques.

Issue requirement: at the default integrator (RK4) and timestep (1 ms), open-loop joint torques held over
each 1 ms control period give a CM within 1 mm and a heading within 2 mrad of the reference over 10 s,
for N = 3, 4 and 8 (and two friction settings). Measured, the same with the Python and the C friction:
at most 2.0e-9 m and 4.8e-8 rad over 10 s (N = 4, c_t = 0.5, c_n = 5), 3.1e-11 m and 6.5e-11 rad over 2 s;
the tests hold the simulation to ~50 times that, far inside the requirement.
"""

import numpy as np
import pytest

from snake_mj.controllers.pfl import pfl_terms
from snake_mj import Plant, SnakeParams, SnakeState, build_model, native, simulate
from snake_mj.reference import ReferenceModel, simulate_reference
from tests.conftest import random_state

CM_TOL = 1e-7        # m, over 10 s (measured at most 2.0e-9; the requirement: 1e-3)
HEADING_TOL = 1e-6   # rad, over 10 s (measured at most 4.8e-8; the requirement: 2e-3)


def open_loop(t, state):
    """tau_i = 0.05 sin(6 pi/5 t + (i - 1) 2 pi/9) N m, a gait-like open-loop input."""
    return 0.05 * np.sin(6 * np.pi / 5 * t + np.arange(state.joint_angles.size) * 2 * np.pi / 9)


MODES = ["stage"] + (["native"] if native.available() else [])


def _errors(params, duration, modes=("stage",)):
    """Max CM and heading error of MuJoCo (each friction mode) against the reference."""
    init = SnakeState.straight(params.n_links)
    ref = simulate_reference(params, open_loop, duration, init, control_period=1e-3)
    out = {}
    for mode in modes:
        sim = simulate(params, open_loop, duration, init, 1e-3, friction=mode)
        assert np.array_equal(sim.t, ref.t)
        out[mode] = (np.abs(sim.cm - ref.cm).max(), np.abs(sim.heading - ref.heading).max())
    return out if len(modes) > 1 else out[modes[0]]


def test_short_run_agrees_with_reference():
    for cm, heading in _errors(SnakeParams(n_links=4), 2.0, MODES + ["auto"]).values():
        assert cm < 1e-9 and heading < 2e-9       # measured 3.1e-11 m, 6.5e-11 rad over 2 s


@pytest.mark.slow
@pytest.mark.parametrize("n", [3, 4, 8])
@pytest.mark.parametrize("friction", [dict(c_t=1.0, c_n=20.0), dict(c_t=0.5, c_n=5.0)])
def test_ten_seconds_agree_with_reference(n, friction):
    for cm, heading in _errors(SnakeParams(n_links=n, **friction), 10.0, MODES + ["auto"]).values():
        assert cm < CM_TOL and heading < HEADING_TOL


def test_friction_held_over_a_step_is_measurably_worse():
    """Why friction is evaluated at every RK4 stage: holding it over the step is first order."""
    p = SnakeParams(n_links=4, c_t=0.5, c_n=5.0)
    staged = _errors(p, 2.0, ("stage",))
    held = _errors(p, 2.0, ("held",))
    assert held[0] > 1e5 * staged[0]      # measured: 8.1e-5 m against 2.1e-11 m, a ratio of 3.9e6


@pytest.mark.parametrize("n", [3, 4, 8])
def test_reference_pfl_terms_equal_the_controllers(rng, n):
    """f_N and beta (eq. 22) of the reference model equal those the controller computes from MuJoCo."""
    p = SnakeParams(n_links=n, mu_t=0.1, mu_n=0.2)
    plant, ref = Plant(p, build_model(p)), ReferenceModel(p)
    for _ in range(5):
        s = random_state(rng, n)
        plant.set_state(s)
        terms = pfl_terms(plant.dynamics())
        f_n, beta = ref.pfl_terms(s.q(), s.qdot())
        # measured: f_N 7.2e-15 (relative), beta 1.4e-15, torque 1.1e-13 N m
        assert abs(terms.f_n - f_n) < 1e-13 * max(1.0, abs(f_n))
        assert np.abs(terms.beta - beta).max() < 1e-13
        vartheta = rng.normal(size=n - 1)
        assert np.abs(terms.torque(vartheta) - ref.pfl_torque(s.q(), s.qdot(), vartheta)).max() < 5e-12
