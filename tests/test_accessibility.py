"""Accessibility rank of the angular subsystem (Theorem I, Remark 2, eqs. 40-41), numerically.

Measured (N = 3 and 4, random q_a in [-0.8, 0.8], random rates; rtol = 1e-6, FD step 5e-2, 3 Richardson
levels): Theorem I (f_N = 0) full rank 2N, smallest singular value ~0.05-0.2; Remark 2 rank 2(N-1) with
the dropped singular values exactly 0; eq. (41) (epsilon = 0.1) full rank, smallest singular value
~1e-3 (it scales with epsilon / (1 + epsilon)). In the straight shape D beta = 0, so the paper's families
lose rank there (2N-2 at rest, 2N-1 with q_a' != 0); depth-4/5 brackets restore 2N.
With the physical f_N (Coriolis + friction of the plant) the paper's families give only 2(N-1): the
Coriolis terms cancel the symmetric brackets [g_j, [f, g_i]] in the theta' direction (without friction the
angular momentum about the CM is conserved, so no bracket can leave its level set).
"""

import mujoco
import numpy as np
import pytest

from snake_mj import Plant, SnakeParams, SnakeState, build_model
from snake_mj.accessibility import (BetaFunction, accessibility_rank, angular_fields,
                                    directional_derivative, lie_bracket, numerical_rank, paper_brackets)


def _random_state(rng, n, moving=True):
    return SnakeState(heading=rng.uniform(-np.pi, np.pi), joint_angles=rng.uniform(-0.8, 0.8, n - 1),
                      joint_rates=rng.normal(size=n - 1) if moving else None,
                      heading_rate=float(rng.normal()) if moving else 0.0)


def _dbeta(beta, q, h=1e-5):
    """J[i, j] = d beta_i / d q_j by central differences."""
    return np.column_stack([(beta(q + h * e) - beta(q - h * e)) / (2 * h) for e in np.eye(q.size)])


def test_directional_derivative_and_bracket_on_known_fields():
    """Richardson central differences on a known field, and [X, Y] = (B A - A B) x for linear fields."""
    F = lambda x: np.array([np.sin(x[0]) * x[1], np.exp(x[1]), x[0] ** 3])  # noqa: E731
    x, v = np.array([0.3, -0.7, 0.2]), np.array([1.5, -0.4, 2.0])
    exact = np.array([np.cos(x[0]) * x[1] * v[0] + np.sin(x[0]) * v[1], np.exp(x[1]) * v[1],
                      3 * x[0] ** 2 * v[0]])
    assert np.abs(directional_derivative(F, x, v) - exact).max() < 1e-11
    assert np.all(directional_derivative(F, x, np.zeros(3)) == 0.0)
    rng = np.random.default_rng(1)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    br = lie_bracket(lambda y: A @ y, lambda y: B @ y)
    assert np.abs(br(x) - (B @ A - A @ B) @ x).max() < 1e-12


def test_numerical_rank_reports_gap():
    m = np.diag([1.0, 0.5, 1e-9])
    rank, s, gap, margin = numerical_rank(m, 1e-6)
    assert rank == 2 and np.isclose(gap, 0.5 / 1e-9) and np.isclose(margin, 0.5 / 1e-6)
    assert numerical_rank(np.eye(3))[0] == 3 and numerical_rank(np.eye(3))[2] == np.inf


