"""Path-tangential line of sight for any path, with the path's curvature fed forward, and its integral form.

Both laws steer by the path's tangent angle at the CM's closest point gamma* and the cross-track error e
(e > 0 to the left of the direction of travel, ``controllers.paths``), instead of pointing at a path
point as the paper's (57)-(58) do:

``PathTangentialLOS`` (``"los"``): the LOS steering law of Breivik and Fossen ("Path following of straight
lines and circles for marine surface vessels", IFAC CAMS 2004; "Principles of guidance-based path
following in 2D and 3D", CDC 2005), with the closest point as the path particle (the along-track error
is then zero), as cybergalactic/MSS GNC/LOSchi.m computes it::

    theta_d = chi_p(gamma*) - atan(e / Delta)                                  chi_p = path tangent angle

On a straight line this is the LOS law of Liljebäck et al.'s cascaded controller (IEEE TCST 2012, as
implemented in albertomors/snekloc co_model.m: theta_ref = -atan(p_y / Delta) for the x axis). With
``feedforward`` it also gives the rate of the path's tangent angle as the CM's closest point moves,

    theta_d' = kappa(gamma*) s',   s' = (p' . t) / (1 - kappa e)   (Serret-Frenet: the closest point's speed)

(kappa the path's signed curvature, t its unit tangent), which a heading law with feed-forward (e.g.
``"cascaded"``) uses to turn with the path instead of lagging behind it. The rate given is its
first-order low-pass (``filtered_rate``)::

    T_r r_f' + r_f = r,   r = kappa s':   r_f[k] = a r_f[k-1] + (1 - a) r[k],  a = exp(-h / T_r),  r_f[0] = r[0]

with T_r = ``rate_time_constant`` (0: unfiltered). s' comes from the instantaneous CM velocity, which
oscillates with the gait; the cascaded source law only ever feeds a filtered reference rate (its
third-order reference filter). Unfiltered, cascaded-ilos on the sine (200 s, the paper's start) keeps
5.07 mm but with phi0 saturated 9 % of the last quarter and steady torque peaks of 4.1 N m; with
T_r = 0.5, 1, 2.5, 5 s: 7.07, 10.6, 11.3, 15.4 mm with phi0 saturated 0.8, 0, 0, 0 % and peaks of 0.99,
0.66, 0.57, 0.57 N m (on the circle 5.7, 5.7, 5.2, 5.2 mm, never saturated). T_r = 1 s is the smallest
of these with phi0 never saturated there. The derivative of the -atan(e/Delta) term is not fed forward
(it follows the CM's undulation at the gait's frequency); theta_d'' is not given (NaN).

``IntegralLOS`` (``"ilos"``): the integral LOS of Børhaug, Pavlov and Pettersen ("Integral LOS control for
path following of underactuated marine surface vessels in the presence of constant ocean currents",
CDC 2008), as written in cybergalactic/MSS GNC/ILOSpsi.m and used for snake robots by Kelasidi et al.
(IEEE T-RO 33(3), 2017), here on the tangent at the closest point of any path (this project's use on
curved paths; Lekkas and Fossen's curved-path ILOS, IEEE TCST 22(6), 2014, MSS GNC/ILOSchi.m, is a
different, course-based law, ``CourseILOS`` below)::

    theta_d    = chi_p(gamma*) - atan((e + sigma e_int) / Delta)
    e_int[k+1] = e_int[k] + h Delta e / (Delta^2 + (e + sigma e_int[k])^2)     h: the control period

(forward Euler, as ILOSpsi.m). At an equilibrium e_int' = 0 forces e = 0: a constant side force (an
incline across the path, a current) is balanced by a constant crab angle -atan(sigma e_int / Delta)
without a steady cross-track error. e_int starts at 0; its unit is the second (sigma is a speed).
``feedforward`` adds the same theta_d' as ``"los"``.

Both have C kernels (``snake_mj/_cparts.c``), held to these forms by the twin tests.

Gains (the sources give none for this robot): Delta = 0.25 m and sigma = 0.02 m/s. With the snake moving
at U ~ 0.09 m/s and its heading following theta_d, the linearised ILOS loop e'' + (U/Delta) e' +
(U sigma/Delta^2) e = 0 is critically damped at sigma = U/4 = 0.0225 m/s; Delta was chosen from 200 s runs of
``cascaded-ilos`` on the sine, circle, slope, waypoint and inclined straight paths (Delta in {0.2, 0.25,
0.3, 0.35, 0.5}): 0.25 m gave the smallest worst last-quarter mean |e| over them; the benchmark's
sensitivity table (``docs/benchmark.md``) repeats part of that grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .guidance import Guidance, GuidanceContext, GuidanceOut
from .parts import param, register

__all__ = ["AdaptiveLOS", "CourseILOS", "IntegralLOS", "PathTangentialLOS", "RATE_TIME_CONSTANT", "filtered_rate",
           "tangent_feedforward"]

#: default time constant T_r [s] of the first-order low-pass on the fed-forward rate (module docstring)
RATE_TIME_CONSTANT = 1.0


def tangent_feedforward(ctx: GuidanceContext) -> tuple[float, float]:
    """(chi_p, theta_d') at the closest point: the path's tangent angle [rad] and its rate kappa s'
    [rad/s] with s' = (p' . t) / (1 - kappa e) (0 where 1 - kappa e <= 0, beyond the centre of curvature)."""
    path, g = ctx.path, ctx.gamma_closest
    tx, ty = path.tangent(g)
    norm = math.hypot(tx, ty)
    chi_p = math.atan2(ty, tx)
    kappa = float(path.curvature(g))
    along = (ctx.cm_velocity[0] * tx + ctx.cm_velocity[1] * ty) / norm
    scale = 1.0 - kappa * ctx.cross_track
    rate = kappa * along / scale if scale > 0.0 else 0.0
    return chi_p, rate


def filtered_rate(mem: list, at: int, rate: float, time_constant: float, period: float) -> float:
    """The first-order low-pass T_r r_f' + r_f = r of the fed-forward rate, one control period h on:
    r_f[k] = a r_f[k-1] + (1 - a) r[k], a = exp(-h / T_r) (a = 0, no filter, for T_r = 0), started at
    r_f[0] = r[0]; ``mem[at]`` holds r_f, ``mem[at + 1]`` the flag that it has started. Returns r_f[k]."""
    if mem[at + 1] == 0.0:
        mem[at], mem[at + 1] = rate, 1.0
    else:
        a = math.exp(-period / time_constant) if time_constant > 0.0 else 0.0
        mem[at] = a * mem[at] + (1.0 - a) * rate
    return mem[at]


@register
@dataclass(frozen=True)
class PathTangentialLOS(Guidance):
    """Path-tangential LOS theta_d = chi_p(gamma*) - atan(e / Delta), the path's turn fed forward.

    theta_d' = kappa s' (Breivik and Fossen 2004/2005; see the module docstring)."""

    distance: float = param(0.25, "m", "look-ahead distance Delta", gt=0.0, eq="Breivik & Fossen 2004")
    feedforward: bool = param(True, "-", "give theta_d' = kappa s' (the path's turn) to the heading law")
    rate_time_constant: float = param(RATE_TIME_CONSTANT, "s", "time constant T_r of the low-pass on the "
                                      "fed-forward theta_d' (0: none)", ge=0.0)

    name = "los"
    c_kernel = "los"

    def init(self, setup) -> list:
        """[r_f, started] of the rate's low-pass = [0, 0]."""
        return [0.0, 0.0]

    def __call__(self, ctx: GuidanceContext, mem: list) -> GuidanceOut:
        chi_p, rate = tangent_feedforward(ctx)
        rate = filtered_rate(mem, 0, rate, self.rate_time_constant, ctx.control_period)
        theta_d = chi_p - math.atan(ctx.cross_track / self.distance)
        return GuidanceOut(theta_d=theta_d, gamma=ctx.gamma_closest,
                           theta_d_dot=rate if self.feedforward else math.nan)


