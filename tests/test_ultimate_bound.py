"""Theorem II and eqs. (44)-(55): the Lyapunov matrix, the constants, the bound, and measured perturbations.

Measured with the paper's gains k_theta_p = 50, k_theta_d = 20: P = [[1.475, 0.01], [0.01, 0.0255]],
lambda_min = 0.02543, lambda_max = 1.47507, c_3 = 1, c_4 = 2.95014, so the bound (55) is
22.49 Gamma / kappa (44.99 Gamma for kappa = 0.5). The steady response of (44) to a constant L = Gamma
is |theta~| = Gamma / k_theta_p = 0.02 Gamma: the bound is about 2000 times larger.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from snake_mj.controllers import PaperHeadingLaw, PathFollowingController, SaturatedHeadingPD
from snake_mj import SnakeParams, SnakeState, simulate
from snake_mj.params import ParameterError
from snake_mj.paths import Slope
from snake_mj.ultimate_bound import (heading_error_matrix, lyapunov_matrix, measure_perturbation,
                                     paper_heading_terms, ultimate_bound)

GAINS = [(50.0, 20.0), (1.0, 0.5), (4.0, 0.2), (200.0, 3.0)]


@pytest.mark.parametrize("k_p,k_d", GAINS)
def test_lyapunov_matrix(k_p, k_d):
    """P = P^T > 0, P A + A^T P = -I to 1e-12, and the closed form p2 = 1/(2kp), p4 = (1+2p2)/(2kd)."""
    A, P = heading_error_matrix(k_p, k_d), lyapunov_matrix(k_p, k_d)
    assert np.array_equal(P, P.T)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.abs(P @ A + A.T @ P + np.eye(2)).max() < 1e-12 * max(1.0, np.abs(P).max())
    p2 = 1 / (2 * k_p)
    p4 = (1 + 2 * p2) / (2 * k_d)
    assert np.allclose(P, [[k_d * p2 + k_p * p4, p2], [p2, p4]], rtol=1e-12, atol=0)


def test_paper_numbers():
    b = ultimate_bound(50.0, 20.0, gamma=1.0, kappa=0.5)
    assert np.allclose(b.P, [[1.475, 0.01], [0.01, 0.0255]], rtol=1e-12, atol=0)
    assert math.isclose(b.lambda_min, 0.025431, rel_tol=1e-4)
    assert math.isclose(b.lambda_max, 1.475069, rel_tol=1e-6)
    assert b.c3 == 1.0 and math.isclose(b.c4, 2 * b.lambda_max)
    assert math.isclose(b.mu, b.c4 / 0.5)
    assert math.isclose(b.bound, b.mu * math.sqrt(b.lambda_max / b.lambda_min))
    assert b.bound == pytest.approx(44.936231769902825, rel=1e-12)   # from the paper's gains alone


@pytest.mark.parametrize("k_p,k_d", GAINS)
def test_constants_satisfy_45(rng, k_p, k_d):
    """(45a) lambda_min |x|^2 <= V <= lambda_max |x|^2, (45b) V'_nom = -|x|^2, (45c) |dV/dx| <= c4 |x|."""
    b = ultimate_bound(k_p, k_d, 1.0, 0.5)
    A, P = heading_error_matrix(k_p, k_d), b.P
    for x in rng.normal(size=(200, 2)) * rng.uniform(0.01, 10, size=(200, 1)):
        n2 = x @ x
        V = x @ P @ x
        assert b.lambda_min * n2 * (1 - 1e-12) <= V <= b.lambda_max * n2 * (1 + 1e-12)
        assert math.isclose(2 * x @ P @ (A @ x), -b.c3 * n2, rel_tol=1e-9)
        assert np.linalg.norm(2 * P @ x) <= b.c4 * math.sqrt(n2) * (1 + 1e-12)
    # the printed eq. (47) is garbled; the nominal part is -2 p2 kp th^2 + 2(p1 - p2 kd - p4 kp) th thd
    # + 2 (p2 - p4 kd) thd^2, and with P A + A^T P = -I its coefficients are -1, 0, -1
    p1, p2, p4 = P[0, 0], P[0, 1], P[1, 1]
    assert np.allclose([-2 * p2 * k_p, 2 * (p1 - p2 * k_d - p4 * k_p), 2 * (p2 - p4 * k_d)], [-1, 0, -1],
                       rtol=0, atol=1e-12)                                       # measured 2.8e-14


