"""Observables of thermal runs (docs/theory.md, "Thermal fluctuations"): equipartition per
field, tangent correlation and persistence length from the reconstructed frames."""

from __future__ import annotations

import numpy as np

from shapeflow.model.grid import Grid
from shapeflow.model.noise import FIELDS
from shapeflow.numerics.se3 import so3_exp

#: Degrees of freedom per interior node of each elastic field.
DOF = {"bending": 2, "twist": 1, "stretch": 1, "shear": 2}


def equipartition(mean_energy: dict[str, tuple[float, float]], grid: Grid, temperature: float) -> dict[str, tuple[float, float]]:
    """Mean energy per field over its equipartition value (dof (N-1) kB T / 2), with the error
    scaled alike: {field: (ratio, error)} from ``BrownianRun.mean_energy()``."""
    out = {}
    for field in FIELDS:
        mean, err = mean_energy[field]
        unit = DOF[field] * grid.n_interior * temperature / 2
        out[field] = (mean / unit, err / unit)
    return out


def tangent_correlation(states: np.ndarray, grid: Grid, max_lag: int) -> np.ndarray:
    """<e1(u_i) . e1(u_i + lag du)> (max_lag + 1,) over the states (n, 6 (N-1)) and all start
    nodes of a uniform grid, frames by the Lie-Euler product e_(j+1) = e_j exp(hat(Pi_j) du)."""
    n = grid.n
    corr = np.zeros(max_lag + 1)
    for y in states:
        Pi = np.zeros((n + 1, 3))
        Pi[1:-1] = y.reshape(n - 1, 6)[:, 3:]
        R = np.empty((n + 1, 3, 3))
        R[0] = np.eye(3)
        steps = so3_exp(Pi[:-1] * grid.dm[:, None])
        for j in range(n):
            R[j + 1] = R[j] @ steps[j]
        t = R[:, :, 0]  # e1 in the lab
        for lag in range(max_lag + 1):
            corr[lag] += np.mean(np.sum(t[: n + 1 - lag] * t[lag:], axis=1))
    return corr / len(states)


def persistence_length(corr: np.ndarray, du: float) -> float:
    """l_p [L] of the least-squares fit of log corr[lag] = -lag du / l_p (lags >= 1)."""
    s = np.arange(1, corr.size) * du
    return float(-np.sum(s * s) / np.sum(s * np.log(corr[1:])))
