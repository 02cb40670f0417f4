"""The Lagrangian grid u_0 = 0 < u_1 < ... < u_N = L and its finite-volume widths.

The state lives on the N+1 nodes; h = e1 and Pi = 0 are imposed at the two end
nodes (stress-free ends), so the unknowns are the N-1 interior nodes, six fields
each, ordered node by node (w1, w2, w3, Pi1, Pi2, Pi3 with w = h - e1). The
velocities (v, Omega) live on the N cell midpoints. This staggering makes the
Jacobian block-tridiagonal with 6x6 blocks.

``spacing="clustered"`` refines towards both ends, where the shear/stretch
boundary layer of width ~sqrt(gR/gT) sits (1e-2 L at the paper's parameters).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shapeflow.model.params import ParameterError

MIN_INTERVALS = 8
MAX_INTERVALS = 100_000
SPACINGS = ("uniform", "clustered")


def trapezoid_weights(u: np.ndarray) -> np.ndarray:
    """Trapezoidal quadrature weights (m,) [L] of the nodes u (m,): int f du = weights @ f."""
    w = np.empty(u.size)
    w[0], w[-1] = 0.5 * (u[1] - u[0]), 0.5 * (u[-1] - u[-2])
    w[1:-1] = 0.5 * (u[2:] - u[:-2])
    return w


def rod_mean(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Mean over the rod, int values du / int du, of node values (..., m) with the nodes'
    quadrature weights (m,) (:func:`trapezoid_weights`, or a spectral rule's)."""
    return np.asarray(values) @ weights / np.sum(weights)


def mean_speed(v: np.ndarray, weights: np.ndarray) -> float:
    """The rod's speed [L/T]: the mean of |v| over the rod (:func:`rod_mean`), v (m, 3) on the nodes.
    Applied to Omega it is the rotation rate [1/T]."""
    return float(rod_mean(np.linalg.norm(v, axis=-1), weights))


@dataclass(frozen=True)
class Grid:
    """N intervals on [0, L]. Attributes: ``u`` (N+1,), ``dm`` (N,) cell widths,
    ``dn`` (N-1,) interior-node widths (u_{i+1} - u_{i-1}) / 2, ``weights`` (N+1,) the nodes'
    trapezoidal quadrature weights [L] (:func:`trapezoid_weights`; ``dn`` at the interior nodes)."""

    n: int = 100
    L: float = 1.0
    spacing: str = "uniform"
    stretch: float = 0.6
    u: np.ndarray = field(init=False, repr=False, compare=False)
    dm: np.ndarray = field(init=False, repr=False, compare=False)
    dn: np.ndarray = field(init=False, repr=False, compare=False)
    weights: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or not MIN_INTERVALS <= self.n <= MAX_INTERVALS:
            raise ParameterError(f"grid intervals n={self.n!r} must be an integer in [{MIN_INTERVALS}, {MAX_INTERVALS}]")
        if not isinstance(self.L, (int, float, np.floating)) or not np.isfinite(self.L) or self.L <= 0:
            raise ParameterError(f"length L={self.L} must be finite and > 0")
        if self.spacing not in SPACINGS:
            raise ParameterError(f"grid spacing={self.spacing!r}; allowed: {', '.join(SPACINGS)}")
        if not isinstance(self.stretch, (int, float, np.floating)) or not 0.0 <= self.stretch < 1.0:
            raise ParameterError(f"grid stretch={self.stretch} must be in [0, 1)")
        s = np.linspace(0.0, 1.0, int(self.n) + 1)
        if self.spacing == "clustered":
            # Blend of uniform and Chebyshev-like spacing: smooth, refined at both ends.
            s = (1.0 - self.stretch) * s + self.stretch * 0.5 * (1.0 - np.cos(np.pi * s))
        u = self.L * s
        u[0], u[-1] = 0.0, self.L
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "dm", np.diff(u))
        object.__setattr__(self, "weights", trapezoid_weights(u))
        object.__setattr__(self, "dn", self.weights[1:-1].copy())

    @property
    def n_interior(self) -> int:
        return self.n - 1

    @property
    def n_unknowns(self) -> int:
        return 6 * (self.n - 1)

    def integrate(self, f: np.ndarray, axis: int = -1) -> np.ndarray:
        """Trapezoidal integral over u of node values ``f`` along ``axis`` (with ``weights``)."""
        return np.moveaxis(np.asarray(f), axis, -1) @ self.weights

    def as_dict(self) -> dict[str, object]:
        return {"n": self.n, "L": self.L, "spacing": self.spacing, "stretch": self.stretch}
