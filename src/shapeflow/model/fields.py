"""Lab-frame fields on the rod: a linear background flow u_inf(x) = G x and gravity g (docs/theory.md,
"Flows and gravity"), as compiled kernels for :mod:`shapeflow.model.dynamics`.

The fields need each cell's pose in the lab, so the kernels reconstruct it along the rod inside
the right-hand side: the first cell's pose (R_0, x_0) is the base frame (the state's first block
(r0, theta), R_0 = exp(hat theta), for a free end at u = 0; the clamp's half cell at u = 0
otherwise), then from midpoint k to midpoint k+1 across node k+1 (curvature P, strain h)

    R_node = R_k exp(hat(P) dm_k / 2),  x_{k+1} = x_k + R_node h dn_k,  R_{k+1} = R_node exp(hat(P) dm_{k+1} / 2),

second order like the rest of the discretisation. With the drag relative to the flow,
g (v - U) = D F + f + R^T g and g_R (Omega - w) = D M + h x F + m, the kernels add to the
midpoint velocities U = R^T G x (the flow at the cell, frame components), R^T g / g (the
sedimentation velocity) and w = R^T (curl u_inf) / 2 (the fluid's rotation, all three
components). With a free base the positions x are relative to it (x_0 = 0): a linear flow's
shape dynamics do not depend on where the rod is, and the uniform flow G r0 at the base only
translates it. So the base frame moves with the first cell, dr0/dt = R_0 v_0 + G r0 and
d theta/dt = J_r(theta)^{-1} Omega_0 (J_r the right Jacobian of exp on SO(3), singular only at
|theta| = 2 pi: :func:`wrap_rotation` keeps |theta| <= pi between outputs).

Every kernel takes real or complex states (complex steps differentiate them exactly). Rotations are
9-tuples, row by row.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shapeflow.model.ends import FREE

#: Below this theta^2 the rotation functions use their Taylor series (error < 1e-18).
SMALL = 1e-4


@njit(cache=True, error_model="numpy", inline="always")
def has_fields(ends):
    """True when the end table carries a flow and gravity (:data:`shapeflow.model.ends.FIELD_ROWS` rows)."""
    return ends.shape[0] > 2


@njit(cache=True, error_model="numpy", inline="always")
def base_blocks(ends):
    """1 when the state starts with the base frame's block (fields and a free end at u = 0), else 0."""
    return 1 if ends.shape[0] > 2 and ends[0, 0] == FREE else 0


@njit(cache=True, error_model="numpy")
def exp_so3(a0, a1, a2):
    """exp(hat(a)) (Rodrigues) as a 9-tuple: I + A hat(a) + B hat(a)^2, A = sin t / t, B = (1 - cos t) / t^2."""
    t2 = a0 * a0 + a1 * a1 + a2 * a2
    if abs(t2) < SMALL:
        A = 1.0 - t2 / 6.0 + t2 * t2 / 120.0 - t2 * t2 * t2 / 5040.0
        B = 0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0
    else:
        t = np.sqrt(t2)
        A = np.sin(t) / t
        B = (1.0 - np.cos(t)) / t2
    return (
        1.0 - B * (a1 * a1 + a2 * a2), -A * a2 + B * a0 * a1, A * a1 + B * a0 * a2,
        A * a2 + B * a0 * a1, 1.0 - B * (a0 * a0 + a2 * a2), -A * a0 + B * a1 * a2,
        -A * a1 + B * a0 * a2, A * a0 + B * a1 * a2, 1.0 - B * (a0 * a0 + a1 * a1),
    )  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def dexp_inv(a0, a1, a2, w0, w1, w2):
    """J_r(a)^{-1} w = w + hat(a) w / 2 + c a x (a x w), c = 1/t^2 - (1 + cos t) / (2 t sin t):
    the rate of the rotation vector a of R = exp(hat a) turning at the body rate w (dR/dt = R hat w)."""
    t2 = a0 * a0 + a1 * a1 + a2 * a2
    if abs(t2) < SMALL:
        c = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    else:
        t = np.sqrt(t2)
        c = 1.0 / t2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t))
    b0, b1, b2 = a1 * w2 - a2 * w1, a2 * w0 - a0 * w2, a0 * w1 - a1 * w0
    d0, d1, d2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    return w0 + 0.5 * b0 + c * d0, w1 + 0.5 * b1 + c * d1, w2 + 0.5 * b2 + c * d2


@njit(cache=True, error_model="numpy", inline="always")
def matmul(R, E):
    """R E for 9-tuples."""
    return (
        R[0] * E[0] + R[1] * E[3] + R[2] * E[6], R[0] * E[1] + R[1] * E[4] + R[2] * E[7], R[0] * E[2] + R[1] * E[5] + R[2] * E[8],
        R[3] * E[0] + R[4] * E[3] + R[5] * E[6], R[3] * E[1] + R[4] * E[4] + R[5] * E[7], R[3] * E[2] + R[4] * E[5] + R[5] * E[8],
        R[6] * E[0] + R[7] * E[3] + R[8] * E[6], R[6] * E[1] + R[7] * E[4] + R[8] * E[7], R[6] * E[2] + R[7] * E[5] + R[8] * E[8],
    )  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def apply(R, a0, a1, a2):
    """R a (lab components of the frame vector a)."""
    return R[0] * a0 + R[1] * a1 + R[2] * a2, R[3] * a0 + R[4] * a1 + R[5] * a2, R[6] * a0 + R[7] * a1 + R[8] * a2


