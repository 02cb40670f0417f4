"""A stiff stochastic stepper for the Stratonovich shape-space equations (docs/theory.md,
"Thermal fluctuations").

The model's rates are linear in the midpoint velocities, dy/dt = A(y) V. With V(y) the
gradient-flow velocities (:func:`shapeflow.model.noise.gradient_velocities`), xi the thermal
midpoint velocities of a step and s a Boltzmann sample of the state (independent Gaussians of
standard deviation sqrt(kB T / (k dn)), :func:`shapeflow.model.noise.equilibrium_std`), a step is

    y1 = y0 + dt A(y_mid) [V(y_theta - c s) + xi],
    y_theta = y0 + theta (y1 - y0),   y_mid = (y0 + y1) / 2,

with the kinematics, and so the noise, always at the midpoint of the step (Stratonovich); the
stiff drift velocities cancel most of xi, which they can only do through the same A. Members:

- ``midpoint-redraw`` (theta = 1/2, c = 0), for passive rods: the midpoint step of the stiff limit
  with the unresolved modes taken out of the dynamics (:func:`run_steps`): the stiff fields and
  the bending modes that relax faster than 1 / dt (:func:`shapeflow.model.noise.fast_modes`) are
  0 during the step and redrawn from Boltzmann after it (a Gibbs move), the first cell's pose
  re-placed without net force and torque (:func:`replace_pose`). Redrawing those modes through the
  kinematics, as the shifted scheme does, moves the resolved ones through the cross products of
  A and gives the wrong stationary curvature at strong noise (docs/theory.md). Not the default:
  the redraw is from the passive Boltzmann distribution, so it erases what an active shape has
  in the fast modes (a thermal U-shape swims 13% slow).
- ``SHIFTED_EULER`` (theta = 1, c = 1), the default: implicit in the drift and L-stable, with
  the stresses taken at y1 - s. For a linear gradient system dy = -M H y dt + sqrt(2 kB T M) dW
  its stationary covariance is exactly kB T H^-1 at any step (the shift adds the noise
  kB T dt^2 M H M that backward Euler lacks), and a stiff mode is redrawn from its Boltzmann
  distribution in one step. The model's nonlinearities are cross products, so the shift has
  no mean effect (E[s_a s_b] = 0 for a != b).
- ``MIDPOINT`` (theta = 1/2, c = 0): exact stationary variance for linear modes too, but its
  amplification factor tends to -1 for stiff modes: they keep their initial amplitude for
  ~lambda dt / 4 steps, i.e. never mix at the steps bending needs.
- ``EULER`` (theta = 1, c = 0), plain drift-implicit Euler: the variance of a mode of rate
  lambda comes out too small by the factor 1 / (1 + lambda dt / 2).

Newton's method solves the step on the block-tridiagonal matrix I - dJ/dy1, its exact
Jacobian computed by complex steps (18 evaluations, one per colour and component). The kernels
know the model only through ``gradient_velocities`` and ``rhs_from_velocities``; the noise
arrives as standard normals, drawn (and checkpointed) by the caller.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shapeflow.model.dynamics import _hat, rhs_from_velocities
from shapeflow.model.ends import PAPER_ENDS
from shapeflow.model.noise import (
    N_STIFF,
    elastic_energies,
    equilibrium_std,
    gradient_velocities,
    kinematic_matrix,
    midpoint_drags,
    velocity_noise_std,
)
from shapeflow.numerics.linalg import bt_factor, bt_solve

#: The schemes, as (theta, c) of the module text; ``midpoint-redraw`` (passive rods) is the
#: midpoint step of the stiff limit with the unresolved modes redrawn (:data:`REDRAWN`).
SCHEMES: dict[str, tuple[float, float]] = {"midpoint-redraw": (0.5, 0.0), "shifted-euler": (1.0, 1.0),
                                           "midpoint": (0.5, 0.0), "euler": (1.0, 0.0)}  # fmt: skip
#: The schemes that take the unresolved modes out of each step and redraw them (see :func:`run_steps`).
REDRAWN = frozenset({"midpoint-redraw"})
#: Newton: converged when the largest correction, in units of the state's thermal scale, is below this.
NEWTON_TOL = 1e-9
#: Newton iterations allowed per step.
NEWTON_MAX = 40
#: Newton iterations whose Jacobian leaves out the velocities' direct terms (see :func:`step`).
N_WITHOUT_ROTATION = 2
#: Halvings of a Newton correction allowed while the residual does not decrease.
LINE_SEARCH = 8


@njit(cache=True, error_model="numpy")
def increment(y1, y0, s, xi, coef, dm, dn, dt, theta, c, V, yw, out):
    """The step's right-hand side dt A(y_mid) [V(y_theta - c s) + xi] into out. V (N, 6) and
    yw (6 (N-1),): workspace of y1's dtype (real, or complex for complex steps)."""
    m = y1.shape[0]
    for q in range(m):
        yw[q] = y0[q] + theta * (y1[q] - y0[q]) - c * s[q]
    gradient_velocities(yw, coef, dm, dn, V)
    for k in range(xi.shape[0]):
        for a in range(6):
            V[k, a] += xi[k, a]
    for q in range(m):
        yw[q] = 0.5 * (y0[q] + y1[q])
    rhs_from_velocities(yw, coef, dm, dn, PAPER_ENDS, V, out)
    for q in range(m):
        out[q] *= dt