def test_bound_is_monotone_and_validated():
    gammas = [0.0, 0.1, 1.0, 3.0]
    bounds = [ultimate_bound(50, 20, g, 0.5).bound for g in gammas]
    assert bounds[0] == 0.0 and np.all(np.diff(bounds) > 0)
    assert math.isclose(bounds[3], 30 * bounds[1])           # linear in Gamma
    kappas = [0.9, 0.5, 0.2, 0.05]
    by_kappa = [ultimate_bound(50, 20, 1.0, k).bound for k in kappas]
    assert np.all(np.diff(by_kappa) > 0)                     # increasing in 1/kappa
    assert math.isclose(by_kappa[1] * 0.5, by_kappa[3] * 0.05)
    for bad in (0.0, 1.0, -0.1, math.nan):
        with pytest.raises(ParameterError):
            ultimate_bound(50, 20, 1.0, bad)
    with pytest.raises(ParameterError):
        ultimate_bound(50, 20, -1.0, 0.5)
    with pytest.raises(ParameterError):
        ultimate_bound(-50, 20, 1.0, 0.5)


def _perturbations(gamma, rng):
    levels = rng.uniform(-gamma, gamma, size=200)
    return {
        "constant": lambda t: gamma,
        "resonant": lambda t: gamma * math.sin(math.sqrt(50.0) * t),
        "bang-bang": lambda t: gamma * math.copysign(1.0, math.sin(3.0 * t)),
        "random piecewise": lambda t: levels[min(int(t / 0.1), levels.size - 1)],
    }


@pytest.mark.parametrize("kind", ["constant", "resonant", "bang-bang", "random piecewise"])
def test_synthetic_perturbed_system_ends_inside_the_bound(rng, kind):
    """x' = A x + (0, L(t)), |L| <= Gamma, from |x0| = 3 x bound: (52) holds where |x| >= mu, Omega_1 is
    invariant once entered, and |x| ends (and stays) inside the bound (55)."""
    k_p, k_d, gamma, kappa = 50.0, 20.0, 0.7, 0.5
    b = ultimate_bound(k_p, k_d, gamma, kappa)
    A, P = heading_error_matrix(k_p, k_d), b.P
    L = _perturbations(gamma, rng)[kind]
    x0 = 3 * b.bound * np.array([math.cos(1.0), math.sin(1.0)])
    # inputs that are constant on the 1 ms grid are integrated exactly (matrix exponential); the others
    # go through DOP853
    t = np.linspace(0.0, 10.0, 10001)
    if kind in ("constant", "random piecewise"):
        x = np.empty((t.size, 2))
        x[0] = x0
        dt = t[1] - t[0]
        big = np.zeros((3, 3))
        big[:2, :2], big[1, 2] = A * dt, dt
        E = expm(big)
        for k in range(t.size - 1):
            x[k + 1] = E[:2, :2] @ x[k] + E[:2, 2] * L(t[k] + 0.5 * dt)
    else:
        sol = solve_ivp(lambda s, y: A @ y + np.array([0.0, L(s)]), (0.0, 10.0), x0, method="DOP853",
                        t_eval=t, rtol=1e-10, atol=1e-12, max_step=1e-3)
        x = sol.y.T
    norm = np.linalg.norm(x, axis=1)
    V = np.einsum("ij,jk,ik->i", x, P, x)
    Ls = np.array([L(s) for s in t])
    V_dot = -norm**2 + 2 * (P[0, 1] * x[:, 0] + P[1, 1] * x[:, 1]) * Ls
    outside = norm >= b.mu
    assert np.all(V_dot[outside] <= -(1 - kappa) * b.c3 * norm[outside] ** 2 + 1e-9)   # (52)
    inside = np.nonzero(V <= b.omega1_level)[0]
    assert inside.size and np.all(V[inside[0]:] <= b.omega1_level * (1 + 1e-9))       # Omega_1 invariant
    assert norm[0] > b.bound and np.all(norm[t >= 5.0] <= b.bound)                    # (55)
    assert norm[t >= 5.0].max() <= 0.01 * b.bound                                     # far inside


PAPER_START = SnakeState.straight(4, cm=(-3.0, -2.0))   # (p~_x, p~_y)(0) = (3, 2) m from p_d(0) = 0


