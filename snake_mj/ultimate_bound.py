"""Theorem II: the ultimate bound (55) of the perturbed heading error dynamics (44), and its measurement.

The bound (eqs. 44-55, after Khalil 2002, Sec. 9)
------------------------------------------------
The heading error theta~_s = (theta~, theta~') obeys (44), theta~_s' = A theta~_s + (0, L), with
A = [[0, 1], [-k_theta_p, -k_theta_d]] and |L| <= Gamma (43). P solves P A + A^T P = -I and
V = theta~_s^T P theta~_s (46). Then

* (45a) lambda_min |x|^2 <= V <= lambda_max |x|^2 with lambda_min, lambda_max the eigenvalues of **P** (the
  paper writes "of matrix A" after (45c); the argument of (54)-(55), as in Khalil's Lemma 9.2, needs the
  eigenvalues of P, and those are what is used here);
* (45b) V'_nom = x^T (P A + A^T P) x = -|x|^2, so c_3 = 1;
* (45c) |dV/dx| = |2 P x| <= 2 lambda_max |x|, so c_4 = 2 lambda_max;
* mu = Gamma c_4 / (kappa c_3) (52) and the ultimate bound (55) is mu sqrt(lambda_max / lambda_min).

For PA + A^T P = -I the solution is explicit: p_2 = 1 / (2 k_p), p_4 = (1 + 2 p_2) / (2 k_d),
p_1 = k_d p_2 + k_p p_4. Eq. (47) as printed is garbled: the nominal part of V' is
-2 p_2 k_p theta~^2 + 2 (p_1 - p_2 k_d - p_4 k_p) theta~ theta~' + 2 (p_2 - p_4 k_d) theta~'^2 (= -|x|^2).

Scipy's ``solve_continuous_lyapunov(a, q)`` solves a X + X a^H = q; with a = A^T and q = -I that is
A^T P + P A = -I.

Measuring the perturbation along a run
--------------------------------------
``measure_perturbation`` uses the *identity form* of (44): along any trajectory, with
theta~ = theta_d - theta_bar (theta_d the recorded guidance output, unwrapped in time) and its true
derivatives, L(t) := theta~'' + k_theta_d theta~' + k_theta_p theta~ makes (44) hold exactly. theta_bar'
is the recorded heading rate; theta_d', theta~'' are central finite differences of the samples
(``numpy.gradient``). So Gamma = max |L| over a window is the smallest constant for which (43) holds
there, whatever heading law ran, and the measured ultimate |theta~_s| can be put beside the bound (55).
Sign: this is (44)'s L. Eq. (41b) is written for theta'' and its L has the opposite sign (with theta~ =
theta_d - theta, theta~'' = theta_d'' - theta''); |L| and hence Gamma are the same.

``paper_heading_terms`` recomputes the terms of the paper's heading law (32), (34), (40) along a run of
``PaperHeadingLaw`` (beta, f_N from the plant at every sample, the two reference filters (37) replayed on
the recorded theta_d and phi0). Where the law was neither clipped nor floored, the PFL identity
theta_bar'' = f_N + beta . vartheta gives, with kappa_e = epsilon / (1 + epsilon), A_S and Phi_f as in
(31), (38) and sigma (34):

    theta_bar'' = kappa_e A_S + (1 - 2 kappa_e) sigma - Phi_f                       (derived here)

whereas (41b) with (42) states theta_bar'' = sigma + kappa_e A_S + Phi_f. The two differ by
-2 kappa_e sigma (eq. 40 also scales sigma by (1 - eps)/(1 + eps), not only the beta terms) and by the
sign of Phi_f ((33) gives theta'' = sigma - Phi, so (39b) should read -Phi_f).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from snake_mj.controllers.gait import joint_law
from snake_mj.controllers.heading import ReferenceFilter, wrap_angle
from snake_mj.controllers.pfl import pfl_terms
from snake_mj.model import build_model
from snake_mj.params import ParameterError, SnakeParams, check_nonnegative, check_positive
from snake_mj.plant import Plant
from snake_mj.state import SnakeState

__all__ = ["BoundResult", "HeadingTerms", "PerturbationMeasurement", "heading_error_matrix",
           "lyapunov_matrix", "measure_perturbation", "paper_heading_terms", "ultimate_bound"]


def heading_error_matrix(k_theta_p: float, k_theta_d: float) -> np.ndarray:
    """A = [[0, 1], [-k_theta_p, -k_theta_d]] of eq. (44)."""
    k_p = check_positive("k_theta_p", k_theta_p)
    k_d = check_positive("k_theta_d", k_theta_d)
    return np.array([[0.0, 1.0], [-k_p, -k_d]])


def lyapunov_matrix(k_theta_p: float, k_theta_d: float) -> np.ndarray:
    """P with P A + A^T P = -I (symmetric positive definite for k_theta_p, k_theta_d > 0)."""
    A = heading_error_matrix(k_theta_p, k_theta_d)
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    return 0.5 * (P + P.T)


@dataclass(frozen=True, eq=False)
class BoundResult:
    """The constants of Theorem II (eqs. 45-55).

    Attributes:
        P: solution of P A + A^T P = -I.
        lambda_min, lambda_max: eigenvalues of P (45a).
        c3: 1 (45b); c4: 2 lambda_max (45c).
        mu: Gamma c4 / (kappa c3) (52).
        bound: mu sqrt(lambda_max / lambda_min) (55) [rad, rad/s].
        gamma, kappa: the inputs.
    """

    P: np.ndarray
    lambda_min: float
    lambda_max: float
    c3: float
    c4: float
    mu: float
    bound: float
    gamma: float = math.nan
    kappa: float = math.nan

    @property
    def omega1_level(self) -> float:
        """epsilon_1 = lambda_max mu^2: the sublevel set {V <= epsilon_1} (Omega_1) is invariant."""
        return self.lambda_max * self.mu**2


def ultimate_bound(k_theta_p: float, k_theta_d: float, gamma: float, kappa: float) -> BoundResult:
    """The ultimate bound (55) for gains k_theta_p, k_theta_d, perturbation bound Gamma, 0 < kappa < 1."""
    gamma = check_nonnegative("gamma", gamma)
    kappa = check_positive("kappa", kappa)
    if kappa >= 1.0:
        raise ParameterError("kappa", kappa, "a number with 0 < kappa < 1 (eq. 52)")
    P = lyapunov_matrix(k_theta_p, k_theta_d)
    lam = np.linalg.eigvalsh(P)
    lam_min, lam_max = float(lam[0]), float(lam[-1])
    c3 = 1.0
    c4 = 2.0 * lam_max
    mu = gamma * c4 / (kappa * c3)
    return BoundResult(P=P, lambda_min=lam_min, lambda_max=lam_max, c3=c3, c4=c4, mu=mu,
                       bound=mu * math.sqrt(lam_max / lam_min), gamma=gamma, kappa=kappa)


@dataclass(frozen=True, eq=False)
class PerturbationMeasurement:
    """The perturbation L of (44) along a run and the measured ultimate heading error.

    Attributes:
        t: (T,) sample times [s].
        theta_tilde, theta_tilde_dot: (T,) theta~ [rad] and its time derivative [rad/s].
        perturbation: (T,) L(t) of (44) [rad/s^2].
        norm: (T,) |theta~_s| = sqrt(theta~^2 + theta~'^2).
        gamma: max |L| over ``window``.
        window: (t_start, t_end) of the Gamma window [s].
        ultimate: max |theta~_s| for t >= tail_start.
        tail_start: start of the ultimate window [s].
    """

    t: np.ndarray
    theta_tilde: np.ndarray
    theta_tilde_dot: np.ndarray
    perturbation: np.ndarray
    norm: np.ndarray
    gamma: float
    window: tuple[float, float]
    ultimate: float
    tail_start: float


def measure_perturbation(traj, k_theta_p: float = 50.0, k_theta_d: float = 20.0,
                         window: tuple[float, float] | None = None, tail_start: float | None = None
                         ) -> PerturbationMeasurement:
    """L(t) = theta~'' + k_theta_d theta~' + k_theta_p theta~ along ``traj`` (identity form of eq. 44).

    Args:
        traj: a ``Trajectory`` of a controller that records theta_d (e.g. ``PathFollowingController``).
        k_theta_p, k_theta_d: the nominal gains of (44) (the paper's eq. 34 values by default).
        window: (t_start, t_end) over which Gamma = max |L| is taken (default: the whole run without its
            first and last sample, where the differences are one-sided).
        tail_start: start of the window of the measured ultimate |theta~_s| (default: the last quarter).
    """
    k_p = check_positive("k_theta_p", k_theta_p)
    k_d = check_positive("k_theta_d", k_theta_d)
    t = np.asarray(traj.t, float)
    if t.size < 5:
        raise ParameterError("traj", f"{t.size} samples", "a trajectory with at least 5 samples")
    theta_d = np.asarray(traj.theta_d, float)
    if not np.all(np.isfinite(theta_d)):
        raise ParameterError("traj.theta_d", "NaN", "a run whose controller records theta_d")
    heading = np.asarray(traj.heading, float)
    theta_d_u = np.unwrap(theta_d)
    # theta~ continuous in time and equal to wrap(theta_d - theta_bar) at t = 0
    e = theta_d_u - heading
    e = e - 2 * math.pi * np.round((e[0] - float(wrap_angle(e[0]))) / (2 * math.pi))
    e_dot = np.gradient(theta_d_u, t) - np.asarray(traj.heading_rate, float)
    e_ddot = np.gradient(e_dot, t)
    L = e_ddot + k_d * e_dot + k_p * e
    norm = np.hypot(e, e_dot)
    if window is None:
        window = (float(t[1]), float(t[-2]))
    w = (t >= window[0]) & (t <= window[1])
    if not w.any():
        raise ParameterError("window", window, f"an interval that meets [{t[0]}, {t[-1]}]")
    if tail_start is None:
        tail_start = float(t[0] + 0.75 * (t[-1] - t[0]))
    tail = t >= tail_start
    if not tail.any():
        raise ParameterError("tail_start", tail_start, f"a time <= {t[-1]}")
    return PerturbationMeasurement(t=t, theta_tilde=e, theta_tilde_dot=e_dot, perturbation=L, norm=norm,
                                   gamma=float(np.max(np.abs(L[w]))), window=(float(window[0]),
                                                                              float(window[1])),
                                   ultimate=float(np.max(norm[tail])), tail_start=float(tail_start))


@dataclass(frozen=True, eq=False)
class HeadingTerms:
    """Terms of the paper's heading law along a run (see the module docstring), all (T,).

    Attributes:
        t: sample times.
        sum_beta: sum beta_i from the plant (not floored).
        f_n: f_N.
        a_s: A_S = sum beta_i (S_i'' + k_d S_i' + k_p S_i - k_p q_i - k_d q_i').
        sigma: sigma of (34) as the law computed it (filtered theta_d', theta_d'').
        phi_f: Phi_f = -sum beta_i (phi0f'' + k_d phi0f') (38).
        theta_ddot: f_N + beta . vartheta, the heading acceleration at the sample (PFL identity, 23b).
        derived: kappa_e A_S + (1 - 2 kappa_e) sigma - Phi_f.
        paper: sigma + kappa_e A_S + Phi_f, i.e. (41b) with (42).
        exact: True where the law used the real sum beta and did not clip phi0 (there theta_ddot ==
            derived up to rounding).
    """

    t: np.ndarray
    sum_beta: np.ndarray
    f_n: np.ndarray
    a_s: np.ndarray
    sigma: np.ndarray
    phi_f: np.ndarray
    theta_ddot: np.ndarray
    derived: np.ndarray
    paper: np.ndarray
    exact: np.ndarray


def paper_heading_terms(traj, params: SnakeParams, controller, control_period: float | None = None
                        ) -> HeadingTerms:
    """Replay the paper's heading law (32), (34), (40) along ``traj`` (a run of ``controller``).

    ``controller`` is the ``PathFollowingController`` with a ``PaperHeadingLaw`` that produced ``traj``
    (its gains, gait, joint gains and filter constants are read from it, its state is not touched).
    """
    law = controller.heading_law
    for name in ("k_theta_p", "k_theta_d", "epsilon", "omega_n", "zeta", "sum_beta_min"):
        if not hasattr(law, name):
            raise ParameterError("controller.heading_law", type(law).__name__, "a PaperHeadingLaw")
    t = np.asarray(traj.t, float)
    dt = float(t[1] - t[0]) if control_period is None else float(control_period)
    gains, gait = controller.joint_gains, controller.gait
    k_p, k_d = gains.k_p, gains.k_d
    kappa_e = law.epsilon / (1.0 + law.epsilon)
    theta_filter = ReferenceFilter(law.omega_n, law.zeta, dt)
    phi_filter = ReferenceFilter(law.omega_n, law.zeta, dt)
    plant = Plant(params, build_model(params))
    T = t.size
    out = {k: np.full(T, np.nan) for k in ("sum_beta", "f_n", "a_s", "sigma", "phi_f", "theta_ddot")}
    exact = np.zeros(T, bool)
    unwrapped = None
    for k in range(T):
        if not np.isfinite(traj.phi0[k]):
            break
        td = float(traj.theta_d[k])
        unwrapped = td if unwrapped is None else unwrapped + float(wrap_angle(td - unwrapped))
        _, td_dot, td_ddot = theta_filter.update(unwrapped)
        phi0 = float(traj.phi0[k])
        _, phi_dot, phi_ddot = phi_filter.update(phi0)
        q, qd = traj.joint_angles[k], traj.joint_rates[k]
        plant.set_state(SnakeState(cm=traj.cm[k], heading=traj.heading[k], joint_angles=q,
                                   cm_velocity=traj.cm_velocity[k], heading_rate=traj.heading_rate[k],
                                   joint_rates=qd))
        pfl = pfl_terms(plant.dynamics())
        S, S_dot, S_ddot = gait(t[k], q.size)
        sum_beta = float(pfl.beta.sum())
        a_s = float(pfl.beta @ (S_ddot + k_d * S_dot + k_p * S - k_p * q - k_d * qd))
        sigma = (law.k_theta_p * traj.heading_error[k] + law.k_theta_d * (td_dot - traj.heading_rate[k])
                 + td_ddot)
        vartheta = joint_law(gains, S + phi0, S_dot + phi_dot, S_ddot + phi_ddot, q, qd)
        out["sum_beta"][k], out["f_n"][k], out["a_s"][k], out["sigma"][k] = sum_beta, pfl.f_n, a_s, sigma
        out["phi_f"][k] = -sum_beta * (phi_ddot + k_d * phi_dot)
        out["theta_ddot"][k] = pfl.f_n + float(pfl.beta @ vartheta)
        demanded = float(traj.phi0_demanded[k])
        exact[k] = abs(sum_beta) >= law.sum_beta_min and math.isfinite(demanded) and demanded == phi0
    derived = kappa_e * out["a_s"] + (1 - 2 * kappa_e) * out["sigma"] - out["phi_f"]
    paper = out["sigma"] + kappa_e * out["a_s"] + out["phi_f"]
    return HeadingTerms(t=t, derived=derived, paper=paper, exact=exact, **out)