@njit(cache=True, error_model="numpy")
def jacobian_complex_step(y1, y0, s, xi, coef, dm, dn, dt, theta, c, cw, lower, diag, upper):
    """Exact block-tridiagonal Jacobian of :func:`increment` with respect to y1, by complex
    steps: 18 evaluations, one per colour (node index mod 3) and component, into lower, diag,
    upper (N-1, 6, 6). cw: complex workspace (Vc, y1c, ywc, outc)."""
    Vc, y1c, ywc, outc = cw
    nb = diag.shape[0]
    h = 1e-100
    for colour in range(3):
        for a in range(6):
            for q in range(y1.shape[0]):
                y1c[q] = y1[q]
            for i in range(colour, nb, 3):
                y1c[6 * i + a] += 1j * h
            increment(y1c, y0, s, xi, coef, dm, dn, dt, theta, c, Vc, ywc, outc)
            for i in range(nb):
                for r in range(6):
                    d = outc[6 * i + r].imag / h
                    if i % 3 == colour:
                        diag[i, r, a] = d
                    elif (i - 1) % 3 == colour:
                        lower[i, r, a] = d
                    else:
                        upper[i, r, a] = d


@njit(cache=True, error_model="numpy")
def remove_direct_terms(V, diag, weight):
    """Take out of diag (N-1, 6, 6) weight times the direct terms of the velocities V (N, 6) in
    d(A(y) V)/dy, -hat(v_bar) in (w, Pi) and -hat(Omega_bar) in (w, w) and (Pi, Pi) (from
    Pi x v, h x Omega, Pi x Omega): the rotation of the state by the velocities of an iterate."""
    for i in range(diag.shape[0]):
        v0, v1, v2 = 0.5 * (V[i, 0] + V[i + 1, 0]), 0.5 * (V[i, 1] + V[i + 1, 1]), 0.5 * (V[i, 2] + V[i + 1, 2])
        o0, o1, o2 = 0.5 * (V[i, 3] + V[i + 1, 3]), 0.5 * (V[i, 4] + V[i + 1, 4]), 0.5 * (V[i, 5] + V[i + 1, 5])
        _hat(v0, v1, v2, diag[i], 0, 3, weight)
        _hat(o0, o1, o2, diag[i], 0, 0, weight)
        _hat(o0, o1, o2, diag[i], 3, 3, weight)


@njit(cache=True, error_model="numpy")
def _first_jacobian_without_rotation(y1, y0, s, xi, coef, dm, dn, dt, theta, c, V, yw, diag):
    """Remove the direct terms of the drift velocities and of the noise
    (weight dt / 2) at the first iterates: all of them enter through A(y_mid)."""
    for q in range(y1.shape[0]):
        yw[q] = y0[q] + theta * (y1[q] - y0[q]) - c * s[q]
    gradient_velocities(yw, coef, dm, dn, V)
    V += xi
    remove_direct_terms(V, diag, 0.5 * dt)


