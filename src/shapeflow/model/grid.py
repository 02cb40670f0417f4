"""The Lagrangian grid u_0 = 0 < u_1 < ... < u_N = L and its finite-volume widths.

The state lives on the N+1 nodes; h = e1 and Pi = 0 are imposed at the two end
nodes (stress-free ends), so the unknowns are the N-1 interior nodes, six fields
each, ordered node by node (w1, w2, w3, Pi1, Pi2, Pi3 with w = h - e1). The
velocities (v, Omega) live on the N cell midpoints. This staggering makes the
Jacobian block-tridiagonal with 6x6 blocks.

``spacing="clustered"`` refines towards both ends, where the shear/stretch
boundary layer of width ~sqrt(gR/gT) sits (1e-2 L at the paper's parameters).

``discretisation="spectral"`` puts the nodes at the Chebyshev-Lobatto points
u_j = L (1 - cos(pi j / N)) / 2 with Clenshaw-Curtis weights, for the spectral collocation of
:mod:`shapeflow.model.spectral` (velocities on the nodes, one dense Jacobian block).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shapeflow.model.chebyshev import clenshaw_curtis
from shapeflow.model.params import ParameterError

MIN_INTERVALS = 8
MAX_INTERVALS = 100_000
#: Most intervals of the spectral discretisation (its Jacobian is dense: 6 (N-1) squared).
MAX_SPECTRAL_INTERVALS = 256
SPACINGS = ("uniform", "clustered")
#: The discretisations in u: the second-order finite volumes, or Chebyshev collocation.
DISCRETISATIONS = ("finite-volume", "spectral")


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
    trapezoidal quadrature weights [L] (:func:`trapezoid_weights`; ``dn`` at the interior nodes).
    ``discretisation="spectral"``: Chebyshev-Lobatto nodes (``spacing`` "uniform" only), ``weights``
    and ``dn`` the Clenshaw-Curtis weights."""

    n: int = 100
    L: float = 1.0
    spacing: str = "uniform"
    stretch: float = 0.6
    discretisation: str = "finite-volume"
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
        if self.discretisation not in DISCRETISATIONS:
            raise ParameterError(f"grid discretisation={self.discretisation!r}; allowed: {', '.join(DISCRETISATIONS)}")
        if self.spectral:
            self._spectral_nodes()
            return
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

    def _spectral_nodes(self) -> None:
        if self.spacing != "uniform":
            raise ParameterError(f"grid spacing={self.spacing!r} with discretisation='spectral': the Chebyshev nodes are fixed; allowed: uniform")
        if self.n > MAX_SPECTRAL_INTERVALS:
            raise ParameterError(f"grid intervals n={self.n} with discretisation='spectral' must be in [{MIN_INTERVALS}, {MAX_SPECTRAL_INTERVALS}]")
        u = self.L * 0.5 * (1.0 - np.cos(np.pi * np.arange(self.n + 1) / self.n))
        u[0], u[-1] = 0.0, self.L
        weights = self.L * clenshaw_curtis(int(self.n))
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "dm", np.diff(u))
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "dn", weights[1:-1].copy())

    @property
    def spectral(self) -> bool:
        """True for the Chebyshev collocation (:mod:`shapeflow.model.spectral`)."""
        return self.discretisation == "spectral"

    @property
    def n_interior(self) -> int:
        return self.n - 1

    @property
    def n_unknowns(self) -> int:
        return 6 * (self.n - 1)

    def integrate(self, f: np.ndarray, axis: int = -1) -> np.ndarray:
        """Integral over u of node values ``f`` along ``axis`` with ``weights`` (trapezoidal, or Clenshaw-Curtis)."""
        return np.moveaxis(np.asarray(f), axis, -1) @ self.weights

    def as_dict(self) -> dict[str, object]:
        """The constructor's arguments (``discretisation`` only when not the default, so that
        finite-volume run files stay as they were)."""
        out: dict[str, object] = {"n": self.n, "L": self.L, "spacing": self.spacing, "stretch": self.stretch}
        if self.spectral:
            out["discretisation"] = self.discretisation
        return out
