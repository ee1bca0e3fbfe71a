"""The heading law of Liljebäck, Haugstuen and Pettersen's cascaded path-following controller.

Source: P. Liljebäck, I. U. Haugstuen, K. Y. Pettersen, "Path following control of planar snake robots using
a cascaded approach", IEEE TCST 20(1), 2012. Only its abstract could be read here (a straight path, forward
velocity assumed positive, K-exponential stability, simulations and experiments). The law below is taken
from a third-party implementation of the same authors' control-oriented model, albertomors/snekloc
MATLAB/co_model.m (``casc_heading``, ``ref_filter``), which cites the book's eqs. 6.35, 7.25 and 8.15; where
this implementation departs from that code it says so.

The control-oriented (averaged) model of the heading, in this project's sign (a positive joint offset turns
clockwise, ``shared/CONVENTIONS.md``; the source's phi has the opposite sign, so its +lambda_2 is -lambda_2
here), with phi_bar the mean joint angle::

    theta_bar'' = -lambda_1 theta_bar' - lambda_2 v_t phi_bar

The law (co_model.m ``casc_heading``, signs as above)::

    phi0 = -(theta_ref'' + lambda_1 theta_ref' - k_theta wrap(theta_bar - theta_ref)) / (lambda_2 v_t)
    phi0 = 0 where v_t <= v_min;   |phi0| <= phi0_max
    q_ref,i = S_i + phi0 - (1/(N-1)) sum_j S_j     (with ``cancel_gait_mean``: the gait's mean is removed)

which makes the model's heading error obey e'' + lambda_1 e' + k_theta e = 0. theta_ref, theta_ref',
theta_ref'' come from the third-order reference filter of co_model.m ``ref_filter`` driven by the
guidance's theta_d (unwrapped)::

    x''' = omega_f^3 (theta_d - x) - (2 zeta_f + 1) omega_f^2 x' - (2 zeta_f + 1) omega_f x''

(co_model.m: zeta = 1, omega_f = 2 pi / 4 s, forward Euler; here it is discretized exactly for an input
held over the control period, ``c_params``). Where the guidance gives a feed-forward theta_d' (e.g.
``"los"``, the path's curvature) the law uses theta_ref = theta_d, theta_ref' = theta_d' and
theta_ref'' = theta_d'' (0 where the guidance gives none) instead of the filter.

Departures from the source, each a documented choice of this project:

* lambda_1 and lambda_2 are computed from the controller's robot model and the gait
  (``controllers.averaged``: the source calls them empirical; co_model.m uses lambda_1 = 0.5,
  lambda_2 = 20 for its robot); ``lambda_1`` / ``lambda_2`` > 0 override them.
* v_t (the averaged model's forward velocity) is the CM velocity along the heading, p' . (cos theta_bar,
  sin theta_bar), low-passed with time constant ``speed_time_constant``: the plant's instantaneous v_t
  oscillates with the gait (the source's model has no such oscillation).
* phi0_max defaults to pi/4 (as the ``pd`` law), not co_model.m's N sqrt(c_t c_n) / (2 (N - 1) c_p) (its
  "eq. 7.25"), which is 0.044 rad for the paper's robot, too little to follow a 2 m circle.
* phi0' = phi0'' = 0 are given to the joint law for the feedback part (co_model.m filters phi0 through a
  second third-order filter); the gait-mean part has its exact derivatives.
* The source's Delta bound (stated with X, Y of v_n' = X theta_bar' + Y v_n) could not be read; X and Y
  of co_model.m's ``dyn815`` are in ``controllers.averaged.AveragedModel`` for reference.

Gains: k_theta = 60 1/s^2 puts the averaged model's heading error roots, s^2 + lambda_1 s + k_theta = 0,
at -0.764 and -78.5 1/s for the paper's robot (lambda_1 = 79.29 1/s): the slow root is 2.0 times the LOS
loop's rate v_bar / Delta = 0.377 1/s (v_bar = 0.0943 m/s, Delta = 0.25 m; 2.1 times U / Delta = 0.36 1/s
at the measured U ~ 0.09 m/s) and below the gait's 1.26 rad/s. At Delta = 2.24 m (the benchmark's
``cascaded-theorem``) it is 18 times the LOS loop's rate. It was chosen with the LOS
gains from 200 s runs (k_theta in {15, 30, 60, 90}); co_model.m's k_theta = 0.05 belongs to its own
lambda_1 = 0.5 1/s. The filter keeps co_model.m's omega_f = 2 pi / 4 s, zeta_f = 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .averaged import averaged_model
from .heading import HeadingLaw, Offset, wrap_angle
from .parts import param, register
from snake_mj.params import ParameterError

__all__ = ["CascadedHeading", "reference_filter_matrices"]

#: memory layout of the law (Python list and C kernel): filter state x, x', x'' (3), unwrapped theta_d,
#: its validity flag, the low-passed v_t, its validity flag
_MEMORY = 7


def reference_filter_matrices(omega: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi (3, 3), Gamma (3,)) of x_{k+1} = Phi x_k + Gamma u_k, the exact discretization of the
    third-order filter x''' = omega^3 (u - x) - (2 zeta + 1) omega^2 x' - (2 zeta + 1) omega x'' for an
    input held over dt."""
    a = 2.0 * zeta + 1.0
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-omega**3, -a * omega**2, -a * omega]])
    b = np.array([0.0, 0.0, omega**3])
    big = np.zeros((4, 4))
    big[:3, :3], big[:3, 3] = A * dt, b * dt
    e = expm(big)
    return e[:3, :3], e[:3, 3]


