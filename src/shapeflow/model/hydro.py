"""Slender-body theory (SBT): the nonlocal mobility of a thin rod and the resistance of the
straight rigid rod (docs/theory.md, "Slender-body theory").

Units: lengths in the rod length L (any unit, the centreline fixes it), viscosity mu (1 by
default), so a force density f [force / length] gives a velocity U [f / mu]; resistances are in
mu L (force per unit velocity) and mu L^3 (torque per unit angular velocity).

The continuous operator (Keller & Rubinow 1976, Johnson 1980), f the force per unit length that
the rod exerts on the fluid, t the unit tangent, R = r(s) - r(s'):

    8 pi mu U(s) = [c(s) (I + t t) + (I - 3 t t)] f(s)
                   + int_0^L [S(R) f(s') - (I + t t) f(s) / |s - s'|] ds',
    c(s) = ln(4 s (L - s) / a(s)^2),   S(R) = (I + R R / |R|^2) / |R|.

Discretised and regularised here by the Rotne-Prager-Yamakawa (RPY) line integral of width
delta (the idea of Maxian, Mogilner, Donev and of Maxian & Donev; the construction below is this
module's): U = C f / (8 pi mu) + int K_delta(R) f ds', with the trapezoidal rule on the nodes,
and the local correction C chosen so that a constant f on the tangent line gets the SBT velocity
exactly. The RPY kernel is a positive-definite kernel, so with C >= 0 (floored where it is not:
within 2 delta of a blunt end, where SBT does not hold) the weighted matrix W M is symmetric
positive definite at every resolution. The width delta = max(e^{3/2} a_max / 4, h_max): the RPY
line of width e^{3/2} a / 4 reproduces SBT's local term, and tying delta to the largest node
spacing keeps the kernel resolved by the nodes on coarse grids (errors O(delta^2)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shapeflow.model.params import RADIUS_PROFILES, ParameterError

#: Radius profiles a(s): ``uniform`` a = eps L, ``spheroid`` a = 2 eps sqrt(s (L - s)).
PROFILES = RADIUS_PROFILES
#: RPY width of a line that matches SBT's local term for radius a: delta = RPY_WIDTH * a.
RPY_WIDTH = math.exp(1.5) / 4
#: Margin of the RPY width over the SBT-matching one: keeps the local correction positive where the
#: trapezoidal RPY sum overshoots its integral (delta ~ h) and at the ends of short thick rods.
WIDTH_MARGIN = 1.1
#: Smallest and largest number of grid intervals of the resistance computation.
N_MIN, N_MAX = 8, 1000


@dataclass(frozen=True)
class Radius:
    """Radius profile of the rod: ``profile`` in PROFILES and the aspect ratio ``aspect`` = eps =
    radius / length at the middle, 0 < eps < 1/2 (not the odd active force ``Params.eps``)."""

    profile: str = "uniform"
    aspect: float = 0.01

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ParameterError(f"radius profile {self.profile!r}: must be one of {', '.join(PROFILES)}")
        if not (math.isfinite(self.aspect) and 0.0 < self.aspect < 0.5):
            raise ParameterError(f"aspect {self.aspect}: the aspect ratio radius/length must be in (0, 0.5)")

    def radius(self, s: np.ndarray, length: float) -> np.ndarray:
        """Radius a(s) [L units] at arc lengths s in [0, length]."""
        s = np.asarray(s, dtype=float)
        if self.profile == "uniform":
            return np.full(s.shape, self.aspect * length)
        return 2.0 * self.aspect * np.sqrt(np.clip(s * (length - s), 0.0, None))

    def mean_log(self, lo: np.ndarray, hi: np.ndarray, length: float) -> np.ndarray:
        """Mean of c(s) = ln(4 s (L - s) / a(s)^2) over the cells [lo, hi] (integrable at the ends)."""
        if self.profile == "spheroid":
            return np.full(np.shape(lo), -2.0 * math.log(self.aspect))

        def antiderivative(x: np.ndarray) -> np.ndarray:  # of ln x, 0 at x = 0
            return np.where(x > 0, x * np.log(np.where(x > 0, x, 1.0)) - x, 0.0)

        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        integral = antiderivative(hi) - antiderivative(lo) + antiderivative(length - lo) - antiderivative(length - hi)
        return math.log(4.0) + integral / (hi - lo) - 2.0 * math.log(self.aspect * length)


def rpy_coefficients(distance: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """8 pi mu times the RPY tensor of width delta as (c_I, c_RR): K = (c_I I + c_RR R^ R^) / (8 pi mu),
    far field (|R| >= 2 delta) (I + R^R^)/|R| + (2 delta^2 / 3)(I - 3 R^R^)/|R|^3, bounded inside."""
    R = np.asarray(distance, dtype=float)
    far = R >= 2.0 * delta
    Rf = np.where(far, R, 1.0)
    c_i = np.where(far, (1.0 + 2.0 * delta**2 / (3.0 * Rf**2)) / Rf, (4.0 / (3.0 * delta)) * (1.0 - 9.0 * R / (32.0 * delta)))
    c_rr = np.where(far, (1.0 - 2.0 * delta**2 / Rf**2) / Rf, (4.0 / (3.0 * delta)) * (3.0 * R / (32.0 * delta)))
    return c_i, c_rr


@dataclass(frozen=True)
class Discretisation:
    """Nodes of a centreline: arc lengths s (M+1,), trapezoidal weights w (M+1,) [L], unit
    tangents t (M+1, 3), the RPY width delta [L] and the local correction C = c_i I + c_tt t t
    (M+1,) each, in units of 8 pi mu times the mobility (C >= 0: c_i >= 0, c_i + c_tt >= 0)."""

    s: np.ndarray
    w: np.ndarray
    t: np.ndarray
    delta: float
    c_i: np.ndarray
    c_tt: np.ndarray


def discretise(r: np.ndarray, radius: Radius) -> Discretisation:
    """Arc length, weights, tangents, regularisation width and local correction of the polygon r (M+1, 3)."""
    r = np.asarray(r, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3 or r.shape[0] < 3:
        raise ParameterError(f"centreline of shape {r.shape}: must be (M+1, 3) with M >= 2")
    h = np.linalg.norm(np.diff(r, axis=0), axis=1)
    if not np.all(h > 0):
        raise ParameterError("centreline: consecutive points must be distinct")
    s = np.concatenate([[0.0], np.cumsum(h)])
    length = s[-1]
    bounds = np.concatenate([[0.0], 0.5 * (s[1:] + s[:-1]), [length]])
    w = np.diff(bounds)
    t = tangents(r, s)
    delta = rpy_width(radius, length, float(h.max()))
    c_i, c_tt = local_correction(s, w, bounds, radius, delta)
    return Discretisation(s=s, w=w, t=t, delta=delta, c_i=c_i, c_tt=c_tt)


def tangents(r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Unit tangents (M+1, 3) of the polygon r (M+1, 3) at its nodes of arc length s (M+1,):
    second-order differences, one-sided at the ends."""
    t = np.gradient(r, s, axis=0, edge_order=2)
    return t / np.linalg.norm(t, axis=1)[:, None]


