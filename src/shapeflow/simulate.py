"""One call from parameters to a trajectory Dataset: ``simulate(params, t_end)``."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import xarray as xr

from . import initial
from .grid import Grid
from .integrate import SolverFailure, SolverSettings, Trajectory, integrate, output_times
from .io import to_dataset
from .model import ParameterError, Params


def initial_state(grid: Grid, ic: str | np.ndarray | None = None, seed: int = 0, eps0: float = initial.EPS0) -> np.ndarray:
    """Initial interior state: ``"paper"`` (default), ``"random"`` (seeded), or a state array."""
    if ic is None or (isinstance(ic, str) and ic == "paper"):
        return initial.paper(grid, eps0)
    if isinstance(ic, str) and ic == "random":
        return initial.random(grid, seed=seed, amplitude=eps0)
    if isinstance(ic, str):
        raise ParameterError(f"initial condition {ic!r}; allowed: 'paper', 'random', or an array")
    return np.asarray(ic, dtype=float)


def simulate(
    params: Params,
    t_end: float,
    n_out: int | None = None,
    grid: Grid | None = None,
    settings: SolverSettings | None = None,
    y0: str | np.ndarray | None = None,
    dt_out: float | None = None,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
) -> xr.Dataset:
    """Integrate the shape-space system from t = 0 to ``t_end`` and return the trajectory.

    params: physical parameters; grid: default ``Grid(100)``; settings: solver settings;
    y0: initial condition ("paper", "random" with ``seed``, or an interior state array
    from :mod:`shapeflow.initial`); outputs at ``n_out`` intervals or spacing ``dt_out``.
    Returns an xarray Dataset (see :func:`shapeflow.io.to_dataset`). On solver failure
    raises :class:`SolverFailure` whose ``.dataset`` holds the partial trajectory.
    """
    grid = Grid() if grid is None else grid
    settings = SolverSettings() if settings is None else settings
    t_out = output_times(t_end, n_out, dt_out)
    y = initial_state(grid, y0, seed)
    try:
        traj: Trajectory = integrate(params, grid, y, t_out, settings, progress)
    except SolverFailure as failure:
        failure.dataset = to_dataset(failure.trajectory, params, grid, settings)
        raise
    return to_dataset(traj, params, grid, settings)
