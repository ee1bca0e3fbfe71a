"""Joint laws: from the joint reference q_ref (eq. 28) to the joint torques. A part of kind "joint".

A joint law is ``law(ctx) -> tau`` (N-1,) [N m], with ``ctx`` a ``JointContext``: the reference q_ref,
q_ref', q_ref'' (the gait plus the offset, eq. 28), the measured q, q', the controller's joint gains
(eq. 29) and ``pfl()``, the partially feedback linearized model at this state (eqs. 19-23). Stock laws:

* ``pfl`` (the default; the paper's): vartheta = q_ref'' + k_d (q_ref' - q') + k_p (q_ref - q) (eq. 29),
  then tau = Schur vartheta + offset (eq. 21), so that q'' = vartheta exactly (eq. 22a) and the error
  obeys q~'' + k_d q~' + k_p q~ = 0 (eq. 30). The gains are the controller's ``JointGains`` (the
  scenario's ``k_p``, ``k_d``) [1/s^2, 1/s]. Stiff: whatever pushes on the body, the joints follow the
  reference.
* ``pd`` (compliant, model-free; not in the paper): tau = sat(k_p (q_ref - q) + k_d (q_ref' - q')), each
  torque clipped to [-torque_limit, torque_limit] (no clipping when torque_limit = 0), with its own gains
  in N m/rad and N m s/rad. A servo of this kind gives way where the body is pushed, as the compliant
  joints of obstacle-aided locomotion do (Transeth et al. 2008; Liljebäck et al. 2010).
* ``directional`` (contact-aware; compliant where an obstacle jams the body, stiff where it pushes it
  on): the ``pd`` servo with the stiffness of joint i scaled by the contacts of its two links i and i+1
  (the last completed step's, ``snake_mj.contacts``):

      s_i = (F_i + F_{i+1}) . e(theta_bar),    k_i = k_p (1 + a tanh(s_i / F_0)),
      tau_i = sat(k_i (q_ref,i - q_i) + k_d (q_ref,i' - q_i')),

  F_j the total contact force on link j (world axes), e(theta_bar) = (cos theta_bar, sin theta_bar) the
  direction the snake moves in (toward its head), 0 <= a < 1, F_0 > 0 a force scale. A push-point that
  pushes the body forward (s_i > 0) is resisted (k_i up to (1 + a) k_p) so the body keeps pushing on it; an
  obstacle that holds the body back (s_i < 0) is given way to (k_i down to (1 - a) k_p); without contacts
  it is ``pd``. The idea is the *directional compliance* of Wang, Whitman, Travers and Choset (ACC 2020:
  "modulates the effective stiffness of the robot so that it conforms to the terrain in some directions
  and resists in others") and the propulsion-or-jam distinction of Liljebäck, Pettersen and Stavdahl (ICRA
  2009: measured contact forces used "to maintain propulsion while simultaneously preventing the snake
  robot from being jammed"). Only their abstracts could be read here: the equations above are this
  project's own, not theirs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .gait import JointGains, joint_law
from .parts import Part, param, register

__all__ = ["CompliantPD", "DirectionalCompliance", "JointContext", "JointLaw", "PFLJointLaw"]


@dataclass(frozen=True)
class JointContext:
    """What a joint law may read at one control instant (arrays (N-1,)).

    Attributes:
        t: time [s].
        q_ref, q_ref_dot, q_ref_ddot: the joint reference and its derivatives (eq. 28) [rad, rad/s, rad/s^2].
        q, q_dot: the measured joint angles and rates [rad, rad/s].
        joint_gains: the controller's ``JointGains`` (eq. 29).
        pfl: ``pfl() -> controllers.pfl.PFLTerms`` at this state (computed once, on demand).
        contacts: the contacts of the last completed step (``snake_mj.contacts.Contacts``: per link
            ``force`` (N, 2), ``normal``, ...), or None where the loop gives none (no obstacles, or the
            controller in C).
        heading: theta_bar [rad] (eq. 2).
    """

    t: float
    q_ref: np.ndarray
    q_ref_dot: np.ndarray
    q_ref_ddot: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    joint_gains: JointGains
    pfl: Callable[[], Any]
    contacts: Any = None
    heading: float = float("nan")


class JointLaw(Part):
    """Base of the joint laws: ``__call__(ctx: JointContext) -> tau`` (N-1,) [N m]."""

    kind = "joint"

    def __call__(self, ctx: JointContext) -> np.ndarray:
        raise NotImplementedError


@register
@dataclass(frozen=True)
class PFLJointLaw(JointLaw):
    """The paper's joint law (29) through partial feedback linearization (21) (the default).

    Its gains are the controller's ``JointGains`` (k_p [1/s^2], k_d [1/s]; the scenario's top-level keys)."""

    name = "pfl"
    c_kernel = "pfl"

    def __call__(self, ctx: JointContext) -> np.ndarray:
        vartheta = joint_law(ctx.joint_gains, ctx.q_ref, ctx.q_ref_dot, ctx.q_ref_ddot, ctx.q, ctx.q_dot)  # (29)
        return ctx.pfl().torque(vartheta)                                                              # (21)


@register
@dataclass(frozen=True)
class CompliantPD(JointLaw):
    """tau = sat(k_p (q_ref - q) + k_d (q_ref' - q')), |tau_i| <= torque_limit (0: unlimited)."""

    name = "pd"
    c_kernel = "pd"
    k_p: float = param(2.0, "N m/rad", "joint stiffness", gt=0.0)
    k_d: float = param(0.05, "N m s/rad", "joint damping", ge=0.0)
    torque_limit: float = param(0.0, "N m", "torque bound of each joint (0: none)", ge=0.0)

    def __call__(self, ctx: JointContext) -> np.ndarray:
        tau = self.k_p * (ctx.q_ref - ctx.q) + self.k_d * (ctx.q_ref_dot - ctx.q_dot)
        if self.torque_limit > 0.0:
            tau = np.clip(tau, -self.torque_limit, self.torque_limit)
        return tau


@register
@dataclass(frozen=True)
class DirectionalCompliance(JointLaw):
    """Contact-aware servo: stiff where a peg pushes the body on, compliant where one holds it back.

    The equations are in the module docstring (this project's own). No C kernel: it reads the contacts,
    which the C stack does not have; a controller with it runs in Python."""

    name = "directional"
    k_p: float = param(2.0, "N m/rad", "joint stiffness without contacts", gt=0.0)
    k_d: float = param(0.05, "N m s/rad", "joint damping", ge=0.0)
    gain: float = param(0.8, "-", "a: the stiffness ranges over (1 -+ a) k_p", ge=0.0, lt=1.0)
    force_scale: float = param(1.0, "N", "F_0: the push that changes the stiffness by a tanh(1)", gt=0.0)
    torque_limit: float = param(0.0, "N m", "torque bound of each joint (0: none)", ge=0.0)

    def stiffness(self, ctx: JointContext) -> np.ndarray:
        """k_i (N-1,) [N m/rad] from the contacts of links i and i+1 along e(theta_bar)."""
        nj = ctx.q.shape[0]
        contacts = ctx.contacts
        if contacts is None:
            return np.full(nj, self.k_p)
        along = np.asarray(contacts.force, float) @ np.array([np.cos(ctx.heading), np.sin(ctx.heading)])
        s = along[:-1] + along[1:]
        return self.k_p * (1.0 + self.gain * np.tanh(s / self.force_scale))

    def __call__(self, ctx: JointContext) -> np.ndarray:
        tau = self.stiffness(ctx) * (ctx.q_ref - ctx.q) + self.k_d * (ctx.q_ref_dot - ctx.q_dot)
        if self.torque_limit > 0.0:
            tau = np.clip(tau, -self.torque_limit, self.torque_limit)
        return tau
