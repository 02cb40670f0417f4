"""Brownian (thermal) runs of the shape-space model: the driver of the stochastic stepper
(docs/theory.md, "Thermal fluctuations").

``brownian(params, t_end, dt, temperature, seed)`` integrates with fixed steps dt from the
straight rod (or ``y0``) with the scheme ``shifted-euler`` (or another of
:data:`shapeflow.numerics.stochastic.SCHEMES`; ``midpoint-redraw`` for passive equilibrium at strong noise), draws the noise from numpy's PCG64 generator seeded with ``seed`` (the
same seed gives the same run to the bit; the generator's state is returned, so a run can be
continued exactly, see ``resume``), and returns the states at ``n_out`` equally spaced output times and the
elastic energy per field after every step. A step whose Newton iteration fails is retried as
two half steps, the noise split by a Brownian bridge (recursively, at most ``MAX_HALVINGS``
times).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import xarray as xr

from shapeflow.io.runfile import grid_of, to_dataset
from shapeflow.model.grid import Grid
from shapeflow.model.initial import pack
from shapeflow.model.noise import (
    FIELDS,
    equilibrium_std,
    fast_modes,
    velocity_noise_std,
)
from shapeflow.model.params import ParameterError, Params
from shapeflow.numerics.stepping import (
    COMPLETE,
    FAILED,
    INTERRUPTED,
    SolverFailure,
    SolverSettings,
    StepperState,
    Trajectory,
)
from shapeflow.numerics.stochastic import REDRAWN, SCHEMES, run_steps, workspace
from shapeflow.solve.integrate import POLL_S
from shapeflow.solve.tracking import Tracker, tracker_of

#: Default (largest) time step of a thermal run [T]: resolves bending at N = 100.
DEFAULT_DT = 1e-4
#: Steps drawn and integrated per compiled call.
CHUNK = 500
#: The default scheme (:data:`shapeflow.numerics.stochastic.SCHEMES`).
DEFAULT_SCHEME = "shifted-euler"
#: Halvings of a failed step allowed before the run is given up.
MAX_HALVINGS = 6


class BrownianFailure(RuntimeError):
    """A step failed even after MAX_HALVINGS halvings; ``.run`` is the run to its last output
    (set by :func:`brownian`). The same seed and dt fail the same way."""

    run: "BrownianRun | None" = None


class BrownianStopped(RuntimeError):
    """A tracker asked the run to stop; ``.run`` is the run up to its last output (resumable)."""

    def __init__(self, reason: str, run: "BrownianRun"):
        super().__init__(reason)
        self.run = run


@dataclass
class BrownianRun:
    """A Brownian run. t (n_out+1,) [T]; states (n_out+1, 6 (N-1)) at t; energies (steps, 4)
    [kR_perp / L] per field (:data:`shapeflow.model.noise.FIELDS`) after each step; newton:
    Newton iterations over the run; halved: steps retried in halves; rng_state: the
    generator's state at the end (numpy ``bit_generator.state``); poses (n_out+1, 4, 3): the
    first cell's pose in the lab at t (:func:`shapeflow.numerics.stochastic.move_pose`: its
    frame's directors as columns, then its position [L]); continue with
    ``brownian(..., resume=(states[-1], rng_state, len(energies), poses[-1]))`` and a later t_end."""

    t: np.ndarray
    states: np.ndarray
    energies: np.ndarray
    dt: float
    temperature: float
    scheme: str
    newton: int
    halved: int
    rng_state: dict
    poses: np.ndarray

    def mean_energy(self, burn_in: float = 0.2, blocks: int = 20) -> dict[str, tuple[float, float]]:
        """:func:`mean_energy` of this run's steps."""
        return mean_energy(self.energies, burn_in, blocks)


