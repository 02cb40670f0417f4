"""Buckling of a filament in a compressional flow (docs/theory.md, "Flows and gravity: buckling").

A straight rod along the compressional axis y of the planar extensional flow u_inf = E (x, -y, 0)
(``--flow extension:E``), centred on the origin, local drag g_perp = gT, g_par = drag_ratio gT, is
compressed by the axial drag: T(s) = g_par E (s^2 - L^2/4) / 2 (s the arc length from the
middle; T < 0 is compression). Linearised on the slow manifold (inextensible, unshearable), a
transverse displacement X(s) along a neutral (a = 0, z) or stretching (a = 1, x) axis obeys

    g (X_t - a E X - E s X') = T X'' - kR X'''',     X'' = X''' = 0 at s = +-L/2,

and its curvature K = X'' (the shape: rigid motions drop out)

    K_t = E ((a + 2) K + s K') + ((T K)'' - kR K'''') / g,     K = K' = 0 at the ends.

The ratio of viscous to elastic stress is eta = g_perp E L^4 / kR_perp; the straight rod buckles
when the leading eigenvalue of the in-plane operator (a = 1) crosses zero, at eta_c
(:func:`buckling_threshold`). Discretisation: Chebyshev tau (the four end conditions replace the
top four rows), a generalised eigenproblem whose infinite eigenvalues are dropped.

:func:`full_model_growth` is the independent route: the exact (complex-step) Jacobian of the full
six-field model with the base frame in the state, about the compressed straight rod, restricted to
the shape (the node blocks).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.polynomial import chebyshev as cheb

from shapeflow.model.dynamics import evaluate, jacobian_dense, rhs_into
from shapeflow.model.ends import Layout, end_table
from shapeflow.model.grid import Grid
from shapeflow.model.params import ParameterError, Params

DEFAULT_SIZE = 24  #: Chebyshev degree of the tau method
#: Axis factor a of the transverse displacement: along the stretching axis (in the plane of the
#: flow) or along the neutral axis (out of it).
AXES = {"in-plane": 1.0, "out-of-plane": 0.0}


def curvature_operator(eta: float, drag_ratio: float = 1.0, axis: str = "in-plane", size: int = DEFAULT_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) (size+1, size+1) of the Chebyshev tau form A c = zeta B c of the curvature equation
    in units L = kR_perp = g_perp = 1 (so E = eta), c the Chebyshev coefficients of K in x = 2 s."""
    if axis not in AXES:
        raise ParameterError(f"axis {axis!r}; allowed: {', '.join(AXES)}")
    if not (np.isfinite(eta) and np.isfinite(drag_ratio) and drag_ratio > 0):
        raise ParameterError(f"eta={eta}, drag_ratio={drag_ratio}: eta finite, drag_ratio finite and > 0")
    a, m = AXES[axis], size + 1
    x = np.cos(np.pi * (np.arange(m - 4) + 0.5) / (m - 4))  # interior collocation points (Gauss-Chebyshev)
    s = 0.5 * x
    T = 0.5 * drag_ratio * eta * (s * s - 0.25)
    eye = np.eye(m)

    def d(k: int, c: np.ndarray) -> np.ndarray:  # d^k/ds^k of the series c, as a series (ds = dx / 2)
        return cheb.chebder(c, k, scl=2.0) if k else c

    A, B = np.zeros((m, m)), np.zeros((m, m))
    for j in range(m):
        c = eye[j]
        value = lambda k: cheb.chebval(x, d(k, c))  # noqa: E731
        TK2 = T * value(2) + 2.0 * (drag_ratio * eta * s) * value(1) + drag_ratio * eta * value(0)  # (T K)''
        A[: m - 4, j] = eta * ((a + 2.0) * value(0) + s * value(1)) + TK2 - value(4)
        B[: m - 4, j] = value(0)
        for r, (k, end) in enumerate(((0, -1.0), (1, -1.0), (0, 1.0), (1, 1.0))):
            A[m - 4 + r, j] = cheb.chebval(end, d(k, c))
    return A, B


