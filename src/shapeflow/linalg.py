"""Block-tridiagonal solver (block Thomas algorithm, partial pivoting inside each block).

Matrices are given by three block diagonals ``lower, diag, upper`` of shape (n, 6, 6);
``lower[0]`` and ``upper[n-1]`` are ignored. The factorisation overwrites its own
arrays only: the inputs are left untouched.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Block size: the six fields (w, Pi) of one node. A compile-time constant for speed.
BLOCK = 6


@njit(cache=True, error_model="numpy", inline="always")
def _lu_inplace(A, piv):
    """LU with partial pivoting of a small dense block A (b, b), in place. Returns False if singular."""
    b = BLOCK
    for k in range(b):
        p = k
        amax = abs(A[k, k])
        for i in range(k + 1, b):
            if abs(A[i, k]) > amax:
                amax = abs(A[i, k])
                p = i
        piv[k] = p
        if amax == 0.0 or not np.isfinite(amax):
            return False
        if p != k:
            for j in range(b):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[k, k]
        for i in range(k + 1, b):
            A[i, k] *= inv
            lik = A[i, k]
            if lik != 0.0:
                for j in range(k + 1, b):
                    A[i, j] -= lik * A[k, j]
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _lu_solve_mat(LU, piv, X):
    """Solve in place LU X = P B for a block of columns X (b, m)."""
    b = BLOCK
    m = X.shape[1]
    for k in range(b):
        p = piv[k]
        if p != k:
            for j in range(m):
                tmp = X[k, j]
                X[k, j] = X[p, j]
                X[p, j] = tmp
    for i in range(b):
        for j in range(i):
            lij = LU[i, j]
            if lij != 0.0:
                for c in range(m):
                    X[i, c] -= lij * X[j, c]
    for i in range(b - 1, -1, -1):
        inv = 1.0 / LU[i, i]
        for j in range(i + 1, b):
            uij = LU[i, j]
            if uij != 0.0:
                for c in range(m):
                    X[i, c] -= uij * X[j, c]
        for c in range(m):
            X[i, c] *= inv


@njit(cache=True, error_model="numpy")
def bt_factor(lower, diag, upper, Dinv, Uc, work, piv):
    """Factor the block-tridiagonal matrix (block Thomas with explicit pivot-block inverses).

    D_i = diag[i] - lower[i] Uc[i-1], Dinv[i] = D_i^{-1} (by LU with partial pivoting),
    Uc[i] = Dinv[i] upper[i]; Dinv, Uc (n, 6, 6); work (6, 6) and piv (6,) are scratch.
    Returns False if a pivot block is singular or non-finite.
    """
    n = diag.shape[0]
    b = BLOCK
    for i in range(n):
        work[:, :] = diag[i]
        if i > 0:
            L = lower[i]
            U = Uc[i - 1]
            for r in range(b):
                for k in range(b):
                    a = L[r, k]
                    for c in range(b):
                        work[r, c] -= a * U[k, c]
        if not _lu_inplace(work, piv):
            return False
        D = Dinv[i]
        D[:, :] = 0.0
        for r in range(b):
            D[r, r] = 1.0
        _lu_solve_mat(work, piv, D)
        if i < n - 1:
            Up = upper[i]
            C = Uc[i]
            for r in range(b):
                for c in range(b):
                    C[r, c] = 0.0
                for k in range(b):
                    a = D[r, k]
                    for c in range(b):
                        C[r, c] += a * Up[k, c]
    return True


@njit(cache=True, error_model="numpy")
def bt_solve(lower, Dinv, Uc, x, tmp):
    """Solve A x = rhs in place (x holds rhs on entry, (n*6,)); tmp (6,) is scratch."""
    n = Dinv.shape[0]
    b = BLOCK
    for i in range(n):
        o = i * b
        for r in range(b):
            s = x[o + r]
            if i > 0:
                for k in range(b):
                    s -= lower[i, r, k] * x[o - b + k]
            tmp[r] = s
        for r in range(b):
            s = 0.0
            for k in range(b):
                s += Dinv[i, r, k] * tmp[k]
            x[o + r] = s
    for i in range(n - 2, -1, -1):
        o = i * b
        for r in range(b):
            s = 0.0
            for k in range(b):
                s += Uc[i, r, k] * x[o + b + k]
            x[o + r] -= s
