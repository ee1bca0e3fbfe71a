"""The snake's state in the paper's coordinates, q = [q_1 ... q_{N-1}, theta_bar, p_x, p_y] (Sec. 2).

Conventions (see ``shared/CONVENTIONS.md``): links 1..N, link 1 the tail, link N the head; theta_i is the
absolute angle of link i (axis from its rear end to its front end, counter-clockwise from world x);
joint angles q_i = theta_i - theta_{i+1} (eq. 1); heading theta_bar = mean theta_i (eq. 2); CM p = mean of
the link CMs (eq. 5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snake_mj.params import ParameterError, SnakeParams

__all__ = ["SnakeState", "link_angles", "joint_angles_from_links", "heading_from_links",
           "link_positions", "tail_sum_matrix", "head_offset_coefficients"]


def _vector(name: str, value, size: int) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1) if np.ndim(value) else np.full(size, float(value))
    if arr.shape != (size,):
        raise ParameterError(name, value, f"an array of shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, value, "finite numbers")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class SnakeState:
    """Position and velocity of the snake in the paper's coordinates.

    Attributes:
        cm: (p_x, p_y), position of the centre of mass [m] (eq. 5).
        heading: theta_bar, mean of the link angles [rad] (eq. 2).
        joint_angles: (q_1 ... q_{N-1}) [rad] (eq. 1); q_i = theta_i - theta_{i+1}. Length fixes N.
        cm_velocity: (p_x', p_y') [m/s]; zero by default.
        heading_rate: theta_bar' [rad/s]; zero by default.
        joint_rates: (q_1' ... q_{N-1}') [rad/s]; zero by default.
    """

    cm: np.ndarray = field(default_factory=lambda: np.zeros(2))
    heading: float = 0.0
    joint_angles: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cm_velocity: np.ndarray | None = None
    heading_rate: float = 0.0
    joint_rates: np.ndarray | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.joint_angles, dtype=float).reshape(-1)
        n_joints = q.size
        if n_joints < 1:
            raise ParameterError("joint_angles", self.joint_angles, "at least one joint angle (N >= 2)")
        object.__setattr__(self, "joint_angles", _vector("joint_angles", q, n_joints))
        object.__setattr__(self, "cm", _vector("cm", self.cm, 2))
        object.__setattr__(self, "cm_velocity", _vector(
            "cm_velocity", np.zeros(2) if self.cm_velocity is None else self.cm_velocity, 2))
        object.__setattr__(self, "joint_rates", _vector(
            "joint_rates", np.zeros(n_joints) if self.joint_rates is None else self.joint_rates, n_joints))
        for name in ("heading", "heading_rate"):
            value = _vector(name, getattr(self, name), 1)
            object.__setattr__(self, name, float(value[0]))

    @property
    def n_links(self) -> int:
        return self.joint_angles.size + 1

    @classmethod
    def straight(cls, n_links: int, cm=(0.0, 0.0), heading: float = 0.0) -> SnakeState:
        """The snake at rest in the straight shape (all q_i = 0)."""
        return cls(cm=np.asarray(cm, float), heading=heading, joint_angles=np.zeros(n_links - 1))

    def q(self) -> np.ndarray:
        """The paper's generalized coordinates [q_1 .. q_{N-1}, theta_bar, p_x, p_y]."""
        return np.concatenate([self.joint_angles, [self.heading], self.cm])

    def qdot(self) -> np.ndarray:
        """The paper's generalized velocities [q_1' .. q_{N-1}', theta_bar', p_x', p_y']."""
        return np.concatenate([self.joint_rates, [self.heading_rate], self.cm_velocity])

    def __repr__(self) -> str:
        return (f"SnakeState(cm={self.cm.tolist()}, heading={self.heading:.6g}, "
                f"joint_angles={self.joint_angles.tolist()})")


def link_angles(heading, joint_angles) -> np.ndarray:
    """Absolute link angles theta_1..theta_N from theta_bar and q (eq. 7). Broadcasts over leading axes.

    theta_i = sum_{t=i}^{N-1} q_t + theta_bar - (1/N) sum_z z q_z.
    """
    q = np.asarray(joint_angles, float)
    n = q.shape[-1] + 1
    tail_sums = np.concatenate([np.cumsum(q[..., ::-1], axis=-1)[..., ::-1],
                                np.zeros(q.shape[:-1] + (1,))], axis=-1)
    z = np.arange(1, n)
    theta_n = np.asarray(heading, float) - (q * z).sum(axis=-1) / n
    return tail_sums + theta_n[..., None]


def tail_sum_matrix(n_links: int) -> np.ndarray:
    """T (N, N-1) with theta = T q + theta_N (eq. 1): T[i, t] = 1 for t >= i (0-based)."""
    return np.triu(np.ones((n_links, n_links - 1)))


def head_offset_coefficients(n_links: int, half_length) -> np.ndarray:
    """a_j (..., N) with head front end - CM = sum_j a_j e(theta_j), a_j = l (2j - 1) / N (eqs. 3, 5).

    ``half_length`` may be an array (one l per snake); the result then has a leading axis.
    """
    j = np.arange(1, n_links + 1)
    return np.asarray(half_length, float)[..., None] * (2 * j - 1) / n_links


def joint_angles_from_links(theta) -> np.ndarray:
    """q_i = theta_i - theta_{i+1} (eq. 1)."""
    theta = np.asarray(theta, float)
    return theta[..., :-1] - theta[..., 1:]


def heading_from_links(theta) -> np.ndarray:
    """theta_bar = mean of theta_i (eq. 2)."""
    return np.asarray(theta, float).mean(axis=-1)


def link_positions(cm, theta, half_length: float) -> np.ndarray:
    """CM positions (x_i, y_i) of links 1..N (eqs. 3, 6), shape (..., N, 2), given p and theta_i."""
    theta = np.asarray(theta, float)
    e = np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # (..., N, 2)
    # x_i - x_0 = 2l sum_{j<i} e_j + l e_i
    rel = 2.0 * half_length * (np.cumsum(e, axis=-2) - e) + half_length * e
    return rel - rel.mean(axis=-2, keepdims=True) + np.asarray(cm, float)[..., None, :]


def params_match_state(params: SnakeParams, state: SnakeState) -> None:
    if state.n_links != params.n_links:
        raise ParameterError("initial.joint_angles", state.joint_angles.tolist(),
                             f"{params.n_links - 1} joint angles for n_links = {params.n_links}")
