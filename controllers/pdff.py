"""The saturated PD offset law with the path's turn fed forward through the averaged model.

``FeedforwardPD`` (``"pd-ff"``), a baseline for the laws with a curvature feed-forward: the PD law of
``controllers.heading`` (``"pd"``) plus the offset that, on the averaged model (``controllers.averaged``),
turns the snake at the guidance's theta_d'::

    phi0 = -sat_{phi0_max}(k_p theta~ - k_d theta_bar' + c_ff theta_d'),   c_ff = 1 / (|g| v_bar)

with g = -lambda_2 / lambda_1 the averaged model's turn gain and v_bar its mean speed (the steady turn
rate of a constant offset is g v_bar phi0, this project's sign: a positive offset turns clockwise), and
theta_d' the guidance's feed-forward (0 where it gives none, NaN). For the paper's robot and gait
c_ff = 2.565 s, the same as the cascaded law's lambda_1 / (lambda_2 v_bar) on theta_ref'. Not from a
source: the PD law with the feed-forward a reviewer would ask for beside the cascaded law's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .averaged import averaged_model
from .heading import HeadingLaw, Offset
from .parts import param, register
from snake_mj.params import ParameterError

__all__ = ["FeedforwardPD"]


@register
@dataclass(frozen=True)
class FeedforwardPD(HeadingLaw):
    """phi0 = -sat(k_p theta~ - k_d theta_bar' + c_ff theta_d'), c_ff = 1 / (|g| v_bar); see the module
    docstring."""

    k_p: float = param(0.6, "rad/rad", "gain on the heading error", gt=0.0)
    k_d: float = param(0.0, "s", "gain on -theta_bar'", ge=0.0)
    phi0_max: float = param(math.pi / 4, "rad", "saturation of |phi0|", gt=0.0)

    name = "pd-ff"
    c_kernel = "pd_ff"

    def feedforward_gain(self, setup) -> float:
        """c_ff = 1 / (|g| v_bar) [s] of the averaged model of ``setup.robot`` and ``setup.gait``."""
        model = averaged_model(setup.robot, setup.gait)
        g = model.turn_gain * model.speed
        if not (math.isfinite(g) and g < 0):
            raise ParameterError(self.qualified("k_p"), self.k_p, "a robot and gait whose averaged model turns "
                                 f"the snake the law's way (turn gain times speed {g:.4g} 1/(s rad), needs < 0)")
        return -1.0 / g

    def c_params(self, setup) -> list[float]:
        """What the kernel reads: k_p, k_d, phi0_max, c_ff."""
        return [self.k_p, self.k_d, self.phi0_max, self.feedforward_gain(setup)]

    def init(self, setup) -> list:
        """[c_ff]."""
        return [self.feedforward_gain(setup)]

    def __call__(self, ctx, mem: list) -> Offset:
        rate = ctx.theta_d_dot if math.isfinite(ctx.theta_d_dot) else 0.0
        demand = self.k_p * ctx.heading_error - self.k_d * ctx.heading_rate + mem[0] * rate
        return Offset(-min(max(demand, -self.phi0_max), self.phi0_max), phi0_demanded=-demand)