@njit(cache=True, error_model="numpy")
def step(y0, y1, s, xi, coef, dm, dn, dt, theta, c, scale, ws):
    """One step from y0 into y1 (6 (N-1),): shift s (6 (N-1),), thermal midpoint velocities
    xi (N, 6), scheme (theta, c) of the module text.

    scale (6 (N-1),): the state's thermal size (Newton's norm). ws: :func:`workspace`.
    Returns the number of Newton iterations, or -1 if Newton failed.

    Newton starts with the stiff fields (strain w, twist Pi1) where a stiff mode's step takes
    them, y1 = c s + (1 - 1 / theta) y0 (so the first iterate's stresses are thermal, not the
    unrelaxed ones of y0), and its first iterations leave out the direct terms of the velocities,
    whose size at an unrelaxed iterate (stiff rates ~1e8 / T) says nothing about the step.
    Without these two the iteration diverges from thermal states (docs/theory.md).
    """
    V, yw, res, cw, lower, diag, upper, Dinv, Lc, Uc, work, piv, y2, res2 = ws
    m = y0.shape[0]
    nb = diag.shape[0]
    for q in range(m):
        y1[q] = y0[q] if q % 6 >= N_STIFF else c * s[q] + (1.0 - 1.0 / theta) * y0[q]
    norm = _residual(y1, y0, s, xi, coef, dm, dn, dt, theta, c, scale, V, yw, res)
    for it in range(NEWTON_MAX):
        jacobian_complex_step(y1, y0, s, xi, coef, dm, dn, dt, theta, c, cw, lower, diag, upper)
        if it < N_WITHOUT_ROTATION:
            _first_jacobian_without_rotation(y1, y0, s, xi, coef, dm, dn, dt, theta, c, V, yw, diag)
        for i in range(nb):
            for a in range(6):
                for b in range(6):
                    lower[i, a, b] = -lower[i, a, b]
                    diag[i, a, b] = -diag[i, a, b]
                    upper[i, a, b] = -upper[i, a, b]
                diag[i, a, a] += 1.0
        if not bt_factor(lower, diag, upper, Dinv, Lc, Uc, work, piv):
            return -1
        bt_solve(Dinv, Lc, Uc, res)
        err = 0.0
        for q in range(m):
            e = abs(res[q]) / scale[q]
            if not e < np.inf:
                return -1
            err = max(err, e)
        lam = 1.0
        for _ in range(LINE_SEARCH):  # backtracking on the scaled residual
            for q in range(m):
                y2[q] = y1[q] + lam * res[q]
            trial = _residual(y2, y0, s, xi, coef, dm, dn, dt, theta, c, scale, V, yw, res2)
            if trial < norm or err * lam < NEWTON_TOL:
                break
            lam *= 0.5
        for q in range(m):
            y1[q] = y2[q]
        if err * lam < NEWTON_TOL:
            return it + 1
        norm = _residual(y1, y0, s, xi, coef, dm, dn, dt, theta, c, scale, V, yw, res)
    return -1


@njit(cache=True, error_model="numpy")
def _residual(y1, y0, s, xi, coef, dm, dn, dt, theta, c, scale, V, yw, out):
    """Newton's right-hand side -(y1 - y0 - increment) into out; returns its largest entry in
    units of scale."""
    increment(y1, y0, s, xi, coef, dm, dn, dt, theta, c, V, yw, out)
    big = 0.0
    for q in range(y1.shape[0]):
        out[q] = -(y1[q] - y0[q] - out[q])
        big = max(big, abs(out[q]) / scale[q])
    return min(np.inf, big)


def workspace(n: int) -> tuple:
    """Scratch arrays of :func:`step` for N intervals."""
    m = 6 * (n - 1)
    complex_ws = (np.empty((n, 6), dtype=complex), *(np.empty(m, dtype=complex) for _ in range(3)))
    blocks = [np.zeros((n - 1, 6, 6)) for _ in range(6)]
    return (np.empty((n, 6)), np.empty(m), np.empty(m), complex_ws, *blocks,
            np.empty((6, 6)), np.empty(6, dtype=np.int64), np.empty(m), np.empty(m))  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def _rotation(w0, w1, w2):
    """exp(hat(w)) (3, 3) by Rodrigues' formula."""
    a = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    s, c = (1.0 - a * a / 6.0, 0.5 - a * a / 24.0) if a < 1e-4 else (math.sin(a) / a, (1.0 - math.cos(a)) / (a * a))
    K = np.array([[0.0, -w2, w1], [w2, 0.0, -w0], [-w1, w0, 0.0]])
    return np.eye(3) + s * K + c * (K @ K)


