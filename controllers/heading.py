"""Heading laws: how the joint offset phi0 of eq. (28) steers the heading theta_bar toward theta_d.

A heading law is a part of kind "heading" (``controllers.parts``): ``init(setup) -> memory`` and
``__call__(ctx, mem) -> Offset``, where ``ctx`` is a ``HeadingContext`` (time, theta_d and its
feed-forward derivatives from the guidance, the state, the gait's S, S', S'', the joint gains, the
controller's robot model and, on demand, the PFL terms ``ctx.pfl()`` with beta and f_N of eq. 22b).

* ``PaperHeadingLaw`` (``"paper"``): the paper's model-based law, eqs. (32), (34), (40), with the
  reference filters of eq. (37), implemented exactly as written. It divides by k_p sum_i beta_i, which is
  exactly zero in the straight shape and changes sign several times per gait period (see the README), so
  it stops with ``HeadingLawSingular`` where sum beta ~ 0 or the demanded offset leaves a stated bound,
  unless the caller asks for the documented regularization.
* ``SaturatedHeadingPD`` (``"pd"``): phi0 = -sat(k_p theta~ + k_d theta~'), |phi0| <= phi0_max, the kind
  of offset law used in Liljebäck's experiments. The minus sign follows this project's steering
  convention: a positive offset curves the body clockwise and decreases theta_bar
  (``shared/CONVENTIONS.md``).
* ``ZeroOffset`` (``"zero"``): phi0 = 0 (the gait alone); ``ConstantOffset`` (``"constant"``): a fixed
  phi0.

Each law returns ``Offset(phi0, phi0_dot, phi0_ddot)``: the offset and the derivatives that enter the
joint reference q_ref = S + phi0, q_ref' = S' + phi0', q_ref'' = S'' + phi0'' of the joint law (29).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .parts import Part, make_part, param, register, registry_view
from snake_mj.faults import ControllerFault
from snake_mj.params import check_nonnegative, check_positive

__all__ = ["ConstantOffset", "ControllerFault", "HEADING_LAWS", "HeadingContext", "HeadingLaw",
           "HeadingLawSingular", "Offset", "PaperHeadingLaw", "ReferenceFilter", "SaturatedHeadingPD",
           "ZeroOffset", "make_heading_law", "wrap_angle"]


def wrap_angle(a):
    """a wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


class HeadingLawSingular(ControllerFault):
    """The paper's law (32)/(40) is undefined or demands an offset beyond the stated bound."""


@dataclass(frozen=True, init=False)
class Offset:
    """phi0 [rad], phi0' [rad/s], phi0'' [rad/s^2], and diagnostics of the law (NaN where it has none)."""

    phi0: float
    phi0_dot: float
    phi0_ddot: float
    sum_beta: float
    phi0_demanded: float

    def __init__(self, phi0: float, phi0_dot: float = 0.0, phi0_ddot: float = 0.0, sum_beta: float = math.nan,
                 phi0_demanded: float = math.nan):
        # made every control period: the instance dict filled at once (a frozen dataclass's generated
        # __init__ sets each field through object.__setattr__)
        self.__dict__.update(phi0=phi0, phi0_dot=phi0_dot, phi0_ddot=phi0_ddot, sum_beta=sum_beta,
                             phi0_demanded=phi0_demanded)


