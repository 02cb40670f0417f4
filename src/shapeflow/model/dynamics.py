"""The shape-space right-hand side N(E) of the paper (SM Eq. S5 and "Numerical methods"),
discretised, with its exact Jacobian.

The physics (constitutive laws, active densities, balance and compatibility laws) is in
:mod:`shapeflow.model.physics`, the only place with it (its docstring lists the equations); this
module discretises it. All vectors are frame components. Discretisation (second order,
conservative): F, M, f, m on the nodes; v, Omega on the cell midpoints from centred differences
and midpoint averages; dh/dt, dPi/dt on the nodes from the differences of the velocities on the
two sides of each node's finite volume (see :mod:`shapeflow.model.grid`).

The ends (free, clamped, hinged, dead-loaded; :mod:`shapeflow.model.ends`, whose table
``ends`` (2, 3) the kernels take) decide which nodes carry unknowns: the paper's stress-free
ends have h = e1, Pi = 0 at u = 0 and u = L, and the unknowns are the interior nodes. The
unknown vector ``y`` (6 n_blocks) holds, node by node, (w1, w2, w3, Pi1, Pi2, Pi3) with
w = h - e1, the strain from the straight rod, so that the paper's straight rod is y = 0 exactly.

``_fields`` states the discretisation with whole-array numpy operations
(``rhs_numpy``: the benchmark's baseline and the tests' reference); the compiled
kernels (``rhs``, ``jacobian_into``) evaluate the same formulas node by node
without temporaries, and the analytic block-tridiagonal Jacobian is their
exact derivative.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.linalg
from numba import njit

from shapeflow.model.ends import CLAMPED, DEAD, FREE, HINGED, Layout, end_table
from shapeflow.model.fields import (
    apply_t,
    base_blocks,
    base_rate,
    exp_so3,
    field_terms,
    first_cell,
    has_fields,
    next_cell,
)
from shapeflow.model.grid import Grid
from shapeflow.model.initial import shape_state
from shapeflow.model.params import ROW, Params
from shapeflow.model.physics import (
    active_density,
    cross,
    curvature_rate,
    elastic_force,
    elastic_moment,
    force_balance,
    strain_rate,
    torque_balance,
)

#: Row indices of the coefficient table (from :data:`shapeflow.model.params.ROW`).
KT1, KT2, KR1, KR2 = ROW["kT_par"], ROW["kT_perp"], ROW["kR_par"], ROW["kR_perp"]
GT, GR = ROW["gT"], ROW["gR"]
ALPHA, BETA, DELTA, EPS = ROW["alpha"], ROW["beta"], ROW["delta"], ROW["eps"]
PT, GTP, GRP = ROW["p"], ROW["gT_par"], ROW["gR_par"]


def _fields(y, coef, dm, dn, ends):
    """Rates and velocities from the state (the numpy reference of the compiled kernels).

    y: (6 n_blocks,); coef: (13, N+1); dm: (N,); dn: (N-1,); ends: (2, 3) end table.
    Returns (ydot (n_blocks, 6), v (N, 3), Omega (N, 3)), velocities on cell midpoints.
    """
    if ends.shape[0] > 2:
        raise NotImplementedError("the numpy reference covers the rod without lab-frame fields (flow, gravity)")
    n = dm.shape[0]
    lo, hi = (0 if ends[0, 0] != FREE else 1), (n if ends[1, 0] != FREE else n - 1)
    x = y.reshape((hi - lo + 1, 6))
    W = np.zeros((n + 1, 3), dtype=y.dtype)
    P = np.zeros((n + 1, 3), dtype=y.dtype)
    W[[0, n], 0] = 0.0 - ends[:, 1] / coef[KT1, [0, n]]
    P[[0, n], 0] = ends[:, 2] / coef[KR1, [0, n]]
    W[lo : hi + 1] = x[:, 0:3]
    P[lo : hi + 1] = x[:, 3:6]

    F = np.stack(elastic_force(coef[KT1], coef[KT2], *W.T), axis=-1)
    M = np.stack(elastic_moment(coef[KR1], coef[KR2], *P.T), axis=-1)
    fa = np.zeros((n + 1, 3), dtype=y.dtype)
    ma = np.zeros((n + 1, 3), dtype=y.dtype)
    fa[:, 0] = coef[PT]
    fa[:, 1], fa[:, 2] = active_density(coef[ALPHA], coef[EPS], P[:, 1], P[:, 2])
    ma[:, 1], ma[:, 2] = active_density(coef[DELTA], coef[BETA], P[:, 1], P[:, 2])

    def mid(a):
        return tuple(0.5 * (a[1:] + a[:-1]).T)

    def drag(par, perp):
        return np.stack([0.5 * (coef[par, 1:] + coef[par, :-1])] + 2 * [0.5 * (coef[perp, 1:] + coef[perp, :-1])], axis=-1)

    Hb = mid(W)
    Hb = (Hb[0] + 1.0, Hb[1], Hb[2])
    dF = tuple(((F[1:] - F[:-1]) / dm[:, None]).T)
    dM = tuple(((M[1:] - M[:-1]) / dm[:, None]).T)
    v = np.stack(force_balance(dF, mid(P), mid(F), mid(fa)), axis=-1) / drag(GTP, GT)
    Om = np.stack(torque_balance(dM, mid(P), mid(M), Hb, mid(F), mid(ma)), axis=-1) / drag(GRP, GR)

    # velocities on both sides of every node's finite volume: the ends' own at the two ends
    # (zero at a clamp; v = 0 and the next cell's Omega at a hinge), widths the half cells
    Ve = np.concatenate([np.zeros((1, 6)), np.concatenate([v, Om], axis=1), np.zeros((1, 6))]).astype(y.dtype)
    for e, k in ((0, 1), (1, n)):
        if ends[e, 0] == HINGED:
            Ve[0 if e == 0 else n + 1, 3:] = Ve[k, 3:]
    width = np.concatenate([[0.5 * dm[0]], dn, [0.5 * dm[-1]]])[lo : hi + 1]
    vl, vr = Ve[lo : hi + 1], Ve[lo + 1 : hi + 2]
    Pi = tuple(P[lo : hi + 1].T)
    Hi = (W[lo : hi + 1, 0] + 1.0, W[lo : hi + 1, 1], W[lo : hi + 1, 2])
    d = tuple(((vr - vl) / width[:, None]).T)
    a = tuple((0.5 * (vl + vr)).T)
    ydot = np.empty((hi - lo + 1, 6), dtype=y.dtype)
    ydot[:, 0:3] = np.stack(strain_rate(d[:3], Pi, a[:3], Hi, a[3:]), axis=-1)
    ydot[:, 3:6] = np.stack(curvature_rate(d[3:], Pi, a[3:]), axis=-1)
    for e in range(2):
        row = 0 if e == 0 else -1
        if ends[e, 0] == HINGED:
            ydot[row, 3:] = 0.0
        if ends[e, 0] == DEAD:  # F, M turn with the last cell: dF/dt = F x Omega
            kT = np.array([coef[KT1, n], coef[KT2, n], coef[KT2, n]])
            kR = np.array([coef[KR1, n], coef[KR2, n], coef[KR2, n]])
            ydot[row, :3] = np.cross(kT * x[row, :3], Om[-1]) / kT
            ydot[row, 3:] = np.cross(kR * x[row, 3:], Om[-1]) / kR
    return ydot, v, Om


def _rhs(y, coef, dm, dn, ends):
    """dy/dt, shape (6 n_blocks,)."""
    return _fields(y, coef, dm, dn, ends)[0].reshape(-1)


rhs_numpy = _rhs  # plain numpy: the benchmark's baseline and the tests' reference


# ----------------------------------------------------------------------------
# Compiled kernels: the same discretisation as _fields, node by node without
# temporaries (the tests check that both agree to round-off). ``ends`` (2, 3) is the
# end table of :mod:`shapeflow.model.ends`.
# ----------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", inline="always")
def first_node(ends):
    """Grid index of the node of block 0: 0 when the end u = 0 carries unknowns, else 1."""
    return 0 if ends[0, 0] != FREE else 1


@njit(cache=True, error_model="numpy", inline="always")
def last_node(ends, n):
    """Grid index of the node of the last block: N when the end u = L carries unknowns, else N-1."""
    return n if ends[1, 0] != FREE else n - 1


@njit(cache=True, error_model="numpy", inline="always")
def _node(y, j, n, coef, ends):
    """(w, Pi) at node j as six scalars: from y, or the known values at a free end
    (w = -f / kT_par e1, Pi = tau / kR_par e1 under a follower load, zero unloaded)."""
    lo = first_node(ends)
    if j == 0 and lo == 1:
        return 0.0 - ends[0, 1] / coef[KT1, 0], 0.0, 0.0, ends[0, 2] / coef[KR1, 0], 0.0, 0.0
    if j == n and ends[1, 0] == FREE:
        return 0.0 - ends[1, 1] / coef[KT1, n], 0.0, 0.0, ends[1, 2] / coef[KR1, n], 0.0, 0.0
    b = 6 * (j - lo + base_blocks(ends))
    return y[b], y[b + 1], y[b + 2], y[b + 3], y[b + 4], y[b + 5]


@njit(cache=True, error_model="numpy")
def midpoint_velocities(y, coef, dm, ends, V, lab=False):
    """(v, Omega) on the N cell midpoints into V (N, 6); with lab-frame fields (:mod:`shapeflow.model.fields`)
    the cells' poses are reconstructed along the way and the fields' terms added, the flow at the
    positions relative to a free base (what the shape rates need) or, if ``lab``, at the lab
    positions (the lab velocities, which add the uniform flow G r0 of the base)."""
    n = dm.shape[0]
    fields = has_fields(ends)
    R, X = first_cell(y, _node(y, 0, n, coef, ends), _node(y, 1, n, coef, ends), dm[0], ends, lab)
    for k in range(n):
        wl0, wl1, wl2, pl0, pl1, pl2 = _node(y, k, n, coef, ends)
        wr0, wr1, wr2, pr0, pr1, pr2 = _node(y, k + 1, n, coef, ends)
        r = k + 1
        Fl0, Fl1, Fl2 = elastic_force(coef[KT1, k], coef[KT2, k], wl0, wl1, wl2)
        Fr0, Fr1, Fr2 = elastic_force(coef[KT1, r], coef[KT2, r], wr0, wr1, wr2)
        Ml0, Ml1, Ml2 = elastic_moment(coef[KR1, k], coef[KR2, k], pl0, pl1, pl2)
        Mr0, Mr1, Mr2 = elastic_moment(coef[KR1, r], coef[KR2, r], pr0, pr1, pr2)
        f1, f2 = active_density(coef[ALPHA, k], coef[EPS, k], pl1, pl2)
        f1, f2 = active_density(coef[ALPHA, r], coef[EPS, r], pr1, pr2, f1, f2)
        m1, m2 = active_density(coef[DELTA, k], coef[BETA, k], pl1, pl2)
        m1, m2 = active_density(coef[DELTA, r], coef[BETA, r], pr1, pr2, m1, m2)
        P = (0.5 * (pl0 + pr0), 0.5 * (pl1 + pr1), 0.5 * (pl2 + pr2))
        F = (0.5 * (Fl0 + Fr0), 0.5 * (Fl1 + Fr1), 0.5 * (Fl2 + Fr2))
        M = (0.5 * (Ml0 + Mr0), 0.5 * (Ml1 + Mr1), 0.5 * (Ml2 + Mr2))
        H = (1.0 + 0.5 * (wl0 + wr0), 0.5 * (wl1 + wr1), 0.5 * (wl2 + wr2))
        inv_d = 1.0 / dm[k]
        igT, igTp = 2.0 / (coef[GT, k] + coef[GT, r]), 2.0 / (coef[GTP, k] + coef[GTP, r])
        igR, igRp = 2.0 / (coef[GR, k] + coef[GR, r]), 2.0 / (coef[GRP, k] + coef[GRP, r])
        dF = ((Fr0 - Fl0) * inv_d, (Fr1 - Fl1) * inv_d, (Fr2 - Fl2) * inv_d)
        dM = ((Mr0 - Ml0) * inv_d, (Mr1 - Ml1) * inv_d, (Mr2 - Ml2) * inv_d)
        b0, b1, b2 = force_balance(dF, P, F, (0.5 * (coef[PT, k] + coef[PT, r]), 0.5 * f1, 0.5 * f2))
        c0, c1, c2 = torque_balance(dM, P, M, H, F, (0.0, 0.5 * m1, 0.5 * m2))
        if fields:  # g (v - U) = ... + R^T g, gR (Omega - w) = ...
            U, w, g = field_terms(R, X, ends)
            V[k, 0], V[k, 1], V[k, 2] = (b0 + g[0]) * igTp + U[0], (b1 + g[1]) * igT + U[1], (b2 + g[2]) * igT + U[2]
            V[k, 3], V[k, 4], V[k, 5] = c0 * igRp + w[0], c1 * igR + w[1], c2 * igR + w[2]
            if k < n - 1:
                R, X = next_cell(R, X, (wr0, wr1, wr2, pr0, pr1, pr2), 0.5 * dm[k], 0.5 * dm[k + 1])
            continue
        V[k, 0], V[k, 1], V[k, 2] = b0 * igTp, b1 * igT, b2 * igT
        V[k, 3], V[k, 4], V[k, 5] = c0 * igRp, c1 * igR, c2 * igR


@njit(cache=True, error_model="numpy")
def uniform_flow(y, coef, dm, ends, W):
    """W (K, 3): the uniform flow R_k^T G r0 of a free base at r0 in the frames of the first K cells
    (0 without a base frame), what the lab velocities add to :func:`midpoint_velocities`' relative ones."""
    n = dm.shape[0]
    W[:] = 0.0
    if base_blocks(ends) == 0:
        return
    R, X = first_cell(y, _node(y, 0, n, coef, ends), _node(y, 1, n, coef, ends), dm[0], ends, False)
    G = ends
    u0 = G[2, 0] * y[0] + G[2, 1] * y[1] + G[2, 2] * y[2]
    u1 = G[3, 0] * y[0] + G[3, 1] * y[1] + G[3, 2] * y[2]
    u2 = G[4, 0] * y[0] + G[4, 1] * y[1] + G[4, 2] * y[2]
    for k in range(W.shape[0]):
        W[k, 0], W[k, 1], W[k, 2] = apply_t(R, u0, u1, u2)
        if k < n - 1:
            R, X = next_cell(R, X, _node(y, k + 1, n, coef, ends), 0.5 * dm[k], 0.5 * dm[k + 1])