def curvature_spectrum(eta: float, drag_ratio: float = 1.0, axis: str = "in-plane", size: int = DEFAULT_SIZE) -> np.ndarray:
    """Eigenvalues [kR_perp / (g_perp L^4)] of :func:`curvature_operator`, largest real part first: the
    four end rows eliminate the top four coefficients (no infinite or spurious eigenvalues)."""
    A, B = curvature_operator(eta, drag_ratio, axis, size)
    m = A.shape[0]
    top, rest = slice(m - 4, m), slice(0, m - 4)
    S = -np.linalg.solve(A[m - 4 :, top], A[m - 4 :, rest])  # c_top = S c_rest
    Ar = A[: m - 4, rest] + A[: m - 4, top] @ S
    Br = B[: m - 4, rest] + B[: m - 4, top] @ S
    zeta = scipy.linalg.eigvals(np.linalg.solve(Br, Ar))
    return zeta[np.argsort(-zeta.real)]


def leading_growth(eta: float, drag_ratio: float = 1.0, axis: str = "in-plane", size: int = DEFAULT_SIZE) -> float:
    """Real part of the leading shape eigenvalue [kR_perp / (g_perp L^4)]."""
    return float(curvature_spectrum(eta, drag_ratio, axis, size)[0].real)


def buckling_threshold(drag_ratio: float = 1.0, axis: str = "in-plane", size: int = DEFAULT_SIZE, eta_max: float = 2000.0) -> float:
    """The smallest eta = g_perp E L^4 / kR_perp at which the leading shape eigenvalue crosses zero
    (bracketed on a grid of steps of 5, then Brent)."""
    grid = np.arange(5.0, eta_max + 5.0, 5.0)
    for lo, hi in zip(grid[:-1], grid[1:]):
        if leading_growth(hi, drag_ratio, axis, size) > 0.0:
            return float(scipy.optimize.brentq(lambda e: leading_growth(e, drag_ratio, axis, size), lo, hi, xtol=1e-12))
    raise ParameterError(f"no buckling below eta = {eta_max}")


def compressed_rod(params: Params, grid: Grid) -> np.ndarray:
    """The straight rod along the compressional axis y of ``params.flow`` (planar extension),
    centred on the origin, with the axial strain of its compression (Newton on the stretch): the state."""
    layout = Layout.of(grid, params)
    if not layout.base:
        raise ParameterError("compressed_rod needs a free rod in a flow (the base frame in the state)")
    y = layout.with_base(np.zeros(layout.n_unknowns - 6), [0.0, -0.5 * grid.L + 0.5 * grid.dm[0], 0.0], [0.0, 0.0, 0.5 * np.pi])
    stretch = np.arange(6, y.size, 6)
    for _ in range(50):
        f = evaluate(y, params, grid)[stretch]
        if np.max(np.abs(f)) < 1e-9:
            return y
        J = jacobian_dense(params, grid, y)[np.ix_(stretch, stretch)]
        y[stretch] -= np.linalg.lstsq(J, f, rcond=None)[0]
    raise ParameterError("the compressed straight rod did not converge")


def exact_jacobian(params: Params, grid: Grid, y: np.ndarray) -> np.ndarray:
    """The exact dense Jacobian (6 n_blocks, 6 n_blocks) about the state y: complex steps of the
    compiled right-hand side, the fields' nonlocal terms included (the stepper's is banded)."""
    coef, ends = params.coefficients(grid.n + 1), end_table(params)
    n = y.size
    V, out = np.empty((grid.n, 6), dtype=complex), np.empty(n, dtype=complex)
    J = np.empty((n, n))
    for c in range(n):
        yc = y.astype(complex)
        yc[c] += 1e-30j
        rhs_into(yc, coef, grid.dm, grid.dn, ends, V, out)
        J[:, c] = out.imag * 1e30
    return J


def full_model_growth(params: Params, grid: Grid) -> tuple[float, np.ndarray, np.ndarray]:
    """(leading shape eigenvalue's real part [1/T], its eigenvector over the whole state, the compressed
    straight state) of the full model about the rod of :func:`compressed_rod`. The shape eigenvalues
    are those of the node blocks' own Jacobian (their rates do not depend on the base frame to linear
    order: a rigid displacement of a straight rod changes its flow by a rigid motion); the
    eigenvector comes from the whole Jacobian, so that it carries the base frame's response."""
    y = compressed_rod(params, grid)
    J = exact_jacobian(params, grid, y)
    shape = np.linalg.eigvals(J[6:, 6:])
    lead = shape[np.argmax(shape.real)]
    zeta, vectors = np.linalg.eig(J)
    k = int(np.argmin(np.abs(zeta - lead)))
    return float(lead.real), np.real(vectors[:, k]), y
