"""Trajectories as xarray Datasets, saved and loaded as NetCDF (h5netcdf engine).

Layout of a run file:

- coords ``t`` (n_t,) [T], ``u`` (N+1,) [L], ``component`` = 1, 2, 3 (frame index)
- ``h``, ``Pi``, ``v``, ``Omega`` (t, u, component): frame components of the strain,
  curvature-twist, velocity and angular velocity on the nodes; ``kappa`` (t, u) the
  scalar curvature sqrt(Pi2^2 + Pi3^2) [1/L]
- ``state`` (unknown,): the exact solver state at the last frame (for resuming)
- ``t_step`` (step,) [T], ``v_base``, ``Omega_base`` (step, component): the velocities at
  u = 0 after every accepted step (the solver's record, for the reconstruction)
- attrs: ``param_*`` (every :class:`~shapeflow.model.params.Params` field), ``grid_*``,
  ``solver_*`` (settings), ``stat_*`` (solver statistics), ``status``
  (complete / failed / interrupted), ``complete`` (1/0), ``message``, provenance
  (``shapeflow_version``, ``git_commit``, ``host``, ``command_line``, ``created_utc``),
  ``schema_version``, ``sha256`` (checksum of the numbers, checked on load), and
  ``config_json`` (all of it as one JSON object, with the output schedule and the
  stepper state needed to resume).
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

from shapeflow._version import __version__
from shapeflow.model.coefficients import Profiles
from shapeflow.model.dynamics import node_velocities
from shapeflow.model.grid import Grid
from shapeflow.model.initial import unpack
from shapeflow.model.params import COEF_ROWS, ParameterError, Params
from shapeflow.numerics.stepping import SolverSettings, StepRecord, Trajectory

SCHEMA_VERSION = 1
ENGINE = "h5netcdf"


class FileFormatError(ValueError):
    """A file that is not a readable shapeflow run."""


def _provenance() -> dict[str, str]:
    """Package version, git commit of the source tree (if any), host, command line, time."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=5
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {
        "shapeflow_version": __version__,
        "git_commit": commit or "unknown",
        "host": socket.gethostname(),
        "command_line": " ".join(sys.argv),
        "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def to_dataset(
    traj: Trajectory, params: Params, grid: Grid, settings: SolverSettings, profiles: Profiles | None = None
) -> xr.Dataset:
    """Node fields, velocities and metadata of a (possibly partial) trajectory as a Dataset.

    With ``profiles`` the coefficients vary (see :mod:`shapeflow.model.coefficients`): each profiled
    field is stored as a variable ``profile_<name>`` (t, u) and its description in config_json.
    """
    profiles = Profiles() if profiles is None else profiles
    table = profiles.table(params, grid, float(traj.t_out[-1]))
    h, Pi = unpack(traj.Y, grid)
    v = np.empty_like(h)
    Om = np.empty_like(h)
    coefs = np.empty((traj.t.size,) + table.base.shape)
    for k, y in enumerate(traj.Y):
        coefs[k] = table.at(float(traj.t[k]))
        v[k], Om[k] = node_velocities(y, coefs[k], grid)
    dims = ("t", "u", "component")
    ds = xr.Dataset(
        {
            "h": (dims, h, {"long_name": "strain h (frame components)", "units": "1"}),
            "Pi": (dims, Pi, {"long_name": "curvature-twist Pi (frame components)", "units": "1/L"}),
            "v": (dims, v, {"long_name": "velocity v (frame components)", "units": "L/T"}),
            "Omega": (dims, Om, {"long_name": "angular velocity Omega (frame components)", "units": "1/T"}),
            "kappa": (("t", "u"), np.hypot(Pi[..., 1], Pi[..., 2]), {"long_name": "scalar curvature", "units": "1/L"}),
            "state": (
                ("unknown",),
                traj.Y[-1],
                {"long_name": "exact solver state (w = h - e1, Pi on interior nodes) at the last frame"},
            ),
        },
        coords={"t": ("t", traj.t, {"units": "T"}), "u": ("u", grid.u, {"units": "L"}), "component": [1, 2, 3]},
    )
    for name in profiles.specs:
        ds[f"profile_{name}"] = (("t", "u"), coefs[:, COEF_ROWS.index(name)], {"long_name": f"{name}(u, t)"})
    if traj.record is not None:
        V = traj.record.V
        ds = ds.assign_coords(t_step=("step", traj.record.t, {"units": "T", "long_name": "time of every accepted step"}))
        ds["v_base"] = (("step", "component"), V[:, :3], {"long_name": "v at u = 0 after every step", "units": "L/T"})
        ds["Omega_base"] = (("step", "component"), V[:, 3:], {"long_name": "Omega at u = 0 after every step", "units": "1/T"})
    config = {
        "params": params.as_dict(),
        "grid": grid.as_dict(),
        "solver": settings.as_dict(),
        "schedule": {"t_end": float(traj.t_out[-1]), "n_out": int(traj.t_out.size - 1)},
        "profiles": profiles.describe(),
        "stats": traj.stats,
        "status": traj.status,
        "complete": traj.complete,
        "message": traj.message,
        "stepper": traj.stepper.as_dict(),
        "provenance": _provenance(),
    }
    attrs: dict[str, object] = {f"param_{k}": v for k, v in params.as_dict().items()}
    attrs.update({f"grid_{k}": v for k, v in grid.as_dict().items()})
    attrs.update({f"solver_{k}": v for k, v in settings.as_dict().items()})
    attrs.update({f"stat_{k}": v for k, v in traj.stats.items()})
    attrs.update(config["provenance"])
    attrs.update(
        complete=int(traj.complete),
        status=traj.status,
        message=traj.message,
        schema_version=SCHEMA_VERSION,
        config_json=json.dumps(config),
    )
    ds.attrs = attrs
    return ds