class ReferenceFilter:
    """Second-order low-pass reference model (eq. 37), discretized exactly for a held input.

    x' = A x + b u with A = [[0, 1], [-w_n^2, -2 zeta w_n]], b = [0, w_n^2]; x = (y_f, y_f'). The input is
    held constant over each control period (as the controller's own output is), so
    x_{k+1} = e^{A dt} x_k + A^{-1}(e^{A dt} - I) b u_k is exact. ``update(u)`` returns (y_f, y_f', y_f'')
    at the current sample, with y_f'' = w_n^2 (u - y_f) - 2 zeta w_n y_f', then advances one period.
    """

    def __init__(self, omega_n: float, zeta: float, dt: float):
        self.omega_n = check_positive("omega_n", omega_n)
        self.zeta = check_nonnegative("zeta", zeta)
        dt = check_positive("control_period", dt)
        A = np.array([[0.0, 1.0], [-omega_n**2, -2 * zeta * omega_n]])
        b = np.array([0.0, omega_n**2])
        big = np.zeros((3, 3))
        big[:2, :2], big[:2, 2] = A * dt, b * dt
        e = expm(big)
        self._phi, self._gamma = e[:2, :2], e[:2, 2]
        self.x: np.ndarray | None = None

    def reset(self, y0: float) -> None:
        """Omega_f(0) = [y0, 0] (Sec. 8)."""
        self.x = np.array([float(y0), 0.0])

    def update(self, u: float) -> tuple[float, float, float]:
        if self.x is None:
            self.reset(u)
        y, yd = self.x
        ydd = self.omega_n**2 * (u - y) - 2 * self.zeta * self.omega_n * yd
        self.x = self._phi @ self.x + self._gamma * u
        return float(y), float(yd), float(ydd)


@dataclass(frozen=True, eq=False)
class HeadingContext:
    """What a heading law may read at one control instant.

    Attributes:
        t [s], control_period [s].
        theta_d [rad]: the guidance's desired heading; theta_d_dot [rad/s], theta_d_ddot [rad/s^2]: its
            feed-forward derivatives where the guidance gives them, else NaN.
        heading, heading_rate: theta_bar [rad], theta_bar' [rad/s]; heading_error: wrap(theta_d -
            theta_bar) [rad].
        cross_track [m], gamma_closest: the CM's closest-point error and path variable (NaN without a
            path).
        cm, cm_velocity: p (2,) [m], p' (2,) [m/s].
        q, q_dot: joint angles and rates (N-1,).
        gait: (S, S', S'') of the gait at t, each (N-1,); gait_part: the gait itself (its parameters).
        joint_gains: the joint law's ``JointGains``.
        robot: the controller's model of the robot (``SnakeParams``), e.g. for averaged-model constants.
        pfl: callable () -> ``PFLTerms`` (eqs. 21-22) at this state, computed on demand.
    """

    t: float
    control_period: float
    theta_d: float
    theta_d_dot: float
    theta_d_ddot: float
    heading: float
    heading_rate: float
    heading_error: float
    cross_track: float
    gamma_closest: float
    cm: np.ndarray
    cm_velocity: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    gait: tuple
    gait_part: object
    joint_gains: object
    robot: object
    pfl: object


class HeadingLaw(Part):
    """Base of the heading laws: ``init(setup) -> memory`` and ``__call__(ctx, mem) -> Offset``."""

    kind = "heading"

    def init(self, setup):
        """The initial memory of one run (None: the law keeps no state)."""
        return None

    def __call__(self, ctx: HeadingContext, mem) -> Offset:
        raise NotImplementedError


@register
@dataclass(frozen=True)
class ZeroOffset(HeadingLaw):
    """phi0 = 0: the serpenoid gait alone."""

    name = "zero"
    c_kernel = "zero"

    def __call__(self, ctx, mem=None) -> Offset:
        return Offset(0.0)


@register
@dataclass(frozen=True)
class ConstantOffset(HeadingLaw):
    """phi0 = a constant offset (no feedback): the gait turns at a steady rate."""

    phi0: float = param(0.0, "rad", "the offset phi0 of eq. (28)", eq="eq. (28)")

    name = "constant"
    c_kernel = "constant"

    def __call__(self, ctx, mem=None) -> Offset:
        return Offset(self.phi0)


