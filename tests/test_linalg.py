"""The block-tridiagonal solver against dense LAPACK."""

from __future__ import annotations

import numpy as np
import pytest

from shapeflow.model import dynamics
from shapeflow.numerics import linalg


def factors(n: int) -> tuple[np.ndarray, ...]:
    return np.empty((n, 6, 6)), np.empty((n, 6, 6)), np.empty((n, 6, 6)), np.empty((6, 6)), np.empty(6, np.int64)


def test_solve_matches_dense_solve_on_a_matrix_that_needs_pivoting():
    """Pivot blocks with a zero (1, 1) entry and tiny diagonals: no pivoting would fail or lose
    all accuracy; the residual must stay at round-off times the condition number."""
    rng = np.random.default_rng(3)
    n = 40
    lower, diag, upper = (rng.standard_normal((n, 6, 6)) for _ in range(3))
    diag += 6.0 * np.eye(6)[::-1]  # the weight sits on the anti-diagonal
    diag[:, 0, 0] = 0.0
    A = dynamics.blocks_to_dense(lower, diag, upper)
    b = rng.standard_normal(6 * n)
    Dinv, Lc, Uc, work, piv = factors(n)
    inputs = [m.copy() for m in (lower, diag, upper)]
    assert linalg.bt_factor(lower, diag, upper, Dinv, Lc, Uc, work, piv)
    x = b.copy()
    linalg.bt_solve(Dinv, Lc, Uc, x)
    assert all(np.array_equal(m, m0) for m, m0 in zip((lower, diag, upper), inputs))  # inputs untouched
    exact = np.linalg.solve(A, b)
    assert np.abs(x - exact).max() < 1e-13 * np.linalg.cond(A) * np.abs(exact).max()
    assert np.abs(A @ x - b).max() < 1e-12 * np.abs(A).max() * np.abs(x).max()


@pytest.mark.parametrize("bad", [0.0, np.nan])
def test_singular_or_non_finite_pivot_block_is_reported(bad):
    n = 5
    diag = np.tile(np.eye(6), (n, 1, 1))
    diag[2, 3, :] = bad  # row 3 of block 2 zero (singular) or NaN
    zero = np.zeros((n, 6, 6))
    assert not linalg.bt_factor(zero, diag, zero, *factors(n))
