"""The rod by Chebyshev collocation in u (docs/theory.md, "Spectral discretisation in u"): a model
for the compiled steppers (:mod:`shapeflow.model.interface`), free (stress-free) ends only.

On the N + 1 Chebyshev-Lobatto nodes u_j = L (1 - cos(pi j / N)) / 2 of
``Grid(N, discretisation="spectral")`` the state is, as for the finite volumes, (w, Pi) at the N - 1
interior nodes with h = e1, Pi = 0 at the two end nodes. With D the differentiation matrix of the
degree-N interpolant (:class:`shapeflow.model.chebyshev.Chebyshev`), the physics of
:mod:`shapeflow.model.physics` is collocated: F, M, f, m on all nodes, the velocities on all nodes
(the ends included)

    gT v_j = (D F)_j + Pi_j x F_j + f_j,   gR Omega_j = (D M)_j + Pi_j x M_j + h_j x F_j + m_j,

and the rates at the interior nodes dh_j/dt = (D v)_j + Pi_j x v_j + h_j x Omega_j,
dPi_j/dt = (D Omega)_j + Pi_j x Omega_j. Conservative form: with the Clenshaw-Curtis weights c_j,
sum_j c_j (D v)_j = v(L) - v(0) exactly (D v is the exact derivative of a polynomial of degree N,
integrated exactly by the rule), the discrete int dv/du du of the continuum.

The Jacobian is dense, one block of 6 (N-1) (the steppers' block solver is then a dense LU with
partial pivoting, :mod:`shapeflow.numerics.linalg`), analytic (:func:`jacobian_into`; the FV
kernels' local 6 x 6 derivatives of :mod:`shapeflow.model.dynamics`); ``jvp`` is one complex step
through the compiled right-hand side. Tangent vectors (J'(y)[w]) are not
provided: :func:`jacobian_derivative` raises.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numba import njit

from shapeflow.model import interface
from shapeflow.model import rod as rod_model
from shapeflow.model.chebyshev import Chebyshev
from shapeflow.model.coefficients import CoefficientTable
from shapeflow.model.dynamics import (
    ALPHA,
    BETA,
    DELTA,
    EPS,
    GR,
    GRP,
    GT,
    GTP,
    KR1,
    KR2,
    KT1,
    KT2,
    PT,
    _direct_terms,
    _hat,
    _midpoint_block,
    shape_channel_weights,
    shape_channels_into,
)
from shapeflow.model.grid import Grid
from shapeflow.model.params import ParameterError, Params
from shapeflow.model.physics import (
    active_density,
    curvature_rate,
    elastic_force,
    elastic_moment,
    force_balance,
    strain_rate,
    torque_balance,
)

#: Imaginary step of the complex steps (exact to round-off for any tiny step).
STEP = rod_model.STEP


def check_supported(params: Params, profiles: bool = False) -> None:
    """Raise :class:`ParameterError`, naming the parameter, for what the spectral model does not
    cover: ends other than free, tip loads, temperature > 0, flows or gravity, hydro='sbt',
    coefficient profiles."""
    unsupported = {
        "left": (params.left != "free", f"left={params.left!r}; allowed: free"),
        "right": (params.right != "free", f"right={params.right!r}; allowed: free"),
        "tip_force": (params.tip_force != 0.0 or params.tip_torque != 0.0, "tip_force/tip_torque must be 0"),
        "temperature": (params.temperature > 0.0, f"temperature={params.temperature:g} must be 0"),
        "flow": (params.has_fields, "flow/gravity must be zero"),
        "hydro": (params.hydro != "local", f"hydro={params.hydro!r}; allowed: local"),
        "profiles": (profiles, "coefficient profiles are not supported (uniform coefficients only)"),
    }
    for name, (bad, text) in unsupported.items():
        if bad:
            raise ParameterError(f"discretisation='spectral' (free ends, uniform coefficients, local drag): {name}: {text}")


@njit(cache=True, error_model="numpy", inline="always")
def _node(y, j, n):
    """(w, Pi) at node j: from y at the interior nodes, zero at the two free ends."""
    if j == 0 or j == n:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    b = 6 * (j - 1)
    return y[b], y[b + 1], y[b + 2], y[b + 3], y[b + 4], y[b + 5]


@njit(cache=True, error_model="numpy", inline="always")
def _derivative(D, j, A):
    """(D A)[j] as a 6-tuple: row j of the derivative of the node values A (N+1, 6)."""
    d0 = d1 = d2 = d3 = d4 = d5 = 0.0 * A[0, 0]
    for k in range(D.shape[0]):
        a = D[j, k]
        d0 += a * A[k, 0]
        d1 += a * A[k, 1]
        d2 += a * A[k, 2]
        d3 += a * A[k, 3]
        d4 += a * A[k, 4]
        d5 += a * A[k, 5]
    return d0, d1, d2, d3, d4, d5


@njit(cache=True, error_model="numpy")
def node_velocities_into(y, coef, D, FM, V):
    """(v, Omega) on the N+1 nodes into V (N+1, 6); FM (N+1, 6): workspace (F, M on the nodes),
    of y's dtype like V."""
    n = D.shape[0] - 1
    for j in range(n + 1):
        w0, w1, w2, p0, p1, p2 = _node(y, j, n)
        FM[j, 0], FM[j, 1], FM[j, 2] = elastic_force(coef[KT1, j], coef[KT2, j], w0, w1, w2)
        FM[j, 3], FM[j, 4], FM[j, 5] = elastic_moment(coef[KR1, j], coef[KR2, j], p0, p1, p2)
    for j in range(n + 1):
        d0, d1, d2, d3, d4, d5 = _derivative(D, j, FM)
        w0, w1, w2, p0, p1, p2 = _node(y, j, n)
        P, F, M = (p0, p1, p2), (FM[j, 0], FM[j, 1], FM[j, 2]), (FM[j, 3], FM[j, 4], FM[j, 5])
        f1, f2 = active_density(coef[ALPHA, j], coef[EPS, j], p1, p2)
        m1, m2 = active_density(coef[DELTA, j], coef[BETA, j], p1, p2)
        b0, b1, b2 = force_balance((d0, d1, d2), P, F, (coef[PT, j], f1, f2))
        c0, c1, c2 = torque_balance((d3, d4, d5), P, M, (1.0 + w0, w1, w2), F, (0.0, m1, m2))
        V[j, 0], V[j, 1], V[j, 2] = b0 / coef[GTP, j], b1 / coef[GT, j], b2 / coef[GT, j]
        V[j, 3], V[j, 4], V[j, 5] = c0 / coef[GRP, j], c1 / coef[GR, j], c2 / coef[GR, j]