@njit(cache=True, error_model="numpy", inline="always")
def _node_rate(y, b, vl, vr, inv_d, out):
    """Rates of block b from the velocities vl, vr (6-tuples) on either side of its finite
    volume of width 1 / inv_d: dh/dt = Dv + h x Omega, dPi/dt = D Omega, with v, Omega
    the mean of the two sides."""
    P = (y[b + 3], y[b + 4], y[b + 5])
    H = (1.0 + y[b], y[b + 1], y[b + 2])
    vb = (0.5 * (vl[0] + vr[0]), 0.5 * (vl[1] + vr[1]), 0.5 * (vl[2] + vr[2]))
    ob = (0.5 * (vl[3] + vr[3]), 0.5 * (vl[4] + vr[4]), 0.5 * (vl[5] + vr[5]))
    dv = ((vr[0] - vl[0]) * inv_d, (vr[1] - vl[1]) * inv_d, (vr[2] - vl[2]) * inv_d)
    dO = ((vr[3] - vl[3]) * inv_d, (vr[4] - vl[4]) * inv_d, (vr[5] - vl[5]) * inv_d)
    out[b], out[b + 1], out[b + 2] = strain_rate(dv, P, vb, H, ob)
    out[b + 3], out[b + 4], out[b + 5] = curvature_rate(dO, P, ob)


