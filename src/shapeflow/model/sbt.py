"""The rod with slender-body theory as its drag law, a model for the compiled steppers
(:mod:`shapeflow.model.interface`; docs/theory.md, "Slender-body theory in the integrator").

Everything but the translational velocity is the rod's (:mod:`shapeflow.model.dynamics`): the force
density b = DF + f that the rod exerts on the fluid and the rotation Omega = (DM + h x F + m) / gR
on the N cell midpoints (``midpoint_velocities`` with a coefficient table whose gT rows are 1, so
that it returns b itself), and the compatibility rates from the midpoint velocities
(``rhs_from_velocities``). In between, the midpoint velocities (frame components)

    v_k = Q_k^T sum_j M_kj Q_j b_j

with M the RPY-regularised SBT mobility of :mod:`shapeflow.model.hydro` on the midpoints (midpoint
rule, weights dm; local correction from the reference arc length u) and Q_k, r_k the frame and
position of midpoint k relative to midpoint 0, integrated along u from the state inside the
right-hand side (dQ/du = Q hat(Pi), dr/du = Q h: Cayley steps through the nodes, second order).
The state is the rod's, and the mobility depends on the shape alone (Euclidean-invariant). With a
background flow or gravity (:mod:`shapeflow.model.fields`) the state starts with the base frame's
block, the force density carries gravity, b + R^T g, and v_k adds the flow R_k^T G x_k at the
cell's pose relative to the base (:func:`cell_flow`; the base's uniform flow G r0 moves the base
frame, :func:`shapeflow.model.fields.base_rate`); Omega is relative to the fluid's rotation, as
for the local drag.
Rotation about the axis and the rotational drag stay local: the rotlet terms of SBT are
O(aspect^2) smaller than the force terms for a slender rod.

Units: SBT has a viscosity mu, the model a drag gT (the time unit T = gT L^4 / kR_perp). They are
tied by 8 pi mu = gT (c + 1), c = 2 ln(1/aspect): SBT's local term alone is then resistive-force
theory with the paper's perpendicular drag gT and the parallel drag gT (c + 1) / (2 c - 2)
(:func:`local_drag_ratio`; -> 1/2 as aspect -> 0), to which ``hydro='sbt'`` tends at small aspect ratio
with relative corrections O(1/c).

The Jacobian the steppers get is the rod's analytic block-tridiagonal one with that local drag
(``rod.coef``: the rod's table with those drags), an approximation (the exact one is dense), so any
stepper of :mod:`shapeflow.numerics.rodas` runs the model; ``jvp`` is exact (complex step through the
SBT right-hand side), and so is the dense one of :func:`jacobian_dense` (the linearisation); runs use
the dense difference Jacobian of :func:`timed_jacobian` (:func:`shapeflow.solve.integrate.integrate`:
BDF; RODAS5's steps collapse with the approximate one; docs/theory.md gives the measurements).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba import njit

from shapeflow.model import interface
from shapeflow.model import rod as rod_model
from shapeflow.model.coefficients import CoefficientTable
from shapeflow.model.dynamics import (
    SHAPE_CHANNELS,
    _node,
    _to_nodes,
    midpoint_velocities,
    rhs_from_velocities,
    uniform_flow,
)
from shapeflow.model.fields import field_terms, first_cell, has_fields, next_cell
from shapeflow.model.grid import Grid
from shapeflow.model.hydro import Radius, local_correction, rpy_width
from shapeflow.model.params import ROW, ParameterError, Params
from shapeflow.model.rod import Rod

GT, GTP = ROW["gT"], ROW["gT_par"]


def log_coefficient(aspect: float) -> float:
    """SBT's c = ln(1/aspect^2) at the middle of the rod."""
    return -2.0 * math.log(aspect)


def local_drag_ratio(aspect: float) -> float:
    """g_par / g_perp of SBT's local term: (c + 1) / (2 c - 2)."""
    c = log_coefficient(aspect)
    return (c + 1.0) / (2.0 * c - 2.0)


class Slender(NamedTuple):
    """The rod model ``rod`` (:class:`shapeflow.model.rod.Rod`; its ``coef`` the table of the
    approximate Jacobian: the local drag of SBT's local term; its workspace ``V`` the midpoint
    velocities of the last right-hand side) and SBT's data: cf (13, N+1) the same table with the
    translational drag rows 1 (force densities); corr (2, N) the local correction (c_i, c_tt) of the
    midpoints; wq (N,) their weights dm [L]; par (2,) the RPY width delta [L] and
    1 / (8 pi mu) = 1 / (gT (c + 1)) [L^2 / (T kR_perp)]."""

    rod: Rod
    cf: np.ndarray
    corr: np.ndarray
    wq: np.ndarray
    par: np.ndarray

    BLOCK = 6

    @property
    def n_blocks(self) -> int:
        return self.rod.n_blocks


