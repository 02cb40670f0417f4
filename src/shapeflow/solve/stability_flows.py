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

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.polynomial import chebyshev as cheb

from shapeflow.model import dynamics, hydro, sbt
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
    return _first_crossing(lambda e: leading_growth(e, drag_ratio, axis, size), eta_max)


def _first_crossing(growth: Callable[[float], float], eta_max: float) -> float:
    """The smallest eta in (0, eta_max] at which growth(eta) turns positive (steps of 5, then Brent)."""
    grid = np.arange(5.0, eta_max + 5.0, 5.0)
    for lo, hi in zip(grid[:-1], grid[1:]):
        if growth(hi) > 0.0:
            return float(scipy.optimize.brentq(growth, lo, hi, xtol=1e-12))
    raise ParameterError(f"no buckling below eta = {eta_max}")


# ----------------------------------------------------------------------------
# Any drag law, nonlocal included: the displacement operator on a grid
# ----------------------------------------------------------------------------

#: A drag law of the straight rod: centreline (n+1, 3) -> mobility (3(n+1), 3(n+1)), node force
#: densities on the fluid to node velocities relative to the flow, in units g_perp = 1.
Mobility = Callable[[np.ndarray], np.ndarray]


def local_mobility(drag_ratio: float) -> Mobility:
    """Resistive-force theory, (I - t t) / g_perp + t t / g_par node by node, g_par = drag_ratio g_perp."""
    if not (np.isfinite(drag_ratio) and drag_ratio > 0):
        raise ParameterError(f"drag_ratio={drag_ratio}: must be finite and > 0")

    def mobility(r: np.ndarray) -> np.ndarray:
        t = hydro.tangents(r, np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(r, axis=0), axis=1))]))
        n = t.shape[0]
        M = np.zeros((n, 3, n, 3))
        M[np.arange(n), :, np.arange(n), :] = np.eye(3) + (1.0 / drag_ratio - 1.0) * t[:, :, None] * t[:, None, :]
        return M.reshape(3 * n, 3 * n)

    return mobility


def sbt_mobility(aspect: float, profile: str = "uniform") -> Mobility:
    """Slender-body theory (:func:`shapeflow.model.hydro.mobility`) with the viscosity of the runs'
    convention 8 pi mu = g_perp (c + 1), c = ln(1/aspect^2) (:mod:`shapeflow.model.sbt`)."""
    radius = hydro.Radius(profile, aspect)
    mu = (sbt.log_coefficient(aspect) + 1.0) / (8.0 * np.pi)
    return lambda r: hydro.mobility(r, radius, mu)


class DisplacementOperator(NamedTuple):
    """dX/dt = (L0 + eta L1) X for the transverse displacement X (n+1,) on the nodes s (n+1,) of the
    rod along the compressional axis, in units L = kR_perp = g_perp = 1 (so E = eta)."""

    s: np.ndarray
    L0: np.ndarray
    L1: np.ndarray


def _transverse_force(X: np.ndarray, tension: np.ndarray, h: float, w: np.ndarray) -> np.ndarray:
    """The linearised transverse force density on the fluid, (T X')' - X'''', on the nodes (n+1,):
    moments X'' on the nodes (0 at the free ends), shear forces T X' - X''' on the midpoints (0
    beyond the ends), their differences over the nodes' cells w (second order, conservative)."""
    m = np.zeros_like(X)
    m[1:-1] = (X[2:] - 2.0 * X[1:-1] + X[:-2]) / h**2
    F = np.zeros(X.size + 1)
    F[1:-1] = tension * np.diff(X) / h - np.diff(m) / h
    return np.diff(F) / w


