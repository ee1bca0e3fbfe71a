"""Every control law, stated from its equation, on every backend that evaluates it.

Each check recomputes what the paper's equation says from the recorded state, with formulas written here
(and, for the dynamics, the independent Lagrangian model ``snake_mj.reference``), and compares it with
what the backend did. None of them compares two implementations: a bug written into the Python and the
C form alike fails here. Backends: ``tests.backends`` (the Python classes, their C form, the batch).

* (28) the serpenoid reference q_ref_i(t) = alpha sin(omega t + (i - 1) delta) + phi0, by value, and the
  phase direction (joint i + 1 leads joint i by delta);
* (29) + (21) + (22a): the recorded torque is the PFL input (21) for the joint law (29), with M and h of
  the reference model, so that the reference model's joint acceleration is vartheta (22a);
* (30) the joint error q~ = q_ref - q decays as s^2 + k_d s + k_p = 0 says: the closed form, and the
  fitted rate against the slow root;
* the heading laws by value: pd, phi0 = -sat_{phi0_max}(k_p theta~ - k_d theta_bar'), theta~ =
  wrap(theta_d - theta_bar); zero, phi0 = 0; and the documented defaults (k_p = 0.6, |phi0| <= pi/4);
* the steering sign: phi0 > 0 held constant makes theta_bar decrease (and phi0 < 0 increase);
* (37) the reference filter against its closed-form step response (omega_n, zeta), and the paper's law
  (32), (34), (40) by value with f_N and beta of the reference model.

The guidance geometry (57)-(58) is in ``test_guidance_geometry.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from snake_mj.controllers import GaitController, ReferenceFilter, SaturatedHeadingPD, Serpenoid
from snake_mj import ParameterError, native
from snake_mj.reference import ReferenceModel
from snake_mj.scenario import Scenario
from tests.backends import BACKENDS, Case, case_params, in_python, run, simulate_case

# --------------------------------------------------------------------------------- the equations


def serpenoid(sc: Scenario, t: np.ndarray, n_joints: int):
    """S_i(t) = alpha sin(omega t + (i - 1) delta) (eq. 28 without phi0), and its two time derivatives,
    each (T, N-1)."""
    g = sc.gait
    phase = g.omega * np.asarray(t)[:, None] + np.arange(n_joints) * g.delta
    a, w = g.alpha, g.omega
    return a * np.sin(phase), a * w * np.cos(phase), -a * w * w * np.sin(phase)


def wrap(a):
    """a wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def pd_offset(sc: Scenario, r) -> np.ndarray:
    """phi0 = -sat_{phi0_max}(k_p theta~ - k_d theta_bar'), theta~ = wrap(theta_d - theta_bar)."""
    law = sc.heading
    demand = law.k_p * wrap(r.theta_d - r.heading) - law.k_d * r.heading_rate
    return -np.clip(demand, -law.phi0_max, law.phi0_max)


#: the offset phi0 each heading law demands from the recorded signals (a new law: one entry)
HEADING_LAWS = {"pd": pd_offset, "zero": lambda sc, r: np.zeros_like(r.t)}


def joint_law(sc: Scenario, r, k) -> np.ndarray:
    """vartheta (eq. 29) at rows k, with q_ref = S + phi0 (eq. 28) and phi0' = phi0'' = 0 (the offset of
    the pd and zero laws is piecewise constant, as documented)."""
    S, S_dot, S_ddot = serpenoid(sc, r.t[k], r.joint_angles.shape[1])
    q_ref = S + r.phi0[k][:, None]
    return S_ddot + sc.k_d * (S_dot - r.joint_rates[k]) + sc.k_p * (q_ref - r.joint_angles[k])


def pfl_input(model: ReferenceModel, q, qd, vartheta) -> np.ndarray:
    """psi = (m11 - m12 m22^-1 m21) vartheta - m12 m22^-1 h2 + h1 (eq. 21), with the split (17)-(18) of
    the reference model's M q'' + h = B tau, h = C q' - Q_f, a = joints, u = (theta_bar, p)."""
    j = q.size - 3
    M = model.mass_matrix(q)
    h = model.coriolis(q, qd) - model.friction(q, qd)
    m11, m12, m21, m22 = M[:j, :j], M[:j, j:], M[j:, :j], M[j:, j:]
    G = m12 @ np.linalg.inv(m22)
    return (m11 - G @ m21) @ vartheta - G @ h[j:] + h[:j]


# --------------------------------------------------------------------------------- the cases

