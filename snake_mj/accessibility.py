"""Numerical accessibility-rank test of the angular subsystem (paper Sec. 3, Theorem I; Sec. 6, Remark 2).

State and coordinates
---------------------
The angular subsystem (23a)-(23b) is second order. It is written here in first-order form on the state

    x = (q_a, theta, q_a', theta')  in R^{2N},   q_a = (q_1 .. q_{N-1}),  theta = theta_bar (eq. 2),

i.e. ``x[:N-1]`` joint angles, ``x[N-1]`` heading, ``x[N:2N-1]`` joint rates, ``x[2N-1]`` heading rate.
The input is the PFL input vartheta (eq. 21): q_a'' = vartheta (23a), theta'' = f_N + beta . vartheta (23b).

How the paper's notation is read
--------------------------------
Sec. 3 writes the fields as f = sum q_i' d/dq_i + theta' d/dtheta and g_i = d/dq_i + beta_i d/dtheta. The
control enters the *accelerations*, so in the first-order form the control field of vartheta_i is

    g_i = d/dq_i' + beta_i(q_a) d/dtheta'          (components (0, 0, e_i, beta_i))

and the drift is f = sum q_i' d/dq_i + theta' d/dtheta + f_N d/dtheta' (components (q_a', theta', 0, f_N)).
We read the paper's d/dq_i, d/dtheta in g_i (and d/dtheta~ on l_1, on beta_i in Remark 2 and after (41))
as the velocity directions d/dq_i', d/dtheta' (d/dtheta~'); with the literal position reading the
control-affine system would not be the one of eq. (23).

Cases (``accessibility_rank(case, ...)``)
-----------------------------------------
* ``"theorem1"``: (23a)-(23b) with f_N = 0 (Theorem I). Drift f = (q_a', theta', 0, 0),
  g_i = (0, 0, e_i, beta_i(q_a)).
* ``"theorem1_fn"``: as above but with the physical f_N(q, q') of the MuJoCo plant (Coriolis, centrifugal
  and friction terms, eq. 22b). (23a)-(23b) is not a closed system then: friction couples theta'' to the
  CM velocity, so the CM position and velocity are frozen at the values of the given state. Measured:
  the paper's families then span only 2(N-1) directions. The brackets [g_j, [f, g_i]] are vertical lifts
  of symmetric products, and the Coriolis part of f_N cancels their theta' component (friction is linear
  in the velocities and does not enter them); without friction the angular momentum about the CM is
  conserved, so no bracket can leave its level set. ``extra=True`` adds [f, [f, g_i]] and
  [[f, g_i], [f, g_j]]: rank 2N-1 without friction (the missing direction is dL), 2N with friction.
* ``"remark2"``: the closed loop (39). The heading law has cancelled every beta term, so g_i = d/dq_i'
  only; the drift is f = (q_a', theta', 0, l_1) with the heading error dynamics
  l_1 = theta_d'' + k_theta_d (theta_d' - theta') + k_theta_p (theta_d - theta) + Phi_f, where theta_d and
  its derivatives and Phi_f are treated as exogenous signals frozen at the evaluation time (Remark 2 writes
  l_1 as a function of theta_bar, theta~' and t only, independent of q_a, q_a'). We keep the state in
  theta (not theta~ = theta_d - theta): for a frozen theta_d that is an affine change of coordinates and
  does not change any rank. With this drift the span {d/dq_i, d/dq_i'} is invariant under f and all g_i,
  so every bracket of any depth lies in it: rank 2(N-1).
* ``"eq41"``: eqs. (40)-(41) with epsilon > 0: g_i = d/dq_i' + (epsilon / (1 + epsilon)) beta_i d/dtheta',
  drift as in ``"remark2"``. (In theta~ = theta_d - theta coordinates the beta component changes sign; the
  paper prints +; the rank is the same.)

Brackets and numerics
---------------------
Lie brackets use [X, Y](x) = DY(x) X(x) - DX(x) Y(x). Each bracket is a function built recursively from
its two arguments; DY(x) X(x) is the directional derivative d/ds Y(x + s X(x)) at s = 0, computed by
central differences along the unit direction X/|X|_inf with Richardson extrapolation (steps h, h/2, h/4,
which removes the h^2 and h^4 error terms; h = 5e-2 by default). Rounding is amplified by about 1/h per
nesting level, so a fairly large h with extrapolation is more accurate here than a small one.
beta(q_a) comes from MuJoCo (``Plant`` + ``pfl_terms``) and is cached per exact q_a, which makes
derivatives along directions without a q_a component (all g_i) free.
The fields are stacked as columns of a 2N x K matrix; its rank is the number of singular values above
``rtol`` times the largest (``rtol`` = 1e-6 by default), and ``RankResult`` reports the singular values,
the gap between the smallest kept and the largest dropped one, and the margins to the threshold.

The paper's bracket families are g_i, [f, g_i], [g_i0, [f, g_j0]], [f, [g_i0, [f, g_j0]]] (proof of
Theorem I). For case ``"theorem1"`` they give, in closed form (used in the tests),

    [f, g_i]               = (-e_i, -beta_i, 0, Dbeta_i . q_a')
    [g_j, [f, g_i]]        = (0, 0, 0, s_ij),     s_ij = d beta_i/d q_j + d beta_j/d q_i
    [f, [g_j, [f, g_i]]]   = (0, -s_ij, 0, Ds_ij . q_a')

so the paper's families span R^{2N} exactly where the symmetric part of D beta is non-zero. In the
straight shape D beta = 0 (beta is even in q_a by the mirror symmetry), so these families give only rank
2(N-1) at rest and 2N-1 with q_a' != 0 there; ``extended=True`` adds
[g_k, [f, [g_j, [f, g_i]]]] = (0, 0, 0, d s_ij/d q_k) and [f, [g_k, [f, [g_j, [f, g_i]]]]], which restore
rank 2N wherever the second derivatives of beta do not vanish (in particular in the straight shape).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from snake_mj.controllers.pfl import pfl_terms
from snake_mj.model import build_model
from snake_mj.params import ParameterError, SnakeParams, check_positive
from snake_mj.plant import Plant
from snake_mj.state import SnakeState

__all__ = ["CASES", "RankResult", "AngularFields", "BetaFunction", "accessibility_rank", "angular_fields",
           "directional_derivative", "lie_bracket", "numerical_rank", "paper_brackets", "state_vector"]

CASES = ("theorem1", "theorem1_fn", "remark2", "eq41")

VectorField = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class RankResult:
    """The outcome of a rank test.

    Attributes:
        rank: numerical rank of the stacked fields (singular values > rtol * largest).
        dimension: 2N, the dimension of the state space.
        singular_values: all min(2N, K) singular values, descending.
        fields_used: names of the K fields, in column order.
        rtol: the relative threshold.
        gap: s[rank-1] / s[rank], the ratio of the smallest kept to the largest dropped singular value
            (inf when nothing is dropped or the dropped one is exactly 0).
        margin: s[rank-1] / (rtol s[0]), how far the smallest kept value is above the threshold.
        matrix: the 2N x K matrix of field values at the state (columns = fields_used).
        case: the case name.
        fd_error: with ``estimate_error``, the spectral norm of the difference between the matrices
            computed with the finite-difference step and with twice that step. By Weyl's inequality no
            singular value moves by more than that between the two, so a singular value far above it is
            resolved and one at or below it is indistinguishable from 0 (NaN when not estimated).
    """

    rank: int
    dimension: int
    singular_values: np.ndarray
    fields_used: tuple[str, ...]
    rtol: float = 1e-6
    gap: float = math.inf
    margin: float = math.inf
    matrix: np.ndarray | None = field(default=None, repr=False)
    case: str = ""
    fd_error: float = math.nan

    @property
    def full_rank(self) -> bool:
        return self.rank == self.dimension


def numerical_rank(matrix: np.ndarray, rtol: float = 1e-6) -> tuple[int, np.ndarray, float, float]:
    """(rank, singular values, gap, margin) of ``matrix`` with the relative threshold ``rtol``."""
    s = np.linalg.svd(np.asarray(matrix, float), compute_uv=False)
    if s.size == 0 or s[0] == 0.0:
        return 0, s, math.inf, 0.0
    rank = int(np.sum(s > rtol * s[0]))
    margin = s[rank - 1] / (rtol * s[0])
    gap = math.inf if rank == s.size or s[rank] == 0.0 else s[rank - 1] / s[rank]
    return rank, s, gap, margin


def directional_derivative(F: VectorField, x: np.ndarray, v: np.ndarray, step: float = 1e-2,
                           levels: int = 3) -> np.ndarray:
    """DF(x) v by central differences along v / |v|_inf with ``levels`` Richardson levels.

    The steps are step, step/2, ..., step/2^(levels-1); the Neville table removes the error terms in
    h^2, h^4, ..., h^(2 levels - 2). Returns exactly 0 for v = 0.
    """
    x = np.asarray(x, float)
    v = np.asarray(v, float)
    scale = float(np.max(np.abs(v))) if v.size else 0.0
    if scale == 0.0:
        return np.zeros(x.size)
    u = v / scale
    table = []
    for k in range(levels):
        h = step / 2**k
        row = [(F(x + h * u) - F(x - h * u)) / (2.0 * h)]
        for j in range(1, k + 1):
            row.append(row[j - 1] + (row[j - 1] - table[k - 1][j - 1]) / (4.0**j - 1.0))
        table.append(row)
    return scale * table[-1][-1]


def lie_bracket(X: VectorField, Y: VectorField, step: float = 1e-2, levels: int = 3) -> VectorField:
    """The vector field [X, Y](x) = DY(x) X(x) - DX(x) Y(x), by ``directional_derivative``."""

    def bracket(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        return (directional_derivative(Y, x, X(x), step, levels)
                - directional_derivative(X, x, Y(x), step, levels))

    return bracket


class BetaFunction:
    """beta(q_a) of eq. (22b) from the MuJoCo plant, cached per exact q_a (and the number of evaluations).

    beta depends on the configuration only (it is built from the mass matrix: beta = w_a - M_au M_uu^-1
    w_u); it is evaluated at the heading, CM and velocities of ``reference`` (zero by default), which do
    not affect it.
    """

    def __init__(self, params: SnakeParams, plant: Plant | None = None):
        self.params = params
        self.plant = plant if plant is not None else Plant(params, build_model(params))
        self._cache: dict[bytes, np.ndarray] = {}
        self.evaluations = 0

    def __call__(self, q_a) -> np.ndarray:
        q_a = np.ascontiguousarray(q_a, dtype=float)
        key = q_a.tobytes()
        hit = self._cache.get(key)
        if hit is None:
            self.plant.set_state(SnakeState(joint_angles=q_a))
            hit = pfl_terms(self.plant.dynamics()).beta.copy()
            hit.setflags(write=False)
            self._cache[key] = hit
            self.evaluations += 1
        return hit


class _PhysicalDrift:
    """f_N(q, q') from the plant (eq. 22b), with the CM position and velocity frozen."""

    def __init__(self, params: SnakeParams, frozen: SnakeState):
        self.plant = Plant(params, build_model(params))
        self.cm = np.array(frozen.cm, float)
        self.cm_velocity = np.array(frozen.cm_velocity, float)
        self.evaluations = 0

    def __call__(self, q_a, theta, q_a_dot, theta_dot) -> float:
        self.plant.set_state(SnakeState(cm=self.cm, heading=theta, joint_angles=q_a,
                                        cm_velocity=self.cm_velocity, heading_rate=theta_dot,
                                        joint_rates=q_a_dot))
        self.evaluations += 1
        return pfl_terms(self.plant.dynamics()).f_n


@dataclass(frozen=True, eq=False)
class AngularFields:
    """The drift ``f``, the control fields ``g`` (N-1 of them) and the state ``x`` of one case."""

    case: str
    f: VectorField
    g: tuple[VectorField, ...]
    x: np.ndarray
    beta: BetaFunction | None = None


def state_vector(state: SnakeState) -> np.ndarray:
    """x = (q_a, theta_bar, q_a', theta_bar') of a ``SnakeState``."""
    return np.concatenate([state.joint_angles, [state.heading], state.joint_rates, [state.heading_rate]])


def angular_fields(case: str, params: SnakeParams, state: SnakeState, epsilon: float = 0.1, *,
                   k_theta_p: float = 50.0, k_theta_d: float = 20.0, theta_d: float = 0.0,
                   exogenous: float = 0.0, beta: BetaFunction | None = None) -> AngularFields:
    """The vector fields of ``case`` (see the module docstring) at ``state``.

    ``k_theta_p``, ``k_theta_d`` (eq. 34), the frozen desired heading ``theta_d`` and the frozen exogenous
    part ``exogenous`` = theta_d'' + k_theta_d theta_d' + Phi_f of l_1 only enter cases "remark2", "eq41".
    """
    if case not in CASES:
        raise ParameterError("case", case, f"one of {', '.join(CASES)}")
    if state.n_links != params.n_links:
        raise ParameterError("state", state, f"a state with {params.n_links} links")
    n = params.n_links
    na = n - 1
    beta = beta if beta is not None else BetaFunction(params)
    x0 = state_vector(state)

    def parts(x):
        return x[:na], x[na], x[n:n + na], x[n + na]

    if case == "theorem1":
        def f(x):
            x = np.asarray(x, float)
            return np.concatenate([x[n:n + na], [x[n + na]], np.zeros(na), [0.0]])
    elif case == "theorem1_fn":
        drift = _PhysicalDrift(params, state)

        def f(x):
            x = np.asarray(x, float)
            qa, th, qad, thd = parts(x)
            return np.concatenate([qad, [thd], np.zeros(na), [drift(qa, th, qad, thd)]])
    else:
        k_p = check_positive("k_theta_p", k_theta_p)
        k_d = check_positive("k_theta_d", k_theta_d)

        def f(x):
            x = np.asarray(x, float)
            _, th, qad, thd = parts(x)
            l_1 = exogenous + k_p * (theta_d - th) - k_d * thd
            return np.concatenate([qad, [thd], np.zeros(na), [l_1]])

    if case == "remark2":
        gain = 0.0
    elif case == "eq41":
        eps = check_positive("epsilon", epsilon)
        gain = eps / (1.0 + eps)
    else:
        gain = 1.0

    def make_g(i):
        e = np.zeros(na)
        e[i] = 1.0

        def g(x):
            x = np.asarray(x, float)
            b = beta(x[:na])[i] if gain != 0.0 else 0.0
            return np.concatenate([np.zeros(na), [0.0], e, [gain * b]])

        return g

    return AngularFields(case=case, f=f, g=tuple(make_g(i) for i in range(na)), x=x0, beta=beta)


def paper_brackets(fields: AngularFields, step: float = 5e-2, levels: int = 3, extended: bool = False,
                   extra: bool = False) -> list[tuple[str, VectorField]]:
    """The paper's bracket families (Theorem I): g_i, [f,g_i], [g_i0,[f,g_j0]], [f,[g_i0,[f,g_j0]]].

    With ``extended``: also [g_k,[f,[g_i,[f,g_j]]]] and [f,[g_k,[f,[g_i,[f,g_j]]]]] for i <= j (the
    depth-2 brackets are symmetric in i, j because the g's commute) and every k.
    With ``extra``: also [f,[f,g_i]] and [[f,g_i],[f,g_j]] (i < j), which are not in the paper's list; the
    latter carries the curvature of the mechanical connection (the geometric phase of Sec. 3).
    """
    f, g = fields.f, fields.g
    na = len(g)
    out: list[tuple[str, VectorField]] = [(f"g{i + 1}", g[i]) for i in range(na)]
    fg = [lie_bracket(f, g[i], step, levels) for i in range(na)]
    out += [(f"[f,g{i + 1}]", fg[i]) for i in range(na)]
    g_fg = {(i, j): lie_bracket(g[i], fg[j], step, levels) for i in range(na) for j in range(na)}
    out += [(f"[g{i + 1},[f,g{j + 1}]]", g_fg[i, j]) for i in range(na) for j in range(na)]
    f_g_fg = {(i, j): lie_bracket(f, g_fg[i, j], step, levels) for i in range(na) for j in range(na)}
    out += [(f"[f,[g{i + 1},[f,g{j + 1}]]]", f_g_fg[i, j]) for i in range(na) for j in range(na)]
    if extra:
        out += [(f"[f,[f,g{i + 1}]]", lie_bracket(f, fg[i], step, levels)) for i in range(na)]
        out += [(f"[[f,g{i + 1}],[f,g{j + 1}]]", lie_bracket(fg[i], fg[j], step, levels))
                for i in range(na) for j in range(i + 1, na)]
    if extended:
        for i in range(na):
            for j in range(i, na):
                for k in range(na):
                    b4 = lie_bracket(g[k], f_g_fg[i, j], step, levels)
                    out.append((f"[g{k + 1},[f,[g{i + 1},[f,g{j + 1}]]]]", b4))
                    out.append((f"[f,[g{k + 1},[f,[g{i + 1},[f,g{j + 1}]]]]]",
                                lie_bracket(f, b4, step, levels)))
    return out


def accessibility_rank(case: str, params: SnakeParams, state: SnakeState, epsilon: float = 0.1, *,
                       extended: bool = False, extra: bool = False, rtol: float = 1e-6,
                       step: float | None = None, levels: int = 3, estimate_error: bool = False,
                       **field_options) -> RankResult:
    """Rank of the paper's bracket families of ``case`` at ``state`` (dimension 2N).

    Args:
        case: "theorem1", "theorem1_fn", "remark2" or "eq41" (module docstring).
        params: the robot; beta is computed from its MuJoCo model.
        state: where to evaluate (its joint angles, heading and their rates; CM only for "theorem1_fn").
        epsilon: epsilon of eq. (40), for "eq41".
        extended: add the depth-4 and depth-5 brackets (see ``paper_brackets``).
        extra: add [f,[f,g_i]] and [[f,g_i],[f,g_j]] (see ``paper_brackets``).
        rtol: relative singular-value threshold for the rank.
        step: finite-difference step (default 5e-2; 1e-1 for "theorem1_fn", whose drift is large and
            amplifies rounding in the nested differences). beta is smooth on the scale of radians, so
            rounding, not truncation, limits the accuracy: ``fd_error`` falls as the step grows from 1e-2
            to 1e-1 (e.g. 1.2e-7, 6e-9, 1e-9 for steps 0.01, 0.04, 0.08 for "theorem1", N = 3).
        levels: Richardson levels.
        estimate_error: also evaluate with twice the step and report ``fd_error``.
        field_options: k_theta_p, k_theta_d, theta_d, exogenous (see ``angular_fields``).
    """
    fields = angular_fields(case, params, state, epsilon, **field_options)
    if step is None:
        step = 1e-1 if case == "theorem1_fn" else 5e-2
    step = check_positive("step", step)

    def evaluate(h):
        named = paper_brackets(fields, step=h, levels=levels, extended=extended, extra=extra)
        return [name for name, _ in named], np.column_stack([F(fields.x) for _, F in named])

    names, columns = evaluate(step)
    fd_error = math.nan
    if estimate_error:
        fd_error = float(np.linalg.norm(columns - evaluate(2 * step)[1], 2))
    rank, s, gap, margin = numerical_rank(columns, rtol)
    return RankResult(rank=rank, dimension=2 * params.n_links, singular_values=s,
                      fields_used=tuple(names), rtol=rtol, gap=gap, margin=margin, matrix=columns,
                      case=case, fd_error=fd_error)