@register
@dataclass(frozen=True)
class SaturatedHeadingPD(HeadingLaw):
    """phi0 = -sat_{phi0_max}(k_p theta~ + k_d theta~'), theta~ = wrap(theta_d - theta_bar).

    theta~' is -theta_bar' (the guidance's theta_d' is not differentiated). phi0' = phi0'' = 0 are fed to
    the joint law: the offset is treated as piecewise constant. Defaults: k_p = 0.6 [rad/rad],
    k_d = 0 [s], phi0_max = pi/4 [rad].
    """

    k_p: float = param(0.6, "rad/rad", "gain on the heading error", gt=0.0)
    k_d: float = param(0.0, "s", "gain on -theta_bar'", ge=0.0)
    phi0_max: float = param(math.pi / 4, "rad", "saturation of |phi0|", gt=0.0)

    name = "pd"
    c_kernel = "pd"

    def __call__(self, ctx, mem=None) -> Offset:
        demand = self.k_p * ctx.heading_error - self.k_d * ctx.heading_rate
        return Offset(-min(max(demand, -self.phi0_max), self.phi0_max), phi0_demanded=-demand)


class _PaperMemory:
    """The paper law's state in one run: the filters (37) of theta_d and phi0_new, unwrapped theta_d."""

    __slots__ = ("theta_filter", "phi_filter", "theta_unwrapped")

    def __init__(self, law: PaperHeadingLaw, control_period: float):
        self.theta_filter = ReferenceFilter(law.omega_n, law.zeta, control_period)
        self.phi_filter = ReferenceFilter(law.omega_n, law.zeta, control_period)
        self.theta_unwrapped: float | None = None