@register
@dataclass(frozen=True)
class CascadedHeading(HeadingLaw):
    """Cascaded heading law (Liljebäck, Haugstuen, Pettersen, TCST 2012) on the averaged model.

    phi0 = -(theta_ref'' + lambda_1 theta_ref' - k_theta (theta_bar - theta_ref)) / (lambda_2 v_t); see the
    module docstring."""

    k_theta: float = param(60.0, "1/s^2", "heading error gain", gt=0.0, eq="TCST 2012 (co_model.m ktheta)")
    omega_f: float = param(2 * math.pi / 4, "rad/s", "natural frequency of the reference filter", gt=0.0,
                           eq="co_model.m ref_filter (2 pi / deltaT, deltaT = 4 s)")
    zeta_f: float = param(1.0, "-", "damping of the reference filter", gt=0.0, eq="co_model.m ref_filter")
    v_min: float = param(0.02, "m/s", "no offset while the low-passed v_t is at most this", gt=0.0,
                         eq="co_model.m vt_min")
    speed_time_constant: float = param(5.0, "s", "time constant of the low-pass on v_t (0: none)", ge=0.0)
    phi0_max: float = param(math.pi / 4, "rad", "saturation of |phi0|", gt=0.0)
    cancel_gait_mean: bool = param(False, "-", "remove the gait's mean from the joints (co_model.m phi0_bar)")
    lambda_1: float = param(0.0, "1/s", "heading damping of the averaged model (0: computed)", ge=0.0)
    lambda_2: float = param(0.0, "1/(m rad)", "heading input gain of the averaged model (0: computed)", ge=0.0)

    name = "cascaded"
    c_kernel = "cascaded"

    def constants(self, setup) -> tuple[float, float]:
        """(lambda_1, lambda_2): the parameters where set, else ``averaged_model(robot, gait)``'s."""
        if self.lambda_1 > 0 and self.lambda_2 > 0:
            return self.lambda_1, self.lambda_2
        model = averaged_model(setup.robot, MeanFree(setup.gait) if self.cancel_gait_mean else setup.gait)
        lam1 = self.lambda_1 if self.lambda_1 > 0 else model.lambda_1
        lam2 = self.lambda_2 if self.lambda_2 > 0 else model.lambda_2
        if not (lam1 > 0 and lam2 > 0):
            raise ParameterError(self.qualified("lambda_2"), lam2, "> 0: the averaged model of this robot and "
                                 f"gait gives lambda_1 = {model.lambda_1:.4g} 1/s, lambda_2 = "
                                 f"{model.lambda_2:.4g} 1/(m rad) (it does not turn the snake the law's way); "
                                 "set lambda_1 and lambda_2")
        return lam1, lam2

    def c_params(self, setup) -> list[float]:
        """What the kernel reads: k_theta, v_min, the low-pass factor a = exp(-h / T) (0 without one),
        phi0_max, cancel_gait_mean, lambda_1, lambda_2, then Phi (9, row-major) and Gamma (3) of the
        filter (``reference_filter_matrices``) for the control period h."""
        lam1, lam2 = self.constants(setup)
        phi, gam = reference_filter_matrices(self.omega_f, self.zeta_f, setup.control_period)
        a = math.exp(-setup.control_period / self.speed_time_constant) if self.speed_time_constant > 0 else 0.0
        return [self.k_theta, self.v_min, a, self.phi0_max, float(self.cancel_gait_mean), lam1, lam2,
                *phi.ravel().tolist(), *gam.tolist()]

    def init(self, setup) -> _Memory:
        return _Memory([0.0] * _MEMORY, self.c_params(setup))

    def __call__(self, ctx, mem: _Memory) -> Offset:
        return cascaded_step(mem.numbers, mem.state, ctx.theta_d, ctx.theta_d_dot, ctx.theta_d_ddot,
                             ctx.heading, ctx.cm_velocity, ctx.gait)