@njit(cache=True, error_model="numpy", inline="always")
def _row(V, k):
    return V[k, 0], V[k, 1], V[k, 2], V[k, 3], V[k, 4], V[k, 5]


@njit(cache=True, error_model="numpy", inline="always")
def _end_velocity(kind, V, k):
    """The velocity (6-tuple) at a clamped (zero) or hinged (v = 0, Omega of midpoint k) end."""
    if kind == HINGED:
        return 0.0, 0.0, 0.0, V[k, 3], V[k, 4], V[k, 5]
    return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _dead_load_rate(y, b, coef, j, V, k, out):
    """Rates of a dead-loaded tip block b (node j): F and M turn with the tip,
    dF/dt = F x Omega, dM/dt = M x Omega, Omega that of the last midpoint k; stored / kT, / kR."""
    t1, t2, r1, r2 = coef[KT1, j], coef[KT2, j], coef[KR1, j], coef[KR2, j]
    O = (V[k, 3], V[k, 4], V[k, 5])
    a0, a1, a2 = cross(elastic_force(t1, t2, y[b], y[b + 1], y[b + 2]), O)
    out[b], out[b + 1], out[b + 2] = a0 / t1, a1 / t2, a2 / t2
    a0, a1, a2 = cross(elastic_moment(r1, r2, y[b + 3], y[b + 4], y[b + 5]), O)
    out[b + 3], out[b + 4], out[b + 5] = a0 / r1, a1 / r2, a2 / r2


