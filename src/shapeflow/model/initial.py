"""Initial conditions: the paper's, user arrays or callables, and seeded random perturbations.

All return the interior state vector y (6 (N-1),) of :mod:`shapeflow.model.dynamics`
(w = h - e1 and Pi, node by node).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from shapeflow.model.grid import Grid
from shapeflow.model.params import ParameterError

#: The paper's perturbation amplitude (SM "Numerical methods").
EPS0 = 1e-3

FieldSpec = np.ndarray | Callable[[np.ndarray], np.ndarray]


def pack(h: np.ndarray, Pi: np.ndarray, grid: Grid) -> np.ndarray:
    """Node fields h, Pi (N+1, 3) -> interior state y; the end values are not used
    (the ends are fixed at h = e1, Pi = 0)."""
    h = np.asarray(h, dtype=float)
    Pi = np.asarray(Pi, dtype=float)
    for name, a in (("h", h), ("Pi", Pi)):
        if a.shape != (grid.n + 1, 3):
            raise ParameterError(f"initial {name} has shape {a.shape}; expected (n+1, 3) = {(grid.n + 1, 3)}")
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"initial {name} has non-finite values; finite values are required")
    x = np.empty((grid.n - 1, 6))
    x[:, 0:3] = h[1:-1] - np.array([1.0, 0.0, 0.0])
    x[:, 3:6] = Pi[1:-1]
    return x.reshape(-1)


def unpack(Y: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """States Y (..., 6 (N-1)) -> node fields h, Pi (..., N+1, 3), ends included."""
    Y = np.asarray(Y)
    lead = Y.shape[:-1]
    x = Y.reshape(lead + (grid.n - 1, 6))
    h = np.zeros(lead + (grid.n + 1, 3))
    Pi = np.zeros(lead + (grid.n + 1, 3))
    h[..., 0] = 1.0
    h[..., 1:-1, :] += x[..., 0:3]
    Pi[..., 1:-1, :] = x[..., 3:6]
    return h, Pi


def paper(grid: Grid, eps0: float = EPS0) -> np.ndarray:
    """h = e1 + eps0 sin(2 pi u/L) (0,1,1), Pi = eps0 sin(2 pi u/L) (0,1,1)."""
    s = eps0 * np.sin(2.0 * np.pi * grid.u / grid.L)
    pert = np.outer(s, [0.0, 1.0, 1.0])
    return pack(np.array([1.0, 0.0, 0.0]) + pert, pert, grid)


def from_fields(h: FieldSpec, Pi: FieldSpec, grid: Grid) -> np.ndarray:
    """Arrays (N+1, 3) or callables u -> (N+1, 3) for h and Pi."""
    h_arr = h(grid.u) if callable(h) else h
    Pi_arr = Pi(grid.u) if callable(Pi) else Pi
    return pack(h_arr, Pi_arr, grid)


def random(grid: Grid, seed: int = 0, amplitude: float = EPS0, modes: int = 4) -> np.ndarray:
    """Seeded smooth random perturbation of the straight rod: a sum of ``modes``
    sine modes with normal coefficients, the same for h and Pi's shape, scaled to
    max |Pi| = amplitude."""
    if amplitude < 0 or not np.isfinite(amplitude):
        raise ParameterError(f"amplitude={amplitude} must be finite and >= 0")
    rng = np.random.default_rng(seed)
    s = grid.u / grid.L
    basis = np.sin(np.pi * np.outer(s, np.arange(1, modes + 1)))  # (N+1, modes)
    Pi = basis @ rng.normal(size=(modes, 3))
    hp = basis @ rng.normal(size=(modes, 3))
    scale = amplitude / max(np.abs(Pi).max(), 1e-300)
    return pack(np.array([1.0, 0.0, 0.0]) + scale * hp, scale * Pi, grid)
