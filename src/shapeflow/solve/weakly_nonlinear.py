"""Weakly nonlinear analysis of the U-shape near alpha_c (SM "Weakly nonlinear analysis"),
computed numerically.

Planar filament (Pi = Pi3, F = F1 the tension), alpha = alpha_c + Delta:

    F'' + 2 Pi Pi'' + Pi'^2 + (alpha - F) Pi^2 = 0,
    Pi''' - 2 Pi F' - Pi^2 Pi' + (alpha - F) Pi' = 0,       F = Pi = Pi' = 0 at u = 0, 1.

Expanding Pi = A Pi1 + ..., F = A^2 F2 + ...: Pi1 is the critical mode of the slow-manifold operator
at alpha_c (normalised to unit mean, so Pi1 = 1 - cos 2 pi u); F2'' = -(2 Pi1 Pi1'' + Pi1'^2 +
alpha_c Pi1^2) with F2(0) = F2(1) = 0; at cubic order the forcing (F2 + Pi1^2 - Delta) Pi1' +
2 Pi1 F2' must be orthogonal to the adjoint null function w = Pi1' / max|Pi1'| (= sin 2 pi u),
which gives the amplitude equation

    cubic A^3 - linear Delta A = 0,   cubic = int (F2 + Pi1^2) Pi1' w + 2 Pi1 F2' w du,
                                      linear = int Pi1' w du

(paper: cubic = 35 pi / 8 + pi^3 / 3, linear = pi). With v = 2 alpha sin(kappa_bar / 2) to leading
order, v = C sqrt(alpha - alpha_c), C = alpha_c int(Pi1) sqrt(linear / cubic) = 4 pi^2 / sqrt(35/8 + pi^2/3)
= 14.2596. (The paper quotes "14.676" for this formula, an arithmetic slip: the formula, this
computation and the steady nonlinear U-shape near onset all give 14.2596.)
All integrals by Gauss-Legendre quadrature, exact for the polynomial integrands.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Legendre
from numpy.polynomial import legendre as leg

from shapeflow.solve import stability


def critical_mode(size: int = stability.DEFAULT_SIZE) -> tuple[float, Legendre]:
    """(alpha_c, Pi1): the onset threshold and the critical U-mode of the slow-manifold operator
    there (eigenfunction of the leading eigenvalue), real and normalised to int_0^1 Pi1 du = 1."""
    alpha_c = stability.alpha_threshold(1, None, size)
    mode = stability.modes(0.0, alpha_c, size, k=1)
    Pi1 = mode.basis.legendre(mode.coeffs[:, 0])
    Pi1 = Pi1 / Pi1.integ(1, lbnd=0.0)(1.0)
    return alpha_c, Legendre(Pi1.coef.real, domain=[0.0, 1.0])


def second_order_tension(Pi1: Legendre, alpha_c: float) -> Legendre:
    """F2 (per A^2): F2'' = -(2 Pi1 Pi1'' + Pi1'^2 + alpha_c Pi1^2), F2(0) = F2(1) = 0."""
    dPi, d2Pi = Pi1.deriv(1), Pi1.deriv(2)
    F = (-(2 * Pi1 * d2Pi + dPi * dPi + alpha_c * Pi1 * Pi1)).integ(2, lbnd=0.0)  # F(0) = F'(0) = 0
    return F - F(1.0) * Legendre.identity(domain=[0.0, 1.0])


def _max_abs(f: Legendre) -> float:
    """max |f| on [0, 1], over the ends and the real critical points in between."""
    r = f.deriv().roots()
    r = r[(np.abs(r.imag) < 1e-9) & (r.real >= 0.0) & (r.real <= 1.0)].real
    return float(np.max(np.abs(f(np.concatenate([[0.0, 1.0], r])))))


@dataclass(frozen=True)
class AmplitudeEquation:
    """cubic A^3 - linear Delta A = 0 for the U-mode amplitude A (Pi ~ A Pi1, Pi1 of unit mean).

    speed_constant C: v = C sqrt(alpha - alpha_c) near onset (speed in L / T).
    """

    alpha_c: float
    cubic: float
    linear: float
    speed_constant: float

    def amplitude(self, alpha: np.ndarray) -> np.ndarray:
        """Steady amplitude A = sqrt(linear (alpha - alpha_c) / cubic), 0 below onset."""
        return np.sqrt(self.linear * np.maximum(np.asarray(alpha, dtype=float) - self.alpha_c, 0.0) / self.cubic)

    def speed(self, alpha: np.ndarray) -> np.ndarray:
        """Predicted U-shape speed v(alpha) = C sqrt(alpha - alpha_c) [L / T], 0 below onset."""
        return self.speed_constant * np.sqrt(np.maximum(np.asarray(alpha, dtype=float) - self.alpha_c, 0.0))


def amplitude_equation(size: int = stability.DEFAULT_SIZE) -> AmplitudeEquation:
    """The amplitude equation's coefficients by quadrature of the SM's solvability integral."""
    alpha_c, Pi1 = critical_mode(size)
    F2 = second_order_tension(Pi1, alpha_c)
    dPi = Pi1.deriv()
    u, weights = leg.leggauss(2 * (Pi1.degree() + F2.degree()))
    u, weights = 0.5 * (u + 1.0), 0.5 * weights
    w = dPi(u) / _max_abs(dPi)
    cubic = weights @ (((F2(u) + Pi1(u) ** 2) * dPi(u) + 2.0 * Pi1(u) * F2.deriv()(u)) * w)
    linear = weights @ (dPi(u) * w)
    mean = weights @ Pi1(u)
    return AmplitudeEquation(alpha_c, float(cubic), float(linear), float(alpha_c * mean * np.sqrt(linear / cubic)))
