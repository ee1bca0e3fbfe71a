"""Plug your own pieces into snake-mj: a controller, a heading law, a guidance law and a path.

    python examples/custom_controller.py

Each part below is self-contained; the comments say which protocol it follows (docs/architecture.md).
"""

import math
from dataclasses import dataclass

import numpy as np

from snake_mj.controllers import (Guidance, GuidanceOut, HeadingLaw, JointGains, Offset, PathFollowingController,
                         Serpenoid, joint_law, param, pfl_terms, register, wrap_angle)
from snake_mj.controllers.paths import Slope
from snake_mj import SnakeParams, SnakeState, simulate


# 1. A controller is any callable (t, state) -> joint torques (N-1,), held for one control period.
#    state.dynamics() gives M, h and the friction for model-based designs; here: PFL + the joint law
#    tracking a serpenoid with a slowly growing offset (the snake turns one way). It runs in Python.
def turning_gait(t: float, state) -> np.ndarray:
    gait, gains = Serpenoid(), JointGains()
    S, S_dot, S_ddot = gait(t, state.joint_angles.size)
    phi0 = 0.2 * min(t / 5.0, 1.0)
    vartheta = joint_law(gains, S + phi0, S_dot, S_ddot, state.joint_angles, state.joint_rates)
    return pfl_terms(state.dynamics()).torque(vartheta)        # eq. (21)


# 2. A heading law: a frozen dataclass with typed parameters and __call__(ctx, mem) -> Offset.
#    ctx carries t, theta_d, heading, heading_rate, heading_error, cross_track, q, q_dot, gait, joint_gains,
#    robot and pfl() (the PFL terms, with beta and f_N of eq. 22b). Registered, it is selectable by name.
@register
@dataclass(frozen=True)
class BangBangHeading(HeadingLaw):
    """phi0 = -phi0_max sign(theta~) with a dead band (a deliberately crude law)."""

    name = "bang_bang"
    phi0_max: float = param(0.3, "rad", "|phi0| outside the dead band", gt=0.0)
    dead_band: float = param(0.05, "rad", "|theta~| below which phi0 = 0", ge=0.0)

    def __call__(self, ctx, mem=None) -> Offset:
        e = ctx.heading_error
        return Offset(0.0 if abs(e) < self.dead_band else -math.copysign(self.phi0_max, e))


# 3. A guidance law: __call__(ctx, mem) -> GuidanceOut(theta_d, gamma). ctx has the CM, the path, the CM's
#    closest path point gamma_closest and the cross-track error. With state, init(setup) returns memory.
@register
@dataclass(frozen=True)
class ProportionalLookahead(Guidance):
    """Look further ahead when far from the path: Delta = base + gain |e| (at most 2 m)."""

    name = "proportional_lookahead"
    base: float = param(0.4, "m", "the look-ahead on the path", gt=0.0)
    gain: float = param(0.5, "-", "extra look-ahead per metre of cross-track error", ge=0.0)

    def __call__(self, ctx, mem=None) -> GuidanceOut:
        gamma = ctx.path.lookahead(ctx.gamma_closest, min(self.base + self.gain * abs(ctx.cross_track), 2.0))
        x, y = ctx.path.point(gamma)
        return GuidanceOut(theta_d=math.atan2(y - ctx.cm[1], x - ctx.cm[0]), gamma=gamma)


# 4. A path: subclass controllers.paths.Path (pure geometry: point, tangent, project, arc_length,
#    lookahead; cross_track, normal, curvature and polyline come with the base class);
#    controllers.paths.Straight is the smallest example. Here: the paper's slope shifted up by 1 m,
#    reusing Slope's geometry. (A subclass does not inherit its parent's C kernel: it runs in Python.)
@register
@dataclass(frozen=True)
class ShiftedSlope(Slope):
    name = "shifted_slope"

    def point(self, gamma):
        return super().point(gamma) + np.array([0.0, 1.0])

    def project(self, p, gamma_hint=None):
        return super().project(np.asarray(p, float) - [0.0, 1.0], gamma_hint)


if __name__ == "__main__":
    params = SnakeParams()
    traj = simulate(params, turning_gait, 10.0, SnakeState.straight(4))
    print(f"turning gait: heading {traj.heading[0]:.3f} -> {traj.heading[-1]:.3f} rad "
          f"({traj.controller_backend})")

    ctrl = PathFollowingController(ShiftedSlope(), BangBangHeading(), guidance=ProportionalLookahead())
    traj = simulate(params, ctrl, 30.0, SnakeState.straight(4, cm=(-3.0, -2.0)))
    print(f"bang-bang heading law: cross-track {traj.cross_track[0]:.2f} -> {traj.cross_track[-1]:.2f} m, "
          f"|theta~| {abs(wrap_angle(traj.heading_error[-1])):.3f} rad ({traj.controller_backend})")