@pytest.mark.parametrize("n", [3, 4])
def test_theorem1_brackets_match_closed_form(rng, n):
    """[f,g_i] = (-e_i, -beta_i, 0, Dbeta_i.q'), [g_j,[f,g_i]] = (0,0,0,s_ij),
    [f,[g_j,[f,g_i]]] = (0,-s_ij,0,Ds_ij.q'), with s = Dbeta + Dbeta^T."""
    p = SnakeParams(n_links=n)
    state = _random_state(rng, n)
    fields = angular_fields("theorem1", p, state)
    beta, x, na = fields.beta, fields.x, n - 1
    q, qd = state.joint_angles, state.joint_rates
    D = _dbeta(beta, q)
    s = D + D.T
    cols = dict(paper_brackets(fields))
    for i in range(na):
        e = np.eye(na)[i]
        expect = np.concatenate([-e, [-beta(q)[i]], np.zeros(na), [D[i] @ qd]])
        assert np.abs(cols[f"[f,g{i + 1}]"](x) - expect).max() < 1e-9
        for j in range(na):
            b2 = cols[f"[g{j + 1},[f,g{i + 1}]]"](x)
            assert np.abs(b2[:-1]).max() < 1e-12 and abs(b2[-1] - s[i, j]) < 1e-8
            b3 = cols[f"[f,[g{j + 1},[f,g{i + 1}]]]"](x)
            h = 1e-4  # D s_ij . q' by a central difference of the FD Jacobian
            ds = ((_dbeta(beta, q + h * qd) + _dbeta(beta, q + h * qd).T)[i, j]
                  - (_dbeta(beta, q - h * qd) + _dbeta(beta, q - h * qd).T)[i, j]) / (2 * h)
            expect3 = np.concatenate([np.zeros(na), [-s[i, j]], np.zeros(na), [ds]])
            assert np.abs(b3 - expect3).max() < 1e-5


@pytest.mark.parametrize("n", [3, 4])
def test_three_verdicts_at_random_states(rng, n):
    """Theorem I: rank 2N; Remark 2: rank 2(N-1) (not accessible); eq. (41), epsilon = 0.1: rank 2N."""
    p = SnakeParams(n_links=n)
    for k, moving in enumerate((True, False, True)):
        state = _random_state(rng, n, moving)
        th1 = accessibility_rank("theorem1", p, state, estimate_error=k == 0)
        assert th1.rank == th1.dimension == 2 * n
        assert th1.margin > 1e3
        if k == 0:   # the smallest singular value is resolved by the finite differences
            assert th1.singular_values[-1] > 1e4 * th1.fd_error
        r2 = accessibility_rank("remark2", p, state, extra=True)
        assert r2.rank == 2 * (n - 1) and r2.gap == np.inf   # dropped singular values are exactly 0
        # every bracket beyond g_i, [f, g_i] vanishes (Remark 2); [f,[f,g_i]] too
        deeper = [k for k, name in enumerate(r2.fields_used) if not name.startswith(("g", "[f,g"))]
        assert np.abs(r2.matrix[:, deeper]).max() < 1e-9
        r3 = accessibility_rank("eq41", p, state, epsilon=0.1, estimate_error=k == 0)
        assert r3.rank == 2 * n
        assert r3.margin > 10
        if k == 0:
            assert r3.singular_values[-1] > 100 * r3.fd_error


def test_eq41_smallest_singular_value_shrinks_with_epsilon(rng):
    """The beta-terms enter with epsilon / (1 + epsilon): smaller epsilon, closer to Remark 2's deficiency."""
    p = SnakeParams(n_links=3)
    state = _random_state(rng, 3)
    s_min = [accessibility_rank("eq41", p, state, epsilon=e).singular_values[-1] for e in (0.1, 0.01)]
    assert s_min[1] < 0.2 * s_min[0]
    assert accessibility_rank("eq41", p, state, epsilon=0.01).rank == 6


