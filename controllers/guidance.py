"""Guidance: the desired heading theta_d from the CM and the path (eqs. 57-58, and laws that replace them).

A guidance law is a part of kind "guidance" (``controllers.parts``). At each control instant the
controller first finds the CM's closest point on the path, gamma* (``Path.project``, hinted by the
previous gamma* so that it is incremental), and the signed cross-track error e (positive to the left of
the direction of increasing gamma); the guidance law then gets a ``GuidanceContext`` and returns a
``GuidanceOut``: theta_d and, where the law defines them, the path variable gamma of its target point
and feed-forward derivatives of theta_d.

The paper's law (57)-(58) is theta_d = atan2(p_yd(gamma) - p_y, p_xd(gamma) - p_x): the snake heads for
the point p_d(gamma). The paper does not say how gamma evolves; two stock laws give it:

* ``Lookahead(distance)`` (``"lookahead"``, the default, Delta = 0.5 m): gamma is gamma* advanced by
  Delta metres of arc length. Far from the path the snake heads almost straight at it; on the path it
  heads along the tangent.
* ``ConstantRate(rate, gamma0)`` (``"rate"``): gamma(t) = gamma0 + rate t, a target that moves at a
  fixed pace.

A law with state (an integrator, a filter) returns its initial memory from ``init(setup)`` and gets it
back on every call; the memory is the law's own, mutable, and nothing else reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .parts import Part, param, register

__all__ = ["ConstantRate", "Guidance", "GuidanceContext", "GuidanceOut", "Lookahead", "PointLOS"]


@dataclass(frozen=True, eq=False)
class GuidanceContext:
    """What a guidance law may read at one control instant.

    Attributes:
        t: time [s]; control_period [s].
        cm, cm_velocity: p (2,) [m], p' (2,) [m/s].
        heading, heading_rate: theta_bar [rad], theta_bar' [rad/s].
        path: the ``controllers.paths.Path``.
        gamma_closest: gamma* of the CM's closest path point; cross_track: e [m] (> 0 to the left).
    """

    t: float
    control_period: float
    cm: np.ndarray
    cm_velocity: np.ndarray
    heading: float
    heading_rate: float
    path: object
    gamma_closest: float
    cross_track: float


@dataclass(frozen=True)
class GuidanceOut:
    """theta_d [rad]; gamma, the path variable of the target point (NaN if the law has none);
    theta_d_dot [rad/s] and theta_d_ddot [rad/s^2], feed-forward derivatives of theta_d (NaN where the
    law does not give them: a heading law that needs them then filters theta_d itself)."""

    theta_d: float
    gamma: float = math.nan
    theta_d_dot: float = math.nan
    theta_d_ddot: float = math.nan


class Guidance(Part):
    """Base of the guidance laws: ``init(setup) -> memory`` and ``__call__(ctx, mem) -> GuidanceOut``."""

    kind = "guidance"

    def init(self, setup):
        """The initial memory of one run (None: the law keeps no state)."""
        return None

    def __call__(self, ctx: GuidanceContext, mem) -> GuidanceOut:
        raise NotImplementedError


class PointLOS(Guidance):
    """Line of sight to a point of the path (eqs. 57-58): theta_d = atan2(p_d(gamma) - p), with
    ``gamma(path, t, gamma_closest)`` given by the subclass."""

    def gamma(self, path, t: float, gamma_closest: float) -> float:
        raise NotImplementedError

    def __call__(self, ctx: GuidanceContext, mem) -> GuidanceOut:
        gamma = self.gamma(ctx.path, ctx.t, ctx.gamma_closest)
        target = ctx.path.point(gamma)
        theta_d = math.atan2(target[1] - ctx.cm[1], target[0] - ctx.cm[0])     # eqs. (57)-(58)
        return GuidanceOut(theta_d=theta_d, gamma=float(gamma))


@register
@dataclass(frozen=True)
class Lookahead(PointLOS):
    """gamma = gamma* + ``distance`` metres of arc length along the path (then eqs. 57-58)."""

    distance: float = param(0.5, "m", "look-ahead distance Delta along the path", gt=0.0)

    name = "lookahead"
    c_kernel = "lookahead"

    def gamma(self, path, t: float, gamma_closest: float) -> float:
        return path.lookahead(gamma_closest, self.distance)


@register
@dataclass(frozen=True)
class ConstantRate(PointLOS):
    """gamma(t) = gamma0 + rate * t (then eqs. 57-58)."""

    rate: float = param(0.1, "1/s", "d gamma / dt [path units per second]")
    gamma0: float = param(0.0, "-", "gamma at t = 0 [path units]")

    name = "rate"
    c_kernel = "rate"

    def gamma(self, path, t: float, gamma_closest: float) -> float:
        return self.gamma0 + self.rate * t