@njit(cache=True, error_model="numpy")
def rhs_from_velocities(y, coef, dm, dn, ends, V, out):
    """dy/dt into out (6 n_blocks,) from the midpoint velocities V (N, 6); the base frame's block
    (if any) moves with the first cell (:func:`shapeflow.model.fields.base_rate`)."""
    n = dm.shape[0]
    lo = first_node(ends) - base_blocks(ends)  # node j's block is j - lo
    if base_blocks(ends) == 1:
        (out[0], out[1], out[2]), (out[3], out[4], out[5]) = base_rate(y, ends, _row(V, 0))
    for j in range(max(lo, 1), min(last_node(ends, n), n - 1) + 1):
        _node_rate(y, 6 * (j - lo), _row(V, j - 1), _row(V, j), 1.0 / dn[j - 1], out)
    for e in range(2):
        kind = ends[e, 0]
        if kind == FREE:
            continue
        j, k = (0, 0) if e == 0 else (n, n - 1)
        b = 6 * (j - lo)
        if kind == DEAD:
            _dead_load_rate(y, b, coef, j, V, k, out)
            continue
        inv_d = 2.0 / dm[k]
        if e == 0:
            _node_rate(y, b, _end_velocity(kind, V, k), _row(V, k), inv_d, out)
        else:
            _node_rate(y, b, _row(V, k), _end_velocity(kind, V, k), inv_d, out)
        if kind == HINGED:
            out[b + 3], out[b + 4], out[b + 5] = 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def rhs_into(y, coef, dm, dn, ends, V, out):
    """dy/dt into out, using V (N, 6) as workspace (it ends holding the velocities)."""
    midpoint_velocities(y, coef, dm, ends, V)
    rhs_from_velocities(y, coef, dm, dn, ends, V, out)


@njit(cache=True, error_model="numpy")
def rhs(y, coef, dm, dn, ends):
    """Compiled dy/dt, shape (6 n_blocks,)."""
    V = np.empty((dm.shape[0], 6))
    out = np.empty(y.shape[0])
    rhs_into(y, coef, dm, dn, ends, V, out)
    return out


# ----------------------------------------------------------------------------
# Analytic Jacobian, block-tridiagonal with 6x6 blocks.
# ----------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", inline="always")
def _hat(a0, a1, a2, out, r, c, s):
    """out[r:r+3, c:c+3] += s * hat(a), hat(a) b = a x b."""
    out[r + 0, c + 1] -= s * a2
    out[r + 0, c + 2] += s * a1
    out[r + 1, c + 0] += s * a2
    out[r + 1, c + 2] -= s * a0
    out[r + 2, c + 0] -= s * a1
    out[r + 2, c + 1] += s * a0


@njit(cache=True, error_model="numpy", inline="always")
def _hat_diag(a0, a1, a2, k0, k1, k2, out, r, c, s):
    """out[r:r+3, c:c+3] += s * hat(a) diag(k0, k1, k2)."""
    out[r + 0, c + 1] -= s * a2 * k1
    out[r + 0, c + 2] += s * a1 * k2
    out[r + 1, c + 0] += s * a2 * k0
    out[r + 1, c + 2] -= s * a0 * k2
    out[r + 2, c + 0] -= s * a1 * k0
    out[r + 2, c + 1] += s * a0 * k1


@njit(cache=True, error_model="numpy", inline="always")
def _midpoint_block(P, F, M, H, coef, j, sigma, dmk, ig, out):
    """d(v, Omega)_k / d(w, Pi)_j for node j next to midpoint k, into out (6, 6).

    P, F, M, H: midpoint averages (3,); sigma = -1 (left node) or +1 (right node);
    ig (6,): the inverse drags of the six velocity components at the midpoint.
    """
    out[:, :] = 0.0
    t1, t2, r1, r2 = coef[KT1, j], coef[KT2, j], coef[KR1, j], coef[KR2, j]
    d = sigma / dmk
    out[0, 0] = d * t1
    out[1, 1] = d * t2
    out[2, 2] = d * t2
    out[3, 3] = d * r1
    out[4, 4] = d * r2
    out[5, 5] = d * r2
    _hat_diag(P[0], P[1], P[2], t1, t2, t2, out, 0, 0, 0.5)  # v: P x F, the F part
    _hat(F[0], F[1], F[2], out, 0, 3, -0.5)  # v: P x F, the P part
    _hat_diag(P[0], P[1], P[2], r1, r2, r2, out, 3, 3, 0.5)  # Om: P x M, the M part
    _hat(M[0], M[1], M[2], out, 3, 3, -0.5)  # Om: P x M, the P part
    _hat_diag(H[0], H[1], H[2], t1, t2, t2, out, 3, 0, 0.5)  # Om: H x F, the F part
    _hat(F[0], F[1], F[2], out, 3, 0, -0.5)  # Om: H x F, the H part
    # active densities (linear in Pi), averaged onto the midpoint: their columns d/dPi2, d/dPi3
    f12, f22 = active_density(coef[ALPHA, j], coef[EPS, j], 1.0, 0.0)
    f13, f23 = active_density(coef[ALPHA, j], coef[EPS, j], 0.0, 1.0)
    m12, m22 = active_density(coef[DELTA, j], coef[BETA, j], 1.0, 0.0)
    m13, m23 = active_density(coef[DELTA, j], coef[BETA, j], 0.0, 1.0)
    out[1, 4] += 0.5 * f12
    out[1, 5] += 0.5 * f13
    out[2, 4] += 0.5 * f22
    out[2, 5] += 0.5 * f23
    out[4, 4] += 0.5 * m12
    out[4, 5] += 0.5 * m13
    out[5, 4] += 0.5 * m22
    out[5, 5] += 0.5 * m23
    for b in range(6):
        for a in range(6):
            out[a, b] *= ig[a]


