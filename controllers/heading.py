"""Heading laws: how the joint offset phi0 of eq. (28) steers the heading theta_bar toward theta_d.

* ``PaperHeadingLaw``: the paper's model-based law, eqs. (32), (34), (40), with the reference filters of
  eq. (37), implemented exactly as written. It divides by k_p sum_i beta_i, which is exactly zero in the
  straight shape and changes sign several times per gait period (see ``docs/heading_law.md``), so it stops
  with ``HeadingLawSingular`` where sum beta ~ 0 or the demanded offset leaves a stated bound, unless the
  caller asks for the documented regularization.
* ``SaturatedHeadingPD``: phi0 = -sat(k_p theta~ + k_d theta~'), |phi0| <= phi0_max, the kind of offset law
  used in Liljebäck's experiments. The minus sign follows this project's steering convention: a positive
  offset curves the body clockwise and decreases theta_bar (``shared/CONVENTIONS.md``).
* ``ZeroOffset``: phi0 = 0 (the gait alone).

Each law returns ``Offset(phi0, phi0_dot, phi0_ddot)``: the offset and the derivatives that enter the
joint reference q_ref = S + phi0, q_ref' = S' + phi0', q_ref'' = S'' + phi0'' of the joint law (29).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from snake_mj.faults import ControllerFault
from snake_mj.params import ParameterError, check_nonnegative, check_positive

__all__ = ["ControllerFault", "HeadingLawSingular", "Offset", "ReferenceFilter", "PaperHeadingLaw",
           "SaturatedHeadingPD", "ZeroOffset", "wrap_angle"]


def wrap_angle(a):
    """a wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


class HeadingLawSingular(ControllerFault):
    """The paper's law (32)/(40) is undefined or demands an offset beyond the stated bound."""


@dataclass(frozen=True)
class Offset:
    """phi0 [rad], phi0' [rad/s], phi0'' [rad/s^2], and diagnostics of the law."""

    phi0: float
    phi0_dot: float = 0.0
    phi0_ddot: float = 0.0
    sum_beta: float = math.nan
    phi0_demanded: float = math.nan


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


@dataclass
class ZeroOffset:
    """phi0 = 0: the serpenoid gait alone."""

    name: str = "zero"
    needs_dynamics: bool = False

    def reset(self, control_period: float) -> None:
        pass

    def __call__(self, ctx) -> Offset:
        return Offset(0.0)


@dataclass
class SaturatedHeadingPD:
    """phi0 = -sat_{phi0_max}(k_p theta~ + k_d theta~'), theta~ = wrap(theta_d - theta_bar).

    theta~' is -theta_bar' (the guidance's theta_d' is not differentiated). phi0' = phi0'' = 0 are fed to
    the joint law: the offset is treated as piecewise constant. Defaults: k_p = 0.6 [rad/rad],
    k_d = 0 [s], phi0_max = pi/4 [rad].
    """

    k_p: float = 0.6
    k_d: float = 0.0
    phi0_max: float = math.pi / 4
    name: str = "pd"
    needs_dynamics: bool = False

    def __post_init__(self) -> None:
        self.k_p = check_positive("heading_k_p", self.k_p)
        self.k_d = check_nonnegative("heading_k_d", self.k_d)
        self.phi0_max = check_positive("phi0_max", self.phi0_max)

    def reset(self, control_period: float) -> None:
        pass

    def __call__(self, ctx) -> Offset:
        demand = self.k_p * ctx.heading_error - self.k_d * ctx.heading_rate
        return Offset(-min(max(demand, -self.phi0_max), self.phi0_max), phi0_demanded=-demand)


@dataclass
class PaperHeadingLaw:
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

    k_theta_p: float = 50.0
    k_theta_d: float = 20.0
    epsilon: float = 0.1
    omega_n: float = 0.08
    zeta: float = 0.07
    phi0_bound: float = math.pi / 2
    sum_beta_min: float = 1e-6
    regularize: bool = False
    name: str = "paper"
    needs_dynamics: bool = True
    _theta_filter: ReferenceFilter | None = field(default=None, repr=False)
    _phi_filter: ReferenceFilter | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.k_theta_p = check_positive("k_theta_p", self.k_theta_p)
        self.k_theta_d = check_positive("k_theta_d", self.k_theta_d)
        self.epsilon = check_nonnegative("epsilon", self.epsilon)
        self.phi0_bound = check_positive("phi0_bound", self.phi0_bound)
        self.sum_beta_min = check_positive("sum_beta_min", self.sum_beta_min)
        check_positive("omega_n", self.omega_n)
        check_nonnegative("zeta", self.zeta)

    def reset(self, control_period: float) -> None:
        self._theta_filter = ReferenceFilter(self.omega_n, self.zeta, control_period)
        self._phi_filter = ReferenceFilter(self.omega_n, self.zeta, control_period)
        self._theta_unwrapped = None

    def __call__(self, ctx) -> Offset:
        if self._theta_filter is None:
            raise RuntimeError("PaperHeadingLaw.reset(control_period) must be called first")
        # filter an unwrapped theta_d so that the +-pi seam does not kick the filter
        if self._theta_unwrapped is None:
            self._theta_unwrapped = ctx.theta_d
        else:
            self._theta_unwrapped += float(wrap_angle(ctx.theta_d - self._theta_unwrapped))
        _, theta_d_dot, theta_d_ddot = self._theta_filter.update(self._theta_unwrapped)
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
        _, phi_dot, phi_ddot = self._phi_filter.update(phi0_new)
        return Offset(phi0_new, phi_dot, phi_ddot, sum_beta=float(beta.sum()), phi0_demanded=demanded)


HEADING_LAWS = {"pd": SaturatedHeadingPD, "paper": PaperHeadingLaw, "zero": ZeroOffset}


def make_heading_law(name: str, **kwargs):
    """A heading law by name: 'pd' (default), 'paper', 'zero'."""
    try:
        cls = HEADING_LAWS[name]
    except KeyError:
        raise ParameterError("heading_law", name, f"one of {', '.join(HEADING_LAWS)}") from None
    return cls(**kwargs)
