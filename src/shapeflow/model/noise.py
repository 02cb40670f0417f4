"""Thermal noise of the shape-space model: fluctuation-dissipation amplitudes on the cell
midpoints and the elastic energy per field (docs/theory.md, "Thermal fluctuations").

Thermal force and torque densities xi_T, xi_R (frame components) with
<xi_T,a(u,t) xi_T,b(u',t')> = 2 kB T gT_ab delta(u-u') delta(t-t') (and gR for xi_R) enter the
balances, gT v = D F + f + xi_T and gR Omega = D M + h x F + m + xi_R. On the conservative
grid the velocities live on the cell midpoints k (width dm_k), so over a step dt each midpoint
velocity component c receives a Gaussian kick of variance 2 kB T / (g_c dm_k dt), g_c the
drag of that component (g_par, g_perp, g_perp for v: drag_ratio gT, gT, gT; the same for Omega
with gR and rot_drag_ratio).

Temperature is kB T in units of kR_perp / L: the persistence length is kR_perp / kB T.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from shapeflow.model.params import ROW
from shapeflow.model.physics import active_density, cross, elastic_force, elastic_moment

KT1, KT2, KR1, KR2 = ROW["kT_par"], ROW["kT_perp"], ROW["kR_par"], ROW["kR_perp"]
GT, GR, GT1, GR1 = ROW["gT"], ROW["gR"], ROW["gT_par"], ROW["gR_par"]
ALPHA, BETA, DELTA, EPS = ROW["alpha"], ROW["beta"], ROW["delta"], ROW["eps"]

#: The four elastic fields, in the order of :func:`elastic_energies`, with their components
#: among (w1, w2, w3, Pi1, Pi2, Pi3) and the number of degrees of freedom per interior node.
FIELDS = ("bending", "twist", "stretch", "shear")
FIELD_COMPONENTS = {"bending": (4, 5), "twist": (3,), "stretch": (0,), "shear": (1, 2)}


def midpoint_drags(coef: np.ndarray) -> np.ndarray:
    """Drag per component on the N cell midpoints, (N, 6): (g_par, g_perp, g_perp) of the
    translational and then of the rotational drag: the arithmetic mean of the two nodes, as in
    the deterministic kernels (1 / g = 2 / (g_k + g_{k+1}))."""
    rows = (GT1, GT, GT, GR1, GR, GR)
    return np.stack([0.5 * (coef[r, 1:] + coef[r, :-1]) for r in rows], axis=1)


def velocity_noise_std(coef: np.ndarray, dm: np.ndarray, temperature: float, dt: float) -> np.ndarray:
    """Standard deviation (N, 6) of the midpoint velocities' thermal part over a step dt:
    sqrt(2 kB T / (g_c dm_k dt)) [L/T for v, 1/T for Omega]."""
    return np.sqrt(2.0 * temperature / (midpoint_drags(coef) * dm[:, None] * dt))


@njit(cache=True, error_model="numpy")
def elastic_energies(y, coef, dn, out):
    """Elastic energy [kR_perp / L] of bending, twist, stretch and shear into out (4,):
    sum over interior nodes i of dn_i (kR_perp (Pi2^2 + Pi3^2), kR_par Pi1^2, kT_par w1^2,
    kT_perp (w2^2 + w3^2)) / 2, node coefficients at grid node i + 1."""
    out[:] = 0.0
    for i in range(dn.shape[0]):
        b = 6 * i
        j = i + 1
        d = 0.5 * dn[i]
        out[0] += d * coef[KR2, j] * (y[b + 4] ** 2 + y[b + 5] ** 2)
        out[1] += d * coef[KR1, j] * y[b + 3] ** 2
        out[2] += d * coef[KT1, j] * y[b] ** 2
        out[3] += d * coef[KT2, j] * (y[b + 1] ** 2 + y[b + 2] ** 2)


def equilibrium_std(coef: np.ndarray, dn: np.ndarray, temperature: float) -> np.ndarray:
    """Boltzmann standard deviation of each unknown, (6 (N-1),): sqrt(kB T / (k_c dn_i)),
    k_c the stiffness of its component (the natural scale of the state at temperature T)."""
    k = coef[[KT1, KT2, KT2, KR1, KR2, KR2], 1:-1].T  # (N-1, 6)
    return np.sqrt(temperature / (k * dn[:, None])).reshape(-1)


@njit(cache=True, error_model="numpy")
def gradient_velocities(y, coef, dm, dn, V):
    """(v, Omega) on the N cell midpoints into V (N, 6), in the discretisation that is an exact
    discrete gradient flow: g dm_k V_k = -(A^T grad U)_k (plus the active densities), U the
    elastic energy of :func:`elastic_energies` and A the model's V -> dy/dt
    (``rhs_from_velocities``). It differs from ``midpoint_velocities`` only in the nonlinear
    terms, averages of products instead of products of averages,

        gT v_k     = (F_{k+1} - F_k) / dm_k + [dn Pi x F]_k + f_bar,
        gR Omega_k = (M_{k+1} - M_k) / dm_k + [dn (Pi x M + h x F)]_k + m_bar,
        [dn X]_k = (dn_k X_k + dn_{k+1} X_{k+1}) / (2 dm_k)   (X = 0 at the end nodes),

    a second-order change, which makes the thermal model satisfy detailed balance exactly
    (docs/theory.md, "Thermal fluctuations"). Generic in the dtype (real or complex y and V)."""
    n = dm.shape[0]
    for k in range(n):
        V[k, :] = 0.0
    for j in range(1, n):
        b = 6 * (j - 1)
        w0, w1, w2, p0, p1, p2 = y[b], y[b + 1], y[b + 2], y[b + 3], y[b + 4], y[b + 5]
        F = elastic_force(coef[KT1, j], coef[KT2, j], w0, w1, w2)
        M = elastic_moment(coef[KR1, j], coef[KR2, j], p0, p1, p2)
        f1, f2 = active_density(coef[ALPHA, j], coef[EPS, j], p1, p2)
        m1, m2 = active_density(coef[DELTA, j], coef[BETA, j], p1, p2)
        P = (p0, p1, p2)
        a = cross(P, F)
        c = cross(P, M)
        d = cross((1.0 + w0, w1, w2), F)
        # node j is the right node of midpoint j - 1 and the left node of midpoint j
        for k, sgn in ((j - 1, 1.0), (j, -1.0)):
            inv = 1.0 / dm[k]
            q = 0.5 * dn[j - 1] * inv
            V[k, 0] += sgn * F[0] * inv + q * a[0]
            V[k, 1] += sgn * F[1] * inv + q * a[1] + 0.5 * f1
            V[k, 2] += sgn * F[2] * inv + q * a[2] + 0.5 * f2
            V[k, 3] += sgn * M[0] * inv + q * (c[0] + d[0])
            V[k, 4] += sgn * M[1] * inv + q * (c[1] + d[1]) + 0.5 * m1
            V[k, 5] += sgn * M[2] * inv + q * (c[2] + d[2]) + 0.5 * m2
    for k in range(n):
        V[k, 0] *= 2.0 / (coef[GT1, k] + coef[GT1, k + 1])
        V[k, 3] *= 2.0 / (coef[GR1, k] + coef[GR1, k + 1])
        igT = 2.0 / (coef[GT, k] + coef[GT, k + 1])
        igR = 2.0 / (coef[GR, k] + coef[GR, k + 1])
        for c3 in range(1, 3):
            V[k, c3] *= igT
            V[k, 3 + c3] *= igR


#: Components of a node's six unknowns that are stiff at every resolution (w1, w2, w3, Pi1):
#: the constraints of the stiff limit.
N_STIFF = 4


def kinematic_matrix(y: np.ndarray, coef: np.ndarray, dm: np.ndarray, dn: np.ndarray) -> np.ndarray:
    """A(y) (6 (N-1), 6 N), dense: dy/dt = A(y) V for the midpoint velocities V (N, 6), free ends."""
    from shapeflow.model.dynamics import rhs_from_velocities  # the compiled kinematics
    from shapeflow.model.ends import PAPER_ENDS

    n = dm.shape[0]
    A, V, out = np.zeros((y.shape[0], 6 * n)), np.zeros((n, 6)), np.empty(y.shape[0])
    for q in range(6 * n):
        V[:] = 0.0
        V.flat[q] = 1.0
        rhs_from_velocities(y, coef, dm, dn, PAPER_ENDS, V, out)
        A[:, q] = out
    return A


def fast_modes(coef: np.ndarray, dm: np.ndarray, dn: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The bending modes of the straight rod in the stiff limit that relax faster than 1 / dt.

    In the stiff limit (w = Pi1 = 0 as constraints) the soft unknowns x = (Pi2, Pi3) per node
    relax as dx/dt = -M_eff H x, M_eff = A_x P (g dm)^-1 A_x^T, P the (g dm)-orthogonal projection
    of the velocities onto the kernel of the stiff rows A_z, H = diag(dn kR_perp). With
    H^1/2 M_eff H^1/2 = Q diag(lambda) Q^T, x = phi a and a = psi^T x (phi = H^-1/2 Q, psi = H^1/2 Q)
    the amplitudes a are independent N(0, kB T) under Boltzmann. Returns (phi, psi) (2 (N-1), n_fast)
    of the modes with lambda dt > 1 (straight-rod modes; 1 / T)."""
    m = 6 * (dm.shape[0] - 1)
    A = kinematic_matrix(np.zeros(m), coef, dm, dn)
    stiff = np.arange(m) % 6 < N_STIFF
    gi = 1.0 / (midpoint_drags(coef) * dm[:, None]).reshape(-1)
    Ax, Az = A[~stiff], A[stiff]
    P = np.eye(A.shape[1]) - (gi[:, None] * Az.T) @ np.linalg.solve((Az * gi) @ Az.T, Az)
    M = Ax @ P @ (gi[:, None] * Ax.T)
    h = np.sqrt(coef[[KR2, KR2], 1:-1].T * dn[:, None]).reshape(-1)
    lam, Q = np.linalg.eigh(h[:, None] * (0.5 * (M + M.T)) * h[None, :])
    fast = lam * dt > 1.0
    return np.ascontiguousarray(Q[:, fast] / h[:, None]), np.ascontiguousarray(Q[:, fast] * h[:, None])