SHORT = dict(duration=2.0)
MIXED = ("mixed", "python", "batch")
#: the path-following stack with each heading law, on the paper's slope, from a state where the pd law
#: saturates (facing away from the path) and one where it does not
LAW_CASES = [
    Case("slope-pd", Scenario(**SHORT)),
    Case("slope-pd-facing-away", Scenario(initial_heading=math.pi, **SHORT)),
    Case("straight-pd-kd", Scenario(path="straight", pd_k_d=0.5, phi0_max=1.2, initial_error_y=-1.0,
                                    initial_heading=1.0, **SHORT)),
    Case("slope-zero", Scenario(heading_law="zero", duration=5.0)),
    # the same laws called back in Python from the C controller
    Case("slope-pd-mixed", Scenario(heading=in_python(SaturatedHeadingPD()), **SHORT), MIXED),
    Case("slope-zero-gait-mixed", Scenario(heading_law="zero", gait=in_python(Serpenoid()), duration=5.0),
         MIXED),
]


def _step_case(k_p, k_d, period=1e-3, duration=2.0):
    """The joint law's step response: no gait (alpha = 0), and the offset held at phi0 = +0.3 by a pd law
    that stays saturated (the path 10 m to the snake's right), so q_ref = 0.3 from straight at rest."""
    return Case(f"step-{k_p:g}-{k_d:g}-{period:g}",
                Scenario(path="straight", alpha=0.0, k_p=k_p, k_d=k_d, initial_error_x=0.0,
                         initial_error_y=-10.0, pd_k_p=50.0, phi0_max=0.3, timestep=period,
                         control_period=period, duration=duration))


#: eq. (30) without forcing: the paper's gains, and others with distinct real roots. Holding the torque
#: over a control period while the friction (c_n / m = 200 / s) changes within it perturbs the decay in
#: proportion to the period (the middle joint most): the other gains are run at 0.25 and 0.1 ms. Each with the
#: tolerances (closed form, fitted rate), relative, and what was measured.
DECAY = {
    "step-500-200-0.001": (_step_case(500.0, 200.0), 1e-2, 1e-2),     # 1.2e-3, 1.4e-3
    "step-100-25-0.00025": (_step_case(100.0, 25.0, 2.5e-4, 1.5), 2e-2, 5e-2),   # 2.3e-3, 9.2e-3
    "step-2000-100-0.0001": (_step_case(2000.0, 100.0, 1e-4, 0.6), 1e-2, 3e-2),   # 7.8e-4, 6.2e-3
}
DECAY_CASES = [case for case, _, _ in DECAY.values()]
GAIT_CASES = [Case("gait", Scenario(heading_law="zero", duration=2.0))]


# --------------------------------------------------------------------------------- (28)

@pytest.mark.parametrize("case,backend", case_params(LAW_CASES))
def test_serpenoid_reference_by_value(case, backend):
    """q_ref_i(t) = alpha sin(omega t + (i - 1) delta) + phi0 (eq. 28), column i = joint i (q_1 at the
    tail). That the joints get their own column is the torque check below (it uses the formula)."""
    r, sc = run(case, backend), case.scenario
    assert r.status == "completed"
    S, _, _ = serpenoid(sc, r.t, r.q_ref.shape[1])
    # measured: 4.4e-16 rad on every backend
    assert np.abs(r.q_ref - (S + r.phi0[:, None])).max() < 1e-14


def phases(t, x, omega):
    """The phase of each column of x (T, k) as a sin(omega t + phase) + c, by least squares."""
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return np.arctan2(b, a)       # a sin + b cos = |.| sin(omega t + atan2(b, a))


@pytest.mark.parametrize("case,backend", case_params(c for c in LAW_CASES if c.scenario.heading.name == "zero"))
def test_serpenoid_phase_direction(case, backend):
    """With phi0 = 0, joint i + 1 moves delta ahead of joint i (eq. 28: phase (i - 1) delta), in the
    reference and in the joints themselves: the body wave runs from the head (joint N-1) to the tail."""
    r, sc = run(case, backend), case.scenario
    late = r.t >= 3.0
    # measured: 2.2e-16 rad (q_ref) and 2.3e-4 rad (the joints, 4e-4 rad behind their reference at t = 3 s)
    for x, tol in ((r.q_ref, 1e-14), (r.joint_angles, 3e-3)):
        step = np.diff(np.unwrap(phases(r.t[late], x[late], sc.gait.omega)))
        assert np.abs(step - sc.gait.delta).max() < tol


# --------------------------------------------------------------------------------- (29), (21), (22a)