@njit(cache=True, error_model="numpy")
def rhs_into(y, coef, D, FM, V, out):
    """dy/dt into out (6 (N-1),); V (N+1, 6) ends holding the node velocities, FM a workspace."""
    node_velocities_into(y, coef, D, FM, V)
    n = D.shape[0] - 1
    for j in range(1, n):
        d0, d1, d2, d3, d4, d5 = _derivative(D, j, V)
        b = 6 * (j - 1)
        P, H = (y[b + 3], y[b + 4], y[b + 5]), (1.0 + y[b], y[b + 1], y[b + 2])
        v, O = (V[j, 0], V[j, 1], V[j, 2]), (V[j, 3], V[j, 4], V[j, 5])
        out[b], out[b + 1], out[b + 2] = strain_rate((d0, d1, d2), P, v, H, O)
        out[b + 3], out[b + 4], out[b + 5] = curvature_rate((d3, d4, d5), P, O)


#: Coefficient rows of the six velocity components' drags and of the six fields' stiffnesses.
DRAG_ROWS = (GTP, GT, GT, GRP, GR, GR)
STIFFNESS_ROWS = (KT1, KT2, KT2, KR1, KR2, KR2)


@njit(cache=True, error_model="numpy")
def jacobian_into(y, coef, D, FM, V, A, E, C, J):
    """The exact Jacobian d(dy/dt)/dy (n, n) into J, analytically. With V_j = g_j^-1 s_j (g_j the
    drags at node j), ds_j/dy_k = D_jk K_k + delta_jk A_k (K the stiffnesses, A the local part) and
    dy_i/dt = (D V)_i + b(y_i, V_i), C_i = db/dV_i:
    J_ik = sum_j D_ij g_j^-1 D_jk K_k + D_ik (g_k^-1 A_k + C_i g_i^-1 K_k) + delta_ik (db/dy_i + C_i g_i^-1 A_i).
    Workspaces: FM, V (N+1, 6), A (N+1, 6, 6), E (6, N+1, N+1), C (6, 6)."""
    n = D.shape[0] - 1
    node_velocities_into(y, coef, D, FM, V)
    E[:, :, :] = 0.0
    for a in range(6):
        for i in range(1, n):
            for j in range(n + 1):
                t = D[i, j] / coef[DRAG_ROWS[a], j]
                for k in range(1, n):
                    E[a, i, k] += t * D[j, k]
    ig = np.empty(6)
    for k in range(1, n):
        b = 6 * (k - 1)
        P, H = (y[b + 3], y[b + 4], y[b + 5]), (1.0 + y[b], y[b + 1], y[b + 2])
        F = elastic_force(coef[KT1, k], coef[KT2, k], y[b], y[b + 1], y[b + 2])
        M = elastic_moment(coef[KR1, k], coef[KR2, k], y[b + 3], y[b + 4], y[b + 5])
        for a in range(6):
            ig[a] = 1.0 / coef[DRAG_ROWS[a], k]
        _midpoint_block(P, F, M, H, coef, k, 0.0, 1.0, ig, A[k])  # sigma = 0: half the local part g^-1 A
        A[k] *= 2.0
    J[:, :] = 0.0
    for i in range(1, n):
        r = 6 * (i - 1)
        C[:, :] = 0.0
        _hat(y[r + 3], y[r + 4], y[r + 5], C, 0, 0, 1.0)  # d(Pi x v)/dv
        _hat(1.0 + y[r], y[r + 1], y[r + 2], C, 0, 3, 1.0)  # d(h x Omega)/dOmega
        _hat(y[r + 3], y[r + 4], y[r + 5], C, 3, 3, 1.0)  # d(Pi x Omega)/dOmega
        for a in range(6):
            ig[a] = 1.0 / coef[DRAG_ROWS[a], i]
        for k in range(1, n):
            c = 6 * (k - 1)
            dik = D[i, k]
            for a in range(6):
                J[r + a, c + a] += E[a, i, k] * coef[STIFFNESS_ROWS[a], k]
                for q in range(6):
                    J[r + a, c + q] += dik * (A[k, a, q] + C[a, q] * ig[q] * coef[STIFFNESS_ROWS[q], k])
        own = J[r : r + 6, r : r + 6]
        _direct_terms((V[i, 0], V[i, 1], V[i, 2]), (V[i, 3], V[i, 4], V[i, 5]), own)
        for a in range(6):
            for q in range(6):
                t = 0.0
                for p in range(6):
                    t += C[a, p] * A[i, p, q]
                own[a, q] += t


