"""Trajectories as xarray Datasets, saved and loaded as NetCDF (h5netcdf engine).

Layout of a run file:

- coords ``t`` (n_t,) [T], ``u`` (N+1,) [L], ``component`` = 1, 2, 3 (frame index)
- ``h``, ``Pi``, ``v``, ``Omega`` (t, u, component): frame components of the strain,
  curvature-twist, velocity and angular velocity on the nodes; ``kappa`` (t, u) the
  scalar curvature sqrt(Pi2^2 + Pi3^2) [1/L]
- ``state`` (``unknown``,): the exact solver state at the last frame (for resuming). The
  dimension ``unknown`` has 6 (N-1) entries: the interior nodes j = 1..N-1, six per node in
  the order w1, w2, w3, Pi1, Pi2, Pi3 (w = h - e1; the end nodes are fixed by the boundary
  conditions and not unknowns)
- ``base_r``, ``base_theta`` (t, xyz): with a flow or gravity and a free end at u = 0, the base
  frame of every frame: the lab position of the first cell's midpoint and the rotation vector
  of its frame (R = exp(hat theta)); the first block of the state
- ``t_step`` (``step``,) [T], ``v_base``, ``Omega_base`` (step, component): the velocities at
  u = 0 after every accepted step (the solver's record, for the reconstruction). The dimension
  ``step`` counts the solver's accepted time steps (thousands per output frame in stiff runs),
  independent of the output times ``t``
- attrs: ``param_*`` (every :class:`~shapeflow.model.params.Params` field), ``grid_*``,
  ``solver_*`` (settings; an SBT run's ``solver_method`` is the method that ran, BDF, its
  ``config_json`` keeping the settings), ``stat_*`` (solver statistics), ``status``
  (complete / failed / interrupted), ``complete`` (1/0), ``message``, provenance
  (``shapeflow_version``, ``git_commit``, ``host``, ``command_line``, ``created_utc``),
  ``schema_version``, ``sha256`` (checksum of the numbers and of every other attribute, checked
  on load: an edited parameter or config_json is refused), and
  ``config_json`` (all of it as one JSON object, with the output schedule and the
  stepper state needed to resume).
"""

from __future__ import annotations

import datetime
import glob
import hashlib
import json
import os
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import xarray as xr

from shapeflow._version import __version__
from shapeflow.model import sbt, spectral
from shapeflow.model.coefficients import Profiles, set_row
from shapeflow.model.dynamics import node_velocities
from shapeflow.model.ends import Layout, end_table
from shapeflow.model.grid import Grid
from shapeflow.model.initial import unpack
from shapeflow.model.params import COEF_ROWS, ParameterError, Params
from shapeflow.model.rod import StepRecord
from shapeflow.numerics.stepping import (
    COMPLETE,
    INTERRUPTED,
    METHOD_0_1_0,
    SolverSettings,
    StepperState,
    Trajectory,
    output_times,
)

#: 2: the checksum covers the attributes too (1, 0.1.0's: the numbers only; read, checked as written).
SCHEMA_VERSION = 2
ENGINE = "h5netcdf"
#: Doubles per frame and per node of a run in memory at its peak (:func:`trajectory_bytes`).
PEAK_DOUBLES_PER_NODE = 23  # measured 22.2-22.4 (N = 1000-20000, 300-6000 frames; tests/test_hardening.py)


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


def _node_velocities(y: np.ndarray, coef: np.ndarray, grid: Grid, params: Params, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v, Omega) (N+1, 3) each on the nodes, by the run's model (slender-body, spectral or finite-volume)."""
    if params.hydro == "sbt":
        return sbt.node_velocities(y, coef, grid, params)
    if grid.spectral:
        return spectral.node_velocities(y, coef, grid)
    return node_velocities(y, coef, grid, ends)


