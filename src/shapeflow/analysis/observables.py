"""Observables of a saved run shared by the analysis modules: the analysis window and the exact
rate of change of the curvature."""

from __future__ import annotations

import numpy as np
import xarray as xr

from shapeflow.io.runfile import coefficients_of, grid_of, params_of
from shapeflow.model import spectral
from shapeflow.model.dynamics import rhs, rhs_numpy
from shapeflow.model.ends import Layout
from shapeflow.model.initial import pack

#: Fraction of the run (at its end) over which windowed observables are averaged.
WINDOW = 0.1
#: Most frames whose rates :func:`kappa_rate` evaluates with the numpy right-hand side (0.25 ms
#: each at N = 100); beyond, the compiled one, whose first call loads it from numba's cache (0.5 s).
NUMPY_FRAMES = 2000


def kappa_rate(ds: xr.Dataset, t_index: slice | int = slice(None)) -> np.ndarray:
    """d kappa/dt (t, u) [1/(L T)] at the saved times, exact from the right-hand side:
    (Pi2 dPi2/dt + Pi3 dPi3/dt) / kappa, or |dPi_perp/dt| where kappa = 0."""
    grid, params = grid_of(ds), params_of(ds)
    layout = Layout.of(grid, params)
    nodes = layout.nodes
    frames = np.arange(ds.sizes["t"])[t_index]
    frames = np.atleast_1d(frames)
    h = ds["h"].values[frames]
    Pi = ds["Pi"].values[frames]
    out = np.zeros(Pi.shape[:2])
    # fields (a free base's pose in the state, or a clamped rod's lab-frame loads): compiled only
    evaluate = rhs_numpy if frames.size <= NUMPY_FRAMES and not params.has_fields else rhs
    for k, frame in enumerate(frames):
        coef = coefficients_of(ds, int(frame))
        y = pack(h[k], Pi[k], grid, params)
        if layout.base:  # the stored base frame (flows, gravity)
            y[0:3], y[3:6] = ds["base_r"].values[frame], ds["base_theta"].values[frame]
        f = spectral.evaluate(y, coef, grid) if grid.spectral else evaluate(y, coef, grid.dm, grid.dn, layout.ends)
        rate = layout.shape_part(f).reshape(-1, 6)[:, 4:6]
        p = Pi[k, nodes, 1:3]
        kap = np.hypot(p[:, 0], p[:, 1])
        proj = np.einsum("ij,ij->i", p, rate) / np.where(kap > 0, kap, 1.0)
        out[k, nodes] = np.where(kap > 0, proj, np.hypot(rate[:, 0], rate[:, 1]))
    return out


def window(ds: xr.Dataset, fraction: float = WINDOW) -> slice:
    """Index slice of the saved times in the last ``fraction`` of the run (at least one)."""
    t = ds["t"].values
    start = int(np.searchsorted(t, t[-1] - fraction * (t[-1] - t[0]), side="left"))
    return slice(min(start, t.size - 1), None)