@njit(cache=True, error_model="numpy", inline="always")
def _node_times_block(p0, p1, p2, h0, h1, h2, a, B, out, ch=1.0):
    """out += G B with G = d(ydot)/d(v, Omega)_midpoint = [[a I + P^/2, ch h^/2], [0, a I + P^/2]]
    (ch = 2 where the node's rotation rate is that midpoint's alone: a hinge)."""
    for j in range(6):
        bt0, bt1, bt2 = B[0, j], B[1, j], B[2, j]
        bb0, bb1, bb2 = B[3, j], B[4, j], B[5, j]
        c0, c1, c2 = cross((p0, p1, p2), (bt0, bt1, bt2))
        d0, d1, d2 = cross((h0, h1, h2), (bb0, bb1, bb2))
        e0, e1, e2 = cross((p0, p1, p2), (bb0, bb1, bb2))
        out[0, j] += a * bt0 + 0.5 * (c0 + ch * d0)
        out[1, j] += a * bt1 + 0.5 * (c1 + ch * d1)
        out[2, j] += a * bt2 + 0.5 * (c2 + ch * d2)
        out[3, j] += a * bb0 + 0.5 * e0
        out[4, j] += a * bb1 + 0.5 * e1
        out[5, j] += a * bb2 + 0.5 * e2


@njit(cache=True, error_model="numpy", inline="always")
def _direct_terms(vb, ob, out):
    """out += the dependence of block b's rates on its own state through Pi x v, h x Omega,
    Pi x Omega at fixed velocities (v, Omega) = (vb, ob)."""
    _hat(vb[0], vb[1], vb[2], out, 0, 3, -1.0)
    _hat(ob[0], ob[1], ob[2], out, 0, 0, -1.0)
    _hat(ob[0], ob[1], ob[2], out, 3, 3, -1.0)


@njit(cache=True, error_model="numpy", inline="always")
def _dead_load_rows(y, b, coef, j, V, k, B, lower, diag, i):
    """Jacobian rows of a dead-loaded tip block (block i, node j = N, last midpoint k):
    d(F x Omega)/kT and d(M x Omega)/kR, through the block itself and through Omega_k."""
    t = (coef[KT1, j], coef[KT2, j], coef[KT2, j])
    r = (coef[KR1, j], coef[KR2, j], coef[KR2, j])
    O = (V[k, 3], V[k, 4], V[k, 5])
    Fv = elastic_force(t[0], t[1], y[b], y[b + 1], y[b + 2])
    Mv = elastic_moment(r[0], r[1], y[b + 3], y[b + 4], y[b + 5])
    _hat_diag(O[0], O[1], O[2], t[0], t[1], t[2], diag[i], 0, 0, -1.0)  # -hat(O) kT
    _hat_diag(O[0], O[1], O[2], r[0], r[1], r[2], diag[i], 3, 3, -1.0)
    for side in range(2):
        target = lower[i] if side == 0 else diag[i]
        for c in range(6):
            g = (B[k, side, 3, c], B[k, side, 4, c], B[k, side, 5, c])
            a = cross(Fv, g)
            m = cross(Mv, g)
            for q in range(3):
                target[q, c] += a[q]
                target[3 + q, c] += m[q]
    for q in range(3):
        for c in range(6):
            diag[i, q, c] /= t[q]
            lower[i, q, c] /= t[q]
            diag[i, 3 + q, c] /= r[q]
            lower[i, 3 + q, c] /= r[q]


@njit(cache=True, error_model="numpy", inline="always")
def _first_cell_fields(coef, ends, t0, t1, t2):
    """The fields' terms of cell 0's (v, Omega) (6-tuple) for a base frame rotation theta (real or
    complex); the flow there is 0, the positions being relative to the base."""
    U, w, g = field_terms(exp_so3(t0, t1, t2), (0.0 * t0, 0.0 * t0, 0.0 * t0), ends)
    igT, igTp = 2.0 / (coef[GT, 0] + coef[GT, 1]), 2.0 / (coef[GTP, 0] + coef[GTP, 1])
    return g[0] * igTp + U[0], g[1] * igT + U[1], g[2] * igT + U[2], w[0], w[1], w[2]


@njit(cache=True, error_model="numpy")
def _base_rows(y, coef, ends, V, B01, diag, upper):
    """Jacobian rows of the base frame's block (block 0): through its own (r0, theta), with the
    fields' terms of the first cell (complex steps of :func:`shapeflow.model.fields.base_rate`), and
    through the first cell's (v, Omega), whose derivative by node 1 is B01 (6, 6). The fields'
    dependence of the other cells on the pose is left out (docs/theory.md, "Flows and gravity")."""
    V0 = _row(V, 0)
    own = _first_cell_fields(coef, ends, y[3], y[4], y[5])
    s = np.empty(6, dtype=np.complex128)
    for c in range(6):
        for q in range(6):
            s[q] = complex(y[q], 1e-30 if q == c else 0.0)
        moved = _first_cell_fields(coef, ends, s[3], s[4], s[5])
        Vc = (V0[0] - own[0] + moved[0], V0[1] - own[1] + moved[1], V0[2] - own[2] + moved[2],
              V0[3] - own[3] + moved[3], V0[4] - own[4] + moved[4], V0[5] - own[5] + moved[5])  # fmt: skip
        dr, dt = base_rate(s, ends, Vc)
        for q in range(3):
            diag[q, c] = dr[q].imag * 1e30
            diag[3 + q, c] = dt[q].imag * 1e30
    rotation = np.zeros(6)  # (0, theta): the rates' part linear in V0
    rotation[3:] = y[3:6]
    for c in range(6):
        dr, dt = base_rate(rotation, ends, (B01[0, c], B01[1, c], B01[2, c], B01[3, c], B01[4, c], B01[5, c]))
        for q in range(3):
            upper[q, c] = dr[q]
            upper[3 + q, c] = dt[q]


