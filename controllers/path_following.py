"""The paper's controller stack, end to end: guidance -> heading law -> gait + joint law -> PFL.

At each control instant t, from the observed state:

1. guidance (57)-(58) gives theta_d, and the heading error theta~ = wrap(theta_d - theta_bar);
2. the heading law gives the offset phi0 and its derivatives (eqs. 32-40, or another law);
3. the joint reference q_ref = S(t) + phi0 (eq. 28) and the joint law give vartheta (eq. 29);
4. partial feedback linearization turns vartheta into joint torques (eq. 21) from mj_fullM, qfrc_bias
   and the generalized friction.

The controller is pure in the sense of this project: it reads the observation (and the dynamics the
plant computes on request), keeps only its own filter states, never logs and never steps. After each
call ``last`` holds a ``ControlInfo`` with the internal signals, for the simulation loop to record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.gait import JointGains, Serpenoid, joint_law
from controllers.guidance import LineOfSight
from controllers.heading import SaturatedHeadingPD, wrap_angle
from controllers.pfl import pfl_terms

__all__ = ["ControlInfo", "HeadingContext", "PathFollowingController", "GaitController"]


@dataclass(frozen=True, eq=False)
class ControlInfo:
    """Internal signals of one control step (all NaN where a controller does not define them)."""

    q_ref: np.ndarray
    phi0: float
    theta_d: float
    heading_error: float
    cross_track: float
    gamma: float = math.nan
    sum_beta: float = math.nan
    phi0_demanded: float = math.nan


@dataclass(frozen=True, eq=False)
class HeadingContext:
    """What a heading law may read at one control instant."""

    t: float
    theta_d: float
    heading: float
    heading_rate: float
    heading_error: float
    q: np.ndarray
    q_dot: np.ndarray
    gait: tuple[np.ndarray, np.ndarray, np.ndarray]
    joint_gains: JointGains
    pfl: object  # callable () -> PFLTerms, evaluated on demand


class PathFollowingController:
    """Path following with the serpenoid gait, a heading law, LOS guidance and PFL (Secs. 5-7).

    Args:
        path: a ``snake_mj.paths.Path``.
        heading_law: ``SaturatedHeadingPD()`` (default), ``PaperHeadingLaw()`` or ``ZeroOffset()``.
        gait: ``Serpenoid`` (Sec. 8 numbers by default).
        joint_gains: ``JointGains`` (k_p = 500, k_d = 200).
        gamma_law: ``Lookahead(0.5)`` (default) or ``ConstantRate``.
    """

    def __init__(self, path, heading_law=None, gait: Serpenoid | None = None,
                 joint_gains: JointGains | None = None, gamma_law=None):
        self.path = path
        self.heading_law = heading_law if heading_law is not None else SaturatedHeadingPD()
        self.gait = gait if gait is not None else Serpenoid()
        self.joint_gains = joint_gains if joint_gains is not None else JointGains()
        self.guidance = LineOfSight(path, gamma_law)
        self.last: ControlInfo | None = None

    def reset(self, control_period: float) -> None:
        """Called by the simulation before the first step."""
        self.heading_law.reset(control_period)
        self.guidance.reset()
        self.last = None

    def __call__(self, t: float, obs) -> np.ndarray:
        q, q_dot = obs.joint_angles, obs.joint_rates
        guide = self.guidance(t, obs.cm)
        heading_error = float(wrap_angle(guide.theta_d - obs.heading))
        gait = self.gait(t, q.size)
        cache: list = []

        def pfl():
            if not cache:
                cache.append(pfl_terms(obs.dynamics()))
            return cache[0]

        ctx = HeadingContext(t=t, theta_d=guide.theta_d, heading=obs.heading,
                             heading_rate=obs.heading_rate, heading_error=heading_error, q=q,
                             q_dot=q_dot, gait=gait, joint_gains=self.joint_gains, pfl=pfl)
        off = self.heading_law(ctx)
        S, S_dot, S_ddot = gait
        q_ref = S + off.phi0                                         # eq. (28)
        vartheta = joint_law(self.joint_gains, q_ref, S_dot + off.phi0_dot, S_ddot + off.phi0_ddot,
                             q, q_dot)                                # eq. (29)
        tau = pfl().torque(vartheta)                                 # eq. (21)
        self.last = ControlInfo(q_ref=q_ref, phi0=off.phi0, theta_d=guide.theta_d,
                                heading_error=heading_error, cross_track=guide.cross_track,
                                gamma=guide.gamma, sum_beta=off.sum_beta,
                                phi0_demanded=off.phi0_demanded)
        return tau


class GaitController:
    """The serpenoid gait with a constant offset phi0 under the joint law and PFL (no guidance)."""

    def __init__(self, gait: Serpenoid | None = None, joint_gains: JointGains | None = None,
                 phi0: float = 0.0):
        self.gait = gait if gait is not None else Serpenoid()
        self.joint_gains = joint_gains if joint_gains is not None else JointGains()
        self.phi0 = float(phi0)
        self.last: ControlInfo | None = None

    def reset(self, control_period: float) -> None:
        self.last = None

    def __call__(self, t: float, obs) -> np.ndarray:
        S, S_dot, S_ddot = self.gait(t, obs.joint_angles.size)
        q_ref = S + self.phi0
        vartheta = joint_law(self.joint_gains, q_ref, S_dot, S_ddot, obs.joint_angles, obs.joint_rates)
        self.last = ControlInfo(q_ref=q_ref, phi0=self.phi0, theta_d=math.nan, heading_error=math.nan,
                                cross_track=math.nan)
        return pfl_terms(obs.dynamics()).torque(vartheta)