@pytest.mark.parametrize("case,backend", case_params(LAW_CASES))
def test_torque_is_the_pfl_input_of_the_joint_law(case, backend):
    """The recorded torque is psi of eq. (21) for vartheta of eq. (29), with M and h of the independent
    Lagrangian model; hence that model's joint acceleration under it is vartheta (eq. 22a)."""
    r, sc = run(case, backend), case.scenario
    model = ReferenceModel(sc.params())
    rows = np.arange(0, r.t.size, 40)
    vartheta = joint_law(sc, r, rows)
    worst_tau = worst_acc = 0.0
    for k, v in zip(rows, vartheta):
        s = r.state(k)
        psi = pfl_input(model, s.q(), s.qdot(), v)
        worst_tau = max(worst_tau, np.abs(r.torques[k] - psi).max() / max(1.0, np.abs(psi).max()))
        acc = model.acceleration(s.q(), s.qdot(), r.torques[k])[: v.size]
        worst_acc = max(worst_acc, np.abs(acc - v).max() / max(1.0, np.abs(v).max()))
    # measured on every backend: torque 1.2e-14, acceleration 8.8e-13 (relative to max(1, |.|))
    assert worst_tau < 1e-12 and worst_acc < 2e-11


# --------------------------------------------------------------------------------- (30)

def eq30(k_p, k_d, e0, e_dot0, t):
    """q~(t) of q~'' + k_d q~' + k_p q~ = 0 (eq. 30) from q~(0) = e0, q~'(0) = e_dot0 (real roots)."""
    s_fast, s_slow = sorted(np.roots([1.0, k_d, k_p]).real)
    c_fast, c_slow = np.linalg.solve([[1.0, 1.0], [s_fast, s_slow]], np.vstack([e0, e_dot0]))
    return np.outer(np.exp(s_fast * t), c_fast) + np.outer(np.exp(s_slow * t), c_slow)


@pytest.mark.parametrize("case,backend", case_params(DECAY_CASES))
def test_joint_error_decays_as_eq30(case, backend):
    """q~'' + k_d q~' + k_p q~ = 0 (eq. 30) from q~(0) = 0.3, q~'(0) = 0: the error q_ref - q follows the
    closed form with the roots of s^2 + k_d s + k_p, and its fitted decay rate is the slow root."""
    r, sc = run(case, backend), case.scenario
    assert np.all(r.phi0 == 0.3) and np.all(r.q_ref == 0.3)
    err = r.q_ref - r.joint_angles
    n = err.shape[1]
    predicted = eq30(sc.k_p, sc.k_d, np.full(n, 0.3), np.zeros(n), r.t)
    _, closed_tol, rate_tol = DECAY[case.id]
    assert np.abs(err - predicted).max() < closed_tol * 0.3
    # the slow mode alone: from when the fast one is below 1e-6 of it, while above 1e-8 rad
    s_fast, s_slow = sorted(np.roots([1.0, sc.k_d, sc.k_p]).real)
    window = (r.t >= math.log(1e-6) / (s_fast - s_slow)) & (np.abs(err).min(axis=1) > 1e-8)
    assert window.sum() > 200
    rates = [-np.polyfit(r.t[window], np.log(np.abs(e)), 1)[0] for e in err[window].T]
    assert np.abs(np.array(rates) / -s_slow - 1).max() < rate_tol


@pytest.mark.parametrize("case,backend", case_params(GAIT_CASES))
def test_joint_error_under_the_gait_follows_eq30(case, backend):
    """Under the gait (phi0 = 0) from straight at rest, q~(0) = S(0), q~'(0) = S'(0), and q~ follows the
    closed form of eq. (30) up to what holding the torque over the 1 ms control period adds."""
    r, sc = run(case, backend), case.scenario
    err = r.q_ref - r.joint_angles
    S0, S_dot0, _ = serpenoid(sc, np.zeros(1), err.shape[1])
    predicted = eq30(sc.k_p, sc.k_d, S0[0], S_dot0[0], r.t)
    # measured 1.25e-3 of the largest error on every backend
    assert np.abs(err - predicted).max() < 1e-2 * np.abs(err).max()


# --------------------------------------------------------------------------------- heading laws

