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

The Jacobian is dense (the mobility couples all midpoints) and analytic, in O(N^2)
(:func:`dense_jacobian_into`): the rates are banded in (y, v, Omega), the force density is banded in
y, and a node's (w, Pi) moves the midpoints after it rigidly, which by Euclidean invariance changes
the velocities through the pairs of midpoints on either side of it only (prefix sums). The runs use
it (:func:`timed_jacobian`; :func:`shapeflow.solve.integrate.integrate`: BDF). The compiled steppers
get it in a workspace of one dense block, or, in 6 x 6 blocks, the rod's analytic
block-tridiagonal Jacobian with SBT's local drag (``rod.coef``: the rod's table with those drags),
an approximation with which RODAS5's steps collapse; ``jvp`` is exact (complex step through the
SBT right-hand side), and so is :func:`jacobian_dense` (column by column; the linearisation).
docs/theory.md gives the measurements.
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
    assemble_into,
    first_node,
    last_node,
    midpoint_blocks_into,
    midpoint_velocities,
    rhs_from_velocities,
    uniform_flow,
)
from shapeflow.model.fields import (
    apply,
    base_blocks,
    exp_so3,
    field_terms,
    first_cell,
    has_fields,
    next_cell,
)
from shapeflow.model.grid import Grid
from shapeflow.model.hydro import Radius, local_correction, rpy_width
from shapeflow.model.params import ROW, ParameterError, Params
from shapeflow.model.physics import cross
from shapeflow.model.rod import Rod

GT, GTP = ROW["gT"], ROW["gT_par"]
#: The block size of the rod's block-tridiagonal Jacobian (a compile-time constant for the kernels).
ROD_BLOCK = Rod.BLOCK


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


#: The largest N for SBT: its mobility is dense (O(N^2) memory and work a right-hand side) and its
#: Jacobian's factorisation O(N^3): 80 ms a step at N = 400 (benchmarks/bench_sbt.py), ~1 s at 1000.
MAX_N = 1000


def slender(table: CoefficientTable, grid: Grid, t: float, params: Params, channels: bool = True) -> Slender:
    """The SBT model of ``grid`` with coefficients ``table`` at time t [T] (``params.hydro`` = 'sbt')."""
    _check(params, table)
    if grid.n > MAX_N:
        raise ParameterError(f"N={grid.n} (--n): hydro='sbt' allows N <= {MAX_N} (a dense mobility and Jacobian; about 1 s a step at N = {MAX_N})")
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
        _next_midpoint(Q, X, k, (wr0, wr1, wr2), (p0, p1, p2), dm[k], dm[k + 1], P, Q, X, k + 1)


@njit(cache=True, error_model="numpy", inline="always")
def _next_midpoint(Q, X, k, w, p, dm0, dm1, P, Qn, Xn, q):
    """Qn[q], Xn[q]: the frame and position of the midpoint after midpoint k (Q[k], X[k]) through
    the node between them, its strain w and curvature p (3-tuples), dm0, dm1 the two cells' widths:
    a Cayley half step to the node, its chord, and a Cayley half step on (P (1, 3, 3): workspace)."""
    half = 0.5 * dm0
    _cayley_step(Q, k, p[0] * half, p[1] * half, p[2] * half, P, 0)
    half = 0.5 * dm1
    _cayley_step(P, 0, p[0] * half, p[1] * half, p[2] * half, Qn, q)
    step = 0.5 * (dm0 + dm1)
    for r in range(3):
        Xn[q, r] = X[k, r] + step * (P[0, r, 0] * (1.0 + w[0]) + P[0, r, 1] * w[1] + P[0, r, 2] * w[2])


