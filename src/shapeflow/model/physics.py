"""The rod's physics, once: constitutive laws, active densities and the balance laws (paper SM
Eq. S5; docs/theory.md "The model"), as small functions of frame components.

With e1 = (1, 0, 0), D = d/du + Pi x, w = h - e1:

    F = kT (h - e1),  M = kR Pi                        (linear elasticity)
    f = e1 x (alpha Pi + eps Pi x e1)                   (active force density)
    m = e1 x (delta Pi + beta Pi x e1)                  (active torque density)
    gT v     = D F + f                                  (force balance)
    gR Omega = D M + h x F + m                          (torque balance)
    dh/dt  = D v + h x Omega,   dPi/dt = D Omega        (compatibility)

Every function takes and returns frame components (scalars, or equal-shape arrays of any float
or complex dtype), vectors as 3-tuples; they are plain Python and compiled inline into the
kernels that call them (``register_jitable``), so that the compiled full model
(:mod:`shapeflow.model.dynamics`), its numpy reference and the filament limit of
:mod:`shapeflow.solve.steady` evaluate the same expressions in the same order.

A derivative ``dF`` stands for the discrete or exact d/du of F supplied by the caller. Numba's
cache does not follow edits of this file into the kernels that inline it; importing shapeflow
clears that cache when a file with kernels, this one included, changed (``shapeflow._kernel_cache``).
"""

from __future__ import annotations

from numba.extending import register_jitable

_jitable = register_jitable(inline="always", error_model="numpy")


@_jitable
def cross(a, b):
    """a x b for 3-tuples."""
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


@_jitable
def elastic_force(kT_par, kT_perp, w0, w1, w2):
    """F = kT (h - e1) [force], kT = diag(kT_par, kT_perp, kT_perp), from w = h - e1."""
    return kT_par * w0, kT_perp * w1, kT_perp * w2


@_jitable
def elastic_moment(kR_par, kR_perp, p0, p1, p2):
    """M = kR Pi [force L], kR = diag(kR_par, kR_perp, kR_perp)."""
    return kR_par * p0, kR_perp * p1, kR_perp * p2


@_jitable
def active_density(chiral, polar, p1, p2, acc1=0.0, acc2=0.0):
    """acc + e1 x (chiral Pi + polar Pi x e1), components 1 and 2 (component 0 vanishes).

    The active force density f is ``active_density(alpha, eps, ...)`` [kR_perp / L^3], the
    active torque density m is ``active_density(delta, beta, ...)`` [kR_perp / L^2]. The
    accumulator (acc1, acc2) sums densities in a fixed order (the kernels' midpoint averages).
    """
    return acc1 - chiral * p2 + polar * p1, acc2 + chiral * p1 + polar * p2


@_jitable
def force_balance(dF, Pi, F, f):
    """D F + f = dF + Pi x F + f (3-tuples): gT v, the drag force per unit length."""
    c = cross(Pi, F)
    return dF[0] + c[0] + f[0], dF[1] + c[1] + f[1], dF[2] + c[2] + f[2]


@_jitable
def torque_balance(dM, Pi, M, h, F, m):
    """D M + h x F + m = dM + Pi x M + h x F + m (3-tuples): gR Omega, the drag torque per unit length."""
    c = cross(Pi, M)
    d = cross(h, F)
    return dM[0] + c[0] + d[0] + m[0], dM[1] + c[1] + d[1] + m[1], dM[2] + c[2] + d[2] + m[2]


@_jitable
def strain_rate(dv, Pi, v, h, Omega):
    """dh/dt = D v + h x Omega = dv + Pi x v + h x Omega (3-tuples)."""
    a = cross(Pi, v)
    c = cross(h, Omega)
    return dv[0] + a[0] + c[0], dv[1] + a[1] + c[1], dv[2] + a[2] + c[2]


@_jitable
def curvature_rate(dOmega, Pi, Omega):
    """dPi/dt = D Omega = dOmega + Pi x Omega (3-tuples)."""
    a = cross(Pi, Omega)
    return dOmega[0] + a[0], dOmega[1] + a[1], dOmega[2] + a[2]
