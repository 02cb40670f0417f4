"""Local polynomial interpolation on non-uniform nodes."""

from __future__ import annotations

import numpy as np

from shapeflow.model.params import ParameterError


def cubic_interpolation_matrix(x: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Matrix W (m, n) with (W @ f)[i] the cubic through the 4 nodes of ``x`` (n >= 4,
    increasing) nearest ``points[i]`` (one-sided at the ends), evaluated there: 4th-order
    accurate on non-uniform grids, exact at the nodes."""
    if x.size < 4:
        raise ParameterError(f"cubic interpolation needs >= 4 nodes; got {x.size}")
    start = np.clip(np.searchsorted(x, points, side="right") - 2, 0, x.size - 4)
    stencil = x[start[:, None] + np.arange(4)]  # (m, 4)
    W = np.zeros((points.size, x.size))
    for j in range(4):
        others = [m for m in range(4) if m != j]
        basis = np.prod([(points - stencil[:, m]) / (stencil[:, j] - stencil[:, m]) for m in others], axis=0)
        W[np.arange(points.size), start + j] = basis
    return W