@njit(cache=True, error_model="numpy", inline="always")
def _rpy_pair(d2, delta, self_i):
    """(c_I, c_RR) of the RPY tensor c_I I + c_RR R R^T of width delta at |R|^2 = d2 (as
    :func:`shapeflow.model.hydro.rpy_coefficients`; self_i = 4 / (3 delta), its value at R = 0)."""
    d = np.sqrt(d2)
    if d.real >= 2.0 * delta:
        return (1.0 + 2.0 * delta * delta / (3.0 * d2)) / d, (1.0 - 2.0 * delta * delta / d2) / (d * d2)
    return self_i * (1.0 - 9.0 * d / (32.0 * delta)), self_i * 3.0 / (32.0 * delta * d)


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
            ci, crr = _rpy_pair(R0 * R0 + R1 * R1 + R2 * R2, delta, self_i)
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
    Q = np.empty((n, 3, 3), dtype=V.dtype)
    X = np.empty((n, 3), dtype=V.dtype)
    T = np.empty((n, 3), dtype=V.dtype)
    G = np.empty((n, 3), dtype=V.dtype)
    _velocities(y, cf, dm, ends, corr, wq, par, V, Q, X, T, G)


@njit(cache=True, error_model="numpy")
def _velocities(y, cf, dm, ends, corr, wq, par, V, Q, X, T, G):
    """:func:`sbt_midpoint_velocities`, leaving the midpoint frames, positions and tangents in
    Q (N, 3, 3), X, T (N, 3) (:func:`midpoint_frames`) and the lab force densities in G (N, 3)."""
    n = dm.shape[0]
    midpoint_velocities(y, cf, dm, ends, V)  # V[:, :3]: b (+ R^T g + U with fields; the gT rows of cf are 1)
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


@njit(cache=True, error_model="numpy")
def frame_mobility(Q, X, T, corr, wq, delta, scale, P):
    """P (N, N, 3, 3) = scale Q_k^T M_kj Q_j: the mobility of :func:`mobility_apply` (weights
    included) from the force density at midpoint j to the velocity at midpoint k, frame components."""
    n = X.shape[0]
    self_i = 4.0 / (3.0 * delta)
    for k in range(n):
        a = np.empty(3)
        for r in range(3):
            a[r] = Q[k, 0, r] * T[k, 0] + Q[k, 1, r] * T[k, 1] + Q[k, 2, r] * T[k, 2]  # Q_k^T t_k
        for r in range(3):
            for c in range(3):
                P[k, k, r, c] = scale * ((corr[0, k] + self_i * wq[k]) * (r == c) + corr[1, k] * a[r] * a[c])
        for j in range(k + 1, n):
            R0, R1, R2 = X[k, 0] - X[j, 0], X[k, 1] - X[j, 1], X[k, 2] - X[j, 2]
            ci, crr = _rpy_pair(R0 * R0 + R1 * R1 + R2 * R2, delta, self_i)
            bk0 = Q[k, 0, 0] * R0 + Q[k, 1, 0] * R1 + Q[k, 2, 0] * R2  # Q_k^T R, Q_j^T R
            bk1 = Q[k, 0, 1] * R0 + Q[k, 1, 1] * R1 + Q[k, 2, 1] * R2
            bk2 = Q[k, 0, 2] * R0 + Q[k, 1, 2] * R1 + Q[k, 2, 2] * R2
            bj0 = Q[j, 0, 0] * R0 + Q[j, 1, 0] * R1 + Q[j, 2, 0] * R2
            bj1 = Q[j, 0, 1] * R0 + Q[j, 1, 1] * R1 + Q[j, 2, 1] * R2
            bj2 = Q[j, 0, 2] * R0 + Q[j, 1, 2] * R1 + Q[j, 2, 2] * R2
            bk, bj = (bk0, bk1, bk2), (bj0, bj1, bj2)
            for r in range(3):
                for c in range(3):
                    qq = Q[k, 0, r] * Q[j, 0, c] + Q[k, 1, r] * Q[j, 1, c] + Q[k, 2, r] * Q[j, 2, c]  # (Q_k^T Q_j)_rc
                    P[k, j, r, c] = scale * wq[j] * (ci * qq + crr * bk[r] * bj[c])
                    P[j, k, c, r] = scale * wq[k] * (ci * qq + crr * bj[c] * bk[r])