@njit(cache=True, error_model="numpy", inline="always")
def apply_t(R, a0, a1, a2):
    """R^T a (frame components of the lab vector a)."""
    return R[0] * a0 + R[3] * a1 + R[6] * a2, R[1] * a0 + R[4] * a1 + R[7] * a2, R[2] * a0 + R[5] * a1 + R[8] * a2


@njit(cache=True, error_model="numpy")
def first_cell(y, node0, node1, dm0, ends, lab):
    """Pose (R (9-tuple), x (3-tuple)) of cell 0 in the lab: the base frame's block of y, or, at a
    clamp at u = 0 (origin, identity), half a cell along from it with node 0's curvature
    and the strain at the quarter point. node0, node1: (w, Pi) 6-tuples of nodes 0 and 1. With a
    base frame, x is r0 if ``lab`` and else 0: positions relative to the base, whose flow G r0 is
    a uniform translation that moves the rod and leaves its shape alone (:func:`base_rate`)."""
    if base_blocks(ends) == 1:
        x = (y[0], y[1], y[2]) if lab else (0.0 * y[0], 0.0 * y[1], 0.0 * y[2])
        return exp_so3(y[3], y[4], y[5]), x
    s = 0.5 * dm0
    R = exp_so3(node0[3] * s, node0[4] * s, node0[5] * s)
    Rq = exp_so3(node0[3] * 0.5 * s, node0[4] * 0.5 * s, node0[5] * 0.5 * s)
    h0 = 1.0 + 0.75 * node0[0] + 0.25 * node1[0]
    h1, h2 = 0.75 * node0[1] + 0.25 * node1[1], 0.75 * node0[2] + 0.25 * node1[2]
    x0, x1, x2 = apply(Rq, h0 * s, h1 * s, h2 * s)
    return R, (x0, x1, x2)


@njit(cache=True, error_model="numpy")
def next_cell(R, x, node, left, right):
    """Pose of the next cell from (R, x) across a node with (w, Pi) ``node`` (6-tuple) and the cells'
    half widths ``left``, ``right`` (the midpoints are dn = left + right apart)."""
    dn = left + right
    Rn = matmul(R, exp_so3(node[3] * left, node[4] * left, node[5] * left))
    d0, d1, d2 = apply(Rn, (1.0 + node[0]) * dn, node[1] * dn, node[2] * dn)
    return matmul(Rn, exp_so3(node[3] * right, node[4] * right, node[5] * right)), (x[0] + d0, x[1] + d1, x[2] + d2)


@njit(cache=True, error_model="numpy", inline="always")
def field_terms(R, x, ends):
    """At a cell of pose (R, x): the flow velocity U = R^T G x, the fluid's rotation
    w = R^T curl(u_inf) / 2 and gravity R^T g, frame components (three 3-tuples)."""
    G = ends
    u0 = G[2, 0] * x[0] + G[2, 1] * x[1] + G[2, 2] * x[2]
    u1 = G[3, 0] * x[0] + G[3, 1] * x[1] + G[3, 2] * x[2]
    u2 = G[4, 0] * x[0] + G[4, 1] * x[1] + G[4, 2] * x[2]
    w0, w1, w2 = 0.5 * (G[4, 1] - G[3, 2]), 0.5 * (G[2, 2] - G[4, 0]), 0.5 * (G[3, 0] - G[2, 1])
    return apply_t(R, u0, u1, u2), apply_t(R, w0, w1, w2), apply_t(R, G[5, 0], G[5, 1], G[5, 2])


@njit(cache=True, error_model="numpy", inline="always")
def base_rate(y, ends, V0):
    """Rates (dr0/dt, d theta/dt) (two 3-tuples) of the base frame's block (r0, theta) = y[:6] from the
    first cell's (v, Omega) V0 (6 values, frame components; v relative to the flow at r0, the
    positions being relative to the base): dr0/dt = R v + G r0, d theta/dt = J_r(theta)^{-1} Omega."""
    G = ends
    d0, d1, d2 = apply(exp_so3(y[3], y[4], y[5]), V0[0], V0[1], V0[2])
    u0 = G[2, 0] * y[0] + G[2, 1] * y[1] + G[2, 2] * y[2]
    u1 = G[3, 0] * y[0] + G[3, 1] * y[1] + G[3, 2] * y[2]
    u2 = G[4, 0] * y[0] + G[4, 1] * y[1] + G[4, 2] * y[2]
    return (d0 + u0, d1 + u1, d2 + u2), dexp_inv(y[3], y[4], y[5], V0[3], V0[4], V0[5])


def wrap_rotation(theta: np.ndarray) -> bool:
    """Rewrite the rotation vector theta (3,) in place as the equivalent one of norm <= pi (the same
    rotation: theta (1 - 2 pi / |theta|)) when |theta| > pi; True if it did."""
    t = float(np.linalg.norm(theta))
    if t <= math.pi:
        return False
    theta *= 1.0 - 2.0 * math.pi / t
    return True