@njit(cache=True, error_model="numpy")
def move_pose(pose, V, dt):
    """Move the pose of the first cell, pose (4, 3) = (Q: columns e1, e2, e3 in the lab; r [L]),
    by its velocities V[0] (frame components) over dt: Q <- Q exp(hat(Omega dt)),
    r <- r + Q exp(hat(Omega dt / 2)) v dt (the midpoint rule on SE(3)). The first midpoint's
    velocities are those that the scheme's kinematics applies there, noise included (the node
    strains between midpoints are exactly compatible with them)."""
    Q = pose[0:3].copy()
    half = Q @ _rotation(0.5 * dt * V[0, 3], 0.5 * dt * V[0, 4], 0.5 * dt * V[0, 5])
    for a in range(3):
        pose[3, a] += dt * (half[a, 0] * V[0, 0] + half[a, 1] * V[0, 1] + half[a, 2] * V[0, 2])
    pose[0:3] = Q @ _rotation(dt * V[0, 3], dt * V[0, 4], dt * V[0, 5])


@njit(cache=True, error_model="numpy")
def unresolved_to(y, phi, psi, values, stiff):
    """Set the unresolved modes of y in place: the amplitudes a = psi^T x of the fast bending modes
    (:func:`shapeflow.model.noise.fast_modes`; x: the (Pi2, Pi3) of the nodes) to ``values``
    (n_fast,), and the stiff fields (w, Pi1) to ``stiff`` (6 (N-1),, its stiff entries)."""
    nb = y.shape[0] // 6
    x = np.empty(2 * nb)
    for i in range(nb):
        x[2 * i], x[2 * i + 1] = y[6 * i + 4], y[6 * i + 5]
    dx = phi @ (values - psi.T @ x)
    for i in range(nb):
        for a in range(N_STIFF):
            y[6 * i + a] = stiff[6 * i + a]
        y[6 * i + 4] += dx[2 * i]
        y[6 * i + 5] += dx[2 * i + 1]


@njit(cache=True, error_model="numpy")
def midpoint_chain(y, dn, out):
    """Positions (N, 3) [L] of the N cell midpoints in the frame of the first one (at the origin),
    from the node strains between them: Q_k = Q_(k-1) exp(hat(Pi_k dn_k)),
    r_k = r_(k-1) + Q_(k-1) exp(hat(Pi_k dn_k / 2)) h_k dn_k (as
    :func:`shapeflow.analysis.thermal.midpoint_chain`)."""
    Q = np.eye(3)
    out[0, :] = 0.0
    for k in range(1, out.shape[0]):
        b, d = 6 * (k - 1), dn[k - 1]
        E = _rotation(0.5 * d * y[b + 3], 0.5 * d * y[b + 4], 0.5 * d * y[b + 5])
        half = Q @ E
        for a in range(3):
            out[k, a] = out[k - 1, a] + d * (half[a, 0] * (1.0 + y[b]) + half[a, 1] * y[b + 1] + half[a, 2] * y[b + 2])
        Q = half @ E


@njit(cache=True, error_model="numpy")
def replace_pose(pose, before, after, dm):
    """Move the first cell's pose (4, 3) after a shape change that no velocity carried out (a
    redraw), from midpoint positions ``before`` to ``after`` (N, 3, first-cell frame,
    :func:`midpoint_chain`): the rigid motion that minimises the drag-weighted squared
    displacement of the midpoints (weights dm; Kabsch), i.e. no net force and torque for an
    isotropic drag: the centre of mass and the mean orientation stay."""
    w = dm / dm.sum()
    c0, c1 = w @ before, w @ after
    C = ((before - c0) * w[:, None]).T @ (after - c1)
    U, _, Vt = np.linalg.svd(C)
    flip = np.eye(3)
    flip[2, 2] = np.sign(np.linalg.det(U @ Vt))
    R = U @ flip @ Vt  # body rotation taking the new chain onto the old one
    Q = pose[0:3].copy()
    shift = Q @ (c0 - R @ c1)
    pose[0:3] = Q @ R
    for a in range(3):
        pose[3, a] += shift[a]


