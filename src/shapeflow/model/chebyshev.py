"""Chebyshev-Lobatto nodes on [0, 1] with their differentiation matrix, barycentric interpolation
and Clenshaw-Curtis weights: the spectral collocation of the filament BVP
(:mod:`shapeflow.solve.steady`) and of the spectral rod model (:mod:`shapeflow.model.spectral`).

The Clenshaw-Curtis rule on the n + 1 nodes integrates polynomials of degree <= n exactly; D
differentiates the degree-n interpolant exactly, so that for any node values v,
sum_j w_j (D v)_j = v_n - v_0 (the discrete form of int v' du = v(1) - v(0)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Chebyshev:
    """n + 1 Chebyshev-Lobatto nodes u_j = (1 - cos(pi j / n)) / 2 on [0, 1] with the
    differentiation matrix D (n+1, n+1), the interpolation P (n, n+1) onto the first-kind points
    (1 - cos(pi (k + 1/2) / n)) / 2, and Clenshaw-Curtis weights w (n+1,)."""

    n: int
    u: np.ndarray = field(init=False, repr=False)
    lam: np.ndarray = field(init=False, repr=False)  # barycentric weights
    D: np.ndarray = field(init=False, repr=False)
    P: np.ndarray = field(init=False, repr=False)
    w: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = self.n
        theta = np.pi * np.arange(n + 1) / n
        u = 0.5 * (1.0 - np.cos(theta))
        lam = (-1.0) ** np.arange(n + 1)
        lam[[0, -1]] *= 0.5
        diff = u[:, None] - u[None, :]
        np.fill_diagonal(diff, 1.0)
        D = (lam[None, :] / lam[:, None]) / diff
        np.fill_diagonal(D, 0.0)
        np.fill_diagonal(D, -D.sum(axis=1))
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "lam", lam)
        object.__setattr__(self, "P", self.interpolation(0.5 * (1.0 - np.cos(np.pi * (np.arange(n) + 0.5) / n))))
        object.__setattr__(self, "w", clenshaw_curtis(n))

    def interpolation(self, points: np.ndarray) -> np.ndarray:
        """Barycentric interpolation matrix (m, n+1) from the nodes to ``points`` (m,)."""
        diff = np.asarray(points, dtype=float)[:, None] - self.u[None, :]
        exact = diff == 0.0
        diff[exact] = 1.0
        W = self.lam[None, :] / diff
        W /= W.sum(axis=1, keepdims=True)
        rows = np.flatnonzero(exact.any(axis=1))
        W[rows] = exact[rows].astype(float)
        return W


def clenshaw_curtis(n: int) -> np.ndarray:
    """Clenshaw-Curtis weights (n+1,) on [0, 1] for the nodes of :class:`Chebyshev`."""
    theta = np.pi * np.arange(n + 1) / n
    w = np.zeros(n + 1)
    v = np.ones(n - 1)
    inner = theta[1:-1]
    for k in range(1, n // 2 + (n % 2)):
        v -= 2.0 * np.cos(2 * k * inner) / (4 * k * k - 1)
    if n % 2 == 0:
        w[0] = w[-1] = 1.0 / (n * n - 1)
        v -= np.cos(n * inner) / (n * n - 1)
    else:
        w[0] = w[-1] = 1.0 / (n * n)
    w[1:-1] = 2.0 * v / n
    return 0.5 * w