@register
@dataclass(frozen=True)
class PaperHeadingLaw(HeadingLaw):
    """The paper's heading law: phi0 (eq. 32) with sigma (eq. 34), regularized by epsilon (eq. 40).

    With A_S = sum_i beta_i (S_i'' + k_d S_i' + k_p S_i - k_p q_i - k_d q_i') and B = k_p sum_i beta_i::

        sigma    = k_th_p theta~ + k_th_d theta~' + theta_d''                      (34)
        phi0     = (-f_N - A_S + sigma) / B                                         (32)
        phi0_new = phi0 / (1 + eps) - eps / (1 + eps) (f_N + sigma) / B            (40)

    theta_d' and theta_d'' come from filter (37) driven by theta_d; phi0_new' and phi0_new'' from filter
    (37) driven by phi0_new, both with omega_n, zeta and Omega_f(0) = [u(0), 0] (Sec. 8). The joint law
    receives q_ref = S + phi0_new and the filtered derivatives. theta~ uses the unfiltered theta_d,
    theta~' = theta_d' (filtered) - theta_bar' (the paper obtains theta_d' only through the filter), so
    theta~' is not exactly the time derivative of theta~ while the filter lags.

    Note that substituting (40) into (31) does not give the paper's (41b)-(42): eq. (40) also scales
    sigma, and by (33) Phi enters with the opposite sign; where the law is neither clipped nor floored
    the closed loop is theta_bar'' = k_e A_S + (1 - 2 k_e) sigma - Phi_f, k_e = eps / (1 + eps)
    (measured to 2e-13 in ``snake_mj.ultimate_bound``).

    Guard: if |sum beta| < ``sum_beta_min`` or |phi0_new| > ``phi0_bound`` the law raises
    ``HeadingLawSingular`` with t, sum beta and the demanded phi0. With ``regularize=True`` it instead
    replaces sum beta by sign(sum beta) max(|sum beta|, sum_beta_min) and clips phi0_new to
    [-phi0_bound, phi0_bound]; this is not the paper's law and is reported as such.
    """

    k_theta_p: float = param(50.0, "1/s^2", "heading error gain", gt=0.0, eq="eq. (34), Sec. 8")
    k_theta_d: float = param(20.0, "1/s", "heading error rate gain", gt=0.0, eq="eq. (34), Sec. 8")
    epsilon: float = param(0.1, "-", "regularization of eq. (40)", ge=0.0, eq="eq. (40), Sec. 8")
    omega_n: float = param(0.08, "rad/s", "natural frequency of the filters (37)", gt=0.0,
                           eq="eq. (37), Sec. 8")
    zeta: float = param(0.07, "-", "damping ratio of the filters (37)", ge=0.0, eq="eq. (37), Sec. 8")
    phi0_bound: float = param(math.pi / 2, "rad", "stop (or clip) where |phi0| exceeds this", gt=0.0)
    sum_beta_min: float = param(1e-6, "-", "stop (or floor) where |sum beta| is below this", gt=0.0)
    regularize: bool = param(False, "-", "clip and floor instead of stopping (not the paper's law)")

    name = "paper"

    def init(self, setup) -> _PaperMemory:
        return _PaperMemory(self, setup.control_period)

    def __call__(self, ctx, mem: _PaperMemory) -> Offset:
        # filter an unwrapped theta_d so that the +-pi seam does not kick the filter
        if mem.theta_unwrapped is None:
            mem.theta_unwrapped = ctx.theta_d
        else:
            mem.theta_unwrapped += float(wrap_angle(ctx.theta_d - mem.theta_unwrapped))
        _, theta_d_dot, theta_d_ddot = mem.theta_filter.update(mem.theta_unwrapped)
        pfl = ctx.pfl()
        k_p, k_d = ctx.joint_gains.k_p, ctx.joint_gains.k_d
        S, S_dot, S_ddot = ctx.gait
        beta, f_n = pfl.beta, pfl.f_n
        sum_beta = float(beta.sum())
        heading_error_rate = theta_d_dot - ctx.heading_rate
        sigma = self.k_theta_p * ctx.heading_error + self.k_theta_d * heading_error_rate + theta_d_ddot
        a_s = float(beta @ (S_ddot + k_d * S_dot + k_p * S - k_p * ctx.q - k_d * ctx.q_dot))
        if abs(sum_beta) < self.sum_beta_min:
            if not self.regularize:
                raise HeadingLawSingular(
                    f"eq. (32) divides by k_p*sum(beta) and |sum(beta)| = {abs(sum_beta):.3g} < "
                    f"{self.sum_beta_min:g}", t=ctx.t, sum_beta=sum_beta, phi0_demanded=math.nan,
                    sigma=sigma, f_N=f_n)
            sum_beta = math.copysign(self.sum_beta_min, sum_beta if sum_beta != 0 else 1.0)
        b = k_p * sum_beta
        phi0 = (-f_n - a_s + sigma) / b                                   # eq. (32)
        eps = self.epsilon
        phi0_new = phi0 / (1 + eps) - eps / (1 + eps) * (f_n + sigma) / b  # eq. (40)
        demanded = phi0_new
        if not math.isfinite(phi0_new) or abs(phi0_new) > self.phi0_bound:
            if not self.regularize or not math.isfinite(phi0_new):
                raise HeadingLawSingular(
                    f"eq. (40) demands phi0 = {phi0_new:.4g} rad, beyond the bound "
                    f"+-{self.phi0_bound:.4g} rad", t=ctx.t, sum_beta=float(beta.sum()),
                    phi0_demanded=phi0_new, sigma=sigma, f_N=f_n)
            phi0_new = math.copysign(self.phi0_bound, phi0_new)
        _, phi_dot, phi_ddot = mem.phi_filter.update(phi0_new)
        return Offset(phi0_new, phi_dot, phi_ddot, sum_beta=float(beta.sum()), phi0_demanded=demanded)


HEADING_LAWS = registry_view("heading")
"""Heading law name -> class (a live read-only view of the registry)."""


def make_heading_law(name: str, **kwargs) -> HeadingLaw:
    """A registered heading law by name ('pd', 'paper', 'zero', 'constant', and any plugin's)."""
    return make_part("heading", name, **kwargs)