def config_of(ds: xr.Dataset) -> dict:
    """Everything stored about a run (params, grid, solver, schedule, stats, status, stepper, provenance)."""
    return json.loads(ds.attrs["config_json"])


def params_of(ds: xr.Dataset) -> Params:
    """The :class:`Params` stored in a run Dataset."""
    return Params(**config_of(ds)["params"])


def grid_of(ds: xr.Dataset) -> Grid:
    """The :class:`Grid` stored in a run Dataset."""
    return Grid(**config_of(ds)["grid"])


def coefficients_of(ds: xr.Dataset, k: int) -> np.ndarray:
    """Per-node coefficients (10, N+1) at frame k: the stored parameters with the stored
    profiles (``profile_<name>`` variables) applied."""
    coef = params_of(ds).coefficients(ds.sizes["u"])
    for name in config_of(ds).get("profiles", {}):
        coef[COEF_ROWS.index(name)] = ds[f"profile_{name}"].values[k]
    return coef


def record_of(ds: xr.Dataset) -> StepRecord:
    """The solver's step record stored in a run Dataset (empty if the file has none)."""
    if "t_step" not in ds.coords:
        return StepRecord()
    V = np.concatenate([ds["v_base"].values, ds["Omega_base"].values], axis=1)
    return StepRecord(t=ds["t_step"].values, V=V)


def profiles_of(ds: xr.Dataset) -> Profiles:
    """The stored profiles, rebuilt from their expressions or arrays (callables cannot be)."""
    specs = {}
    for name, record in config_of(ds).get("profiles", {}).items():
        if "callable" in record:
            raise ParameterError(f"profile {name} was a Python callable ({record['callable']}); it cannot be rebuilt from the file")
        specs[name] = record.get("expression", np.array(record.get("values", []), float))
    return Profiles(specs)


def settings_of(ds: xr.Dataset) -> SolverSettings:
    """The :class:`SolverSettings` stored in a run Dataset."""
    values = config_of(ds)["solver"]
    return SolverSettings(**values)


def checksum(ds: xr.Dataset) -> str:
    """SHA-256 over the run's numerical content (coordinates and data variables, in a fixed order)."""
    digest = hashlib.sha256()
    for name in sorted(ds.coords) + sorted(ds.data_vars):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(ds[name].values).tobytes())
    return digest.hexdigest()


def save(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` to NetCDF atomically (temporary file in the same folder, fsync, rename), with a
    SHA-256 of its numbers in the ``sha256`` attribute so that damage is detected on load."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ds = ds.assign_attrs(sha256=checksum(ds))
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
    if "sha256" not in ds.attrs:
        raise FileFormatError(f"{path}: no checksum; not a run file written by shapeflow.io.runfile.save")
    if ds.attrs["sha256"] != checksum(ds):
        raise FileFormatError(f"{path}: the data do not match the file's checksum (damaged or edited file)")
    try:
        config_of(ds)
    except (KeyError, ValueError) as exc:
        raise FileFormatError(f"{path}: damaged run metadata ({exc})") from None
    return ds