class Spectral(NamedTuple):
    """The spectral rod model: coef (13, N+1) the coefficients now, rows/knots/poly their time
    dependence (:class:`~shapeflow.model.coefficients.CoefficientTable`), D (N+1, N+1) the
    differentiation matrix [1/L], chan_w (8, N-1) the shape-channel weights (0 rows: none), then
    workspaces."""

    coef: np.ndarray
    rows: np.ndarray
    knots: np.ndarray
    poly: np.ndarray
    D: np.ndarray
    chan_w: np.ndarray
    FM: np.ndarray  # (N+1, 6) F, M on the nodes
    V: np.ndarray  # (N+1, 6) node velocities of the last rhs evaluation
    A: np.ndarray  # (N+1, 6, 6) Jacobian workspaces (jacobian_into)
    E: np.ndarray  # (6, N+1, N+1)
    C: np.ndarray  # (6, 6)
    FMc: np.ndarray  # complex copies of FM, V (jvp)
    Vc: np.ndarray
    yc: np.ndarray  # (n,) complex
    fc: np.ndarray  # (n,) complex

    @property
    def block(self) -> int:
        """The size of the Jacobian's one block: all unknowns."""
        return self.yc.shape[0]


@functools.lru_cache(maxsize=32)
def _chebyshev(n: int) -> Chebyshev:
    """The nodes and matrices of degree n, built once per n (every model of a run's grid asks)."""
    return Chebyshev(n)


def differentiation(grid: Grid) -> np.ndarray:
    """D (N+1, N+1) [1/L]: d/du of the degree-N interpolant on the nodes of a spectral ``grid``."""
    if not grid.spectral:
        raise ParameterError(f"grid discretisation={grid.discretisation!r}: the spectral model needs discretisation='spectral'")
    return _chebyshev(grid.n).D / grid.L


