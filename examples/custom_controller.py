"""Plug your own pieces into snake-mj: a controller, a heading law, a gamma law and a path.

    python examples/custom_controller.py

Each part below is self-contained; the comments say which protocol it follows.
"""

import math
from dataclasses import dataclass

import numpy as np

from controllers import (JointGains, Offset, PathFollowingController, Serpenoid, joint_law,
                         pfl_terms, wrap_angle)
from snake_mj import SnakeParams, SnakeState, simulate
from snake_mj.paths import Slope


# 1. A controller is any callable (t, state) -> joint torques (N-1,), held for one control period.
#    state.dynamics() gives M, h and the friction for model-based designs; here: PFL + the joint law
#    tracking a serpenoid with a slowly growing offset (the snake turns one way).
def turning_gait(t: float, state) -> np.ndarray:
    gait, gains = Serpenoid(), JointGains()
    S, S_dot, S_ddot = gait(t, state.joint_angles.size)
    phi0 = 0.2 * min(t / 5.0, 1.0)
    vartheta = joint_law(gains, S + phi0, S_dot, S_ddot, state.joint_angles, state.joint_rates)
    return pfl_terms(state.dynamics()).torque(vartheta)        # eq. (21)


# 2. A heading law: reset(control_period) and __call__(ctx) -> Offset(phi0, phi0_dot, phi0_ddot).
#    ctx carries t, theta_d, heading, heading_rate, heading_error, q, q_dot, gait, joint_gains, pfl().
@dataclass
class BangBangHeading:
    """phi0 = -phi0_max sign(theta~) with a dead band (a deliberately crude law)."""

    phi0_max: float = 0.3
    dead_band: float = 0.05

    def reset(self, control_period: float) -> None:
        pass

    def __call__(self, ctx) -> Offset:
        e = ctx.heading_error
        return Offset(0.0 if abs(e) < self.dead_band else -math.copysign(self.phi0_max, e))


# 3. A gamma law: gamma(path, t, gamma_closest) -> gamma of the target point p_d(gamma) (eqs. 57-58).
@dataclass(frozen=True)
class ProportionalLookahead:
    """Look further ahead when far from the path."""

    base: float = 0.4
    gain: float = 0.5

    def gamma(self, path, t: float, gamma_closest: float) -> float:
        distance = self.base + self.gain * np.linalg.norm(path.point(gamma_closest))  # illustrative only
        return path.lookahead(gamma_closest, min(distance, 2.0))


# 4. A path: subclass snake_mj.paths.Path and implement point, tangent, project, arc_length and
#    lookahead (cross_track, normal and polyline come with the base class); snake_mj.paths.Straight is
#    the smallest example. Here: the paper's slope shifted up by 1 m, reusing Slope's geometry.
class ShiftedSlope(Slope):
    def point(self, gamma):
        return super().point(gamma) + np.array([0.0, 1.0])

    def project(self, p, gamma_hint=None):
        return super().project(np.asarray(p, float) - [0.0, 1.0], gamma_hint)


if __name__ == "__main__":
    params = SnakeParams()
    traj = simulate(params, turning_gait, 10.0, SnakeState.straight(4))
    print(f"turning gait: heading {traj.heading[0]:.3f} -> {traj.heading[-1]:.3f} rad")

    ctrl = PathFollowingController(ShiftedSlope(), BangBangHeading(), gamma_law=ProportionalLookahead())
    traj = simulate(params, ctrl, 30.0, SnakeState.straight(4, cm=(-3.0, -2.0)))
    print(f"bang-bang heading law: cross-track {traj.cross_track[0]:.2f} -> {traj.cross_track[-1]:.2f} m, "
          f"|theta~| {abs(wrap_angle(traj.heading_error[-1])):.3f} rad")