@register
@dataclass(frozen=True)
class IntegralLOS(Guidance):
    """Integral LOS theta_d = chi_p(gamma*) - atan((e + sigma e_int) / Delta) (Børhaug et al. 2008).

    e_int' = Delta e / (Delta^2 + (e + sigma e_int)^2); see the module docstring."""

    distance: float = param(0.25, "m", "look-ahead distance Delta", gt=0.0, eq="Børhaug et al. 2008")
    sigma: float = param(0.02, "m/s", "integral gain (kappa of ILOSpsi.m)", gt=0.0, eq="Børhaug et al. 2008")
    feedforward: bool = param(False, "-", "give theta_d' = kappa s' (the path's turn) to the heading law")
    rate_time_constant: float = param(RATE_TIME_CONSTANT, "s", "time constant T_r of the low-pass on the "
                                      "fed-forward theta_d' (0: none)", ge=0.0)

    name = "ilos"
    c_kernel = "ilos"

    def init(self, setup) -> list:
        """[e_int, r_f, started] = [0, 0, 0] (the integral, the rate's low-pass)."""
        return [0.0, 0.0, 0.0]

    def __call__(self, ctx: GuidanceContext, mem: list) -> GuidanceOut:
        chi_p, rate = tangent_feedforward(ctx)
        rate = filtered_rate(mem, 1, rate, self.rate_time_constant, ctx.control_period)
        e, delta = ctx.cross_track, self.distance
        z = e + self.sigma * mem[0]
        theta_d = chi_p - math.atan(z / delta)
        mem[0] += ctx.control_period * delta * e / (delta * delta + z * z)
        return GuidanceOut(theta_d=theta_d, gamma=ctx.gamma_closest,
                           theta_d_dot=rate if self.feedforward else math.nan)


