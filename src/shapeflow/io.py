"""Trajectories as xarray Datasets, saved and loaded as NetCDF (h5netcdf engine).

Layout of a run file:

- coords ``t`` (n_t,) [T], ``u`` (N+1,) [L], ``component`` = 1, 2, 3 (frame index)
- ``h``, ``Pi``, ``v``, ``Omega`` (t, u, component): frame components of the strain,
  curvature-twist, velocity and angular velocity on the nodes; ``kappa`` (t, u) the
  scalar curvature sqrt(Pi2^2 + Pi3^2) [1/L]
- attrs: ``param_*`` (every :class:`~shapeflow.model.Params` field), ``grid_*``,
  ``solver_*`` (settings), ``stat_*`` (solver statistics), ``complete`` (1/0),
  ``message``, ``schema_version``, ``shapeflow_version``, and ``config_json``
  (everything above as one JSON object).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

from . import __version__
from .dynamics import node_velocities
from .grid import Grid
from .initial import unpack
from .integrate import SolverSettings, Trajectory
from .model import Params

SCHEMA_VERSION = 1
ENGINE = "h5netcdf"


class FileFormatError(ValueError):
    """A file that is not a readable shapeflow run."""


def to_dataset(traj: Trajectory, params: Params, grid: Grid, settings: SolverSettings) -> xr.Dataset:
    """Node fields, velocities and metadata of a trajectory as a Dataset."""
    coef = params.coefficients(grid.n + 1)
    h, Pi = unpack(traj.Y, grid)
    v = np.empty_like(h)
    Om = np.empty_like(h)
    for k, y in enumerate(traj.Y):
        v[k], Om[k] = node_velocities(y, coef, grid)
    dims = ("t", "u", "component")
    ds = xr.Dataset(
        {
            "h": (dims, h, {"long_name": "strain h (frame components)", "units": "1"}),
            "Pi": (dims, Pi, {"long_name": "curvature-twist Pi (frame components)", "units": "1/L"}),
            "v": (dims, v, {"long_name": "velocity v (frame components)", "units": "L/T"}),
            "Omega": (dims, Om, {"long_name": "angular velocity Omega (frame components)", "units": "1/T"}),
            "kappa": (("t", "u"), np.hypot(Pi[..., 1], Pi[..., 2]), {"long_name": "scalar curvature", "units": "1/L"}),
        },
        coords={"t": ("t", traj.t, {"units": "T"}), "u": ("u", grid.u, {"units": "L"}), "component": [1, 2, 3]},
    )
    config = {
        "params": params.as_dict(),
        "grid": grid.as_dict(),
        "solver": settings.as_dict(),
        "stats": traj.stats,
        "complete": bool(traj.complete),
        "message": traj.message,
    }
    attrs: dict[str, object] = {f"param_{k}": v for k, v in params.as_dict().items()}
    attrs.update({f"grid_{k}": v for k, v in grid.as_dict().items()})
    attrs.update({f"solver_{k}": v for k, v in settings.as_dict().items()})
    attrs.update({f"stat_{k}": v for k, v in traj.stats.items()})
    attrs.update(
        complete=int(traj.complete),
        message=traj.message,
        schema_version=SCHEMA_VERSION,
        shapeflow_version=__version__,
        config_json=json.dumps(config),
    )
    ds.attrs = attrs
    return ds


def params_of(ds: xr.Dataset) -> Params:
    """The :class:`Params` stored in a run Dataset."""
    return Params(**json.loads(ds.attrs["config_json"])["params"])


def grid_of(ds: xr.Dataset) -> Grid:
    """The :class:`Grid` stored in a run Dataset."""
    return Grid(**json.loads(ds.attrs["config_json"])["grid"])


def save(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` to NetCDF atomically (temporary file in the same folder, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        ds.to_netcdf(tmp, engine=ENGINE)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load(path: str | os.PathLike) -> xr.Dataset:
    """Read a run file fully into memory, checking that it is a shapeflow run."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file")
    try:
        with xr.open_dataset(path, engine=ENGINE) as ds:
            ds = ds.load()
    except Exception as exc:  # h5py/h5netcdf raise many types for damaged files
        raise FileFormatError(f"{path}: not a readable NetCDF file ({type(exc).__name__}: {exc})") from None
    missing = [name for name in ("h", "Pi", "v", "Omega", "kappa") if name not in ds]
    if "schema_version" not in ds.attrs or missing:
        raise FileFormatError(f"{path}: not a shapeflow run file (missing {missing or 'schema_version'})")
    if int(ds.attrs["schema_version"]) > SCHEMA_VERSION:
        raise FileFormatError(
            f"{path}: schema version {ds.attrs['schema_version']} is newer than this shapeflow's ({SCHEMA_VERSION})"
        )
    return ds