def rpy_width(radius: Radius, length: float, spacing: float) -> float:
    """The RPY width delta = max(1.1 e^{3/2} a_max / 4, largest node spacing) [L]."""
    return max(WIDTH_MARGIN * RPY_WIDTH * radius.aspect * length, spacing)


def local_correction(
    s: np.ndarray, w: np.ndarray, bounds: np.ndarray, radius: Radius, delta: float
) -> tuple[np.ndarray, np.ndarray]:
    """The local correction C = c_i I + c_tt t t (8 pi mu times the mobility; (M,) each) of the
    quadrature nodes s (M,) with weights w (M,) whose cells are [bounds[k], bounds[k+1]] on a rod
    of length bounds[-1]: SBT's local term minus the RPY sum of a constant density along the
    tangent line, floored at 0 (within 2 delta of a blunt end)."""
    c = radius.mean_log(bounds[:-1], bounds[1:], float(bounds[-1]))
    line_i, line_rr = rpy_coefficients(np.abs(s[:, None] - s[None, :]), delta)
    perp = np.maximum(c + 1.0 - line_i @ w, 0.0)
    par = np.maximum(2.0 * c - 2.0 - (line_i + line_rr) @ w, 0.0)
    return perp, par - perp


def mobility(r: np.ndarray, radius: Radius, mu: float = 1.0) -> np.ndarray:
    """The SBT mobility (3(M+1), 3(M+1)) of the centreline r (M+1, 3): U = M f node by node,
    f the force density on the fluid [force / L], U [force / (mu L)], components (x, y, z) per node.
    W M (W the trapezoidal weights, each repeated three times) is symmetric positive definite."""
    if not (math.isfinite(mu) and mu > 0.0):
        raise ParameterError(f"mu {mu}: the viscosity must be finite and > 0")
    d = discretise(r, radius)
    n = d.s.size
    R = np.asarray(r, dtype=float)[:, None, :] - np.asarray(r, dtype=float)[None, :, :]
    dist = np.linalg.norm(R, axis=2)
    unit = R / np.where(dist > 0, dist, 1.0)[..., None]
    c_i, c_rr = rpy_coefficients(dist, d.delta)
    K = c_i[..., None, None] * np.eye(3) + c_rr[..., None, None] * unit[..., :, None] * unit[..., None, :]
    K *= d.w[None, :, None, None]
    K[np.arange(n), np.arange(n)] += d.c_i[:, None, None] * np.eye(3) + d.c_tt[:, None, None] * d.t[:, :, None] * d.t[:, None, :]
    return K.transpose(0, 2, 1, 3).reshape(3 * n, 3 * n) / (8.0 * math.pi * mu)


