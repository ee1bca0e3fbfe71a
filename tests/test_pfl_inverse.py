"""The cofactor inverse of M_uu in controllers/pfl.py (``_inv_spd3``) as its docstring promises it: the
inverse of *any* symmetric positive definite 3x3 matrix, and an error for one that is not. The snake's
M_uu has a zero x-y coupling, so the runs cannot tell a wrong cofactor of that entry (found by the
generated mutants: ``det = a A - b B + c C`` and ``B = c e - b / f`` survived the PFL tests)."""

import numpy as np
import pytest

pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from snake_mj.controllers.pfl import _inv_spd3  # noqa: E402


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=9, max_size=9), st.floats(0.05, 5.0))
def test_the_inverse_of_any_spd_matrix(entries, shift):
    a = np.array(entries).reshape(3, 3)
    m = a @ a.T + shift * np.eye(3)               # symmetric positive definite, couplings of every sign
    inv = _inv_spd3(m)
    np.testing.assert_allclose(inv @ m, np.eye(3), atol=1e-9 * np.linalg.cond(m))
    np.testing.assert_allclose(inv, inv.T, atol=1e-12 * np.abs(inv).max())


@pytest.mark.parametrize("m", [np.diag([1.0, -2.0, 3.0]), np.diag([1.0, 2.0, 0.0]),
                               np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])])
def test_a_matrix_that_is_not_positive_definite_is_refused(m):
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        _inv_spd3(m)


def test_the_pfl_terms_cannot_be_changed_by_a_caller():
    """PFLTerms is frozen: a heading law handed the terms cannot alter what the joint law then uses."""
    import dataclasses

    from snake_mj.controllers.pfl import PFLTerms

    terms = PFLTerms(schur=np.eye(2), offset=np.zeros(2), f_n=0.0, beta=np.zeros(2))
    with pytest.raises(dataclasses.FrozenInstanceError):
        terms.f_n = 1.0
