"""Collocated partial feedback linearization (paper eqs. 17-22) from MuJoCo's M and h.

Split the dofs into actuated a (the joints q_1..q_{N-1}) and unactuated u (the root's x, y, yaw).
With M qacc + h = B tau (h = qfrc_bias - tau_f: Coriolis, centrifugal and friction), eq. (18) gives
qacc_u = -M_uu^{-1} (h_u + M_ua qacc_a) (eq. 19), and the input (eq. 21)

    tau = (M_aa - M_au M_uu^{-1} M_ua) vartheta + h_a - M_au M_uu^{-1} h_u

makes qacc_a = vartheta exactly (eq. 22a). Collocated PFL does not depend on how the unactuated
coordinates are chosen, so MuJoCo's root coordinates give the same tau as the paper's (theta_bar, p).
The heading theta_bar = w . q is linear in the coordinates, hence (eq. 23b)

    theta_bar'' = f_N + beta . vartheta,  f_N = -w_u^T M_uu^{-1} h_u,  beta = w_a - M_au M_uu^{-1} w_u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PFLTerms", "pfl_terms"]


@dataclass(frozen=True, eq=False)
class PFLTerms:
    """The partially feedback linearized model (eqs. 21-23) at one state.

    Attributes:
        schur: M_aa - M_au M_uu^{-1} M_ua, (N-1, N-1) (eq. 21).
        offset: h_a - M_au M_uu^{-1} h_u, (N-1,) (eq. 21).
        f_n: f_N, drift of the heading acceleration (eq. 22b) [rad/s^2].
        beta: beta_i, (N-1,), input gains of the heading acceleration (eq. 22b) [-].
    """

    schur: np.ndarray
    offset: np.ndarray
    f_n: float
    beta: np.ndarray

    def torque(self, vartheta: np.ndarray) -> np.ndarray:
        """Joint torques (eq. 21) that give qacc_a = vartheta (eq. 22a)."""
        return self.schur @ vartheta + self.offset


def pfl_terms(dynamics) -> PFLTerms:
    """PFL terms (eqs. 19-23) from a ``snake_mj.Dynamics`` (M, h, index sets, heading weights).

    M_uu is 3x3 and well conditioned (its diagonal holds N m, N m and the chain's inertia), so its
    inverse is formed once, by cofactors, and reused for the four products.
    """
    ix_aa, ix_au, ix_uu = dynamics.blocks
    M, h, w = dynamics.mass_matrix, dynamics.bias, dynamics.heading_weights
    a, u = dynamics.actuated, dynamics.unactuated
    M_au = M[ix_au]
    M_uu_inv = _inv_spd3(M[ix_uu]) if len(u) == 3 else np.linalg.inv(M[ix_uu])
    G = M_au @ M_uu_inv                       # M_au M_uu^{-1}
    h_u, w_u = h[u], w[u]
    return PFLTerms(schur=M[ix_aa] - G @ M_au.T,
                    offset=h[a] - G @ h_u,
                    f_n=-float(w_u @ (M_uu_inv @ h_u)),
                    beta=w[a] - G @ w_u)


def _inv_spd3(m: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive definite 3x3 matrix by cofactors (cheaper than LAPACK here)."""
    (a, b, c), (_, d, e), (_, _, f) = m.tolist()
    A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
    det = a * A + b * B + c * C
    if not det > 0.0:
        raise np.linalg.LinAlgError(f"M_uu is not positive definite (det = {det})")
    D, E, F = a * f - c * c, b * c - a * e, a * d - b * b
    return np.array([[A, B, C], [B, D, E], [C, E, F]]) / det