@njit(cache=True, error_model="numpy")
def run_steps(y, Z, S, std, scale, coef, dm, dn, dt, theta, c, ws, energies, pose, redrawn, phi, psi, temperature):
    """Advance y in place by Z.shape[0] steps. Z (steps, N, 6) and S (steps, 6 (N-1)) standard
    normals: xi = std Z (std (N, 6), :func:`shapeflow.model.noise.velocity_noise_std`) and
    s = scale S (scale: :func:`shapeflow.model.noise.equilibrium_std`). energies (steps, 4):
    the elastic energy per field after each step (:func:`shapeflow.model.noise.elastic_energies`).
    pose (4, 3): the first cell's pose in the lab, moved along (:func:`move_pose`).
    redrawn (``midpoint-redraw``, with (phi, psi) of :func:`shapeflow.model.noise.fast_modes` and
    kB T): the unresolved modes (stiff fields, fast bending modes) are 0 during each step
    (:func:`unresolved_to`) and redrawn from Boltzmann after it, the stiff fields as scale S (S's
    stiff entries), the fast amplitudes as sqrt(kB T) times S's first soft entries (a Gibbs move:
    the amplitudes are independent N(0, kB T)); the step has no shift.
    Returns the total number of Newton iterations, or -(1 + k) if step k failed (y and pose are
    then those before it)."""
    y1 = np.empty_like(y)
    s = np.empty_like(y)
    xi = np.empty_like(std)
    nil, zero, fresh = np.zeros_like(y), np.zeros(phi.shape[1]), np.empty(phi.shape[1])
    before, after = np.empty((dm.shape[0], 3)), np.empty((dm.shape[0], 3))
    total = 0
    for k in range(Z.shape[0]):
        for j in range(std.shape[0]):
            for a in range(6):
                xi[j, a] = std[j, a] * Z[k, j, a]
        for q in range(y.shape[0]):
            s[q] = scale[q] * S[k, q]
        y_start, pose_start = y.copy(), pose.copy()
        if redrawn:
            for f in range(phi.shape[1]):
                fresh[f] = math.sqrt(temperature) * S[k, 6 * (f // 2) + 4 + f % 2]
            midpoint_chain(y, dn, before)
            unresolved_to(y, phi, psi, zero, nil)
            midpoint_chain(y, dn, after)
            replace_pose(pose, before, after, dm)
        it = step(y, y1, nil if redrawn else s, xi, coef, dm, dn, dt, theta, c, scale, ws)
        if it < 0:
            y[:], pose[:] = y_start, pose_start
            return -(1 + k)
        total += it
        y[:] = y1
        move_pose(pose, ws[0], dt)  # ws[0]: the velocities of the converged step
        if redrawn:
            midpoint_chain(y, dn, before)
            unresolved_to(y, phi, psi, fresh, s)
            midpoint_chain(y, dn, after)
            replace_pose(pose, before, after, dm)
        elastic_energies(y, coef, dn, energies[k])
    return total


def linear_variance_ratio(coef: np.ndarray, dm: np.ndarray, dn: np.ndarray, dt: float, scheme: str) -> np.ndarray:
    """Stationary variance of each unknown over Boltzmann's kB T / (k dn) (6 (N-1),) for the step
    ``scheme`` linearised about the straight rod (passive, the stiff fields dynamic: the schemes
    of :data:`SCHEMES` other than the redrawn ones), from the discrete Lyapunov equation
    C = R C R^T + Q of y1 = R y0 + noise, J = -A Gamma^-1 A^T H the model's linear Jacobian
    (A: the kinematics, dense). Independent of kB T. Euler's is 1 / (1 + lambda dt / 2) per mode."""
    import scipy.linalg

    if scheme in REDRAWN:
        raise ValueError(f"scheme={scheme!r}: the redrawn scheme has no linear step of the full model")
    theta, c = SCHEMES[scheme]
    m = 6 * (dm.shape[0] - 1)
    A = kinematic_matrix(np.zeros(m), coef, dm, dn)
    gi = 1.0 / (midpoint_drags(coef) * dm[:, None]).reshape(-1)
    H = equilibrium_std(coef, dn, 1.0) ** -2  # the Hessian diag(k dn)
    J = -(A * gi) @ A.T * H[None, :]
    inv = np.linalg.inv(np.eye(m) - theta * dt * J)
    B = dt * A * velocity_noise_std(coef, dm, 1.0, dt).reshape(-1)[None, :]
    Q = inv @ (B @ B.T + (c * dt) ** 2 * (J / H[None, :]) @ J.T) @ inv.T
    C = scipy.linalg.solve_discrete_lyapunov(inv @ (np.eye(m) + (1.0 - theta) * dt * J), Q)
    return np.diag(C) * H