@dataclass(frozen=True)
class Resistance:
    """Resistance of the straight rigid rod: force per unit velocity along and across the axis
    [mu L], torque per unit angular velocity about a perpendicular axis through the middle [mu L^3]."""

    translation_parallel: float
    translation_perpendicular: float
    rotation_perpendicular: float

    @property
    def drag_ratio(self) -> float:
        """translation_parallel / translation_perpendicular (-> 1/2 for slender rods)."""
        return self.translation_parallel / self.translation_perpendicular


def rigid_resistance(n: int, aspect: float, profile: str = "uniform", mu: float = 1.0) -> Resistance:
    """Resistance of the straight rod of length 1 along x on n + 1 equally spaced nodes: solve
    M f = U for translation along x, along y and rotation about z, and integrate force and torque."""
    if not N_MIN <= n <= N_MAX:
        raise ParameterError(f"n {n}: the number of grid intervals must be in [{N_MIN}, {N_MAX}]")
    radius = Radius(profile, aspect)
    s = np.linspace(0.0, 1.0, n + 1)
    r = np.zeros((n + 1, 3))
    r[:, 0] = s
    w = discretise(r, radius).w
    arm = s - 0.5
    velocities = np.zeros((3, n + 1, 3))
    velocities[0, :, 0] = 1.0  # along the axis
    velocities[1, :, 1] = 1.0  # across it
    velocities[2, :, 1] = arm  # rotation about z through the middle
    f = np.linalg.solve(mobility(r, radius, mu), velocities.reshape(3, -1).T).T.reshape(3, n + 1, 3)
    return Resistance(
        translation_parallel=float(w @ f[0, :, 0]),
        translation_perpendicular=float(w @ f[1, :, 1]),
        rotation_perpendicular=float(w @ (arm * f[2, :, 1])),
    )


def prolate_spheroid(aspect: float, mu: float = 1.0) -> Resistance:
    """Exact Stokes resistance of the prolate spheroid of length 1 (semi-axes 1/2 and eps) (Oberbeck
    1876; Chwang & Wu 1975; Kim & Karrila 1991, sec. 3.3): eccentricity e, L_e = ln((1 + e)/(1 - e)),
    F_par = 16 pi mu a e^3 / ((1 + e^2) L_e - 2 e), F_perp = 32 pi mu a e^3 / ((3 e^2 - 1) L_e + 2 e),
    T_perp = 32 pi mu a^3 e^3 (2 - e^2) / (3 ((1 + e^2) L_e - 2 e)), a = 1/2 the semi-major axis."""
    radius = Radius("spheroid", aspect)  # validates
    a = 0.5
    minor = radius.aspect / a  # b / a = sqrt(1 - e^2)
    e = math.sqrt((1.0 - minor) * (1.0 + minor))
    log_e = 2.0 * math.log((1.0 + e) / minor)  # = ln((1 + e)/(1 - e)), without cancellation at e -> 1
    axial = (1.0 + e * e) * log_e - 2.0 * e
    return Resistance(
        translation_parallel=16.0 * math.pi * mu * a * e**3 / axial,
        translation_perpendicular=32.0 * math.pi * mu * a * e**3 / ((3.0 * e * e - 1.0) * log_e + 2.0 * e),
        rotation_perpendicular=32.0 * math.pi * mu * a**3 * e**3 * (2.0 - e * e) / (3.0 * axial),
    )


def local_sbt(aspect: float, mu: float = 1.0) -> Resistance:
    """Resistive-force theory from SBT's local term alone, c = ln(1/eps^2) (its value at the middle
    for both profiles; exact SBT for the spheroid's translations): drag coefficients
    8 pi mu / (2 c - 2) along and 8 pi mu / (c + 1) across the rod of length 1."""
    c = -2.0 * math.log(Radius("uniform", aspect).aspect)
    along, across = 8.0 * math.pi * mu / (2.0 * c - 2.0), 8.0 * math.pi * mu / (c + 1.0)
    return Resistance(translation_parallel=along, translation_perpendicular=across, rotation_perpendicular=across / 12.0)