@njit(cache=True, error_model="numpy", inline="always")
def _hat_times(A, x, out):
    """out (3, 3) = A hat(x), hat(x) z = x cross z."""
    for r in range(3):
        out[r, 0] = A[r, 1] * x[2] - A[r, 2] * x[1]
        out[r, 1] = A[r, 2] * x[0] - A[r, 0] * x[2]
        out[r, 2] = A[r, 0] * x[1] - A[r, 1] * x[0]


@njit(cache=True, error_model="numpy")
def _pair_derivatives(X, G, wq, delta, k, A, B):
    """For every midpoint j != k: A[j] = d(M_kj G_j) / dX_j and B[j] = A[j] hat(X_j) + M_kj hat(G_j)
    (3, 3 each, lab components; M_kj the RPY term of :func:`mobility_apply`): the change of the
    velocity sum at k when midpoint j moves rigidly, X_j + dc + dPhi x X_j, G_j + dPhi x G_j,
    is A[j] dc - B[j] dPhi. The derivatives of (c_I, c_RR) in |R|^2 by complex steps of ``_rpy_pair``."""
    n = X.shape[0]
    self_i = 4.0 / (3.0 * delta)
    Mh = np.empty((3, 3))
    MG = np.empty((3, 3))
    for j in range(n):
        if j == k:
            continue
        R = (X[k, 0] - X[j, 0], X[k, 1] - X[j, 1], X[k, 2] - X[j, 2])
        d2 = R[0] * R[0] + R[1] * R[1] + R[2] * R[2]
        ci, crr = _rpy_pair(d2, delta, self_i)
        cci, ccrr = _rpy_pair(complex(d2, 1e-30 * d2), delta, self_i)
        dci, dcrr = cci.imag / (1e-30 * d2), ccrr.imag / (1e-30 * d2)
        g = (G[j, 0], G[j, 1], G[j, 2])
        rg = R[0] * g[0] + R[1] * g[1] + R[2] * g[2]
        w = wq[j]
        for r in range(3):
            for c in range(3):
                dmr = 2.0 * dci * g[r] * R[c] + 2.0 * dcrr * rg * R[r] * R[c] + crr * (R[r] * g[c] + rg * (r == c))
                A[j, r, c] = -w * dmr  # d/dX_j = -d/dR
                Mh[r, c] = w * (ci * (r == c) + crr * R[r] * R[c])
        _hat_times(A[j], (X[j, 0], X[j, 1], X[j, 2]), B[j])
        _hat_times(Mh, g, MG)
        for r in range(3):
            for c in range(3):
                B[j, r, c] += MG[r, c]


@njit(cache=True, error_model="numpy")
def _node_motions(y, cf, dm, ends, Q, X, Gam):
    """Gam (N-1, 6, 6): the rigid motion (dc, dPhi) (lab components) of the midpoints after node i
    (1 <= i <= N-1; Gam[i-1]) per unit change of its (w, Pi), dc the move of midpoint i, dPhi the
    turn about it: complex steps of ``_next_midpoint`` from midpoint i - 1."""
    n = dm.shape[0]
    Qc = np.empty((1, 3, 3), dtype=np.complex128)
    Xc = np.empty((1, 3), dtype=np.complex128)
    Pc = np.empty((1, 3, 3), dtype=np.complex128)
    Qo = np.empty((1, 3, 3), dtype=np.complex128)
    Xo = np.empty((1, 3), dtype=np.complex128)
    h = 1e-30
    for i in range(1, n):
        node = _node(y, i, n, cf, ends)
        for r in range(3):
            Xc[0, r] = X[i - 1, r]
            for c in range(3):
                Qc[0, r, c] = Q[i - 1, r, c]
        for c in range(6):
            z = [complex(node[q], h if q == c else 0.0) for q in range(6)]
            _next_midpoint(Qc, Xc, 0, (z[0], z[1], z[2]), (z[3], z[4], z[5]), dm[i - 1], dm[i], Pc, Qo, Xo, 0)
            for r in range(3):
                Gam[i - 1, r, c] = Xo[0, r].imag / h
            dQ = np.empty((3, 3))  # dQ Q^T = hat(dPhi)
            for r in range(3):
                for q in range(3):
                    dQ[r, q] = (Qo[0, r, 0].imag * Q[i, q, 0] + Qo[0, r, 1].imag * Q[i, q, 1] + Qo[0, r, 2].imag * Q[i, q, 2]) / h
            Gam[i - 1, 3, c], Gam[i - 1, 4, c], Gam[i - 1, 5, c] = dQ[2, 1], dQ[0, 2], dQ[1, 0]