@dataclass(frozen=True)
class MeanFree:
    """The gait ``gait`` with its mean over the joints removed, S_i - (1/(N-1)) sum_j S_j: what the joints
    follow with ``cancel_gait_mean`` (for the averaged-model constants)."""

    gait: object

    @property
    def omega(self) -> float:
        return self.gait.omega

    def describe(self) -> str:
        return f"mean-free {self.gait.describe()}"

    def __call__(self, t: float, n_joints: int):
        return tuple(x - x.mean() for x in self.gait(t, n_joints))


class _Memory:
    """The law's state in one run (``_MEMORY`` numbers, as the C kernel's memory) and the numbers of
    ``CascadedHeading.c_params`` for its control period."""

    __slots__ = ("state", "numbers")

    def __init__(self, state: list, numbers: list):
        self.state, self.numbers = state, numbers


def cascaded_step(p, mem, theta_d, theta_d_dot, theta_d_ddot, heading, cm_velocity, gait) -> Offset:
    """One evaluation of the law with the numbers ``p`` of ``CascadedHeading.c_params`` and the memory
    ``mem`` (``_MEMORY`` entries, updated); the C kernel does the same, step by step."""
    k_theta, v_min, a, phi0_max, cancel, lam1, lam2 = p[:7]
    phi, gam = p[7:16], p[16:19]
    if not math.isfinite(theta_d):      # no guidance (no path): no feedback, the memory untouched
        return _with_gait_mean(0.0, math.nan, cancel, gait)
    # unwrapped theta_d (the filter must not see the +-pi seam)
    if mem[4] == 0.0:
        mem[3], mem[4] = theta_d, 1.0
        mem[0], mem[1], mem[2] = theta_d, 0.0, 0.0
    else:
        mem[3] += float(wrap_angle(theta_d - mem[3]))
    # the low-passed forward velocity
    v_t = cm_velocity[0] * math.cos(heading) + cm_velocity[1] * math.sin(heading)
    if mem[6] == 0.0:
        mem[5], mem[6] = v_t, 1.0
    else:
        mem[5] = a * mem[5] + (1.0 - a) * v_t
    # the reference: the guidance's feed-forward, else the filter
    x0, x1, x2 = mem[0], mem[1], mem[2]
    if math.isfinite(theta_d_dot):
        ref, ref_dot, ref_ddot = mem[3], theta_d_dot, theta_d_ddot if math.isfinite(theta_d_ddot) else 0.0
    else:
        ref, ref_dot, ref_ddot = x0, x1, x2
    u = mem[3]
    mem[0] = phi[0] * x0 + phi[1] * x1 + phi[2] * x2 + gam[0] * u
    mem[1] = phi[3] * x0 + phi[4] * x1 + phi[5] * x2 + gam[1] * u
    mem[2] = phi[6] * x0 + phi[7] * x1 + phi[8] * x2 + gam[2] * u
    v = mem[5]
    if v > v_min:
        demand = -(ref_ddot + lam1 * ref_dot - k_theta * float(wrap_angle(heading - ref))) / (lam2 * v)
    else:
        demand = 0.0
    return _with_gait_mean(min(max(demand, -phi0_max), phi0_max), demand, cancel, gait)


def _with_gait_mean(phi0: float, demand: float, cancel: float, gait) -> Offset:
    """The offset phi0 (derivatives 0), minus the gait's mean over the joints (with its derivatives) if
    ``cancel``."""
    phi0_dot = phi0_ddot = 0.0
    if cancel != 0.0:
        n = len(gait[0])
        means = [sum(x.tolist()) / n for x in gait]   # summed in joint order, as the C kernel
        phi0 -= means[0]
        phi0_dot -= means[1]
        phi0_ddot -= means[2]
    return Offset(phi0, phi0_dot, phi0_ddot, phi0_demanded=demand)