def to_dataset(
    traj: Trajectory, params: Params, grid: Grid, settings: SolverSettings, profiles: Profiles | None = None
) -> xr.Dataset:
    """Node fields, velocities and metadata of a (possibly partial) trajectory as a Dataset.

    With ``profiles`` the coefficients vary (see :mod:`shapeflow.model.coefficients`): each profiled
    field is stored as a variable ``profile_<name>`` (t, u) and its description in config_json.
    """
    profiles = Profiles() if profiles is None else profiles
    table = profiles.table(params, grid, float(traj.t_out[-1]))
    h, Pi = unpack(traj.Y, grid, params)
    ends = end_table(params)
    v = np.empty_like(h)
    Om = np.empty_like(h)
    rows = [COEF_ROWS.index(name) for name in profiles.specs]
    profiled = np.empty((traj.t.size, len(rows), grid.n + 1))  # only the profiled rows: memory
    for k, y in enumerate(traj.Y):
        coef = table.at(float(traj.t[k]))
        profiled[k] = coef[rows]
        v[k], Om[k] = _node_velocities(y, coef, grid, params, ends)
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
    if traj.stepper.step is not None:  # dense output: the stepper's last step, past the last frame
        ds["stepper_step"] = (("step_row", "unknown"), traj.stepper.step, {
            "long_name": "the stepper's last step, ahead of the last frame: y and dy/dt at its start, at its end (rows)"})
    layout = Layout.of(grid, params)
    if layout.base:  # the base frame's block of every frame, exactly (docs/theory.md, "Flows and gravity")
        xyz = {"units": "L"}
        ds["base_r"] = (("t", "xyz"), traj.Y[:, 0:3], {"long_name": "position of the first cell's midpoint (lab)", **xyz})
        ds["base_theta"] = (("t", "xyz"), traj.Y[:, 3:6], {"long_name": "rotation vector of the first cell's frame (lab)", "units": "rad"})
    for i, name in enumerate(profiles.specs):
        ds[f"profile_{name}"] = (("t", "u"), profiled[:, i], {"long_name": f"{name}(u, t)"})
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
    attrs.update({f"solver_{k}": int(v) if isinstance(v, bool) else v for k, v in settings.as_dict().items()})  # NetCDF has no bool
    if params.hydro == "sbt":  # the method that ran: BDF, not the Rosenbrock setting (kept in config_json for a resume)
        attrs["solver_method"] = traj.stats["method"]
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
    """Per-node coefficients (13, N+1) at frame k: the stored parameters with the stored
    profiles (``profile_<name>`` variables) applied."""
    params = params_of(ds)
    coef = params.coefficients(ds.sizes["u"])
    for name in config_of(ds).get("profiles", {}):
        set_row(coef, params, name, ds[f"profile_{name}"].values[k])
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
    return SolverSettings(**{"method": METHOD_0_1_0, **values})  # no method: 0.1.0's one stepper


def stepper_of(ds: xr.Dataset) -> StepperState:
    """The :class:`StepperState` stored in a run Dataset (with ``stepper_step`` where dense output left
    the stepper ahead of its last frame)."""
    return StepperState.from_dict(config_of(ds)["stepper"], ds["stepper_step"].values if "stepper_step" in ds else None)


def _plain(value: object) -> object:
    """An attribute value as plain Python (NetCDF gives numpy scalars and arrays back)."""
    return value.tolist() if isinstance(value, (np.ndarray, np.generic)) else value


def _numbers_checksum(ds: xr.Dataset) -> str:
    """The checksum of schema 1 (0.1.0): the coordinates and data variables only."""
    digest = hashlib.sha256()
    for name in sorted(ds.coords) + sorted(ds.data_vars):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(ds[name].values).tobytes())
    return digest.hexdigest()


