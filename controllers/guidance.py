"""Line-of-sight guidance (eqs. 57-58) and the law for the path variable gamma, which the paper leaves open.

theta_d = atan2(p_yd(gamma) - p_y, p_xd(gamma) - p_x) (eqs. 57-58): the snake heads for the point
p_d(gamma). The paper does not say how gamma evolves; two explicit laws are offered:

* ``Lookahead(distance)`` (default, distance Delta = 0.5 m): gamma is the CM's closest point on the path,
  advanced by Delta metres of arc length. Far from the path the snake heads almost straight at it; on the
  path it heads along the tangent.
* ``ConstantRate(rate, gamma0)``: gamma(t) = gamma0 + rate t, a target that moves at a fixed pace.

The cross-track error e is the signed distance from the CM to its closest point on the path (positive to
the left of the direction of increasing gamma), whatever the gamma law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snake_mj.params import check_finite, check_positive

__all__ = ["Guidance", "Lookahead", "ConstantRate", "LineOfSight"]


@dataclass(frozen=True)
class Guidance:
    """theta_d [rad], the path variable gamma, the target p_d(gamma) [m], the cross-track error e [m]
    and the closest point's gamma."""

    theta_d: float
    gamma: float
    target: np.ndarray
    cross_track: float
    gamma_closest: float


@dataclass(frozen=True)
class Lookahead:
    """gamma = closest point of the path to the CM, plus ``distance`` metres of arc length."""

    distance: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "distance", check_positive("lookahead", self.distance))

    def gamma(self, path, t: float, gamma_closest: float) -> float:
        return path.lookahead(gamma_closest, self.distance)


@dataclass(frozen=True)
class ConstantRate:
    """gamma(t) = gamma0 + rate * t [path units, path units per second]."""

    rate: float = 0.1
    gamma0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate", check_finite("gamma_rate", self.rate))
        object.__setattr__(self, "gamma0", check_finite("gamma0", self.gamma0))

    def gamma(self, path, t: float, gamma_closest: float) -> float:
        return self.gamma0 + self.rate * t


class LineOfSight:
    """Guidance law (57)-(58) on ``path`` with a gamma law (``Lookahead`` by default)."""

    def __init__(self, path, gamma_law=None):
        self.path = path
        self.gamma_law = gamma_law if gamma_law is not None else Lookahead()
        self._hint: float | None = None

    def reset(self) -> None:
        self._hint = None

    def __call__(self, t: float, cm: np.ndarray) -> Guidance:
        gamma_c, e = self.path.cross_track(cm, self._hint)
        self._hint = gamma_c
        gamma = self.gamma_law.gamma(self.path, t, gamma_c)
        target = np.asarray(self.path.point(gamma), float)
        d = target - cm                                  # (p~_x, p~_y), eq. (58)
        theta_d = math.atan2(d[1], d[0])                 # eq. (57)
        return Guidance(theta_d=theta_d, gamma=gamma, target=target, cross_track=float(e),
                        gamma_closest=float(gamma_c))
