"""Lateral undulation: the serpenoid joint reference (eq. 28) and the joint PD law (eq. 29)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snake_mj.params import check_finite, check_nonnegative, check_positive

__all__ = ["Serpenoid", "JointGains", "joint_law"]


@dataclass(frozen=True)
class Serpenoid:
    """S_i(t) = alpha sin(omega t + (i - 1) delta), i = 1..N-1 (eq. 28 without the offset phi0).

    Attributes:
        alpha: amplitude [rad] (paper Sec. 8: pi/6).
        omega: angular frequency [rad/s] (Sec. 8: 2 pi / 5).
        delta: phase shift between consecutive joints [rad] (Sec. 8: 2 pi / 9). delta > 0 sends the
            body wave from head to tail, so the snake moves toward its head.
    """

    alpha: float = math.pi / 6
    omega: float = 2 * math.pi / 5
    delta: float = 2 * math.pi / 9

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", check_nonnegative("alpha", self.alpha))
        object.__setattr__(self, "omega", check_finite("omega", self.omega))
        object.__setattr__(self, "delta", check_finite("delta", self.delta))

    def __call__(self, t: float, n_joints: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(S, S', S'') at time t, each (n_joints,)."""
        phase = self.omega * t + np.arange(n_joints) * self.delta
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