def _run(law, duration):
    controller = PathFollowingController(Slope(), heading_law=law)
    traj = simulate(SnakeParams(), controller, duration, PAPER_START)
    assert traj.completed, traj.message
    return controller, traj


def test_measured_perturbation_is_the_residual_of_44():
    """L from the trajectory makes (44) an identity: integrating (44) driven by the measured L from the
    measured theta~_s(t_a) reproduces theta~_s on [t_a, t_b] (to finite-difference accuracy)."""
    _, traj = _run(SaturatedHeadingPD(), 2.0)
    m = measure_perturbation(traj, window=(0.5, 2.0), tail_start=1.5)
    assert np.all(np.isfinite(m.perturbation[1:-1]))
    k_a, k_b = 500, 1500
    A = heading_error_matrix(50.0, 20.0)
    t = m.t[k_a:k_b + 1]
    sol = solve_ivp(lambda s, y: A @ y + np.array([0.0, np.interp(s, m.t, m.perturbation)]),
                    (t[0], t[-1]), [m.theta_tilde[k_a], m.theta_tilde_dot[k_a]], t_eval=t, rtol=1e-9,
                    atol=1e-12, max_step=1e-3)
    err = np.hypot(sol.y[0] - m.theta_tilde[k_a:k_b + 1], sol.y[1] - m.theta_tilde_dot[k_a:k_b + 1])
    assert err.max() < 1e-4 * np.abs(m.theta_tilde_dot[k_a:k_b + 1]).max()
    assert np.isclose(m.theta_tilde[0], traj.heading_error[0])
    b = ultimate_bound(50.0, 20.0, m.gamma, 0.5)
    assert m.ultimate <= b.bound


def test_paper_law_closed_loop_differs_from_41b():
    """Where the paper's law is not clipped or floored, theta'' = kappa_e A_S + (1 - 2 kappa_e) sigma - Phi_f
    to rounding (PFL identity), and (41b)/(42)'s theta'' = sigma + kappa_e A_S + Phi_f is off."""
    law = PaperHeadingLaw(regularize=True)
    controller, traj = _run(law, 2.0)
    h = paper_heading_terms(traj, SnakeParams(), controller)
    ex = h.exact
    assert ex.sum() > 100
    scale = np.abs(h.theta_ddot[ex]).max()
    assert np.abs(h.theta_ddot - h.derived)[ex].max() < 1e-9 * max(1.0, scale)
    assert np.abs(h.theta_ddot - h.paper)[ex].max() > 0.1 * scale
    # the PFL heading acceleration agrees with the recorded heading rate (zero-order hold, 1 ms)
    fd = np.gradient(traj.heading_rate, traj.t)
    assert np.median(np.abs(fd - h.theta_ddot)[1:-1]) < 1e-2 * np.abs(h.theta_ddot).max()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-regularized", "pd"])
def test_bound_against_a_run(name):
    """20 s from the paper's start. Measured (k_theta = 50, 20; Gamma over [10, 20] s; ultimate over
    [15, 20] s): regularized paper law Gamma = 6.1 rad/s^2, bound(kappa = 0.5) = 273, ultimate
    |theta~_s| = 0.091; PD law Gamma = 7.5, bound = 335, ultimate = 0.115. Theorem II holds, but with a
    bound ~3000 times the measured error: L is dominated by the gait's own heading oscillation. (The
    regularized paper law clips phi0 at +-pi/2 about 65 % of the time; the heading error is small but the
    snake barely moves, 1.2 mm/s, against 93 mm/s with the PD law.)"""
    law = PaperHeadingLaw(regularize=True) if name == "paper-regularized" else SaturatedHeadingPD()
    _, traj = _run(law, 20.0)
    m = measure_perturbation(traj, window=(10.0, 20.0), tail_start=15.0)
    b = ultimate_bound(50.0, 20.0, m.gamma, 0.5)
    # measured (with and without the native library alike, to 1e-10): Gamma 6.0745 / 7.4511 rad/s^2,
    # ultimate 0.09144 / 0.11531, bound / ultimate 2985 / 2904
    assert m.gamma == pytest.approx({"paper-regularized": 6.0745, "pd": 7.4511}[name], rel=1e-3)
    assert m.ultimate < b.bound                           # Theorem II holds ...
    assert 1000 < b.bound / m.ultimate < 10000            # ... three orders of magnitude loose