def mean_energy(energies: np.ndarray, burn_in: float = 0.2, blocks: int = 20) -> dict[str, tuple[float, float]]:
    """Time-averaged elastic energy per field of ``energies`` (n, 4) [kR_perp / L] after dropping
    the first ``burn_in`` of them, with the standard error from ``blocks`` block means:
    {field: (mean, error)}."""
    e = energies[int(burn_in * len(energies)) :]
    if len(e) < 2 * blocks:
        raise ParameterError(f"{len(e)} energies after the burn-in are too few for {blocks} block means")
    e = e[: len(e) // blocks * blocks].reshape(blocks, -1, 4).mean(axis=1)
    return {f: (float(e[:, i].mean()), float(e[:, i].std(ddof=1) / np.sqrt(blocks))) for i, f in enumerate(FIELDS)}


def check_thermal(temperature: float, seed: int, dt: float, scheme: str, params: Params) -> None:
    """Refuse a negative or non-finite temperature, a negative seed, a bad step or scheme, and a
    redrawing scheme with an anisotropic drag (its pose correction after the redraw,
    :func:`shapeflow.numerics.stochastic.replace_pose`, is the isotropic drag's)."""
    if not (np.isfinite(temperature) and temperature >= 0.0):
        raise ParameterError(f"temperature={temperature} must be finite and >= 0 (kB T in units of kR_perp / L)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed={seed!r} must be an integer >= 0")
    if not (np.isfinite(dt) and dt > 0.0):
        raise ParameterError(f"dt={dt} must be finite and > 0")
    if scheme not in SCHEMES:
        raise ParameterError(f"scheme={scheme!r}; allowed: {', '.join(SCHEMES)}")
    if scheme in REDRAWN and (params.drag_ratio != 1.0 or params.rot_drag_ratio != 1.0):
        raise ParameterError(
            f"scheme={scheme!r} needs an isotropic drag (drag_ratio = rot_drag_ratio = 1; got {params.drag_ratio:g}, "
            f"{params.rot_drag_ratio:g}): its pose correction after the redraw is the isotropic drag's; use shifted-euler"
        )


def brownian(
    params: Params,
    t_end: float,
    dt: float,
    temperature: float,
    seed: int = 0,
    grid: Grid | None = None,
    n_out: int = 100,
    y0: np.ndarray | None = None,
    scheme: str = DEFAULT_SCHEME,
    resume: tuple[np.ndarray, dict, int, np.ndarray] | None = None,
    progress: Callable[[float], None] | None = None,
    tracker: Tracker | None = None,
) -> BrownianRun:
    """Integrate the thermal shape-space equations from t = 0 to t_end with steps dt [T].

    temperature: kB T [kR_perp / L] (> 0); seed: the generator's seed; y0: interior state
    (default: the straight rod); scheme: one of :data:`shapeflow.numerics.stochastic.SCHEMES`.
    resume = (state, rng_state, steps done, pose) of an earlier run with the same arguments continues
    it exactly; progress(t) is called at every output, and ``tracker``
    (:class:`~shapeflow.solve.tracking.Tracker`) is told of every output, its ``partial`` giving
    the run so far; when its should_stop() gives a reason the run stops at that output with
    :class:`BrownianStopped`; a step that fails after :data:`MAX_HALVINGS` halvings raises
    :class:`BrownianFailure` with the run to its last output. The noise of step k is row k of one PCG64 stream (6 N velocity normals, then
    6 (N-1) shift normals), and a halved step's bridge comes from a generator seeded with
    (seed, k), so the run does not depend on how it is cut.
    """
    check_thermal(temperature, seed, dt, scheme, params)
    if temperature == 0.0:
        raise ParameterError("temperature=0 is the deterministic model: use shapeflow.simulate")
    grid = Grid() if grid is None else grid
    n_steps = max(1, round(t_end / dt))
    stride = max(1, n_steps // n_out)
    rng = np.random.Generator(np.random.PCG64(seed))
    y = np.zeros(grid.n_unknowns) if y0 is None else np.array(y0, dtype=float)
    k, pose = 0, np.vstack([np.eye(3), np.zeros((1, 3))])
    if resume is not None:
        y, rng.bit_generator.state, k = np.array(resume[0], dtype=float), resume[1], int(resume[2])
        pose = np.array(resume[3], dtype=float)
    coef = params.coefficients(grid.n + 1)
    scale = equilibrium_std(coef, grid.dn, temperature)
    std = velocity_noise_std(coef, grid.dm, temperature, dt)
    theta, c = SCHEMES[scheme]
    redrawn = scheme in REDRAWN
    modes = (fast_modes(coef, grid.dm, grid.dn, dt) if redrawn else (np.zeros((2 * grid.n_interior, 0)),) * 2) + (temperature,)
    ws = workspace(grid.n)
    nz = 6 * grid.n
    energies = np.full((n_steps, 4), np.nan)
    states, times, poses = [y.copy()], [k * dt], [pose.copy()]
    newton = halved = 0
    k_out = k  # steps done at the last output

    def partial(status: str = "", message: str = "", at_output: tuple | None = None) -> BrownianRun:
        n_newton, n_halved, rng_state = (newton, halved, rng.bit_generator.state) if at_output is None else at_output
        return BrownianRun(np.array(times), np.array(states), energies[:k_out].copy(), dt, temperature, scheme, n_newton,
                           n_halved, rng_state, np.array(poses))  # fmt: skip

    tracker = Tracker() if tracker is None else tracker
    tracker.on_start(k * dt)
    at_output, last_poll = (newton, halved, rng.bit_generator.state), time.perf_counter()  # what a resume continues from
    while k < n_steps:
        if time.perf_counter() - last_poll >= POLL_S and k > k_out:  # between outputs too, every POLL_S of wall time
            last_poll = time.perf_counter()
            tracker.on_pause(k * dt)
            reason = tracker.should_stop()
            if reason is not None:  # back to the last output: its state, generator and counts (an exact resume)
                raise BrownianStopped(f"run interrupted at t={k_out * dt:.6g} ({reason})", partial(at_output=at_output))
        m = min(CHUNK, n_steps - k, stride - k % stride)
        W = rng.standard_normal((m, nz + grid.n_unknowns))
        Z = np.ascontiguousarray(W[:, :nz]).reshape(m, grid.n, 6)
        S = np.ascontiguousarray(W[:, nz:])
        done = 0
        while done < m:
            r = run_steps(y, Z[done:], S[done:], std, scale, coef, grid.dm, grid.dn, dt, theta, c, ws,
                          energies[k + done : k + m], pose, redrawn, *modes)  # fmt: skip
            if r >= 0:
                newton += r
                done = m
                break
            done += -r - 1
            bridge = np.random.Generator(np.random.PCG64([seed, k + done]))
            try:
                newton += _halved_step(y, Z[done], 0, dt, temperature, coef, grid, scale, (theta, c, redrawn, modes), ws,
                                       bridge, energies[k + done], pose)  # fmt: skip
            except BrownianFailure as failure:
                failure.args = (f"the step from t={(k + done) * dt:.6g} {failure}",)
                failure.run = partial()
                raise
            halved += 1
            done += 1
        k += m
        if k % stride == 0 or k == n_steps:
            k_out = k
            states.append(y.copy())
            times.append(k * dt)
            poses.append(pose.copy())
            if progress is not None:
                progress(k * dt)
            tracker.on_output(k * dt, len(states), n_steps // stride + 1, partial)
            reason = tracker.should_stop()
            at_output, last_poll = (newton, halved, rng.bit_generator.state), time.perf_counter()
            if reason is not None and k < n_steps:
                raise BrownianStopped(f"run interrupted at t={k * dt:.6g} ({reason})", partial())
    return BrownianRun(np.array(times), np.array(states), energies, dt, temperature, scheme, newton, halved,
                       rng.bit_generator.state, np.array(poses))  # fmt: skip


def refinement_levels(
    params: Params,
    t_end: float,
    dt_max: float,
    levels: int,
    temperature: float,
    seed: int = 0,
    grid: Grid | None = None,
    y0: np.ndarray | None = None,
    scheme: str = DEFAULT_SCHEME,
) -> list[np.ndarray]:
    """The same Brownian path integrated with the steps dt_max / 2^j, j = 0 .. levels - 1 [T]
    (coupled levels, for weak-order measurements: a moment's change between two levels has
    far less variance than either). The finest level's normals are :func:`brownian`'s stream
    (so that level is ``brownian(..., dt_max / 2^(levels-1), ...)`` to the bit where that run halves
    no step); each coarser
    step's are those of its two halves summed over sqrt 2 (the velocity normals: the same
    thermal impulse; the shift normals likewise). Returns per level the states (steps of dt_max,
    6 (N-1)) after each step of dt_max. A failed Newton step raises :class:`BrownianFailure` (no
    halving: it would break the coupling)."""
    check_thermal(temperature, seed, dt_max, scheme, params)
    if temperature == 0.0:
        raise ParameterError("temperature=0 is the deterministic model: refinement levels need temperature > 0")
    if isinstance(levels, bool) or not isinstance(levels, int) or levels < 1:
        raise ParameterError(f"levels={levels!r} must be an integer >= 1")
    grid = Grid() if grid is None else grid
    coef = params.coefficients(grid.n + 1)
    scale = equilibrium_std(coef, grid.dn, temperature)
    theta, c = SCHEMES[scheme]
    redrawn = scheme in REDRAWN
    rng = np.random.Generator(np.random.PCG64(seed))
    n_steps, per = max(1, round(t_end / dt_max)), 2 ** (levels - 1)
    y = [np.zeros(grid.n_unknowns) if y0 is None else np.array(y0, dtype=float) for _ in range(levels)]
    poses = [np.vstack([np.eye(3), np.zeros((1, 3))]) for _ in range(levels)]
    dts = [dt_max / 2**j for j in range(levels)]
    modes = [(fast_modes(coef, grid.dm, grid.dn, h) if redrawn else (np.zeros((2 * grid.n_interior, 0)),) * 2) + (temperature,) for h in dts]
    stds = [velocity_noise_std(coef, grid.dm, temperature, h) for h in dts]
    ws, nz = workspace(grid.n), 6 * grid.n
    states = [np.empty((n_steps, grid.n_unknowns)) for _ in range(levels)]
    chunk = max(1, CHUNK // per)
    for k in range(0, n_steps, chunk):
        m = min(chunk, n_steps - k)
        W = rng.standard_normal((m * per, nz + grid.n_unknowns))
        for j in reversed(range(levels)):
            f = 2**j  # steps of this level per step of dt_max
            energies = np.empty((m * f, 4))
            Z = np.ascontiguousarray(W[:, :nz]).reshape(m * f, grid.n, 6)
            S = np.ascontiguousarray(W[:, nz:])
            for i in range(m):
                r = run_steps(y[j], Z[i * f : (i + 1) * f], S[i * f : (i + 1) * f], stds[j], scale, coef, grid.dm,
                              grid.dn, dts[j], theta, c, ws, energies[i * f : (i + 1) * f], poses[j], redrawn, *modes[j])  # fmt: skip
                if r < 0:
                    raise BrownianFailure(f"level dt={dts[j]:g}: Newton failed at step {(k + i) * f - r - 1}")
                states[j][k + i] = y[j]
            if j > 0:
                W = (W[0::2] + W[1::2]) / np.sqrt(2.0)
    return states


def _halved_step(y, Z, depth, dt, temperature, coef, grid, scale, scheme, ws, rng, energy_row, pose) -> int:
    """Advance y over dt as two steps dt / 2, the velocity noise xi = std(dt) Z split by a
    Brownian bridge (xi +- std(dt) eta for the two halves), fresh shifts (and redraws) for each;
    recursively. scheme: (theta, c, redrawn, (phi, psi, kB T)) as for run_steps (the modes of the
    full step: a redraw is exact whatever modes it draws)."""
    theta, c, redrawn, modes = scheme
    if depth >= MAX_HALVINGS:
        raise BrownianFailure(f"failed after {MAX_HALVINGS} halvings (down to dt={dt:g})")  # dt: this depth's step
    eta = rng.standard_normal(Z.shape)
    h = 0.5 * dt
    std = velocity_noise_std(coef, grid.dm, temperature, h)
    total = 0
    for half in (Z + eta, Z - eta):
        # xi_half = std(dt) (Z +- eta) = std(h) (Z +- eta) / sqrt(2)
        Zh = (half / np.sqrt(2.0))[None]
        S = rng.standard_normal((1, grid.n_unknowns))
        r = run_steps(y, Zh, S, std, scale, coef, grid.dm, grid.dn, h, theta, c, ws, energy_row[None], pose, redrawn, *modes)
        total += r if r >= 0 else _halved_step(y, Zh[0], depth + 1, h, temperature, coef, grid, scale, scheme, ws,
                                                rng, energy_row, pose)  # fmt: skip
    return total


def thermal_dataset(
    params: Params,
    grid: Grid,
    t_out: np.ndarray,
    y0: np.ndarray,
    seed: int,
    settings: SolverSettings,
    tracker: Tracker | None = None,
    checkpoint: Callable[[xr.Dataset], None] | None = None,
    checkpoint_every: float | None = None,
    resume_from: xr.Dataset | None = None,
    dt_max: float = DEFAULT_DT,
    scheme: str | None = None,
) -> xr.Dataset:
    """A thermal run (``params.temperature`` > 0) as a run-file Dataset on the output times
    t_out (equally spaced from 0): steps dt <= min(dt_max, settings.h_max) that divide the
    output interval (dt_max [T], default :data:`DEFAULT_DT`); the same variables as a deterministic run (velocities: the deterministic
    part at the stored states), plus ``energy`` (t, field) and the thermal attributes
    ``thermal_seed``, ``thermal_dt``, ``thermal_scheme``, ``thermal_newton``, ``thermal_halved``
    and ``thermal_rng_state`` (the generator after the last frame, JSON). scheme: the stepper
    (:data:`shapeflow.numerics.stochastic.SCHEMES`), default :data:`DEFAULT_SCHEME`; a resumed
    run keeps the scheme of its file.

    ``tracker`` is told of every output; every ``checkpoint_every`` [T] the run so far goes to
    ``checkpoint(partial Dataset)``;
    a stop request raises :class:`SolverFailure` whose ``.dataset`` is the run so far (status
    interrupted). ``resume_from``: such a Dataset, continued exactly (the same bits as a run
    that never stopped). A step that fails after :data:`MAX_HALVINGS` halvings raises
    :class:`SolverFailure` (status failed, ``.dataset`` the run to its last output) from the
    :class:`BrownianFailure`."""
    interval = float(t_out[1] - t_out[0])
    if not (np.isfinite(dt_max) and dt_max > 0.0):
        raise ParameterError(f"dt_max={dt_max} must be finite and > 0")
    per_out = max(1, math.ceil(interval / min(dt_max, settings.h_max) - 1e-9))
    dt = interval / per_out
    n_out = t_out.size - 1
    before = _continued(resume_from, per_out)
    resume = None if before is None else (before.states[-1], before.rng_state, (before.t.size - 1) * per_out, before.poses[-1])

    def dataset(run: BrownianRun, status: str, message: str, wall: float) -> xr.Dataset:
        if before is not None:
            run = _joined(before, run)
        steps = len(run.energies)
        # one Jacobian per Newton iteration; its residual and 18 complex-step evaluations (line-search trials not counted)
        stats = {"solver_wall_s": wall, "n_steps": steps, "n_rhs_evals": 19 * run.newton, "n_jac_evals": run.newton}
        i_out = run.t.size
        traj = Trajectory(t_out[:i_out], run.states, t_out, StepperState(i_out=i_out, h=dt, wall_s=wall), stats, status, message)
        ds = to_dataset(traj, params, grid, settings)
        ds["energy"] = (("t", "field"), np.vstack([np.full(4, np.nan), run.energies[per_out - 1 :: per_out]]),
                        {"long_name": "elastic energy per field after the step ending at t", "units": "kR_perp/L"})  # fmt: skip
        ds = ds.assign_coords(field=list(FIELDS), xyz=["x", "y", "z"], director=[1, 2, 3])
        ds["cell_frame"] = (("t", "director", "xyz"), np.swapaxes(run.poses[:, :3], 1, 2),
                            {"long_name": "directors e_i of the first cell (u = dm_0 / 2), lab components", "units": "1"})
        ds["cell_position"] = (("t", "xyz"), run.poses[:, 3],
                               {"long_name": "position of the first cell's midpoint (u = dm_0 / 2), lab components", "units": "L"})  # fmt: skip
        ds.attrs.update({"thermal_seed": int(seed), "thermal_dt": dt, "thermal_scheme": run.scheme,
                         "thermal_newton": int(run.newton), "thermal_halved": int(run.halved),
                         "thermal_rng_state": json.dumps(run.rng_state)})  # fmt: skip
        return ds

    start = time.perf_counter()

    def save(run: BrownianRun) -> None:
        if checkpoint is not None:
            checkpoint(dataset(run, INTERRUPTED, f"checkpoint at t={run.t[-1]:.6g}; resume to continue", time.perf_counter() - start))

    def stopped(run: BrownianRun, status: str, message: str) -> SolverFailure:
        """A SolverFailure of ``status`` whose ``.dataset`` is the run to its last output."""
        failure = SolverFailure(message, Trajectory(run.t, run.states, t_out, StepperState(), {}, status, message))
        failure.dataset = dataset(run, status, message, time.perf_counter() - start)
        return failure

    trackers = tracker_of(checkpoint=save, checkpoint_every=checkpoint_every, tracker=tracker)
    try:
        scheme = (scheme or DEFAULT_SCHEME) if before is None else before.scheme  # a resumed run keeps its scheme
        run = brownian(params, float(t_out[-1]), dt, params.temperature, seed, grid, n_out, y0, scheme, resume, tracker=trackers)
    except BrownianStopped as stop:
        raise stopped(stop.run, INTERRUPTED, str(stop)) from None
    except BrownianFailure as failure:
        message = f"thermal run failed: {failure} (the same seed and dt fail the same way)"
        raise stopped(failure.run, FAILED, message) from failure
    return dataset(run, COMPLETE, "ok", time.perf_counter() - start)


def _continued(ds: xr.Dataset | None, per_out: int) -> BrownianRun | None:
    """The run stored in an interrupted thermal run file, for :func:`brownian`'s resume."""
    if ds is None:
        return None
    if "thermal_rng_state" not in ds.attrs:
        raise ParameterError("this thermal run file has no generator state (written before resume existed); it cannot be resumed")
    energy = ds["energy"].values[1:]
    energies = np.full((energy.shape[0] * per_out, 4), np.nan)
    energies[per_out - 1 :: per_out] = energy  # only the frames' energies are stored
    h, Pi = ds["h"].values, ds["Pi"].values
    states = np.array([pack(h[k], Pi[k], grid_of(ds)) for k in range(ds.sizes["t"])])
    states[-1] = ds["state"].values  # exact, not rebuilt from h = e1 + w
    poses = np.concatenate([np.swapaxes(ds["cell_frame"].values, 1, 2), ds["cell_position"].values[:, None]], axis=1)
    return BrownianRun(ds["t"].values, states, energies, float(ds.attrs["thermal_dt"]),
                       float(ds.attrs["param_temperature"]), str(ds.attrs["thermal_scheme"]), int(ds.attrs["thermal_newton"]),
                       int(ds.attrs["thermal_halved"]), json.loads(ds.attrs["thermal_rng_state"]), poses)  # fmt: skip


def _joined(before: BrownianRun, after: BrownianRun) -> BrownianRun:
    """A resumed run's frames after those of the run it continues (its first frame is their last;
    energies are indexed by the step from t = 0 in both)."""
    energies = after.energies.copy()
    energies[: len(before.energies)] = before.energies
    return BrownianRun(np.concatenate([before.t, after.t[1:]]), np.concatenate([before.states, after.states[1:]]),
                       energies, after.dt, after.temperature, after.scheme,
                       before.newton + after.newton, before.halved + after.halved, after.rng_state,
                       np.concatenate([before.poses, after.poses[1:]]))  # fmt: skip
