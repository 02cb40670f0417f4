"""Block-tridiagonal solver (block Thomas algorithm, partial pivoting inside each block).

Matrices are given by three block diagonals ``lower, diag, upper`` of shape (n, b, b), any block
size b (taken from the arrays' shapes): the rod's finite volumes have b = :data:`BLOCK` = 6, for
which the kernels are compiled with the constant size (unrolled); one block (n = 1) larger than
that is a dense matrix, inverted by LAPACK and applied by BLAS (the spectral model,
:mod:`shapeflow.model.spectral`, and slender-body drag, :mod:`shapeflow.model.sbt`).
``lower[0]`` and ``upper[n-1]`` are ignored. The factorisation writes only its own
output arrays: the inputs are left untouched.

Factorisation: with S_0 = diag[0] and S_i = diag[i] - lower[i] Uc[i-1], each pivot block is
inverted (LU with partial pivoting), Dinv[i] = S_i^{-1}, and the off-diagonal blocks are
scaled by it, Lc[i] = Dinv[i] lower[i], Uc[i] = Dinv[i] upper[i]. A solve is then three
sweeps of b x b matrix-vector products: z_i = Dinv[i] b_i for all i (independent), z_i -=
Lc[i] z_{i-1} (forward), x_i = z_i - Uc[i] x_{i+1} (backward), so that the two sequential
sweeps each carry one product per block. The solves dominate a Rosenbrock step (one per
stage), which is what this layout is for.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Block size: the six fields (w, Pi) of one node. A compile-time constant for speed.
BLOCK = 6


@njit(cache=True, error_model="numpy", inline="always")
def _lu_inplace(A, piv, b):
    """LU with partial pivoting of A (b, b) in place: unit-lower L below the diagonal, U on and
    above it, with the reciprocals of U's diagonal stored on it; piv[k]: the row swapped with
    row k at step k. Returns False if A is singular or not finite."""
    for k in range(b):
        p = k
        amax = abs(A[k, k])
        for r in range(k + 1, b):
            a = abs(A[r, k])
            if a > amax:
                amax = a
                p = r
        piv[k] = p
        if not (amax > 0.0 and amax < np.inf):
            return False
        if p != k:
            for c in range(b):
                tmp = A[k, c]
                A[k, c] = A[p, c]
                A[p, c] = tmp
        inv = 1.0 / A[k, k]
        A[k, k] = inv
        for r in range(k + 1, b):
            lrk = A[r, k] * inv
            A[r, k] = lrk
            for c in range(k + 1, b):
                A[r, c] -= lrk * A[k, c]
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _inverse_into(LU, piv, Dinv, i, b):
    """Dinv[i] = A^{-1} (b, b) from the factors of :func:`_lu_inplace`."""
    for r in range(b):
        for c in range(b):
            Dinv[i, r, c] = 1.0 if r == c else 0.0
    for k in range(b):
        p = piv[k]
        if p != k:
            for c in range(b):
                tmp = Dinv[i, k, c]
                Dinv[i, k, c] = Dinv[i, p, c]
                Dinv[i, p, c] = tmp
    for r in range(1, b):
        for k in range(r):
            a = LU[r, k]
            for c in range(b):
                Dinv[i, r, c] -= a * Dinv[i, k, c]
    for r in range(b - 1, -1, -1):
        for k in range(r + 1, b):
            a = LU[r, k]
            for c in range(b):
                Dinv[i, r, c] -= a * Dinv[i, k, c]
        d = LU[r, r]
        for c in range(b):
            Dinv[i, r, c] *= d


@njit(cache=True, error_model="numpy", inline="always")
def _scaled_into(Dinv, M, out, i, b):
    """out[i] = Dinv[i] M[i] (b, b)."""
    for r in range(b):
        for c in range(b):
            s = 0.0
            for k in range(b):
                s += Dinv[i, r, k] * M[i, k, c]
            out[i, r, c] = s


@njit(cache=True, error_model="numpy", inline="always")
def _factor_blocks(lower, diag, upper, Dinv, Lc, Uc, work, piv, b):
    """:func:`bt_factor` for blocks of size b (inlined: a constant b compiles to unrolled loops)."""
    n = diag.shape[0]
    for i in range(n):
        for r in range(b):
            for c in range(b):
                s = diag[i, r, c]
                if i > 0:
                    for k in range(b):
                        s -= lower[i, r, k] * Uc[i - 1, k, c]
                work[r, c] = s
        if not _lu_inplace(work, piv, b):
            return False
        _inverse_into(work, piv, Dinv, i, b)
        if i > 0:
            _scaled_into(Dinv, lower, Lc, i, b)
        if i < n - 1:
            _scaled_into(Dinv, upper, Uc, i, b)
    return True


@njit(cache=True, error_model="numpy")
def _dense_inverse(A, Dinv):
    """Dinv[0] = A^{-1} by LAPACK (getrf, getri: numba's np.linalg.inv). Returns False if A is
    singular or not finite."""
    if not np.all(np.isfinite(A)):
        return False
    try:
        Dinv[0] = np.linalg.inv(A)
    except Exception:  # singular
        return False
    return True


@njit(cache=True, error_model="numpy")
def bt_factor(lower, diag, upper, Dinv, Lc, Uc, work, piv):
    """Factor the block-tridiagonal matrix into Dinv, Lc, Uc (n, b, b) (see the module text);
    work (b, b) and piv (b,) int64 are scratch. One block larger than :data:`BLOCK` is a dense
    matrix: LAPACK inverts it. Returns False if a pivot block is singular or not finite."""
    if diag.shape[1] == BLOCK:
        return _factor_blocks(lower, diag, upper, Dinv, Lc, Uc, work, piv, BLOCK)
    if diag.shape[0] == 1 and diag.shape[1] > BLOCK:
        return _dense_inverse(diag[0], Dinv)
    return _factor_blocks(lower, diag, upper, Dinv, Lc, Uc, work, piv, diag.shape[1])


@njit(cache=True, error_model="numpy", inline="always")
def _subtract_product(M, i, x, o, src):
    """x[o:o+6] -= M[i] x[src:src+6] (the two ranges do not overlap)."""
    z0, z1, z2, z3, z4, z5 = x[src], x[src + 1], x[src + 2], x[src + 3], x[src + 4], x[src + 5]
    for r in range(BLOCK):
        x[o + r] -= M[i, r, 0] * z0 + M[i, r, 1] * z1 + M[i, r, 2] * z2 + M[i, r, 3] * z3 + M[i, r, 4] * z4 + M[i, r, 5] * z5


@njit(cache=True, error_model="numpy", inline="always")
def _product_into(M, i, x, o, z, subtract):
    """x[o:o+b] = M[i] z, or x[o:o+b] -= M[i] z if ``subtract`` (z (b,): a copy, not a view of x)."""
    b = z.shape[0]
    for r in range(b):
        s = 0.0
        for k in range(b):
            s += M[i, r, k] * z[k]
        x[o + r] = x[o + r] - s if subtract else s


@njit(cache=True, error_model="numpy")
def _solve_any(Dinv, Lc, Uc, x):
    """:func:`bt_solve` for any block size b (the three sweeps through a copy z of one block)."""
    n, b = Dinv.shape[0], Dinv.shape[1]
    z = np.empty(b)
    for i in range(n):
        z[:] = x[i * b : (i + 1) * b]
        _product_into(Dinv, i, x, i * b, z, False)
    for i in range(1, n):
        z[:] = x[(i - 1) * b : i * b]
        _product_into(Lc, i, x, i * b, z, True)
    for i in range(n - 2, -1, -1):
        z[:] = x[(i + 1) * b : (i + 2) * b]
        _product_into(Uc, i, x, i * b, z, True)


@njit(cache=True, error_model="numpy")
def bt_solve(Dinv, Lc, Uc, x):
    """Solve A x = rhs in place (x holds rhs on entry, (n*b,)) with the factors of bt_factor."""
    if Dinv.shape[0] == 1 and Dinv.shape[1] > BLOCK:  # one dense block: a BLAS product
        x[:] = np.dot(Dinv[0], x)
        return
    if Dinv.shape[1] != BLOCK:
        _solve_any(Dinv, Lc, Uc, x)
        return
    n = Dinv.shape[0]
    b = BLOCK
    for i in range(n):
        o = i * b
        z0, z1, z2, z3, z4, z5 = x[o], x[o + 1], x[o + 2], x[o + 3], x[o + 4], x[o + 5]
        for r in range(b):
            x[o + r] = (
                Dinv[i, r, 0] * z0 + Dinv[i, r, 1] * z1 + Dinv[i, r, 2] * z2
                + Dinv[i, r, 3] * z3 + Dinv[i, r, 4] * z4 + Dinv[i, r, 5] * z5
            )  # fmt: skip
    for i in range(1, n):
        _subtract_product(Lc, i, x, i * b, (i - 1) * b)
    for i in range(n - 2, -1, -1):
        _subtract_product(Uc, i, x, i * b, (i + 1) * b)
