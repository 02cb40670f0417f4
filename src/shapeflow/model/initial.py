"""Initial conditions: the paper's, user arrays or callables, and seeded random perturbations.

All return the state vector y (6 n_blocks,) of :mod:`shapeflow.model.dynamics` (w = h - e1 and
Pi, node by node over the unknown nodes of :class:`~shapeflow.model.ends.Layout`: the interior
nodes for the paper's free ends; ``params`` gives the ends, default the paper's).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from shapeflow.model.ends import DEAD, HINGED, Layout
from shapeflow.model.grid import Grid
from shapeflow.model.params import ParameterError, Params

#: The paper's perturbation amplitude (SM "Numerical methods").
EPS0 = 1e-3

FieldSpec = np.ndarray | Callable[[np.ndarray], np.ndarray]


def pack(h: np.ndarray, Pi: np.ndarray, grid: Grid, params: Params | None = None) -> np.ndarray:
    """Node fields h, Pi (N+1, 3) -> state y over the unknown nodes of the ends of ``params``
    (values at known end nodes are not used), after the base frame's block when lab-frame fields act
    (:meth:`~shapeflow.model.ends.Layout.with_base`: the first cell at the origin, identity frame)."""
    h = np.asarray(h, dtype=float)
    Pi = np.asarray(Pi, dtype=float)
    for name, a in (("h", h), ("Pi", Pi)):
        if a.shape != (grid.n + 1, 3):
            raise ParameterError(f"initial {name} has shape {a.shape}; expected (n+1, 3) = {(grid.n + 1, 3)}")
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"initial {name} has non-finite values; finite values are required")
    layout = Layout.of(grid, params)
    nodes = layout.nodes
    x = np.empty((nodes.size, 6))
    x[:, 0:3] = h[nodes] - np.array([1.0, 0.0, 0.0])
    x[:, 3:6] = Pi[nodes]
    return layout.with_base(x.reshape(-1))


def shape_state(h: np.ndarray, Pi: np.ndarray, grid: Grid, params: Params | None = None) -> np.ndarray:
    """The state of a shape given by node fields h, Pi (N+1, 3), the ends' own conditions imposed:
    Pi = 0 at a hinge, and at a dead-loaded tip (w, Pi) the load in this shape's tip frame
    (:meth:`~shapeflow.model.ends.Layout.dead_load_state`)."""
    y = pack(h, Pi, grid, params).reshape(-1, 6)
    layout = Layout.of(grid, params)
    for end, row in ((0, 0), (1, -1)):
        if layout.ends[end, 0] == HINGED:
            y[row, 3:6] = 0.0
    if layout.ends[1, 0] == DEAD:
        p = Params() if params is None else params
        kT, kR = np.array([p.kT_par, p.kT_perp, p.kT_perp]), np.array([p.kR_par, p.kR_perp, p.kR_perp])
        y[-1] = layout.dead_load_state(np.asarray(Pi, dtype=float), kT, kR)
    return y.reshape(-1)


def unpack(Y: np.ndarray, grid: Grid, params: Params | None = None) -> tuple[np.ndarray, np.ndarray]:
    """States Y (..., 6 n_blocks) -> node fields h, Pi (..., N+1, 3), ends included (known end
    values from the loads of ``params``, default the paper's free ends; a base frame's block is left out)."""
    layout = Layout.of(grid, params)
    Y = layout.shape_part(Y)
    lead = Y.shape[:-1]
    x = Y.reshape(lead + (layout.n_blocks - layout.base, 6))
    p = Params() if params is None else params
    known = layout.end_values(p.kT_par, p.kR_par)
    h = np.zeros(lead + (grid.n + 1, 3))
    Pi = np.zeros(lead + (grid.n + 1, 3))
    h[..., 0, :], Pi[..., 0, :] = known[0, :3], known[0, 3:]
    h[..., -1, :], Pi[..., -1, :] = known[1, :3], known[1, 3:]
    h[..., layout.first : layout.last + 1, :] = x[..., 0:3]
    Pi[..., layout.first : layout.last + 1, :] = x[..., 3:6]
    h[..., 0] += 1.0
    return h, Pi


def paper(grid: Grid, eps0: float = EPS0, params: Params | None = None) -> np.ndarray:
    """h = e1 + eps0 sin(2 pi u/L) (0,1,1), Pi = eps0 sin(2 pi u/L) (0,1,1)."""
    s = eps0 * np.sin(2.0 * np.pi * grid.u / grid.L)
    pert = np.outer(s, [0.0, 1.0, 1.0])
    return shape_state(np.array([1.0, 0.0, 0.0]) + pert, pert, grid, params)


def from_fields(h: FieldSpec, Pi: FieldSpec, grid: Grid, params: Params | None = None) -> np.ndarray:
    """Arrays (N+1, 3) or callables u -> (N+1, 3) for h and Pi."""
    h_arr = h(grid.u) if callable(h) else h
    Pi_arr = Pi(grid.u) if callable(Pi) else Pi
    return shape_state(h_arr, Pi_arr, grid, params)


def random(grid: Grid, seed: int = 0, amplitude: float = EPS0, modes: int = 4, params: Params | None = None) -> np.ndarray:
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
    return shape_state(np.array([1.0, 0.0, 0.0]) + scale * hp, scale * Pi, grid, params)