@pytest.mark.parametrize("case,backend", case_params(LAW_CASES))
def test_heading_law_by_value(case, backend):
    """theta~ = wrap(theta_d - theta_bar) and phi0 as the case's heading law says (HEADING_LAWS)."""
    r, sc = run(case, backend), case.scenario
    e = wrap(r.theta_d - r.heading)
    # measured: exactly 0 on every backend; 1e-15 is two ulps of pi
    assert np.abs(r.heading_error - e).max() < 1e-15
    expected = HEADING_LAWS[sc.heading.name](sc, r)
    assert np.abs(r.phi0 - expected).max() < 1e-15          # measured: exactly 0


@pytest.mark.parametrize("case,backend", case_params(c for c in LAW_CASES if c.scenario.heading.name == "pd"))
def test_pd_offset_is_saturated(case, backend):
    """|phi0| <= phi0_max always; the pd cases are chosen so that the bound is reached (facing away) or
    not (the others), and the saturated value is exactly the bound."""
    r, law = run(case, backend), case.scenario.heading
    assert np.abs(r.phi0).max() <= law.phi0_max
    demand = np.abs(law.k_p * r.heading_error - law.k_d * r.heading_rate)
    saturated = demand >= law.phi0_max
    # saturated at 0 % (slope-pd), 100 % (facing away), 43 % (straight-pd-kd) of the instants
    assert np.all(np.abs(r.phi0[saturated]) == law.phi0_max)
    if case.id == "slope-pd-facing-away":
        assert saturated[:500].all()      # the first half second, heading error ~ 2.6 rad