@njit(cache=True, error_model="numpy")
def midpoint_blocks_into(y, coef, dm, ends, B):
    """B (N, 2, 6, 6): d(v, Omega)_k / d(w, Pi) of the left (B[k, 0]) and right (B[k, 1]) node of
    midpoint k, written where that node carries unknowns (the rest left as it was)."""
    n = dm.shape[0]
    lo, hi = first_node(ends), last_node(ends, n)
    P = np.empty(3)
    F = np.empty(3)
    M = np.empty(3)
    H = np.empty(3)
    ig = np.empty(6)
    for k in range(n):
        wl0, wl1, wl2, pl0, pl1, pl2 = _node(y, k, n, coef, ends)
        wr0, wr1, wr2, pr0, pr1, pr2 = _node(y, k + 1, n, coef, ends)
        r = k + 1
        P[0], P[1], P[2] = 0.5 * (pl0 + pr0), 0.5 * (pl1 + pr1), 0.5 * (pl2 + pr2)
        Fl = elastic_force(coef[KT1, k], coef[KT2, k], wl0, wl1, wl2)
        Fr = elastic_force(coef[KT1, r], coef[KT2, r], wr0, wr1, wr2)
        Ml = elastic_moment(coef[KR1, k], coef[KR2, k], pl0, pl1, pl2)
        Mr = elastic_moment(coef[KR1, r], coef[KR2, r], pr0, pr1, pr2)
        F[0], F[1], F[2] = 0.5 * (Fl[0] + Fr[0]), 0.5 * (Fl[1] + Fr[1]), 0.5 * (Fl[2] + Fr[2])
        M[0], M[1], M[2] = 0.5 * (Ml[0] + Mr[0]), 0.5 * (Ml[1] + Mr[1]), 0.5 * (Ml[2] + Mr[2])
        H[0], H[1], H[2] = 1.0 + 0.5 * (wl0 + wr0), 0.5 * (wl1 + wr1), 0.5 * (wl2 + wr2)
        ig[1] = ig[2] = 2.0 / (coef[GT, k] + coef[GT, r])
        ig[4] = ig[5] = 2.0 / (coef[GR, k] + coef[GR, r])
        ig[0] = 2.0 / (coef[GTP, k] + coef[GTP, r])
        ig[3] = 2.0 / (coef[GRP, k] + coef[GRP, r])
        if k >= lo:
            _midpoint_block(P, F, M, H, coef, k, -1.0, dm[k], ig, B[k, 0])
        if k + 1 <= hi:
            _midpoint_block(P, F, M, H, coef, r, 1.0, dm[k], ig, B[k, 1])


@njit(cache=True, error_model="numpy")
def assemble_into(y, coef, dm, dn, ends, V, B, lower, diag, upper):
    """The block diagonals of d(ydot)/dy (see :func:`jacobian_into`) from the midpoint velocities V
    (N, 6) and their derivatives B (N, 2, 6, 6) (:func:`midpoint_blocks_into`): the rates' own
    dependence on y at fixed V plus their dependence through V."""
    n = dm.shape[0]
    lo, hi = first_node(ends), last_node(ends, n)
    nbase = base_blocks(ends)
    nb = hi - lo + 1 + nbase
    lower[:, :, :] = 0.0
    diag[:, :, :] = 0.0
    upper[:, :, :] = 0.0
    if nbase == 1:
        _base_rows(y, coef, ends, V, B[0, 1], diag[0], upper[0])
    for j in range(max(lo, 1), min(hi, n - 1) + 1):
        i = j - lo + nbase
        b = 6 * i
        w0, w1, w2 = y[b], y[b + 1], y[b + 2]
        p0, p1, p2 = y[b + 3], y[b + 4], y[b + 5]
        a = 1.0 / dn[j - 1]
        # midpoint j-1 is on the left of node j, midpoint j on the right
        if j > lo:
            _node_times_block(p0, p1, p2, 1.0 + w0, w1, w2, -a, B[j - 1, 0], lower[i])
        if j < hi:
            _node_times_block(p0, p1, p2, 1.0 + w0, w1, w2, a, B[j, 1], upper[i])
        _node_times_block(p0, p1, p2, 1.0 + w0, w1, w2, -a, B[j - 1, 1], diag[i])
        _node_times_block(p0, p1, p2, 1.0 + w0, w1, w2, a, B[j, 0], diag[i])
        vl, vr = _row(V, j - 1), _row(V, j)
        vb = (0.5 * (vl[0] + vr[0]), 0.5 * (vl[1] + vr[1]), 0.5 * (vl[2] + vr[2]))
        ob = (0.5 * (vl[3] + vr[3]), 0.5 * (vl[4] + vr[4]), 0.5 * (vl[5] + vr[5]))
        _direct_terms(vb, ob, diag[i])
    for e in range(2):
        kind = ends[e, 0]
        if kind == FREE:
            continue
        j, k, i = (0, 0, nbase) if e == 0 else (n, n - 1, nb - 1)
        b = 6 * i
        if kind == DEAD:
            _dead_load_rows(y, b, coef, j, V, k, B, lower, diag, i)
            continue
        a = 2.0 / dm[k] if e == 0 else -2.0 / dm[k]
        ch = 2.0 if kind == HINGED else 1.0
        w0, w1, w2 = y[b], y[b + 1], y[b + 2]
        p0, p1, p2 = y[b + 3], y[b + 4], y[b + 5]
        own, other = (0, 1) if e == 0 else (1, 0)  # the block's node is midpoint k's left (e = 0) or right node
        _node_times_block(p0, p1, p2, 1.0 + w0, w1, w2, a, B[k, own], diag[i], ch)
        _node_times_block(p0, p1, p2, 1.0 + w0, w1, w2, a, B[k, other], upper[i] if e == 0 else lower[i], ch)
        vm, ve = _row(V, k), _end_velocity(kind, V, k)
        vb = (0.5 * (vm[0] + ve[0]), 0.5 * (vm[1] + ve[1]), 0.5 * (vm[2] + ve[2]))
        ob = (0.5 * (vm[3] + ve[3]), 0.5 * (vm[4] + ve[4]), 0.5 * (vm[5] + ve[5]))
        _direct_terms(vb, ob, diag[i])
        if kind == HINGED:
            diag[i, 3:6, :] = 0.0
            lower[i, 3:6, :] = 0.0
            upper[i, 3:6, :] = 0.0