def spectral(table: CoefficientTable, grid: Grid, t: float, params: Params | None = None, channels: bool = True) -> Spectral:
    """The spectral model of ``grid`` with coefficients ``table`` at time t [T] (``params``: checked
    by :func:`check_supported`); ``channels``: record the shape channels after every step."""
    if params is not None:
        check_supported(params)
    n, nu = grid.n, 6 * (grid.n - 1)
    chan_w = shape_channel_weights(grid, params) if channels else np.empty((0, n - 1))
    c = np.complex128
    return Spectral(
        table.at(t), table.rows, table.knots, table.poly, differentiation(grid), chan_w, np.empty((n + 1, 6)),
        np.empty((n + 1, 6)), np.empty((n + 1, 6, 6)), np.empty((6, n + 1, n + 1)), np.empty((6, 6)),
        np.empty((n + 1, 6), dtype=c), np.empty((n + 1, 6), dtype=c), np.empty(nu, dtype=c), np.empty(nu, dtype=c),
    )  # fmt: skip


def evaluate(y: np.ndarray, coef: np.ndarray, grid: Grid) -> np.ndarray:
    """dy/dt (6 (N-1),) at y with the coefficient table coef (13, N+1) (compiled)."""
    n = grid.n
    out = np.empty(6 * (n - 1))
    rhs_into(np.ascontiguousarray(y, dtype=float), coef, differentiation(grid), np.empty((n + 1, 6)), np.empty((n + 1, 6)), out)
    return out


def node_velocities(y: np.ndarray, coef: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """v and Omega on the N+1 nodes, (N+1, 3) each, collocated (no averaging or extrapolation)."""
    V = np.empty((grid.n + 1, 6))
    node_velocities_into(np.ascontiguousarray(y, dtype=float), coef, differentiation(grid), np.empty((grid.n + 1, 6)), V)
    return V[:, :3], V[:, 3:]


def jacobian_dense(params: Params, grid: Grid, y: np.ndarray | None = None) -> np.ndarray:
    """The dense Jacobian (6 (N-1), 6 (N-1)) at y (default: the straight rod, y = 0)."""
    check_supported(params)
    y = np.zeros(6 * (grid.n - 1)) if y is None else np.ascontiguousarray(y, dtype=float)
    m = spectral(CoefficientTable(params.coefficients(grid.n + 1)), grid, 0.0, params, channels=False)
    J = np.empty((y.size, y.size))
    jacobian_into(y, m.coef, m.D, m.FM, m.V, m.A, m.E, m.C, J)
    return J


@njit(cache=True, error_model="numpy", inline="always")
def rhs(m, y, out):
    """out = dy/dt (6 (N-1),); m.V ends holding the node velocities (for :func:`record`)."""
    rhs_into(y, m.coef, m.D, m.FM, m.V, out)


@njit(cache=True, error_model="numpy", inline="always")
def jacobian(m, y, lower, diag, upper):
    """The one block diag[0] (n, n); lower, upper (1, n, n) are not used (zero)."""
    lower[0, :, :] = 0.0
    upper[0, :, :] = 0.0
    jacobian_into(y, m.coef, m.D, m.FM, m.V, m.A, m.E, m.C, diag[0])


@njit(cache=True, error_model="numpy", inline="always")
def jvp(m, y, w, out):
    """out = J(y) w by one complex step through the compiled right-hand side."""
    yc, fc = m.yc, m.fc
    for j in range(y.shape[0]):
        yc[j] = complex(y[j], STEP * w[j])
    rhs_into(yc, m.coef, m.D, m.FMc, m.Vc, fc)
    for j in range(y.shape[0]):
        out[j] = fc[j].imag / STEP


@njit(cache=True, error_model="numpy", inline="always")
def jacobian_derivative(m, y, w, Hl, Hd, Hu):
    """Not available: tangent vectors are refused before a run (:func:`shapeflow.solve.integrate.tangent_flow`)."""
    raise NotImplementedError("tangent vectors (J'(y)[w]) are not available for the spectral discretisation")


@njit(cache=True, error_model="numpy", inline="always")
def record(m, y, f, rec, q):
    """rec = (V (M, 6), G (M, 2K)): (v, Omega) at u = 0 (node 0 of the rhs evaluation of f) and
    the shape channels with rates."""
    rec_v, rec_g = rec
    for r in range(6):
        rec_v[q, r] = m.V[0, r]
    if m.chan_w.shape[0] > 0:
        shape_channels_into(y, f, m.chan_w, rec_g[q])


interface.implement(  # set_time, time_step: the rod's (the same coefficient fields)
    Spectral, set_time=rod_model.set_time, time_step=rod_model.time_step, rhs=rhs, jacobian=jacobian, jvp=jvp,
    jacobian_derivative=jacobian_derivative, record=record,
)  # fmt: skip