@njit(cache=True, error_model="numpy")
def dense_jacobian_into(y, coef, cf, dm, dn, ends, corr, wq, par, B, J):
    """J (n, n): d(ydot)/dy, analytic, in O(N^2) (docs/theory.md, "Slender-body theory in the
    integrator"). The rates are banded functions of (y, v, Omega), and v_k = s Q_k^T sum_j M_kj Q_j b_j
    (s = par[1]): J = (the rates' own dependence on y and through Omega, banded:
    :func:`shapeflow.model.dynamics.assemble_into` with the SBT velocities) + d(ydot)/dv dv/dy, with
    dv/dy = P db/dy (P of :func:`frame_mobility`, b the force density, banded in y) + the shape's
    part: the tangents of the local correction, and the node's (w, Pi) moving the midpoints after it
    rigidly (``_node_motions``), which by Euclidean invariance changes the velocity at k by the
    pairs that straddle the node only (``_pair_derivatives``; prefix sums over j, O(N^2)).
    coef: the rod's table (the local drag's field terms of the base frame), cf: SBT's (translational
    drag rows 1: the translational rows of the midpoint blocks B (N, 2, 6, 6, workspace) are db/dy).
    As for the local drag, the fields' dependence of the cells on the pose is left out."""
    n, nu = dm.shape[0], y.shape[0]
    V = np.empty((n, 6))
    Q = np.empty((n, 3, 3))
    X = np.empty((n, 3))
    T = np.empty((n, 3))
    G = np.empty((n, 3))
    _velocities(y, cf, dm, ends, corr, wq, par, V, Q, X, T, G)
    P = np.empty((n, n, 3, 3))
    frame_mobility(Q, X, T, corr, wq, par[0], par[1], P)
    midpoint_blocks_into(y, cf, dm, ends, B)
    Bv = B[:, :, :3, :].copy()  # db/dy
    B[:, :, :3, :] = 0.0  # the banded part: through Omega only
    nb = nu // 6
    lower, diag, upper = np.empty((nb, 6, 6)), np.empty((nb, 6, 6)), np.empty((nb, 6, 6))
    assemble_into(y, coef, dm, dn, ends, V, B, lower, diag, upper)
    J[:, :] = 0.0
    for i in range(nb):
        for r in range(6):
            for c in range(6):
                J[6 * i + r, 6 * i + c] = diag[i, r, c]
                if i > 0:
                    J[6 * i + r, 6 * (i - 1) + c] = lower[i, r, c]
                if i < nb - 1:
                    J[6 * i + r, 6 * (i + 1) + c] = upper[i, r, c]
    lo, hi, nbase = first_node(ends), last_node(ends, n), base_blocks(ends)
    E = np.zeros((n, 3, nu))  # dv_k/dy
    for j in range(n):  # through the force densities: sum_j P_kj db_j/dy
        for side in range(2):
            node = j + side
            if node < lo or node > hi:
                continue
            col = 6 * (node - lo + nbase)
            for k in range(n):
                for r in range(3):
                    p0, p1, p2 = P[k, j, r, 0], P[k, j, r, 1], P[k, j, r, 2]
                    for c in range(6):
                        E[k, r, col + c] += p0 * Bv[j, side, 0, c] + p1 * Bv[j, side, 1, c] + p2 * Bv[j, side, 2, c]
    s = par[1]
    for k in range(n):  # the local correction's tangent t = H / |H| (frame components) of midpoint k
        b = np.empty(3)
        for r in range(3):
            b[r] = Q[k, 0, r] * G[k, 0] + Q[k, 1, r] * G[k, 1] + Q[k, 2, r] * G[k, 2]
        wl, wr = _node(y, k, n, cf, ends), _node(y, k + 1, n, cf, ends)
        H = (1.0 + 0.5 * (wl[0] + wr[0]), 0.5 * (wl[1] + wr[1]), 0.5 * (wl[2] + wr[2]))
        inv = 1.0 / np.sqrt(H[0] * H[0] + H[1] * H[1] + H[2] * H[2])
        t = (H[0] * inv, H[1] * inv, H[2] * inv)
        tb = t[0] * b[0] + t[1] * b[1] + t[2] * b[2]
        for q in range(3):  # dv = s c_tt (t (b . dt) + (t . b) dt), dt = (I - t t^T) dH / |H|, dH = dw / 2
            dt = (0.5 * inv * ((q == 0) - t[0] * t[q]), 0.5 * inv * ((q == 1) - t[1] * t[q]), 0.5 * inv * ((q == 2) - t[2] * t[q]))
            bdt = b[0] * dt[0] + b[1] * dt[1] + b[2] * dt[2]
            for node in (k, k + 1):
                if lo <= node <= hi:
                    col = 6 * (node - lo + nbase) + q
                    for r in range(3):
                        E[k, r, col] += s * corr[1, k] * (t[r] * bdt + tb * dt[r])
    Gam = np.empty((n - 1, 6, 6))
    _node_motions(y, cf, dm, ends, Q, X, Gam)
    A = np.zeros((n, 3, 3))
    Bk = np.zeros((n, 3, 3))
    CA = np.empty((n + 1, 3, 3))  # prefix sums over j < i
    CB = np.empty((n + 1, 3, 3))
    C = np.empty((3, 6))
    QC = np.empty((3, 6))
    for k in range(n):
        A[k] = 0.0
        Bk[k] = 0.0
        _pair_derivatives(X, G, wq, par[0], k, A, Bk)
        CA[0] = 0.0
        CB[0] = 0.0
        for j in range(n):
            CA[j + 1] = CA[j] + A[j]
            CB[j + 1] = CB[j] + Bk[j]
        for i in range(max(lo, 1), min(hi, n - 1) + 1):
            # the midpoints j >= i turn by dPhi about X_i and move by dc; seen from k >= i, those before i move back
            sign = 1.0 if k < i else -1.0
            for r in range(3):
                for c in range(3):
                    SA = CA[n, r, c] - CA[i, r, c] if k < i else CA[i, r, c]
                    SB = CB[n, r, c] - CB[i, r, c] if k < i else CB[i, r, c]
                    C[r, c] = sign * SA
                    C[r, 3 + c] = -sign * SB
            for r in range(3):  # + SA hat(X_i) dPhi
                SA0 = C[r, 0]
                SA1 = C[r, 1]
                SA2 = C[r, 2]
                C[r, 3] += SA1 * X[i, 2] - SA2 * X[i, 1]
                C[r, 4] += SA2 * X[i, 0] - SA0 * X[i, 2]
                C[r, 5] += SA0 * X[i, 1] - SA1 * X[i, 0]
            for r in range(3):  # s Q_k^T C
                for c in range(6):
                    QC[r, c] = s * (Q[k, 0, r] * C[0, c] + Q[k, 1, r] * C[1, c] + Q[k, 2, r] * C[2, c])
            col = 6 * (i - lo + nbase)
            for r in range(3):
                for c in range(6):
                    acc = 0.0
                    for q in range(6):
                        acc += QC[r, q] * Gam[i - 1, q, c]
                    E[k, r, col + c] += acc
    for node in range(max(lo, 1), min(hi, n - 1) + 1):  # dh/dt = Dv + Pi x v + ...: through v of the two sides
        b = 6 * (node - lo + nbase)
        a = 1.0 / dn[node - 1]
        p = (y[b + 3], y[b + 4], y[b + 5])
        for k, sg in ((node - 1, -a), (node, a)):
            for c in range(nu):
                e = (E[k, 0, c], E[k, 1, c], E[k, 2, c])
                x0, x1, x2 = cross(p, e)
                J[b, c] += sg * e[0] + 0.5 * x0
                J[b + 1, c] += sg * e[1] + 0.5 * x1
                J[b + 2, c] += sg * e[2] + 0.5 * x2
    if nbase == 1:  # dr0/dt = R(theta) v_0 + ...
        R = exp_so3(y[3], y[4], y[5])
        for c in range(nu):
            d0, d1, d2 = apply(R, E[0, 0, c], E[0, 1, c], E[0, 2, c])
            J[0, c] += d0
            J[1, c] += d1
            J[2, c] += d2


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
    """The Jacobian in the stepper's workspace: with one dense block (n, n), that of
    :func:`dense_jacobian_into`; with 6 x 6 blocks, an approximation, the rod's analytic
    block-tridiagonal one with SBT's local drag."""
    r = m.rod
    if diag.shape[1] == ROD_BLOCK:
        rod_model.jacobian(r, y, lower, diag, upper)
    else:
        dense_jacobian_into(y, r.coef, m.cf, r.dm, r.dn, r.ends, m.corr, m.wq, m.par, r.B, diag[0])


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