@njit(cache=True, error_model="numpy")
def jacobian_into(y, coef, dm, dn, ends, V, B, lower, diag, upper):
    """Analytic Jacobian d(ydot)/dy as three block diagonals, in place.

    V (N, 6): workspace for the midpoint velocities; B (N, 2, 6, 6): workspace.
    lower[i] = d ydot_i / d y_{i-1} (lower[0] = 0), diag[i] = d ydot_i / d y_i,
    upper[i] = d ydot_i / d y_{i+1} (upper[-1] = 0); each (n_blocks, 6, 6).
    """
    midpoint_velocities(y, coef, dm, ends, V)
    midpoint_blocks_into(y, coef, dm, ends, B)
    assemble_into(y, coef, dm, dn, ends, V, B, lower, diag, upper)


@njit(cache=True, error_model="numpy")
def jacobian_blocks(y, coef, dm, dn, ends):
    """Analytic Jacobian as (lower, diag, upper), each (n_blocks, 6, 6); see :func:`jacobian_into`."""
    n = dm.shape[0]
    nb = y.shape[0] // 6
    lower = np.empty((nb, 6, 6))
    diag = np.empty((nb, 6, 6))
    upper = np.empty((nb, 6, 6))
    jacobian_into(y, coef, dm, dn, ends, np.empty((n, 6)), np.zeros((n, 2, 6, 6)), lower, diag, upper)
    return lower, diag, upper


def blocks_to_dense(lower: np.ndarray, diag: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Assemble block diagonals (n, 6, 6) into a dense (6n, 6n) matrix."""
    n = diag.shape[0]
    J = np.zeros((6 * n, 6 * n))
    for i in range(n):
        J[6 * i : 6 * i + 6, 6 * i : 6 * i + 6] = diag[i]
        if i > 0:
            J[6 * i : 6 * i + 6, 6 * i - 6 : 6 * i] = lower[i]
        if i < n - 1:
            J[6 * i : 6 * i + 6, 6 * i + 6 : 6 * i + 12] = upper[i]
    return J


def blocks_to_sparse(lower: np.ndarray, diag: np.ndarray, upper: np.ndarray) -> scipy.sparse.csc_matrix:
    """Assemble block diagonals (n, 6, 6) into a sparse CSC (6n, 6n) matrix."""
    n = diag.shape[0]
    block_rows = np.concatenate([np.arange(n), np.arange(1, n), np.arange(n - 1)])
    block_cols = np.concatenate([np.arange(n), np.arange(n - 1), np.arange(1, n)])
    data = np.concatenate([diag, lower[1:], upper[:-1]])
    i6 = np.arange(6)
    rows = np.broadcast_to(6 * block_rows[:, None, None] + i6[None, :, None], data.shape)
    cols = np.broadcast_to(6 * block_cols[:, None, None] + i6[None, None, :], data.shape)
    return scipy.sparse.csc_matrix((data.ravel(), (rows.ravel(), cols.ravel())), shape=(6 * n, 6 * n))


def jacobian_sparsity(n_blocks: int) -> np.ndarray:
    """Boolean block-tridiagonal sparsity pattern (6n, 6n) of the Jacobian."""
    ones = np.ones((n_blocks, 6, 6), dtype=bool)
    return blocks_to_dense(ones, ones, ones).astype(bool)


# ----------------------------------------------------------------------------
# Convenience wrappers in terms of Params and Grid.
# ----------------------------------------------------------------------------


def straight_state(grid: Grid, params: Params | None = None) -> np.ndarray:
    """The straight rod at rest or in steady motion, shape (6 n_blocks,): y = 0 for the paper's
    rod; under loads or a tangential force the straight state's stretch w1 (and a dead load's
    tip force), by Newton's method on the stretch from y = 0 (least squares: with two fixed
    ends the total stretch is conserved, and the smallest change is taken)."""
    layout = Layout.of(grid, params)
    y = np.zeros(layout.n_unknowns)
    if params is None or params.is_paper_rod:
        return y
    h = np.zeros((grid.n + 1, 3))
    h[:, 0] = 1.0
    y = shape_state(h, np.zeros((grid.n + 1, 3)), grid, params)  # with a dead load's tip state
    stretch = np.arange(6 * layout.base, y.size, 6)  # a base frame's block: not a stretch
    if layout.ends[1, 0] == DEAD:
        stretch = stretch[:-1]  # the load's magnitude is given
    for _ in range(20):
        f = evaluate(y, params, grid)
        if np.max(np.abs(layout.shape_part(f))) < 1e-10 * max(1.0, np.max(np.abs(y))):
            break
        J = blocks_to_dense(*jacobian_blocks(y, *_kernel_args(params, grid)))
        y[stretch] -= np.linalg.lstsq(J[np.ix_(stretch, stretch)], f[stretch], rcond=None)[0]
    return y


def conserved_covectors(params: Params, grid: Grid) -> np.ndarray:
    """Covectors c (m, 6 n_blocks) of quantities that the linearised dynamics about the straight
    rod conserves exactly (c^T J = 0) beyond the unknowns with identically zero rates: for a
    dead-loaded tip, the two transverse components of the load in the lab, F_tip + theta x F_tip
    (theta the trapezoidal tip angle, F_tip = -f e1). Each adds an eigenvalue 0 of no dynamics
    (a tilt of the load); m = 0 otherwise."""
    layout = Layout.of(grid, params)
    if layout.ends[1, 0] != DEAD:
        return np.zeros((0, layout.n_unknowns))
    f, w, tip = params.tip_force, layout.weights, 6 * (layout.n_blocks - 1)
    c = np.zeros((2, layout.n_unknowns))
    c[0, 5:tip:6], c[1, 4:tip:6] = -f * w[:-1], f * w[:-1]
    c[0, tip + 1], c[1, tip + 2] = params.kT_perp, params.kT_perp
    return c


def _kernel_args(params: Params, grid: Grid) -> tuple[np.ndarray, ...]:
    """(coef, dm, dn, ends) of the kernels for uniform ``params`` on ``grid``."""
    return params.coefficients(grid.n + 1), grid.dm, grid.dn, end_table(params)


def evaluate(y: np.ndarray, params: Params, grid: Grid) -> np.ndarray:
    """dy/dt at state ``y`` (compiled)."""
    return rhs(np.ascontiguousarray(y, dtype=float), *_kernel_args(params, grid))


def jacobian_dense(params: Params, grid: Grid, y: np.ndarray | None = None) -> np.ndarray:
    """Dense Jacobian d(ydot)/dy (6 n_blocks, 6 n_blocks) at ``y`` (default: the straight rod)."""
    y = straight_state(grid, params) if y is None else np.ascontiguousarray(y, dtype=float)
    return blocks_to_dense(*jacobian_blocks(y, *_kernel_args(params, grid)))


def node_velocities(y: np.ndarray, coef: np.ndarray, grid: Grid, ends: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """v and Omega on all N+1 nodes, (N+1, 3) each: midpoint values averaged to the
    interior nodes and linearly extrapolated (second order) to the two ends, except the
    ends' own (zero at a clamp, v = 0 at a hinge)."""
    ends = end_table() if ends is None else ends
    V = np.empty((grid.n, 6))
    midpoint_velocities(np.ascontiguousarray(y, dtype=float), coef, grid.dm, ends, V, True)
    V = _to_nodes(V, grid)
    for e, row in ((0, 0), (1, -1)):
        if ends[e, 0] in (CLAMPED, HINGED):
            V[row, : 3 if ends[e, 0] == HINGED else 6] = 0.0
    return V[:, :3], V[:, 3:]


