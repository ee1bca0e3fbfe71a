"""An independent reference model of the planar snake robot, without MuJoCo (paper Sec. 2).

The model is the paper's Lagrangian model in the paper's generalized coordinates

    q = [q_1 ... q_{N-1}, theta_bar, p_x, p_y]      (N + 2 of them; q_a = joints, q_u = [theta_bar, p])

with the kinetic energy (8), K = 1/2 m sum |v_i|^2 + 1/2 J sum theta_i'^2, the link angles (7) and the link
CM positions (3), (6). It is used to cross-check the MuJoCo simulation, so it shares nothing with it but
``SnakeParams`` and ``SnakeState``.

Structure used throughout (all exact, no symbolic algebra needed):

* The link angles are linear in q (eq. 7): theta = T [q_a; theta_bar], T an N x N constant matrix.
* The link CMs are r_i = p + l sum_j A_ij e(theta_j), e(a) = (cos a, sin a), with the constant matrix
  A = K - (1/N) 1 1^T K, K_ij = 2 (j < i), 1 (j = i), 0 (j > i)  (eqs. 3, 6). The columns of A sum to zero
  (the CM is the mean of the link CMs), hence the translational and rotational blocks decouple.
* Link CM Jacobian (2 x (N+2)): Jp_i = [ l sum_j A_ij e_perp(theta_j) T_j , I_2 ], e_perp = (-sin, cos).
* Mass matrix (eq. 9): M = sum_i m Jp_i^T Jp_i + J T^T T = blockdiag(T^T (m W o cos(theta_i - theta_j)
  + J I) T, N m I_2), W = l^2 A^T A, "o" the elementwise product.
* Coriolis/centrifugal vector: C(q, q')q' = sum_i m Jp_i^T (d/dt Jp_i) q', with
  (d/dt Jp_i) q' = -l sum_j A_ij e(theta_j) theta_j'^2; in closed form
  [T^T m (W o sin(theta_i - theta_j)) theta'^2 ; 0_2].
* Joint torques: tau_i acts with +tau_i on link i and -tau_i on link i+1, so its virtual work is
  tau_i (d theta_i - d theta_{i+1}) = tau_i d q_i (eq. 1): the generalized force is B tau, B = [I_{N-1}; 0].
* Ground friction (eqs. 10-16) RESISTS motion (the paper prints the formulas without the minus sign,
  see shared/CONVENTIONS.md): in the link frame f = (-c_t v_t - m g mu_t sgn_s(v_t),
  -c_n v_n - m g mu_n sgn_s(v_n)), sgn_s(v) = tanh(v / v_s); Q_f = sum_i Jp_i^T R(theta_i) f_i.

Equations of motion (9) with the sign convention of this module: M q'' + C q' = B tau + Q_f, i.e. the
paper's tau_f is -Q_f.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg.lapack import dposv as _dposv

from snake_mj.params import ParameterError, SnakeParams
from snake_mj.state import SnakeState, params_match_state

__all__ = ["ReferenceModel", "ReferenceTrajectory", "simulate_reference"]


def _theta_matrix(n: int) -> np.ndarray:
    """T (N x N) with theta = T [q_1 .. q_{N-1}, theta_bar] (eq. 7).

    theta_i = sum_{t=i}^{N-1} q_t - (1/N) sum_z z q_z + theta_bar.
    """
    i = np.arange(n)[:, None]          # link index, 0-based
    t = np.arange(n - 1)[None, :]      # joint index, 0-based (joint t+1 in the paper)
    tq = (t >= i).astype(float) - (t + 1) / n
    return np.hstack([tq, np.ones((n, 1))])


def _position_matrix(n: int) -> np.ndarray:
    """A (N x N) with r_i - p = l sum_j A_ij e(theta_j) (eqs. 3, 5, 6)."""
    k = 2.0 * np.tril(np.ones((n, n)), -1) + np.eye(n)
    return k - k.mean(axis=0, keepdims=True)


class ReferenceModel:
    """The paper's Lagrangian snake model (eqs. 1-16), evaluated numerically and exactly.

    All methods take q = [q_1 .. q_{N-1}, theta_bar, p_x, p_y] and qd = q' (each of shape (N+2,)).
    """

    def __init__(self, params: SnakeParams):
        if not isinstance(params, SnakeParams):
            raise ParameterError("params", params, "a SnakeParams")
        self.params = params
        n = params.n_links
        self.n_links = n
        self.n_joints = n - 1
        self.n_dof = n + 2
        self._m = params.link_mass
        self._l = params.link_half_length
        self._J = params.link_inertia
        self._T = _theta_matrix(n)                       # (N, N): rotational coordinates -> theta
        self._Tfull = np.hstack([self._T, np.zeros((n, 2))])   # (N, N+2)
        self._lA = self._l * _position_matrix(n)         # (N, N)
        self._W = self._lA.T @ self._lA                  # (N, N) = l^2 A^T A
        self._mW = self._m * self._W
        self._JI = self._J * np.eye(n)
        self._Nm = n * self._m
        self._coulomb_t = self._m * params.gravity * params.mu_t
        self._coulomb_n = self._m * params.gravity * params.mu_n
        self._vs = params.coulomb_smoothing
        self._has_coulomb = params.has_coulomb

    # ------------------------------------------------------------------ input checking
    def _check(self, name: str, x) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != (self.n_dof,):
            raise ParameterError(name, x, f"an array of shape ({self.n_dof},), got {a.shape}")
        return a

    # ------------------------------------------------------------------ kinematics
    def link_angles(self, q) -> np.ndarray:
        """theta_1 .. theta_N (eq. 7), shape (N,)."""
        q = self._check("q", q)
        return self._T @ q[: self.n_links]

    def link_cm(self, q) -> np.ndarray:
        """Link CM positions r_i (eqs. 3, 6), shape (N, 2)."""
        q = self._check("q", q)
        th = self._T @ q[: self.n_links]
        e = np.stack([np.cos(th), np.sin(th)], axis=-1)
        return self._lA @ e + q[self.n_links:]

    def link_cm_jacobians(self, q) -> np.ndarray:
        """Jp_i = d r_i / d q, shape (N, 2, N+2) (from eqs. 3, 6, 7); link velocities v_i = Jp_i q'."""
        q = self._check("q", q)
        n = self.n_links
        th = self._T @ q[:n]
        jac = np.zeros((n, 2, self.n_dof))
        jac[:, 0, :n] = self._lA @ (-np.sin(th)[:, None] * self._T)
        jac[:, 1, :n] = self._lA @ (np.cos(th)[:, None] * self._T)
        jac[:, 0, n] = 1.0
        jac[:, 1, n + 1] = 1.0
        return jac

    def link_velocities(self, q, qd) -> np.ndarray:
        """World velocities of the link CMs, v_i = Jp_i q' (eq. 4), shape (N, 2)."""
        q = self._check("q", q)
        qd = self._check("qd", qd)
        n = self.n_links
        th = self._T @ q[:n]
        thd = self._T @ qd[:n]
        return self._lA @ np.stack([-np.sin(th) * thd, np.cos(th) * thd], axis=-1) + qd[n:]

    # ------------------------------------------------------------------ dynamics terms
    def _rot_mass(self, th: np.ndarray) -> np.ndarray:
        dth = th[:, None] - th[None, :]
        return self._T.T @ (self._mW * np.cos(dth) + self._JI) @ self._T

    def mass_matrix(self, q) -> np.ndarray:
        """M(q) of eq. (9), (N+2, N+2): sum_i m Jp_i^T Jp_i + J T^T T (from the kinetic energy (8)).

        It is block diagonal: the [q_a, theta_bar] block and N m I_2 for p (the CM decouples).
        """
        q = self._check("q", q)
        n = self.n_links
        th = self._T @ q[:n]
        mm = np.zeros((self.n_dof, self.n_dof))
        mm[:n, :n] = self._rot_mass(th)
        mm[n, n] = mm[n + 1, n + 1] = self._Nm
        return mm

    def _coriolis_rot(self, th: np.ndarray, thd: np.ndarray) -> np.ndarray:
        dth = th[:, None] - th[None, :]
        return self._T.T @ ((self._mW * np.sin(dth)) @ (thd * thd))

    def coriolis(self, q, qd) -> np.ndarray:
        """The velocity-product vector C(q, q') q' of eq. (9), (N+2,).

        C q' = sum_i m Jp_i^T (d/dt Jp_i) q'; its p components are zero.
        """
        q = self._check("q", q)
        qd = self._check("qd", qd)
        n = self.n_links
        out = np.zeros(self.n_dof)
        out[:n] = self._coriolis_rot(self._T @ q[:n], self._T @ qd[:n])
        return out

    def _link_forces(self, c: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
        """World friction forces (N, 2) from cos/sin of the link angles and world link velocities."""
        vt = c * v[:, 0] + s * v[:, 1]
        vn = -s * v[:, 0] + c * v[:, 1]
        p = self.params
        ft = -p.c_t * vt
        fn = -p.c_n * vn
        if self._has_coulomb:
            ft = ft - self._coulomb_t * np.tanh(vt / self._vs)
            fn = fn - self._coulomb_n * np.tanh(vn / self._vs)
        return np.stack([c * ft - s * fn, s * ft + c * fn], axis=-1)

    def link_friction_forces(self, q, qd) -> np.ndarray:
        """World ground friction force on each link CM, (N, 2) (eqs. 10-15; opposes the motion)."""
        q = self._check("q", q)
        qd = self._check("qd", qd)
        th = self._T @ q[: self.n_links]
        return self._link_forces(np.cos(th), np.sin(th), self.link_velocities(q, qd))

    def _gen_friction(self, c, s, forces) -> np.ndarray:
        out = np.empty(self.n_dof)
        n = self.n_links
        ax = self._lA.T @ forces[:, 0]
        ay = self._lA.T @ forces[:, 1]
        out[:n] = self._T.T @ (-s * ax + c * ay)
        out[n:] = forces.sum(axis=0)
        return out

    def friction(self, q, qd) -> np.ndarray:
        """Generalized friction Q_f = sum_i Jp_i^T F_i, (N+2,) (eq. 16 with the resisting sign).

        This is the force on the right-hand side, M q'' + C q' = B tau + Q_f; Q_f . q' <= 0.
        """
        q = self._check("q", q)
        qd = self._check("qd", qd)
        th = self._T @ q[: self.n_links]
        c, s = np.cos(th), np.sin(th)
        return self._gen_friction(c, s, self._link_forces(c, s, self.link_velocities(q, qd)))

    def actuation_matrix(self) -> np.ndarray:
        """B = [I_{N-1}; 0_{3 x (N-1)}] (eq. 9): tau_i does work tau_i dq_i."""
        return np.vstack([np.eye(self.n_joints), np.zeros((3, self.n_joints))])

    def _tau(self, tau) -> np.ndarray:
        t = np.asarray(tau, dtype=float)
        if t.shape != (self.n_joints,):
            raise ParameterError("tau", tau, f"an array of shape ({self.n_joints},), got {t.shape}")
        return t

    def _accel(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q'' without input checks (the ODE right-hand side); same terms as the public methods."""
        n = self.n_links
        tm = self._T
        lat = self._lA.T
        th = tm @ q[:n]
        thd = tm @ qd[:n]
        c, s = np.cos(th), np.sin(th)
        # cos/sin of theta_i - theta_j from the outer products (no N x N trigonometry)
        cd = np.multiply.outer(c, c) + np.multiply.outer(s, s)
        sd = np.multiply.outer(s, c) - np.multiply.outer(c, s)
        m_rot = tm.T @ (self._mW * cd + self._JI) @ tm
        # world link velocities (eq. 4) and their link-frame components (eq. 14)
        vx = self._lA @ (-s * thd) + qd[n]
        vy = self._lA @ (c * thd) + qd[n + 1]
        vt = c * vx + s * vy
        vn = c * vy - s * vx
        ft = -self.params.c_t * vt
        fn = -self.params.c_n * vn
        if self._has_coulomb:
            ft -= self._coulomb_t * np.tanh(vt / self._vs)
            fn -= self._coulomb_n * np.tanh(vn / self._vs)
        fx = c * ft - s * fn
        fy = s * ft + c * fn
        # B tau + Q_f - C q' on the rotational block
        rhs = tm.T @ (c * (lat @ fy) - s * (lat @ fx) - (self._mW * sd) @ (thd * thd))
        rhs[: n - 1] += tau
        out = np.empty(self.n_dof)
        _, x, info = _dposv(m_rot, rhs)
        if info != 0:  # pragma: no cover - M is positive definite
            x = np.linalg.solve(m_rot, rhs)
        out[:n] = x
        out[n] = fx.sum() / self._Nm
        out[n + 1] = fy.sum() / self._Nm
        return out

    def acceleration(self, q, qd, tau) -> np.ndarray:
        """q'' from M q'' + C q' = B tau + Q_f (eq. 9), (N+2,)."""
        return self._accel(self._check("q", q), self._check("qd", qd), self._tau(tau))

    def kinetic_energy(self, q, qd) -> float:
        """K of eq. (8): 1/2 m sum |v_i|^2 + 1/2 J sum theta_i'^2."""
        v = self.link_velocities(q, qd)
        thd = self._T @ np.asarray(qd, float)[: self.n_links]
        return float(0.5 * self._m * np.sum(v * v) + 0.5 * self._J * np.sum(thd * thd))

    def angular_momentum_about_cm(self, q, qd) -> float:
        """sum_i m (r_i - p) x v_i + J theta_i' (z component), about the snake's CM p."""
        q = self._check("q", q)
        r = self.link_cm(q) - q[self.n_links:]
        v = self.link_velocities(q, qd)
        thd = self._T @ np.asarray(qd, float)[: self.n_links]
        return float(self._m * np.sum(r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]) + self._J * thd.sum())

    # ------------------------------------------------------------------ partial feedback linearization
    def _split(self, q, qd):
        q = self._check("q", q)
        qd = self._check("qd", qd)
        na = self.n_joints
        mm = self.mass_matrix(q)
        h = self.coriolis(q, qd) - self.friction(q, qd)    # h includes Coriolis and friction (17-18)
        m11, m12 = mm[:na, :na], mm[:na, na:]
        m21, m22 = mm[na:, :na], mm[na:, na:]
        return m11, m12, m21, m22, h[:na], h[na:]

    def pfl_terms(self, q, qd) -> tuple[float, np.ndarray]:
        """(f_N, beta) of eqs. (22b)/(23b): theta_bar'' = f_N + beta . vartheta when q_a'' = vartheta.

        D = -m22^{-1} h2, C = -m22^{-1} m21 with h = C(q,q')q' - Q_f; f_N = D[0], beta = C[0, :].
        """
        _, _, m21, m22, _, h2 = self._split(q, qd)
        d = -np.linalg.solve(m22, h2)
        cmat = -np.linalg.solve(m22, m21)
        return float(d[0]), cmat[0].copy()

    def pfl_torque(self, q, qd, vartheta) -> np.ndarray:
        """Joint torques psi of eq. (21) that give q_a'' = vartheta (eq. 22a), (N-1,).

        psi = (m11 - m12 m22^{-1} m21) vartheta - m12 m22^{-1} h2 + h1.
        """
        vt = np.asarray(vartheta, dtype=float)
        if vt.shape != (self.n_joints,):
            raise ParameterError("vartheta", vartheta, f"an array of shape ({self.n_joints},)")
        m11, m12, m21, m22, h1, h2 = self._split(q, qd)
        return (m11 - m12 @ np.linalg.solve(m22, m21)) @ vt - m12 @ np.linalg.solve(m22, h2) + h1


@dataclass(frozen=True, eq=False)
class ReferenceTrajectory:
    """Samples of a reference simulation at the control instants t_k = k * control_period.

    Attributes:
        t: (T,) sample times, T = number of control periods + 1 (t[0] = 0, t[-1] = duration).
        cm: (T, 2) CM position p.
        heading: (T,) theta_bar.
        joint_angles: (T, N-1) q_1 .. q_{N-1}.
        link_angles: (T, N) theta_1 .. theta_N (eq. 7).
        qd: (T, N+2) generalized velocities [q_a', theta_bar', p_x', p_y'].
        torques: (T, N-1); row k is the torque applied (held) over [t_k, t_{k+1}); the last row is NaN
            because no torque is applied after the end.
        control_period: the zero-order-hold period [s].
    """

    t: np.ndarray
    cm: np.ndarray
    heading: np.ndarray
    joint_angles: np.ndarray
    link_angles: np.ndarray
    qd: np.ndarray
    torques: np.ndarray
    control_period: float

    def q(self) -> np.ndarray:
        """(T, N+2) generalized coordinates [q_a, theta_bar, p_x, p_y]."""
        return np.hstack([self.joint_angles, self.heading[:, None], self.cm])

    def state(self, k: int) -> SnakeState:
        """The k-th sample as a SnakeState."""
        n = self.joint_angles.shape[1]
        return SnakeState(cm=self.cm[k], heading=self.heading[k], joint_angles=self.joint_angles[k],
                          cm_velocity=self.qd[k, n + 1:], heading_rate=self.qd[k, n],
                          joint_rates=self.qd[k, :n])


def simulate_reference(params: SnakeParams, controller: Callable[[float, SnakeState], np.ndarray],
                       duration: float, initial: SnakeState, control_period: float = 1e-3,
                       rtol: float = 1e-10, atol: float = 1e-12) -> ReferenceTrajectory:
    """Integrate the reference model (9) under a zero-order-hold controller.

    ``controller(t_k, state_k)`` is called at t_k = k * control_period with the state at t_k and must
    return the N-1 joint torques, which are held constant over [t_k, t_{k+1}). Each period is integrated
    separately with scipy's solve_ivp, method DOP853, at the given tolerances (restarting at each period
    boundary keeps the torque discontinuity exact). The step size reached in one period is offered as the
    first step of the next (with viscous friction and a 1 ms period DOP853 then takes one step per period).

    Raises ParameterError for duration <= 0, control_period <= 0, a duration that is not an integer
    multiple of control_period (1e-9 relative), an initial state with the wrong N, or a controller output
    of the wrong shape or not finite.
    """
    if not isinstance(params, SnakeParams):
        raise ParameterError("params", params, "a SnakeParams")
    if not isinstance(initial, SnakeState):
        raise ParameterError("initial", initial, "a SnakeState")
    duration = _positive("duration", duration)
    control_period = _positive("control_period", control_period)
    rtol = _positive("rtol", rtol)
    atol = _positive("atol", atol)
    n_periods = round(duration / control_period)
    if n_periods < 1 or abs(n_periods * control_period - duration) > 1e-9 * duration:
        raise ParameterError("duration", duration,
                             f"a positive integer multiple of control_period = {control_period}")
    params_match_state(params, initial)

    model = ReferenceModel(params)
    n, nd = model.n_links, model.n_dof
    nj = n - 1
    t = np.arange(n_periods + 1) * control_period
    t[-1] = duration
    ys = np.empty((n_periods + 1, 2 * nd))
    taus = np.full((n_periods + 1, nj), np.nan)
    y = np.concatenate([initial.q(), initial.qdot()])
    ys[0] = y
    state = initial
    first_step = None
    accel = model._accel

    for k in range(n_periods):
        tau = np.asarray(controller(float(t[k]), state), dtype=float).reshape(-1)
        if tau.shape != (nj,) or not np.all(np.isfinite(tau)):
            raise ParameterError("controller output", tau, f"{nj} finite joint torques at t = {t[k]}")
        taus[k] = tau

        def rhs(_t, yy, tau=tau):
            return np.concatenate([yy[nd:], accel(yy[:nd], yy[nd:], tau)])

        sol = solve_ivp(rhs, (t[k], t[k + 1]), y, method="DOP853", rtol=rtol, atol=atol,
                        first_step=first_step)
        if not sol.success:
            raise RuntimeError(f"reference integration failed at t = {t[k]}: {sol.message}")
        y = sol.y[:, -1]
        ys[k + 1] = y
        steps = np.diff(sol.t)
        if steps.size and k + 2 <= n_periods:
            # Start the next period with the largest step taken here (doubled when this period needed
            # at most two steps, so that it can grow), at most the whole next period. This only saves
            # solve_ivp's initial step selection; the error control is unchanged.
            grow = 2.0 if steps.size <= 2 else 1.0
            first_step = min(grow * float(steps.max()), abs(float(t[k + 2]) - float(t[k + 1])))
        state = SnakeState(cm=y[n:nd], heading=y[n - 1], joint_angles=y[:nj],
                           cm_velocity=y[nd + n:], heading_rate=y[nd + n - 1], joint_rates=y[nd:nd + nj])

    arrays = dict(t=t, cm=ys[:, n:nd].copy(), heading=ys[:, nj].copy(), joint_angles=ys[:, :nj].copy(),
                  link_angles=ys[:, :n] @ model._T.T, qd=ys[:, nd:].copy(), torques=taus)
    for a in arrays.values():
        a.setflags(write=False)
    return ReferenceTrajectory(control_period=control_period, **arrays)


def _positive(name: str, value) -> float:
    if isinstance(value, bool):
        raise ParameterError(name, value, "a finite number > 0")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "a finite number > 0") from None
    if not math.isfinite(x) or x <= 0.0:
        raise ParameterError(name, value, "a finite number > 0")
    return x
