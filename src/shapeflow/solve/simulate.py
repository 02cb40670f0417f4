"""One call from parameters to a trajectory Dataset: ``simulate(params, t_end)``."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import xarray as xr

from shapeflow.io.runfile import (
    config_of,
    grid_of,
    params_of,
    profiles_of,
    record_of,
    settings_of,
    stepper_of,
    to_dataset,
    trajectory_bytes,
)
from shapeflow.model import initial, spectral
from shapeflow.model.coefficients import Profiles, Spec
from shapeflow.model.dynamics import SHAPE_CHANNELS
from shapeflow.model.grid import Grid
from shapeflow.model.initial import pack
from shapeflow.model.params import ParameterError, Params
from shapeflow.model.rod import StepRecord
from shapeflow.numerics.stepping import (
    INTERRUPTED,
    SolverFailure,
    SolverSettings,
    Trajectory,
    default_method,
    output_times,
)
from shapeflow.solve.brownian import thermal_dataset
from shapeflow.solve.integrate import integrate
from shapeflow.solve.tracking import Tracker, tracker_of


def initial_state(
    grid: Grid,
    ic: str | np.ndarray | tuple | None = None,
    seed: int = 0,
    eps0: float = initial.EPS0,
    params: Params | None = None,
) -> np.ndarray:
    """Initial state for the ends of ``params`` (default the paper's): ``"paper"`` (default),
    ``"random"`` (seeded), a pair ``(h, Pi)`` of node arrays (N+1, 3) or callables
    u -> (N+1, 3), or a state array."""
    if ic is None or (isinstance(ic, str) and ic == "paper"):
        return initial.paper(grid, eps0, params)
    if isinstance(ic, str) and ic == "random":
        return initial.random(grid, seed=seed, amplitude=eps0, params=params)
    if isinstance(ic, str):
        raise ParameterError(f"initial condition {ic!r}; allowed: 'paper', 'random', (h, Pi), or a state array")
    if isinstance(ic, tuple):
        return initial.from_fields(*ic, grid, params)
    return np.asarray(ic, dtype=float)


#: Largest in-memory trajectory accepted [bytes] (its measured peak, :func:`shapeflow.io.runfile.trajectory_bytes`).
MAX_TRAJECTORY_BYTES = 8e9


def check_output_size(n_frames: int, grid: Grid) -> None:
    """Refuse an output schedule whose trajectory would not fit in memory."""
    size = trajectory_bytes(n_frames, grid)
    if size > MAX_TRAJECTORY_BYTES:
        raise ParameterError(
            f"n_out={n_frames - 1} at n={grid.n} would need {size / 1e9:.1f} GB; "
            f"allowed: at most {MAX_TRAJECTORY_BYTES / 1e9:.0f} GB (fewer outputs or a coarser grid)"
        )


def simulate(
    params: Params,
    t_end: float,
    n_out: int | None = None,
    grid: Grid | None = None,
    settings: SolverSettings | None = None,
    y0: str | np.ndarray | tuple | None = None,
    dt_out: float | None = None,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
    checkpoint: Callable[[xr.Dataset], None] | None = None,
    checkpoint_every: float | None = None,
    should_stop: Callable[[], str | None] | None = None,
    profiles: Profiles | Mapping[str, Spec] | None = None,
    tracker: Tracker | None = None,
    thermal_scheme: str | None = None,
) -> xr.Dataset:
    """Integrate the shape-space system from t = 0 to ``t_end`` [T] and return the trajectory.

    Units are the paper's: lengths in L, times in T = gT L^4 / kR_perp (DESIGN section 1).

    params: physical parameters (:class:`~shapeflow.model.params.Params`; activities of either sign);
    t_end: final time [T], finite and > 0;
    n_out: output intervals (default 200, i.e. 201 frames) or ``dt_out``: output spacing [T];
    grid: default ``Grid(100)`` (N = 100 uniform intervals); settings: default
    ``SolverSettings()`` (RODAS5, rtol 1e-6, atol 1e-9), with flow or gravity
    ``SolverSettings(method="ros34pw2")`` (:func:`shapeflow.numerics.stepping.default_method`);
    y0: initial condition, default "paper" (eps0 = 1e-3), or "random" with ``seed`` (>= 0,
    default 0), a pair (h, Pi) of node arrays (N+1, 3) or callables of u, or an interior state
    array from :mod:`shapeflow.model.initial`;
    progress(t [T]) is called as the run advances; checkpoint(partial Dataset) every
    ``checkpoint_every`` [T] of simulated time; should_stop() -> reason or None is polled during
    the run; profiles: coefficients that vary along the rod or in time,
    {field: number | (N+1,) array | f(u [L], t [T]) | expression} (see
    :mod:`shapeflow.model.coefficients`), overriding the same fields of ``params``;
    tracker: a :class:`~shapeflow.solve.tracking.Tracker` watching the run (the hooks above are
    adapted to trackers and join it).

    With ``params.temperature`` > 0 the thermal model runs instead, its noise seeded by ``seed``
    (:func:`shapeflow.solve.brownian.thermal_dataset`; uniform coefficients; checkpoints, stops and resume as for
    a deterministic run); ``thermal_scheme`` picks its stepper (default ``shifted-euler``;
    ``midpoint-redraw`` samples the passive rod's Boltzmann distribution at strong noise).

    Returns an xarray Dataset (layout in :mod:`shapeflow.io.runfile`) with dims
    ``t`` (n_out + 1 frames), ``u`` (N + 1 nodes), ``component`` (3), ``unknown`` (6 (N - 1),
    the solver state) and ``step`` (accepted steps): h, Pi, v, Omega (t, u, component) in
    1, 1/L, L/T, 1/T; kappa (t, u) [1/L]; state (unknown,); t_step (step,) [T]. When the run
    stops early raises :class:`SolverFailure` whose ``.dataset`` holds the partial trajectory.
    """
    grid = Grid() if grid is None else grid
    settings = SolverSettings(method=default_method(params.has_fields)) if settings is None else settings
    t_out = output_times(t_end, n_out, dt_out)
    check_output_size(t_out.size, grid)
    y = initial_state(grid, y0, seed, params=params)
    profiles = profiles if isinstance(profiles, Profiles) else Profiles(dict(profiles or {}))
    if grid.spectral:
        spectral.check_supported(params, profiles=bool(profiles.specs))
    if params.temperature > 0.0:
        if profiles.specs:
            raise ParameterError("profiles with temperature > 0: the thermal model takes uniform coefficients only")
        return thermal_dataset(params, grid, t_out, y, seed, settings, tracker_of(progress, None, None, should_stop, settings.chunk, tracker),
                               checkpoint, checkpoint_every, scheme=thermal_scheme)  # fmt: skip
    if thermal_scheme is not None:
        raise ParameterError(f"thermal_scheme={thermal_scheme!r} needs temperature > 0 (the deterministic model has no thermal stepper)")
    return _run(params, grid, settings, profiles, t_out, y, None, progress, checkpoint, checkpoint_every, should_stop, tracker)


def resume(
    ds: xr.Dataset,
    progress: Callable[[float], None] | None = None,
    checkpoint: Callable[[xr.Dataset], None] | None = None,
    checkpoint_every: float | None = None,
    should_stop: Callable[[], str | None] | None = None,
    tracker: Tracker | None = None,
) -> xr.Dataset:
    """Continue an interrupted run (a Dataset with status "interrupted") to its t_end, exactly
    as if it had not stopped: same parameters, schedule and stepper state."""
    config = config_of(ds)
    if config["status"] != INTERRUPTED:
        raise ParameterError(f"cannot resume a run whose status is {config['status']!r}; only 'interrupted' runs resume")
    params, grid, settings, profiles = params_of(ds), grid_of(ds), settings_of(ds), profiles_of(ds)
    t_out = output_times(config["schedule"]["t_end"], config["schedule"]["n_out"])
    if params.temperature > 0.0:
        tracker = tracker_of(progress, None, None, should_stop, settings.chunk, tracker)
        seed = int(ds.attrs["thermal_seed"])
        return thermal_dataset(params, grid, t_out, None, seed, settings, tracker, checkpoint, checkpoint_every, resume_from=ds)
    stepper = stepper_of(ds)
    h, Pi = ds["h"].values, ds["Pi"].values
    done = np.array([pack(h[k], Pi[k], grid, params) for k in range(ds.sizes["t"])])
    if "base_theta" in ds:  # the base frame's block, stored exactly
        done[:, 0:3], done[:, 3:6] = ds["base_r"].values, ds["base_theta"].values
    done[-1] = ds["state"].values  # exact, not rebuilt from h = e1 + w
    if done.shape[0] != stepper.i_out or not np.array_equal(ds["t"].values, t_out[: stepper.i_out]):
        raise ParameterError("the run file's frames do not match its stored schedule; it cannot be resumed")
    resume_from = (done, stepper, _record_of(ds))
    return _run(params, grid, settings, profiles, t_out, None, resume_from, progress, checkpoint, checkpoint_every, should_stop, tracker)


def _with_channels(ds: xr.Dataset, record: StepRecord | None) -> xr.Dataset:
    """ds with the step record's shape channels: ``shape_channels``, ``shape_rates`` (step, channel)."""
    if record is None:
        return ds
    G, k = record.G, len(SHAPE_CHANNELS)
    ds = ds.assign_coords(channel=("channel", list(SHAPE_CHANNELS)))
    ds["shape_channels"] = (("step", "channel"), G[:, :k], {"long_name": "shape channels after every step (see shapeflow.model.dynamics.SHAPE_CHANNELS)"})
    ds["shape_rates"] = (("step", "channel"), G[:, k:], {"long_name": "time derivatives of the shape channels", "units": "1/T"})
    return ds


def _record_of(ds: xr.Dataset) -> StepRecord:
    """The step record of a run Dataset, shape channels included (NaN where the file has none)."""
    record = record_of(ds)
    if "shape_channels" not in ds:
        return record
    G = np.concatenate([ds["shape_channels"].values, ds["shape_rates"].values], axis=1)
    return StepRecord(t=record.t, V=record.V, G=G)


def _run(params, grid, settings, profiles, t_out, y, resume_from, progress, checkpoint, checkpoint_every, should_stop, tracker) -> xr.Dataset:
    def dataset(traj: Trajectory) -> xr.Dataset:
        return _with_channels(to_dataset(traj, params, grid, settings, profiles), traj.record)

    def save_partial(partial: Trajectory) -> None:
        checkpoint(dataset(partial))

    save = save_partial if checkpoint is not None else None
    tracker = tracker_of(progress, save, checkpoint_every, should_stop, settings.chunk, tracker)
    try:
        traj: Trajectory = integrate(
            params, grid, y, t_out, settings, table=profiles.table(params, grid, float(t_out[-1])),
            resume=resume_from, tracker=tracker,
        )  # fmt: skip
    except SolverFailure as failure:
        failure.dataset = dataset(failure.trajectory)
        raise
    return dataset(traj)