def _to_nodes(mid: np.ndarray, grid: Grid) -> np.ndarray:
    out = np.empty((grid.n + 1, mid.shape[1]))
    out[1:-1] = 0.5 * (mid[1:] + mid[:-1])
    # midpoints at u_k + dm_k / 2: extrapolate linearly to the end nodes
    c0 = 0.5 * grid.dm[0] / (0.5 * (grid.dm[0] + grid.dm[1]))
    out[0] = mid[0] - c0 * (mid[1] - mid[0])
    c1 = 0.5 * grid.dm[-1] / (0.5 * (grid.dm[-1] + grid.dm[-2]))
    out[-1] = mid[-1] + c1 * (mid[-1] - mid[-2])
    return out


# ----------------------------------------------------------------------------
# Shape channels: a few scalars of the state recorded by the stepper at every step.
# ----------------------------------------------------------------------------

#: Names of the shape channels of :func:`shape_channels_into` (z = Pi2 + i Pi3, P_m the
#: Legendre polynomials in 2u/L - 1). The first :data:`N_INVARIANT_CHANNELS` are shape
#: invariants (unchanged by rotating the frame about e1) [1/L^2]; the last four are the
#: frame-dependent moments of z [1], which turn by the rotation angle.
SHAPE_CHANNELS = (
    "kappa2_P0", "kappa2_P1", "kappa2_P2", "kappa2_P3", "turn_P0", "turn_P1",
    "z_P0_re", "z_P0_im", "z_P1_re", "z_P1_im",
)  # fmt: skip
N_INVARIANT_CHANNELS = 6


def shape_channel_weights(grid: Grid, params: Params | None = None) -> np.ndarray:
    """Weights (8, n_blocks) of :func:`shape_channels_into` over the state's blocks (zero for a base
    frame's) and so the unknown nodes of the ends of ``params`` (:class:`~shapeflow.model.ends.Layout`; the known end nodes have Pi2 = Pi3 = 0):
    rows 0-3 the trapezoidal weights times P_0..P_3 (for kappa^2), rows 4-5 P_0, P_1 at the cell
    midpoints between blocks i, i+1 (last column unused), rows 6-7 the node weights times P_0,
    P_1 (for the moments of z)."""
    layout = Layout.of(grid, params)
    nodes = layout.nodes
    x = 2.0 * grid.u / grid.L - 1.0
    w = grid.weights
    P = np.array([np.ones_like(x), x, 1.5 * x * x - 0.5, (2.5 * x * x - 1.5) * x])  # Legendre P_0 .. P_3
    out = np.zeros((8, nodes.size))
    out[0:4] = (P * w)[:, nodes]
    out[4, :-1] = 1.0
    out[5, :-1] = 0.5 * (x[nodes[:-1]] + x[nodes[1:]])
    out[6:8] = (P[:2] * w)[:, nodes]
    return np.concatenate([np.zeros((8, layout.base)), out], axis=1)  # the base frame's block: no shape


@njit(cache=True, error_model="numpy")
def shape_channels_into(y, f, weights, out):
    """The shape channels (:data:`SHAPE_CHANNELS`, K = 10) of state y and their time derivatives
    from its rate f = dy/dt: out (2K,) = (values, rates). weights: :func:`shape_channel_weights`.
    The turn channels sum Im(conj(z_i) z_{i+1}) (= kappa^2 dtheta, theta the angle of z) over
    the cells between interior nodes."""
    K = len(SHAPE_CHANNELS)
    nb = y.shape[0] // 6
    out[:] = 0.0
    for i in range(nb):
        b = 6 * i
        p2, p3, q2, q3 = y[b + 4], y[b + 5], f[b + 4], f[b + 5]
        k2, dk2 = p2 * p2 + p3 * p3, 2.0 * (p2 * q2 + p3 * q3)
        for m in range(4):
            out[m] += weights[m, i] * k2
            out[K + m] += weights[m, i] * dk2
        for m in range(2):
            out[6 + 2 * m] += weights[6 + m, i] * p2
            out[7 + 2 * m] += weights[6 + m, i] * p3
            out[K + 6 + 2 * m] += weights[6 + m, i] * q2
            out[K + 7 + 2 * m] += weights[6 + m, i] * q3
        if i < nb - 1:
            r2, r3, s2, s3 = y[b + 10], y[b + 11], f[b + 10], f[b + 11]
            turn, dturn = p2 * r3 - p3 * r2, q2 * r3 + p2 * s3 - q3 * r2 - p3 * s2
            for m in range(2):
                out[4 + m] += weights[4 + m, i] * turn
                out[K + 4 + m] += weights[4 + m, i] * dturn