@pytest.mark.parametrize("n", [3, 4])
def test_straight_shape_loses_rank_for_the_paper_families(n):
    """Measured: in the straight shape sum beta = 0 and D beta = 0 (beta is even in q_a by mirror symmetry),
    so [g_j,[f,g_i]] = 0 and [f,[g_j,[f,g_i]]] = (0, 0, 0, Ds.q'): the paper's families give rank 2N-2 at
    rest and 2N-1 with q_a' != 0. The depth-4/5 brackets [g_k,[f,[g_j,[f,g_i]]]] = (0,0,0,ds_ij/dq_k) and
    [f, that] involve second derivatives of beta, which do not vanish: rank 2N is restored (the system is
    still accessible there, but not by the brackets listed in the proof of Theorem I)."""
    p = SnakeParams(n_links=n)
    beta = BetaFunction(p)
    q0 = np.zeros(n - 1)
    assert abs(beta(q0).sum()) < 1e-12
    assert np.abs(_dbeta(beta, q0)).max() < 1e-9
    rest = SnakeState.straight(n)
    r = accessibility_rank("theorem1", p, rest)
    assert r.rank == 2 * (n - 1) and r.singular_values[-1] < 1e-12
    moving = SnakeState(joint_angles=q0, joint_rates=np.linspace(0.5, -0.3, n - 1), heading_rate=0.2)
    assert accessibility_rank("theorem1", p, moving).rank == 2 * n - 1
    ext = accessibility_rank("theorem1", p, rest, extended=True)
    assert ext.rank == 2 * n and ext.margin > 1e4
    assert accessibility_rank("eq41", p, rest).rank == 2 * (n - 1)
    assert accessibility_rank("eq41", p, rest, extended=True).rank == 2 * n


def _angular_momentum_gradient(p, x, h=1e-6):
    """d L / d x at x (L = angular momentum about the CM from MuJoCo, CM at rest)."""
    n = p.n_links
    plant = Plant(p, build_model(p))
    root = plant.idx.bodies[-1]

    def L(y):
        plant.set_state(SnakeState(heading=y[n - 1], joint_angles=y[:n - 1], joint_rates=y[n:2 * n - 1],
                                   heading_rate=y[2 * n - 1]))
        mujoco.mj_forward(plant.model, plant.data)
        mujoco.mj_subtreeVel(plant.model, plant.data)
        return plant.data.subtree_angmom[root, 2]

    return np.array([(L(x + h * e) - L(x - h * e)) / (2 * h) for e in np.eye(x.size)])


def test_physical_drift_angular_momentum_blocks_one_direction(rng):
    """With the plant's f_N (no friction): paper families rank 2N-2; adding [f,[f,g_i]], [[f,g_i],[f,g_j]]
    gives 2N-1, and the missing direction is the gradient of the angular momentum (conserved)."""
    n = 3
    p = SnakeParams(n_links=n, c_t=0.0, c_n=0.0)
    state = _random_state(rng, n)
    r0 = accessibility_rank("theorem1_fn", p, state, estimate_error=True)
    assert r0.rank == 2 * (n - 1)
    assert r0.singular_values[r0.rank] < 10 * r0.fd_error < 1e-3 * r0.singular_values[r0.rank - 1]
    r = accessibility_rank("theorem1_fn", p, state, extra=True, estimate_error=True)
    assert r.rank == 2 * n - 1 and r.gap > 1e4
    assert r.singular_values[r.rank] < 10 * r.fd_error < 1e-3 * r.singular_values[r.rank - 1]
    u = np.linalg.svd(r.matrix)[0][:, -1]                      # left null direction
    grad = _angular_momentum_gradient(p, angular_fields("theorem1_fn", p, state).x)
    assert abs(abs(u @ grad) / np.linalg.norm(grad) - 1.0) < 1e-6


def test_physical_drift_with_friction(rng):
    """Paper friction (c_t = 1, c_n = 20): the paper's families still give 2(N-1) with the physical f_N
    (friction is linear in the velocities, the Coriolis cancellation remains); [f,[f,g_i]] and
    [[f,g_i],[f,g_j]] bring rank 2N (friction breaks momentum conservation)."""
    n = 3
    p = SnakeParams(n_links=n)
    state = _random_state(rng, n)
    r0 = accessibility_rank("theorem1_fn", p, state, estimate_error=True)
    assert r0.rank == 2 * (n - 1)
    assert r0.singular_values[r0.rank] < 10 * r0.fd_error < 1e-3 * r0.singular_values[r0.rank - 1]
    r = accessibility_rank("theorem1_fn", p, state, extra=True, estimate_error=True)
    assert r.rank == 2 * n and r.singular_values[-1] > 1e3 * r.fd_error


def test_bad_case_is_rejected():
    from snake_mj.params import ParameterError

    with pytest.raises(ParameterError):
        accessibility_rank("theorem3", SnakeParams(), SnakeState.straight(4))