@register
@dataclass(frozen=True)
class AdaptiveLOS(Guidance):
    """Adaptive LOS theta_d = chi_p(gamma*) - beta_hat - atan(e / Delta) (Fossen, IEEE TCST 2023).

    beta_hat[k+1] = beta_hat[k] + h gamma Delta e / sqrt(Delta^2 + e^2) (forward Euler), beta_hat(0) = 0: the
    estimate of the crab angle a constant side force needs; at an equilibrium beta_hat' = 0 forces e = 0.
    As cybergalactic/MSS GNC/ALOSpsi.m writes it (there for waypoint lines in NED; here on the tangent at
    the closest point of any path, with this project's sign of e, which leaves the form unchanged). The
    gain: with the heading following theta_d at speed U, the linearised loop is
    e'' + (U/Delta) e' + U gamma e = 0, the same as ``ilos``'s for gamma = sigma / Delta^2: the default
    0.32 1/(m s) is ``ilos``'s 0.02 m/s at Delta = 0.25 m, not tuned on its own. ``feedforward`` adds the
    low-passed theta_d' = kappa s' of ``"los"``."""

    distance: float = param(0.25, "m", "look-ahead distance Delta", gt=0.0, eq="Fossen 2023")
    gamma: float = param(0.32, "1/(m s)", "adaptation gain", gt=0.0, eq="Fossen 2023 (ALOSpsi.m gamma)")
    feedforward: bool = param(False, "-", "give theta_d' = kappa s' (the path's turn) to the heading law")
    rate_time_constant: float = param(RATE_TIME_CONSTANT, "s", "time constant T_r of the low-pass on the "
                                      "fed-forward theta_d' (0: none)", ge=0.0)

    name = "alos"
    c_kernel = "alos"

    def init(self, setup) -> list:
        """[beta_hat, r_f, started] = [0, 0, 0]."""
        return [0.0, 0.0, 0.0]

    def __call__(self, ctx: GuidanceContext, mem: list) -> GuidanceOut:
        chi_p, rate = tangent_feedforward(ctx)
        rate = filtered_rate(mem, 1, rate, self.rate_time_constant, ctx.control_period)
        e, delta = ctx.cross_track, self.distance
        theta_d = chi_p - mem[0] - math.atan(e / delta)
        mem[0] += ctx.control_period * self.gamma * delta * e / math.sqrt(delta * delta + e * e)
        return GuidanceOut(theta_d=theta_d, gamma=ctx.gamma_closest,
                           theta_d_dot=rate if self.feedforward else math.nan)


@register
@dataclass(frozen=True)
class CourseILOS(Guidance):
    """Lekkas and Fossen's integral LOS for the course, chi_d = chi_p(gamma*) - atan((e + kappa y_int) / Delta).

    y_int[k+1] = y_int[k] + h U e / sqrt(Delta^2 + (e + kappa y_int[k])^2), U = |p'| the CM's measured speed
    (A. M. Lekkas, T. I. Fossen, "Integral LOS path following for curved paths based on a monotone cubic
    Hermite spline parametrization", IEEE TCST 22(6), 2014, as cybergalactic/MSS GNC/ILOSchi.m writes it;
    the paper's own text was not read). It differs from Børhaug et al.'s ``ilos`` in the integrator's rate
    (U e / sqrt(...) instead of Delta e / (...)) and in commanding the course, the direction of the CM's
    velocity, not the heading: the snake has no course loop, so theta_d = chi_d is given to the heading law
    as it is (the heading differs from the course by the sideslip, which the integral absorbs like any
    other constant bias). The gain: the linearised integral term is kappa U / Delta^2 e, ``ilos``'s
    sigma / Delta^2 e for kappa = sigma / U: the default 0.22 is ``ilos``'s 0.02 m/s at U = 0.09 m/s, not
    tuned on its own. ``feedforward`` adds the low-passed theta_d' = kappa_path s' of ``"los"``."""

    distance: float = param(0.25, "m", "look-ahead distance Delta", gt=0.0, eq="Lekkas & Fossen 2014")
    kappa: float = param(0.22, "-", "integral gain (kappa of ILOSchi.m, K_i = kappa / Delta)", gt=0.0,
                         eq="Lekkas & Fossen 2014")
    feedforward: bool = param(False, "-", "give theta_d' = kappa s' (the path's turn) to the heading law")
    rate_time_constant: float = param(RATE_TIME_CONSTANT, "s", "time constant T_r of the low-pass on the "
                                      "fed-forward theta_d' (0: none)", ge=0.0)

    name = "course-ilos"
    c_kernel = "course_ilos"

    def init(self, setup) -> list:
        """[y_int, r_f, started] = [0, 0, 0]."""
        return [0.0, 0.0, 0.0]

    def __call__(self, ctx: GuidanceContext, mem: list) -> GuidanceOut:
        chi_p, rate = tangent_feedforward(ctx)
        rate = filtered_rate(mem, 1, rate, self.rate_time_constant, ctx.control_period)
        e, delta = ctx.cross_track, self.distance
        z = e + self.kappa * mem[0]
        theta_d = chi_p - math.atan(z / delta)
        speed = math.hypot(ctx.cm_velocity[0], ctx.cm_velocity[1])
        mem[0] += ctx.control_period * speed * e / math.sqrt(delta * delta + z * z)
        return GuidanceOut(theta_d=theta_d, gamma=ctx.gamma_closest,
                           theta_d_dot=rate if self.feedforward else math.nan)