def displacement_operator(mobility: Mobility, n: int = 100, axis: str = "in-plane", step: float = 1e-6) -> DisplacementOperator:
    """The linearisation about the straight rod along y in u_inf = E (x, -y, 0), for any drag law.

    The rod does not move; its force density on the fluid f = T' e_y solves M f = E s e_y (the
    tension T on the midpoints, 0 at the ends). A displacement X along the axis (x in-plane, z out
    of it) moves the nodes relative to the flow by M df + (dM) f: the transverse force density df of
    ``_transverse_force``, and the mobility's change with the shape (central differences of
    ``mobility`` in the node positions, ``step``) acting on f, which for a local drag is the
    anisotropy term (1/g_par - 1/g_perp) T' X'. So dX/dt = a E X + [M df + (dM) f]_axis (a = 1
    in-plane, 0 out of it): the bending part L0, and L1, linear in E through T and f.
    """
    if axis not in AXES:
        raise ParameterError(f"axis {axis!r}; allowed: {', '.join(AXES)}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 8 <= n <= 1000:
        raise ParameterError(f"n={n!r}: the number of grid intervals must be an integer in [8, 1000]")
    s = np.linspace(-0.5, 0.5, n + 1)
    h = s[1] - s[0]
    w = np.full(n + 1, h)
    w[[0, -1]] = 0.5 * h
    r = np.zeros((n + 1, 3))
    r[:, 1] = s
    M = mobility(r)
    k = 0 if axis == "in-plane" else 2
    along, across = slice(1, None, 3), slice(k, None, 3)
    f = np.linalg.solve(M[along, along], s)  # at E = 1
    tension = np.cumsum(w * f)[:-1]
    base = np.zeros(3 * (n + 1))
    base[along] = f
    eye = np.eye(n + 1)
    L0 = M[across, across] @ np.column_stack([_transverse_force(e, 0.0 * tension, h, w) for e in eye])
    L1 = M[across, across] @ np.column_stack([_transverse_force(e, tension, h, w) for e in eye]) - L0
    L1 += AXES[axis] * eye
    for j in range(n + 1):
        up, down = r.copy(), r.copy()
        up[j, k] += step
        down[j, k] -= step
        L1[:, j] += ((mobility(up) - mobility(down)) @ base)[across] / (2.0 * step)
    return DisplacementOperator(s, L0, L1)


def displacement_spectrum(op: DisplacementOperator, eta: float) -> np.ndarray:
    """Shape eigenvalues [kR_perp / (g_perp L^4)] of ``op`` at eta, largest real part first: the two
    rigid motions (X = 1, translation; X = s, rotation; exact eigenvectors) are removed."""
    L = op.L0 + eta * op.L1
    zeta = np.linalg.eigvals(L)
    for v in (np.ones_like(op.s), op.s):
        zeta = np.delete(zeta, np.argmin(np.abs(zeta - v @ L @ v / (v @ v))))
    return zeta[np.argsort(-zeta.real)]


def displacement_threshold(op: DisplacementOperator, eta_max: float = 2000.0) -> float:
    """The buckling threshold eta_c of ``op`` (as :func:`buckling_threshold`)."""
    return _first_crossing(lambda e: float(displacement_spectrum(op, e)[0].real), eta_max)


def sbt_buckling_threshold(aspect: float, profile: str = "uniform", axis: str = "in-plane", n: int = 100) -> float:
    """eta_c = g_perp E L^4 / kR_perp with slender-body theory as the drag law (g_perp = 8 pi mu / (c + 1))."""
    return displacement_threshold(displacement_operator(sbt_mobility(aspect, profile), n, axis))


def compressed_rod(params: Params, grid: Grid) -> np.ndarray:
    """The straight rod along the compressional axis y of ``params.flow`` (planar extension),
    centred on the origin, with the axial strain of its compression (Newton on the stretch): the state."""
    layout = Layout.of(grid, params)
    if not layout.base:
        raise ParameterError("compressed_rod needs a free rod in a flow (the base frame in the state)")
    evaluate, jacobian_dense = _model(params)
    y = layout.with_base(np.zeros(layout.n_unknowns - 6), [0.0, -0.5 * grid.L + 0.5 * grid.dm[0], 0.0], [0.0, 0.0, 0.5 * np.pi])
    stretch = np.arange(6, y.size, 6)
    for _ in range(50):
        f = evaluate(y, params, grid)[stretch]
        if np.max(np.abs(f)) < 1e-9:
            return y
        J = jacobian_dense(params, grid, y)[np.ix_(stretch, stretch)]
        y[stretch] -= np.linalg.lstsq(J, f, rcond=None)[0]
    raise ParameterError("the compressed straight rod did not converge")


def _model(params: Params) -> tuple[Callable, Callable]:
    """(evaluate, jacobian_dense) of the drag law of ``params``: local (:mod:`shapeflow.model.dynamics`) or SBT (:mod:`shapeflow.model.sbt`)."""
    return (sbt.evaluate, sbt.jacobian_dense) if params.hydro == "sbt" else (dynamics.evaluate, dynamics.jacobian_dense)


def exact_jacobian(params: Params, grid: Grid, y: np.ndarray) -> np.ndarray:
    """The exact dense Jacobian (6 n_blocks, 6 n_blocks) about the state y: complex steps of the
    compiled right-hand side, the fields' nonlocal terms included (the stepper's is banded); with
    SBT, :func:`shapeflow.model.sbt.jacobian_dense` (complex steps too)."""
    if params.hydro == "sbt":
        return sbt.jacobian_dense(params, grid, y)
    coef, ends = params.coefficients(grid.n + 1), end_table(params)
    n = y.size
    V, out = np.empty((grid.n, 6), dtype=complex), np.empty(n, dtype=complex)
    J = np.empty((n, n))
    for c in range(n):
        yc = y.astype(complex)
        yc[c] += 1e-30j
        dynamics.rhs_into(yc, coef, grid.dm, grid.dn, ends, V, out)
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