def timed_jacobian(m: Slender) -> Callable[[float, np.ndarray], np.ndarray]:
    """J(t, y): the analytic dense Jacobian (n, n) of the model m at time t (:func:`analytic_jacobian`),
    the runs' (BDF's) Jacobian."""

    def J(t: float, y: np.ndarray) -> np.ndarray:
        _set_time_of(m, t)
        return analytic_jacobian(m, y)

    return J


def _complex_step_jacobian(m: Slender, y: np.ndarray) -> np.ndarray:
    """The exact dense Jacobian (n, n) of the model m at y, column by column by :func:`jvp` (O(N^3))."""
    n = y.size
    y = np.ascontiguousarray(y, dtype=float)
    J, e, col = np.empty((n, n)), np.zeros(n), np.empty(n)
    for j in range(n):
        e[j] = 1.0
        _jvp_of(m, y, e, col)
        J[:, j] = col
        e[j] = 0.0
    return J


@njit(cache=True, error_model="numpy")
def _analytic_jacobian_of(m, y, J):
    r = m.rod
    dense_jacobian_into(y, r.coef, m.cf, r.dm, r.dn, r.ends, m.corr, m.wq, m.par, r.B, J)


def analytic_jacobian(m: Slender, y: np.ndarray) -> np.ndarray:
    """d(ydot)/dy (n, n) of the model m at y by :func:`dense_jacobian_into` (O(N^2); exact without
    flow or gravity, whose dependence on the pose it leaves out)."""
    J = np.empty((y.size, y.size))
    _analytic_jacobian_of(m, np.ascontiguousarray(y, dtype=float), J)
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
    return _complex_step_jacobian(m, np.zeros(6 * m.n_blocks) if y is None else y)


def node_velocities(y: np.ndarray, coef: np.ndarray, grid: Grid, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """v and Omega (N+1, 3) each on the nodes with SBT drag (as :func:`shapeflow.model.dynamics.node_velocities`
    for the local drag: midpoint values averaged and extrapolated to the ends)."""
    m = slender(CoefficientTable(coef), grid, 0.0, params, channels=False)
    rate(m, y)
    W = np.zeros((grid.n, 3))
    uniform_flow(y, coef, grid.dm, m.rod.ends, W)  # lab velocities
    V = _to_nodes(m.rod.V + np.pad(W, ((0, 0), (0, 3))), grid)
    return V[:, :3], V[:, 3:]
