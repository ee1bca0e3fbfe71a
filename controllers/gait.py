"""Gaits (the body wave of the joint reference, eq. 28) and the joint PD law (eq. 29).

A gait is a part of kind "gait" (``controllers.parts``): ``gait(t, n_joints) -> (S, S', S'')``, the
joint reference without the offset, q_ref = S(t) + phi0 (eq. 28), and its first two time derivatives.
Gaits are functions of time only (no memory).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .parts import Part, param, register
from snake_mj.params import check_positive

__all__ = ["Gait", "Serpenoid", "JointGains", "joint_law"]


class Gait(Part):
    """Base of the gaits: ``__call__(t, n_joints) -> (S, S', S'')``, each (n_joints,), [rad, rad/s,
    rad/s^2]."""

    kind = "gait"

    def __call__(self, t: float, n_joints: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError


@register
@dataclass(frozen=True)
class Serpenoid(Gait):
    """S_i(t) = alpha sin(omega t + (i - 1) delta + phase), i = 1..N-1 (eq. 28 without the offset phi0).

    Attributes:
        alpha: amplitude [rad] (paper Sec. 8: pi/6).
        omega: angular frequency [rad/s] (Sec. 8: 2 pi / 5).
        delta: phase shift between consecutive joints [rad] (Sec. 8: 2 pi / 9). delta > 0 sends the
            body wave from head to tail, so the snake moves toward its head.
        phase: the wave's phase at t = 0 [rad] (the paper: 0).
    """

    alpha: float = param(math.pi / 6, "rad", "amplitude", ge=0.0, eq="eq. (28), Sec. 8")
    omega: float = param(2 * math.pi / 5, "rad/s", "angular frequency", eq="eq. (28), Sec. 8")
    delta: float = param(2 * math.pi / 9, "rad", "phase shift between consecutive joints",
                         eq="eq. (28), Sec. 8")
    phase: float = param(0.0, "rad", "phase of the wave at t = 0 (0 in the paper; the benchmark draws it "
                         "per seeded start)")

    name = "serpenoid"
    c_kernel = "serpenoid"

    def __call__(self, t: float, n_joints: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(S, S', S'') at time t, each (n_joints,)."""
        phase = self.omega * t + np.arange(n_joints) * self.delta + self.phase
        s, c = np.sin(phase), np.cos(phase)
        a, w = self.alpha, self.omega
        return a * s, a * w * c, -a * w * w * s


@dataclass(frozen=True)
class JointGains:
    """Gains of the joint law (eq. 29): k_p [1/s^2], k_d [1/s] (Sec. 8: 500, 200)."""

    k_p: float = 500.0
    k_d: float = 200.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_p", check_positive("k_p", self.k_p))
        object.__setattr__(self, "k_d", check_positive("k_d", self.k_d))


def joint_law(gains: JointGains, q_ref, q_ref_dot, q_ref_ddot, q, q_dot) -> np.ndarray:
    """vartheta = q_ref'' + k_d (q_ref' - q') + k_p (q_ref - q) (eq. 29).

    With q_a'' = vartheta (eq. 22a) the error q~ = q_ref - q obeys q~'' + k_d q~' + k_p q~ = 0 (eq. 30).
    """
    return q_ref_ddot + gains.k_d * (q_ref_dot - q_dot) + gains.k_p * (q_ref - q)
