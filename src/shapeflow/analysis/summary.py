"""Observables of a run and the one-object summary behind ``shapeflow summary``."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from shapeflow.analysis.observables import kappa_rate, window
from shapeflow.io.runfile import grid_of
from shapeflow.model.grid import mean_speed


def _mean_and_spread(a: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
    """The rod's mean of |a| (:func:`shapeflow.model.grid.mean_speed`) and the relative spread of |a|, a (N+1, 3)."""
    x = np.linalg.norm(a, axis=-1)
    mean = mean_speed(a, weights)
    return mean, float((x.max() - x.min()) / mean) if mean > 0 else 0.0


def summary(ds: xr.Dataset) -> dict[str, object]:
    """Scalar observables at the final time (``speed_*`` = |v| over the rod, its mean with the
    quadrature weights, ``angular_speed_*`` = |Omega|, ``kappa_bar`` = integral of kappa du, ``kappa_max``), ``dkappa_dt_mean`` over the
    rod and the last 10% of the run, the solver's cost and status, the rigid motion in the
    lab from the reconstruction (``com_speed``, ``rotation_rate``, over the last 10%), and the
    attractor (``classification``, ``period``, ``lyapunov``: see :mod:`shapeflow.analysis.attractors`)."""
    grid = grid_of(ds)
    last = ds.isel(t=-1)
    kappa = last["kappa"].values
    speed_mean, speed_spread = _mean_and_spread(last["v"].values, grid.weights)
    ang_mean, ang_spread = _mean_and_spread(last["Omega"].values, grid.weights)
    config = json.loads(ds.attrs["config_json"])
    stats = config["stats"]
    out: dict[str, object] = {
        "t_end": float(ds["t"].values[-1]),
        "complete": bool(config["complete"]),
        "status": config["status"],
        "message": config["message"],
        "speed_mean": speed_mean,
        "speed_spread": speed_spread,
        "angular_speed_mean": ang_mean,
        "angular_speed_spread": ang_spread,
        "kappa_bar": float(grid.integrate(kappa)),
        "kappa_max": float(kappa.max()),
        "dkappa_dt_mean": float(np.mean(np.abs(kappa_rate(ds, window(ds))))),
        "solver_wall_s": float(stats["solver_wall_s"]),
        "n_steps": int(stats["n_steps"]),
        "n_rhs_evals": int(stats["n_rhs_evals"]),
        "n_jac_evals": int(stats["n_jac_evals"]),
        "params": config["params"],
        "grid": config["grid"],
    }
    out.update(_rigid_motion(ds))
    from shapeflow.analysis.attractors import (
        attractor_summary,  # attractors builds on this module
    )

    out.update(attractor_summary(ds))
    return out


#: Largest body rotation between saved frames [rad] for which the reconstruction is trusted.
MAX_TURN_PER_FRAME = np.pi / 4


def _rigid_motion(ds: xr.Dataset) -> dict[str, object]:
    """Lab-frame observables from a reconstruction of the last 10% of the run (started there,
    so that the initial fast transient never enters); None (with a note) when the window has
    fewer than 3 frames or the rod turns more than MAX_TURN_PER_FRAME between saved frames."""
    from shapeflow.analysis.reconstruct import (
        reconstruction_summary,  # reconstruct builds on this module
    )

    none = {"com_speed": None, "rotation_rate": None}
    last = ds.isel(t=window(ds))
    if last.sizes["t"] < 3:
        return none | {"rigid_motion_note": "fewer than 3 frames in the last 10% of the run; save more outputs"}
    turn = float(np.max(np.linalg.norm(last["Omega"].values[:, 0], axis=-1)) * np.max(np.diff(last["t"].values)))
    if turn > MAX_TURN_PER_FRAME:
        return none | {"rigid_motion_note": f"frames too far apart: the rod turns up to {turn:.3g} rad between them; save more outputs"}
    return reconstruction_summary(last.drop_vars(["r", "frames"], errors="ignore"), window=slice(None))