@functools.cache
def _hydro_data(grid: Grid, profile: str, aspect: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(corr (2, N), wq (N,), delta) of the midpoints of ``grid`` (cached: O(N^2))."""
    radius = Radius(profile, aspect)
    s = 0.5 * (grid.u[1:] + grid.u[:-1])
    delta = rpy_width(radius, grid.L, float(grid.dm.max()))
    c_i, c_tt = local_correction(s, grid.dm, grid.u, radius, delta)
    return np.stack([c_i, c_tt]), grid.dm.copy(), delta


def _check(params: Params, table: CoefficientTable) -> None:
    if params.hydro != "sbt":
        raise ParameterError(f"the slender-body model needs hydro='sbt'; got hydro={params.hydro!r}")
    if any(int(r) in (GT, GTP) for r in table.rows) or np.any(table.base[GT] != params.gT):
        raise ParameterError("hydro='sbt' with a profile of gT: SBT sets the translational drag (from gT and the aspect ratio)")


def slender(table: CoefficientTable, grid: Grid, t: float, params: Params, channels: bool = True) -> Slender:
    """The SBT model of ``grid`` with coefficients ``table`` at time t [T] (``params.hydro`` = 'sbt')."""
    _check(params, table)
    base = rod_model.rod(table, grid, t, params, channels)
    ratio, gT = local_drag_ratio(params.aspect), params.gT
    base.coef[GTP] = ratio * gT  # the approximate Jacobian's local drag
    cf = base.coef.copy()
    cf[GT], cf[GTP] = 1.0, 1.0
    corr, wq, delta = _hydro_data(grid, params.radius_profile, params.aspect)
    par = np.array([delta, 1.0 / (gT * (log_coefficient(params.aspect) + 1.0))])
    return Slender(base, cf, corr, wq, par)


# ----------------------------------------------------------------------------
# Compiled kernels
# ----------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", inline="always")
def _cayley_step(Q, k, a0, a1, a2, out, q):
    """out[q] = Q[k] cay(hat(a)), cay(A) = (I - A/2)^{-1} (I + A/2) = I + 4 / (4 + |a|^2) (A + A^2 / 2):
    orthogonal, exp(A) to second order, rational in a (complex steps pass through)."""
    s = 4.0 / (4.0 + a0 * a0 + a1 * a1 + a2 * a2)
    A = ((0.0 * a0, -a2, a1), (a2, 0.0 * a0, -a0), (-a1, a0, 0.0 * a0))
    for r in range(3):
        for c in range(3):
            acc = Q[k, r, c]
            for p in range(3):
                a2pc = 0.0 * a0
                for m in range(3):
                    a2pc += A[p][m] * A[m][c]
                acc += s * Q[k, r, p] * (A[p][c] + 0.5 * a2pc)
            out[q, r, c] = acc


@njit(cache=True, error_model="numpy")
def midpoint_frames(y, coef, dm, ends, Q, X, T):
    """Frames Q (N, 3, 3) (columns the directors, lab components), positions X (N, 3) and unit
    tangents T (N, 3) of the N midpoints in the frame of midpoint 0, from the state y."""
    n = dm.shape[0]
    P = np.empty((1, 3, 3), dtype=Q.dtype)
    for r in range(3):
        for c in range(3):
            Q[0, r, c] = 1.0 if r == c else 0.0
        X[0, r] = 0.0
    for k in range(n):
        wl0, wl1, wl2, _, _, _ = _node(y, k, n, coef, ends)
        wr0, wr1, wr2, p0, p1, p2 = _node(y, k + 1, n, coef, ends)
        H0, H1, H2 = 1.0 + 0.5 * (wl0 + wr0), 0.5 * (wl1 + wr1), 0.5 * (wl2 + wr2)
        inv = 1.0 / np.sqrt(H0 * H0 + H1 * H1 + H2 * H2)
        for r in range(3):
            T[k, r] = (Q[k, r, 0] * H0 + Q[k, r, 1] * H1 + Q[k, r, 2] * H2) * inv
        if k == n - 1:
            break
        half = 0.5 * dm[k]
        _cayley_step(Q, k, p0 * half, p1 * half, p2 * half, P, 0)
        half = 0.5 * dm[k + 1]
        _cayley_step(P, 0, p0 * half, p1 * half, p2 * half, Q, k + 1)
        step = 0.5 * (dm[k] + dm[k + 1])
        for r in range(3):
            X[k + 1, r] = X[k, r] + step * (P[0, r, 0] * (1.0 + wr0) + P[0, r, 1] * wr1 + P[0, r, 2] * wr2)


@njit(cache=True, error_model="numpy")
def mobility_apply(X, T, G, corr, wq, delta, U):
    """U (N, 3) = 8 pi mu times the SBT velocities of the lab force densities G (N, 3) at the
    midpoints X (N, 3) with tangents T: the local correction plus the RPY sum (symmetric, each pair once)."""
    n = X.shape[0]
    self_i = 4.0 / (3.0 * delta)
    for k in range(n):
        tg = T[k, 0] * G[k, 0] + T[k, 1] * G[k, 1] + T[k, 2] * G[k, 2]
        for r in range(3):
            U[k, r] = (corr[0, k] + self_i * wq[k]) * G[k, r] + corr[1, k] * tg * T[k, r]
    for k in range(n):
        for j in range(k + 1, n):
            R0, R1, R2 = X[k, 0] - X[j, 0], X[k, 1] - X[j, 1], X[k, 2] - X[j, 2]
            d2 = R0 * R0 + R1 * R1 + R2 * R2
            d = np.sqrt(d2)
            if d.real >= 2.0 * delta:  # c_I I + c_RR R R / |R|^2 as in hydro.rpy_coefficients
                ci = (1.0 + 2.0 * delta * delta / (3.0 * d2)) / d
                crr = (1.0 - 2.0 * delta * delta / d2) / (d * d2)
            else:
                ci = self_i * (1.0 - 9.0 * d / (32.0 * delta))
                crr = self_i * 3.0 / (32.0 * delta * d)
            rg_j = R0 * G[j, 0] + R1 * G[j, 1] + R2 * G[j, 2]
            rg_k = R0 * G[k, 0] + R1 * G[k, 1] + R2 * G[k, 2]
            U[k, 0] += wq[j] * (ci * G[j, 0] + crr * rg_j * R0)
            U[k, 1] += wq[j] * (ci * G[j, 1] + crr * rg_j * R1)
            U[k, 2] += wq[j] * (ci * G[j, 2] + crr * rg_j * R2)
            U[j, 0] += wq[k] * (ci * G[k, 0] + crr * rg_k * R0)
            U[j, 1] += wq[k] * (ci * G[k, 1] + crr * rg_k * R1)
            U[j, 2] += wq[k] * (ci * G[k, 2] + crr * rg_k * R2)


@njit(cache=True, error_model="numpy")
def cell_flow(y, coef, dm, ends, W):
    """W (N, 3): the background flow R_k^T G x_k at the N midpoints (frame components), their
    poses (R_k, x_k) relative to the base marched from the base frame by :func:`shapeflow.model.fields.first_cell` and
    :func:`shapeflow.model.fields.next_cell` as in :func:`shapeflow.model.dynamics.midpoint_velocities`."""
    n = dm.shape[0]
    R, X = first_cell(y, _node(y, 0, n, coef, ends), _node(y, 1, n, coef, ends), dm[0], ends, False)
    for k in range(n):
        U, _, _ = field_terms(R, X, ends)
        W[k, 0], W[k, 1], W[k, 2] = U[0], U[1], U[2]
        if k < n - 1:
            R, X = next_cell(R, X, _node(y, k + 1, n, coef, ends), 0.5 * dm[k], 0.5 * dm[k + 1])


@njit(cache=True, error_model="numpy")
def sbt_midpoint_velocities(y, cf, dm, ends, corr, wq, par, V):
    """(v, Omega) on the N midpoints into V (N, 6): v through the SBT mobility, Omega local. With
    lab-frame fields (:mod:`shapeflow.model.fields`) the force density on the fluid carries gravity,
    v = U + Q^T M (Q (b + R^T g)) relative to the flow U at the cell, and Omega the fluid's rotation."""
    n = dm.shape[0]
    midpoint_velocities(y, cf, dm, ends, V)  # V[:, :3]: b (+ R^T g + U with fields; the gT rows of cf are 1)
    Q = np.empty((n, 3, 3), dtype=V.dtype)
    X = np.empty((n, 3), dtype=V.dtype)
    T = np.empty((n, 3), dtype=V.dtype)
    G = np.empty((n, 3), dtype=V.dtype)
    U = np.empty((n, 3), dtype=V.dtype)
    W = np.zeros((n, 3), dtype=V.dtype)  # the flow at the cells
    if has_fields(ends):
        cell_flow(y, cf, dm, ends, W)
    midpoint_frames(y, cf, dm, ends, Q, X, T)
    for k in range(n):
        b0, b1, b2 = V[k, 0] - W[k, 0], V[k, 1] - W[k, 1], V[k, 2] - W[k, 2]
        for r in range(3):
            G[k, r] = Q[k, r, 0] * b0 + Q[k, r, 1] * b1 + Q[k, r, 2] * b2
    mobility_apply(X, T, G, corr, wq, par[0], U)
    for k in range(n):
        for c in range(3):
            V[k, c] = par[1] * (Q[k, 0, c] * U[k, 0] + Q[k, 1, c] * U[k, 1] + Q[k, 2, c] * U[k, 2]) + W[k, c]


@njit(cache=True, error_model="numpy", inline="always")
def rhs(m, y, out):
    r = m.rod
    sbt_midpoint_velocities(y, m.cf, r.dm, r.ends, m.corr, m.wq, m.par, r.V)
    rhs_from_velocities(y, m.cf, r.dm, r.dn, r.ends, r.V, out)


@njit(cache=True, error_model="numpy", inline="always")
def set_time(m, t):
    r = m.rod
    rod_model.coef_at(t, r.coef, r.rows, r.knots, r.poly)
    rod_model.coef_at(t, m.cf, r.rows, r.knots, r.poly)


@njit(cache=True, error_model="numpy", inline="always")
def time_step(m):
    return rod_model.time_step(m.rod)


@njit(cache=True, error_model="numpy", inline="always")
def jacobian(m, y, lower, diag, upper):
    """The rod's analytic block-tridiagonal Jacobian with SBT's local drag: an approximation."""
    rod_model.jacobian(m.rod, y, lower, diag, upper)


@njit(cache=True, error_model="numpy", inline="always")
def jvp(m, y, w, out):
    """out = J(y) w, exact: a complex step through the SBT right-hand side."""
    r = m.rod
    yc, fc = r.yc, r.fc
    for j in range(y.shape[0]):
        yc[j] = complex(y[j], rod_model.STEP * w[j])
    sbt_midpoint_velocities(yc, m.cf, r.dm, r.ends, m.corr, m.wq, m.par, r.Vc)
    rhs_from_velocities(yc, m.cf, r.dm, r.dn, r.ends, r.Vc, fc)
    for j in range(y.shape[0]):
        out[j] = fc[j].imag / rod_model.STEP


@njit(cache=True, error_model="numpy", inline="always")
def jacobian_derivative(m, y, w, Hl, Hd, Hu):
    """J'(y)[w] of the approximate Jacobian (tangent vectors of SBT runs are refused upstream)."""
    rod_model.jacobian_derivative(m.rod, y, w, Hl, Hd, Hu)


@njit(cache=True, error_model="numpy", inline="always")
def record(m, y, f, rec, q):
    """The rod's record, from the SBT velocities of the last right-hand side."""
    rod_model.record(m.rod, y, f, rec, q)


interface.implement(
    Slender, set_time=set_time, time_step=time_step, rhs=rhs, jacobian=jacobian, jvp=jvp,
    jacobian_derivative=jacobian_derivative, record=record,
)  # fmt: skip


# ----------------------------------------------------------------------------
# Python entry points
# ----------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _rhs_of(m, y, out):
    interface.rhs(m, y, out)


@njit(cache=True, error_model="numpy")
def _jvp_of(m, y, w, out):
    interface.jvp(m, y, w, out)


@njit(cache=True, error_model="numpy")
def first_record(m, y, f, rec):
    """Row 0 of the record ``rec`` for state y with rate f, just evaluated by the model (the record before the first step)."""
    interface.record(m, y, f, rec, 0)


@njit(cache=True, error_model="numpy")
def _set_time_of(m, t):
    interface.set_time(m, t)


def timed_rate(m: Slender) -> Callable[[float, np.ndarray], np.ndarray]:
    """f(t, y) = dy/dt of the model m at time t [T] (the coefficients set to t first)."""

    def f(t: float, y: np.ndarray) -> np.ndarray:
        _set_time_of(m, t)
        return rate(m, y)

    return f


#: Relative step of the difference Jacobian, and the floor of |y_j| it scales with (strains ~1e-4, Pi ~1).
DIFFERENCE_STEP, DIFFERENCE_FLOOR = 1e-7, 1e-3


def timed_jacobian(m: Slender) -> Callable[[float, np.ndarray], np.ndarray]:
    """J(t, y): the dense Jacobian (n, n) of the model m at time t by forward differences of the
    real right-hand side (n + 1 of them, O(N^3)), the runs' Jacobian: BDF's Newton iterations took
    the same steps and Jacobians with it as with the exact complex-step one (U-shape, N = 100,
    final states within 1.2e-9) in half the time, a complex SBT right-hand side costing ~8 real ones."""

    def J(t: float, y: np.ndarray) -> np.ndarray:
        _set_time_of(m, t)
        y = np.ascontiguousarray(y, dtype=float)
        f0 = rate(m, y)
        out, yp = np.empty((y.size, y.size)), y.copy()
        for j in range(y.size):
            step = DIFFERENCE_STEP * max(abs(y[j]), DIFFERENCE_FLOOR)
            yp[j] = y[j] + step
            out[:, j] = (rate(m, yp) - f0) / (yp[j] - y[j])
            yp[j] = y[j]
        return out

    return J


def _dense_jacobian(m: Slender, y: np.ndarray) -> np.ndarray:
    n = y.size
    y = np.ascontiguousarray(y, dtype=float)
    J, e, col = np.empty((n, n)), np.zeros(n), np.empty(n)
    for j in range(n):
        e[j] = 1.0
        _jvp_of(m, y, e, col)
        J[:, j] = col
        e[j] = 0.0
    return J


def record_entry(m: Slender, y: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A step-record row ((v, Omega) at u = 0 (6,), the shape channels with rates) of state y whose
    rate f the model just evaluated (:class:`shapeflow.model.rod.StepRecord`)."""
    V, G = np.empty((1, 6)), np.full((1, 2 * len(SHAPE_CHANNELS)), np.nan)
    first_record(m, y, f, (V, G))
    return V[0], G[0]


@functools.cache
def warm_up() -> None:
    """Compile (or load from numba's cache) the model's functions on a tiny grid, so that timed runs exclude compilation."""
    m = model_of(Params(alpha=1.0, hydro="sbt"), Grid(8))
    y = np.full(6 * m.n_blocks, 1e-6)
    record_entry(m, y, timed_rate(m)(0.0, y))
    timed_jacobian(m)(0.0, y)


def model_of(params: Params, grid: Grid) -> Slender:
    """The autonomous SBT model of uniform ``params`` on ``grid``."""
    return slender(CoefficientTable(params.coefficients(grid.n + 1)), grid, 0.0, params)


def rate(m: Slender, y: np.ndarray) -> np.ndarray:
    """dy/dt of the model m at y (6 n_blocks,); m.rod.V ends holding the midpoint velocities."""
    out = np.empty(y.size)
    _rhs_of(m, np.ascontiguousarray(y, dtype=float), out)
    return out


def evaluate(y: np.ndarray, params: Params, grid: Grid) -> np.ndarray:
    """dy/dt at state y with SBT drag (uniform ``params``, compiled)."""
    return rate(model_of(params, grid), y)


def jacobian_dense(params: Params, grid: Grid, y: np.ndarray | None = None) -> np.ndarray:
    """The exact dense Jacobian d(ydot)/dy (n, n) of uniform ``params`` at y (default the straight rod y = 0)."""
    m = model_of(params, grid)
    return _dense_jacobian(m, np.zeros(6 * m.n_blocks) if y is None else y)


def node_velocities(y: np.ndarray, coef: np.ndarray, grid: Grid, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """v and Omega (N+1, 3) each on the nodes with SBT drag (as :func:`shapeflow.model.dynamics.node_velocities`
    for the local drag: midpoint values averaged and extrapolated to the ends)."""
    m = slender(CoefficientTable(coef), grid, 0.0, params, channels=False)
    rate(m, y)
    W = np.zeros((grid.n, 3))
    uniform_flow(y, coef, grid.dm, m.rod.ends, W)  # lab velocities
    V = _to_nodes(m.rod.V + np.pad(W, ((0, 0), (0, 3))), grid)
    return V[:, :3], V[:, 3:]