def checksum(ds: xr.Dataset) -> str:
    """SHA-256 over everything that defines the run: coordinates and data variables (names and
    bytes, in a fixed order) and every attribute but ``sha256`` itself (config_json included)."""
    digest = hashlib.sha256()
    for name in sorted(ds.coords) + sorted(ds.data_vars):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(ds[name].values).tobytes())
    attrs = {key: _plain(value) for key, value in ds.attrs.items() if key != "sha256"}
    digest.update(json.dumps(attrs, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def trajectory_bytes(n_frames: int, grid: Grid) -> float:
    """Peak memory [bytes] of a run of ``n_frames`` output frames on ``grid``, from the solver's
    states to the written file: :data:`PEAK_DOUBLES_PER_NODE` doubles per frame and node (the
    states, h, Pi, v, Omega, kappa, and the copies NetCDF encoding makes), measured."""
    return 8.0 * PEAK_DOUBLES_PER_NODE * n_frames * (grid.n + 1)


def check_input_file(path: str | os.PathLike) -> Path:
    """``path`` as a Path if it is a regular file; else FileFormatError saying what it is."""
    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    if path.is_dir():
        raise FileFormatError(f"{path}: is a directory, not a file")
    if path.is_fifo():
        raise FileFormatError(f"{path}: is a FIFO (named pipe), not a file")
    if not path.is_file():
        raise FileFormatError(f"{path}: is a special file (socket or device), not a file")
    return path


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _writer_tag() -> str:
    """HOST-PID of this process, as it appears in its temporary files' names."""
    return f"{socket.gethostname().replace('.', '_')}-{os.getpid()}"


def remove_stale_temporaries(path: Path) -> None:
    """Delete the temporary files of :func:`write_atomic` for ``path`` written on this host by a
    process that is gone (a kill -9 leaves them behind); other hosts' files are left alone."""
    host = _writer_tag().rsplit("-", 1)[0]
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.{glob.escape(host)}-*.tmp"):
        pid = tmp.name[len(path.name) + len(host) + 3 :].split(".", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
            tmp.unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Write a file atomically: ``write(tmp)`` fills a temporary file in the same folder (named
    ``.NAME.HOST-PID.XXXX.tmp``), which is fsync'ed, given the mode 0666 less the umask, and renamed
    onto ``path`` (through a symlink: the link stays). Stale temporaries of dead writers go."""
    path = Path(path)
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{_writer_tag()}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        os.close(fd)
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def save(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` to NetCDF atomically (temporary file in the same folder, fsync, rename), with a
    SHA-256 of its numbers in the ``sha256`` attribute so that damage is detected on load."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ds = ds.assign_attrs(schema_version=SCHEMA_VERSION)
    ds = ds.assign_attrs(sha256=checksum(ds))
    return write_atomic(path, lambda tmp: ds.to_netcdf(tmp, engine=ENGINE))


def load(path: str | os.PathLike) -> xr.Dataset:
    """Read a run file fully into memory, checking that it is a shapeflow run."""
    path = check_input_file(path)
    try:
        with xr.open_dataset(path, engine=ENGINE) as ds:
            ds = ds.load()
    except Exception as exc:  # h5py/h5netcdf raise many types for damaged files
        raise FileFormatError(f"{path}: not a readable NetCDF file ({type(exc).__name__}: {exc})") from None
    missing = [name for name in ("h", "Pi", "v", "Omega", "kappa") if name not in ds]
    if "schema_version" not in ds.attrs or missing:
        raise FileFormatError(f"{path}: not a shapeflow run file (missing {missing or 'schema_version'})")
    version = _plain(ds.attrs["schema_version"])
    if not isinstance(version, int) or version < 1:
        raise FileFormatError(f"{path}: schema version {version!r} is not a version number")
    if version > SCHEMA_VERSION:
        raise FileFormatError(f"{path}: schema version {version} is newer than this shapeflow's ({SCHEMA_VERSION})")
    if "sha256" not in ds.attrs:
        raise FileFormatError(f"{path}: no checksum; not a run file written by shapeflow.io.runfile.save")
    if ds.attrs["sha256"] != (checksum(ds) if version == SCHEMA_VERSION else _numbers_checksum(ds)):
        raise FileFormatError(f"{path}: the data or metadata do not match the file's checksum (damaged or edited file)")
    _check_metadata(ds, path)
    return ds


#: Entries every run's config_json has.
CONFIG_KEYS = ("params", "grid", "solver", "schedule", "status", "stepper")


def _check_metadata(ds: xr.Dataset, path: Path) -> None:
    """Refuse metadata that does not describe the file's own run (FileFormatError)."""
    try:
        config = config_of(ds)
    except (KeyError, ValueError, TypeError) as exc:
        raise FileFormatError(f"{path}: damaged run metadata (config_json: {exc})") from None
    if not isinstance(config, dict) or any(key not in config for key in CONFIG_KEYS):
        raise FileFormatError(f"{path}: damaged run metadata (config_json lacks {', '.join(CONFIG_KEYS)})")
    try:
        params, grid = params_of(ds), grid_of(ds)
        settings_of(ds)
        stepper_of(ds)
        schedule = (float(config["schedule"]["t_end"]), int(config["schedule"]["n_out"]))
    except (KeyError, ValueError, TypeError, AttributeError) as exc:
        raise FileFormatError(f"{path}: damaged run metadata (config_json: {type(exc).__name__}: {exc})") from None
    if ds.sizes["u"] != grid.n + 1 or not np.array_equal(ds["u"].values, grid.u) or ds["state"].size != Layout.of(grid, params).n_unknowns:
        raise FileFormatError(f"{path}: damaged run metadata (the grid of config_json is not the file's grid)")
    if any(_plain(ds.attrs.get(f"param_{k}")) != v for k, v in params.as_dict().items()):
        raise FileFormatError(f"{path}: damaged run metadata (param_* attributes differ from config_json)")
    if not (np.isfinite(schedule[0]) and schedule[0] > 0 and schedule[1] >= 1):
        raise FileFormatError(f"{path}: damaged run metadata (schedule {schedule})")


def extend_schedule(ds: xr.Dataset, t_end: float) -> xr.Dataset:
    """The run ``ds`` (interrupted or complete) with its output schedule extended to a later
    ``t_end`` [T] at the same output interval, ready for :func:`shapeflow.solve.simulate.resume`.
    The stored frames must be the first frames of the new schedule exactly (ParameterError if
    ``t_end`` is earlier or not a whole number of output intervals)."""
    config = config_of(ds)
    old, n_old = float(config["schedule"]["t_end"]), int(config["schedule"]["n_out"])
    if t_end == old:
        return ds
    if not (np.isfinite(t_end) and t_end > old):
        raise ParameterError(f"--t-end {t_end:g}: the run ends at t={old:g}; only a later --t-end extends it")
    dt = old / n_old
    n_new = int(round(t_end / dt))
    t_new = output_times(t_end, n_new)
    if abs(n_new * dt - t_end) > 1e-9 * t_end or not np.array_equal(t_new[: ds.sizes["t"]], ds["t"].values):
        raise ParameterError(
            f"--t-end {t_end:g}: not a whole number of the run's output intervals dt = {dt:.6g}; e.g. {n_new * dt:.6g}"
        )
    config["schedule"] = {"t_end": float(t_end), "n_out": n_new}
    if config["status"] == COMPLETE:
        config["status"] = INTERRUPTED  # a finished run goes on from its last frame like a stopped one
    return ds.assign_attrs(config_json=json.dumps(config))