def test_documented_defaults_of_the_pd_law():
    """README: "phi0 = -sat(0.6 (theta_d - theta_bar)), |phi0| <= pi/4" is the default heading law."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    assert "The default, `--heading-law pd`" in readme
    assert "φ0 = −sat(0.6 (θ_d − θ̄)), |φ0| ≤ π/4" in readme
    law = SaturatedHeadingPD()
    assert (law.k_p, law.k_d, law.phi0_max) == (0.6, 0.0, math.pi / 4)
    sc = Scenario()
    assert type(sc.heading) is SaturatedHeadingPD
    assert (sc.heading.k_p, sc.heading.k_d, sc.heading.phi0_max) == (0.6, 0.0, math.pi / 4)
    ctrl = sc.make_controller()
    assert type(ctrl.heading_law) is SaturatedHeadingPD
    assert (ctrl.heading_law.k_p, ctrl.heading_law.phi0_max) == (0.6, math.pi / 4)


# --------------------------------------------------------------------------------- the steering sign

#: a faster gait than the paper's (period 2.5 s instead of 5 s): two periods in 5 s
STEER = dict(omega=2 * math.pi / 2.5, duration=5.0)


def _gait_case(phi0):
    sc = Scenario(path="straight", heading_law="zero", **STEER)
    return Case(f"gait-phi0-{phi0:+g}", sc, ("native", "python"),
                controller=lambda: GaitController(sc.gait, sc.joint_gains(), phi0=phi0))


def _saturated_case(side):
    """A pd law that stays saturated: the straight x axis 10 m to the snake's right (side = +1: the path
    is below, theta_d ~ -1.5, phi0 = +0.3) or left (side = -1, phi0 = -0.3)."""
    return Case(f"saturated-pd-{'right' if side > 0 else 'left'}",
                Scenario(path="straight", initial_error_x=0.0, initial_error_y=-10.0 * side, pd_k_p=50.0,
                         phi0_max=0.3, **STEER))


STEERING_CASES = [_gait_case(0.3), _gait_case(-0.3), _saturated_case(+1), _saturated_case(-1)]


@pytest.mark.parametrize("case,backend", case_params(STEERING_CASES))
def test_positive_offset_turns_the_heading_clockwise(case, backend):
    """phi0 > 0 held constant makes theta_bar decrease (the project's steering convention, CONVENTIONS.md);
    phi0 < 0 makes it increase. Measured over the second gait period against the first (T = 2.5 s), as the
    mean of theta_bar, which oscillates with the gait."""
    r, sc = run(case, backend), case.scenario
    assert r.status == "completed"
    phi0 = r.phi0[0]
    assert abs(phi0) == 0.3 and np.all(r.phi0 == phi0)          # held constant
    T = int(round(2 * math.pi / sc.gait.omega / sc.control_period))
    turn = r.heading[T:2 * T].mean() - r.heading[:T].mean()
    # measured on every backend: -0.589 rad (phi0 = +0.3), +0.635 rad (phi0 = -0.3)
    assert math.copysign(1.0, turn) == -math.copysign(1.0, phi0) and abs(turn) > 0.05


# --------------------------------------------------------------------------------- (37)

def step_response(omega_n, zeta, t):
    """y, y', y'' of y'' + 2 zeta omega_n y' + omega_n^2 y = omega_n^2 (unit step), y(0) = y'(0) = 0."""
    s = np.roots([1.0, 2 * zeta * omega_n, omega_n**2]).astype(complex)
    if abs(s[0] - s[1]) < 1e-9 * omega_n:          # critically damped: y = 1 - (1 + w t) e^{-w t}
        w = omega_n
        e = np.exp(-w * t)
        return 1 - (1 + w * t) * e, w * w * t * e, w * w * (1 - w * t) * e
    # y = 1 + c1 e^{s1 t} + c2 e^{s2 t}, c1 + c2 = -1, s1 c1 + s2 c2 = 0
    c1 = s[1] / (s[0] - s[1])
    c2 = -1 - c1
    terms = [c * np.exp(si * t) for c, si in ((c1, s[0]), (c2, s[1]))]
    y = 1 + terms[0] + terms[1]
    yd = s[0] * terms[0] + s[1] * terms[1]
    ydd = s[0] ** 2 * terms[0] + s[1] ** 2 * terms[1]
    return y.real, yd.real, ydd.real


# (omega_n, zeta, tolerance on y, y' / omega_n, y'' / omega_n^2; on the overshoot, relative); measured:
# 7.4e-13, 1.0e-13, 4.9e-15, 1.9e-14; overshoot -7.2e-10, -2.6e-7 (the 1 ms samples around the peak)
@pytest.mark.parametrize("omega_n,zeta,tol,overshoot_tol", [(0.08, 0.07, 1e-11, 1e-8), (2.0, 0.3, 2e-12, 5e-6),
                                                           (5.0, 1.0, 1e-13, None), (3.0, 2.5, 5e-13, None)])
def test_reference_filter_step_response(omega_n, zeta, tol, overshoot_tol):
    """Filter (37) from Omega_f(0) = [0, 0] under a unit step follows the closed-form response of
    y'' + 2 zeta omega_n y' + omega_n^2 y = omega_n^2 u (the paper's omega_n = 0.08, zeta = 0.07 first), to
    rounding: the discretization is exact for a held input."""
    dt = 1e-3
    t_end = min(20.0 / (zeta * omega_n), 100.0)     # 100 s for the paper's: past its first peak (39 s)
    n = int(round(t_end / dt))
    f = ReferenceFilter(omega_n, zeta, dt)
    f.reset(0.0)
    out = np.array([f.update(1.0) for _ in range(n)])
    t = np.arange(n) * dt
    y, yd, ydd = step_response(omega_n, zeta, t)
    assert np.abs(out[:, 0] - y).max() < tol
    assert np.abs(out[:, 1] - yd).max() < tol * omega_n
    assert np.abs(out[:, 2] - ydd).max() < tol * omega_n**2
    if zeta < 1:   # the overshoot exp(-pi zeta / sqrt(1 - zeta^2)): the damping's sign and size
        overshoot = out[:, 0].max() - 1
        expected = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
        assert overshoot == pytest.approx(expected, rel=overshoot_tol)
    else:
        assert out[:, 0].max() <= 1.0


# --------------------------------------------------------------------------------- (32), (34), (40)

def filter37(u, omega_n, zeta, dt):
    """Filter (37) driven by the samples u (held over each period) from Omega_f(0) = [u_0, 0]: (y, y', y'')
    at each sample, from the exact solution of x' = A x + b u over a period (matrix exponential)."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-omega_n**2, -2 * zeta * omega_n]])
    b = np.array([0.0, omega_n**2])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = A * dt, b * dt
    e = expm(aug)
    x, out = np.array([u[0], 0.0]), []
    for uk in u:
        out.append((x[0], x[1], (A @ x + b * uk)[1]))
        x = e[:2, :2] @ x + e[:2, 2] * uk
    return np.array(out).T


PAPER_CASE = Case("paper-regularized", Scenario(heading_law="paper", regularize=True, duration=1.0), MIXED)


@pytest.mark.parametrize("case,backend", case_params([PAPER_CASE]))
def test_paper_heading_law_by_value(case, backend):
    """The paper's law (it has no C kernel: in Python, or called back from C), regularized so that it
    runs on: sigma (34), phi0 (32), phi0_new (40) from the recorded state, with f_N and beta of the
    reference model and theta_d', theta_d'' of filter (37); and the torque is (21) for the joint law (29)
    with q_ref = S + phi0_new and the derivatives of phi0_new filtered by (37)."""
    sc = case.scenario
    law = sc.heading
    r = run(case, backend)
    assert r.status == "completed"
    model = ReferenceModel(sc.params())
    dt = sc.control_period
    theta_u = r.theta_d[0] + np.concatenate([[0.0], np.cumsum(wrap(np.diff(r.theta_d)))])
    _, theta_d_dot, theta_d_ddot = filter37(theta_u, law.omega_n, law.zeta, dt)
    _, phi_dot, phi_ddot = filter37(r.phi0, law.omega_n, law.zeta, dt)
    S, S_dot, S_ddot = serpenoid(sc, r.t, r.q_ref.shape[1])
    worst = {"sum_beta": 0.0, "phi0": 0.0, "tau": 0.0, "floored": 0}
    eps = law.epsilon
    for k in range(0, r.t.size, 10):
        s = r.state(k)
        f_n, beta = model.pfl_terms(s.q(), s.qdot())
        sum_beta = beta.sum()
        floored = math.copysign(max(abs(sum_beta), law.sum_beta_min), sum_beta if sum_beta else 1.0)
        sigma = (law.k_theta_p * wrap(r.theta_d[k] - r.heading[k])
                 + law.k_theta_d * (theta_d_dot[k] - r.heading_rate[k]) + theta_d_ddot[k])       # (34)
        a_s = beta @ (S_ddot[k] + sc.k_d * S_dot[k] + sc.k_p * S[k] - sc.k_p * r.joint_angles[k]
                      - sc.k_d * r.joint_rates[k])
        b = sc.k_p * floored
        phi0 = (-f_n - a_s + sigma) / b                                                           # (32)
        phi0_new = phi0 / (1 + eps) - eps / (1 + eps) * (f_n + sigma) / b                         # (40)
        worst["sum_beta"] = max(worst["sum_beta"], abs(r.sum_beta[k] - sum_beta))
        if abs(sum_beta) > 1e-12:      # a rounding-level zero has no sign: (32) flips with it
            worst["phi0"] = max(worst["phi0"], abs(r.phi0_demanded[k] - phi0_new) / max(1.0, abs(phi0_new)))
        assert r.phi0[k] == np.clip(r.phi0_demanded[k], -law.phi0_bound, law.phi0_bound)
        worst["floored"] += abs(sum_beta) < law.sum_beta_min
        q_ref = S[k] + r.phi0[k]
        assert np.abs(r.q_ref[k] - q_ref).max() < 1e-14          # (28) with phi0_new; measured 2.2e-16
        vartheta = (S_ddot[k] + phi_ddot[k] + sc.k_d * (S_dot[k] + phi_dot[k] - r.joint_rates[k])
                    + sc.k_p * (q_ref - r.joint_angles[k]))
        psi = pfl_input(model, s.q(), s.qdot(), vartheta)
        worst["tau"] = max(worst["tau"], np.abs(r.torques[k] - psi).max() / max(1.0, np.abs(psi).max()))
    # measured: sum beta 1.8e-15, phi0_new 5.4e-10 (relative), torque 1.7e-14 (relative); 2 rows floored
    assert worst["sum_beta"] < 1e-13 and worst["phi0"] < 1e-8 and worst["tau"] < 1e-12
    assert worst["floored"] > 0


# --------------------------------------------------------------------------------- the cases' backends

def all_cases():
    from tests.test_guidance_geometry import CASES as GUIDANCE_CASES

    return LAW_CASES + DECAY_CASES + GAIT_CASES + STEERING_CASES + [PAPER_CASE] + GUIDANCE_CASES


@pytest.mark.parametrize("case", all_cases(), ids=lambda c: c.id)
def test_cases_run_wherever_they_can(case):
    """A case leaves out a backend only if that backend cannot run it: no law goes untested on a
    backend that can evaluate it (when a part gains or loses a C kernel, this fails until the case
    says so). "mixed" is what "auto" runs when a part has no kernel; the batch takes any scenario."""
    assert "python" in case.backends and set(case.backends) <= set(BACKENDS)
    if not native.available():
        pytest.skip("needs the native library (snake_mj/_csnake) to know which C forms exist")
    one_step = case.scenario.control_period
    auto = simulate_case(case, "auto", one_step).controller_backend
    assert ("mixed" in case.backends) == (auto == "mixed")
    assert ("native" in case.backends) == (auto == "native")
    assert ("batch" in case.backends) == (case.controller is None)
    if "native" not in case.backends:
        with pytest.raises(ParameterError, match="controller_backend"):
            simulate_case(case, "native", one_step)
