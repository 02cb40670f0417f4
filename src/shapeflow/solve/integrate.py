"""Stiff time integration of the shape-space system: settings, output schedule, failures.

:func:`integrate` advances the interior state y of :mod:`shapeflow.model.dynamics` with the
compiled Rosenbrock stepper (:mod:`shapeflow.numerics.rodas`, RODAS5 by default) for the rod model
(:mod:`shapeflow.model.rod`) from one output time to the next, reporting to a tracker
(:mod:`shapeflow.solve.tracking`: progress, checkpoints, stop requests). A failing solver raises
:class:`SolverFailure`, which carries the trajectory computed so far.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from shapeflow.model import sbt, spectral
from shapeflow.model.coefficients import CoefficientTable, Profiles
from shapeflow.model.dynamics import (
    SHAPE_CHANNELS,
    node_velocities,
    rhs,
    shape_channel_weights,
    shape_channels_into,
)
from shapeflow.model.ends import Layout, end_table
from shapeflow.model.fields import wrap_rotation
from shapeflow.model.grid import Grid
from shapeflow.model.params import ParameterError, Params
from shapeflow.model.rod import StepRecord, rod
from shapeflow.numerics import rodas
from shapeflow.numerics.stepping import (
    FAILED,
    INTERRUPTED,
    SolverFailure,
    SolverSettings,
    StepperState,
    Trajectory,
)
from shapeflow.solve.tracking import Tracker, tracker_of

FIELD_NAMES = ("h1-1", "h2", "h3", "Pi1", "Pi2", "Pi3")


def _worst(values: np.ndarray, grid: Grid, first: int = 1) -> str:
    """Name, node and value of the largest-magnitude (or first non-finite) entry of a state-like vector."""
    score = np.where(np.isfinite(values), np.abs(values), np.inf)
    idx = int(np.argmax(score))
    node = idx // 6 + first
    return f"{FIELD_NAMES[idx % 6]} at node {node} (u={grid.u[node]:.4g}): {values[idx]:.3g}"


def _diagnosis(status: int, t: float, h: float, y: np.ndarray, f: np.ndarray, grid: Grid, first: int = 1) -> str:
    return (
        f"solver failed at t={t:.6g} (last step h={h:.3g}): {rodas.STATUS_TEXT[status]}; "
        f"worst rate {_worst(f, grid, first)}; worst field {_worst(y, grid, first)}"
    )


def _validity(y: np.ndarray, settings: SolverSettings, grid: Grid, first: int = 1) -> str | None:
    """A message if the strain |h - e1| exceeds ``settings.max_strain`` (outside the model's validity);
    y: the node blocks (without a base frame's block) of a state, or of several (k, n)."""
    if np.max(np.abs(y.reshape(-1, 6)[:, :3])) <= settings.max_strain:  # only the strain fields h - e1 count (NaN: not <=)
        return None
    strain = y.reshape(-1, 6).copy()
    strain[:, 3:] = 0.0
    return f"the state left the model's validity (strain |h - e1| > max_strain={settings.max_strain:g}): {_worst(strain.reshape(-1), grid, first)}"


def _check_valid(
    y: np.ndarray, where: str, settings: SolverSettings, layout: Layout, grid: Grid, partial: Callable[..., Trajectory]
) -> None:
    """Stop the run as failed (the frames so far kept) if the state y is outside the model's validity;
    ``where`` ("t=..." and more) goes into the message. Checked at every output, and at the pauses
    between outputs so that the stepper does not grind on to its step-size floor."""
    invalid = _validity(layout.shape_part(y), settings, grid, layout.first)
    if invalid is not None:
        raise SolverFailure(*_failure(partial, FAILED, f"solver stopped at {where}: {invalid}"))


def _model(table: CoefficientTable, grid: Grid, t: float, params: Params | None, channels: bool = True):
    """The compiled model of ``grid``'s discretisation: the finite-volume rod or the spectral one."""
    if grid.spectral:
        return spectral.spectral(table, grid, t, params, channels)
    return rod(table, grid, t, params, channels)


def _rate(model, y: np.ndarray, grid: Grid) -> np.ndarray:
    """dy/dt of the model at y (compiled), with its coefficients now."""
    if grid.spectral:
        return spectral.evaluate(y, model.coef, grid)
    return rhs(y, model.coef, grid.dm, grid.dn, model.ends)


def _workspace(y: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stepper's linearisation workspace: 6 x 6 blocks, or the spectral model's one dense block."""
    return rodas.workspace(y.size, y.size if grid.spectral else rodas.BLOCK)


@functools.cache
def _warm_up(discretisation: str = "finite-volume") -> None:
    """Compile (or load from numba's cache) the stepper on a tiny problem, so that the timed
    integration (``solver_wall_s``) excludes compilation."""
    grid = Grid(8, discretisation=discretisation)
    coef = Params(alpha=1.0).coefficients(grid.n + 1)
    y = np.full(grid.n_unknowns, 1e-6)
    stats = np.zeros(rodas.N_STATS, dtype=np.int64)
    tables = (CoefficientTable(coef), Profiles({"alpha": "1 + t"}).table(Params(), grid, 1.0, n_knots=3))
    for table in tables[:1] if grid.spectral else tables:
        model = _model(table, grid, 0.0, None)
        f = _rate(model, y, grid)
        for p in (0,) if grid.spectral else (0, 1):
            rodas.advance(
                model, y.copy(), f.copy(), 0.0, 1e-6, 1e-5, 1e-5, 1e-6, 1e-9, math.inf, 1e-14, 100, stats,
                np.zeros(2), *StepRecord(4).buffers(), np.ones((p, y.size)), False, 0, *_method(rodas.RODAS4, rodas.EVERY_STEP),
                *_workspace(y, grid),
            )  # fmt: skip


def _method(tableau: rodas.Tableau, reuse: rodas.Reuse) -> tuple:
    """The trailing arguments of :func:`shapeflow.numerics.rodas.advance` for a method and its
    Jacobian policy."""
    t = tableau
    return (t.gamma, t.a, t.C, t.c, t.d, t.embedded + 1, t.b, t.e, *reuse)


def _method_text(tableau: rodas.Tableau, dense: bool = False) -> str:
    kind = "Rosenbrock" if tableau.w_order < 2 else f"Rosenbrock-W (W-order {tableau.w_order})"
    jacobian = "exact dense Jacobian (spectral)" if dense else "analytic block-tridiagonal Jacobian"
    return f"{tableau.name} ({kind} {tableau.order}({tableau.embedded}), {jacobian})"


def _stats(state: StepperState, t: float, tableau: rodas.Tableau, reuse: rodas.Reuse, dense: bool = False) -> dict[str, object]:
    st = state.stats
    return {
        "solver_wall_s": state.wall_s,
        "n_steps": int(st[rodas.S_STEPS]),
        "n_rejected": int(st[rodas.S_REJECT]),
        "n_rhs_evals": int(st[rodas.S_RHS]),
        "n_jac_evals": int(st[rodas.S_JAC]),
        "n_lu": int(st[rodas.S_LU]),
        "n_solves": int(st[rodas.S_SOLVE]),
        "n_factor_reused": int(st[rodas.S_REUSED]),
        "last_step": state.h,
        "t_reached": t,
        "method": _method_text(tableau, dense),
        "jacobian_reuse": reuse.describe(),
    }


#: Wall time [s] between polls of should_stop and progress reports (at the stepper's returns).
POLL_S = 0.2
#: Unknowns x accepted steps per return of the compiled stepper to Python (at most 256 and at
#: least 8 steps): the returns, and the validity checks made at each, fall on step counts that
#: depend on the problem only, so that where a run leaves the model's validity between outputs
#: does not depend on the machine's speed (a wall-clock pacing made a failing sweep point's record
#: differ between a loaded process and an idle one). About 50 ms a return at N = 100.
STEP_BUDGET = 150_000


def step_limit(n: int) -> int:
    """Accepted steps per call of the compiled stepper for a state of n unknowns (:data:`STEP_BUDGET`)."""
    return int(min(256, max(8, STEP_BUDGET // max(n, 1))))


def _dense_loop(
    model: object, y: np.ndarray, f: np.ndarray, t_out: np.ndarray, Y: np.ndarray, state: StepperState, record: StepRecord,
    settings: SolverSettings, method: tuple, lin: tuple[np.ndarray, ...], tracker: Tracker, layout: Layout, grid: Grid,
    partial: Callable[..., Trajectory],
) -> float:  # fmt: skip
    """:func:`integrate`'s loop with dense output: the compiled :func:`shapeflow.numerics.rodas.advance_dense`
    fills Y's frames, returning every ``settings.chunk`` frames or ~``POLL_S`` of wall time; each
    batch of frames is checked, then reported to the tracker, then stop requests are polled. The
    partial trajectories (checkpoints, stops) are the run as of its last frame: the stepper's
    snapshot there, with the ends of its last two steps (``StepperState.t_step``, ``step``: the run
    file's ``stepper_step``), from where a resume continues to the bit; a resumed run starts from
    them. Returns the time reached."""
    kept, prev = lin[2], lin[3]
    ends_t, ends = np.empty(3), np.empty((6, y.size))
    t = float(t_out[state.i_out - 1])
    if state.t_step is not None:  # resumed ahead of the last frame: the last two steps' ends, in time order
        k = len(state.t_step)
        for r in range(k - 1):  # the workspace holds the starts, the latest first
            kept[3 + r] = state.t_step[k - 2 - r]
            prev[2 * r : 2 * r + 2] = state.step[2 * (k - 2 - r) : 2 * (k - 1 - r)]
        y[:], f[:], t = state.step[-2], state.step[-1], state.t_step[-1]
    snap = np.concatenate([[state.h, *state.ctrl, len(record)], state.stats]).astype(float)  # as of the last frame
    i_out, limit, last_poll, ends_k = np.array([state.i_out]), step_limit(y.size), time.perf_counter(), [0]

    def as_of_last_frame(status: str, message: str) -> Trajectory:
        rows = int(snap[rodas.SNAP_REC])
        step = None if state.step is None else state.step.copy()
        stepper = StepperState(state.i_out, float(snap[rodas.SNAP_H]), snap[rodas.SNAP_CTRL : rodas.SNAP_CTRL + 2].copy(),
                               snap[rodas.SNAP_STATS :].astype(np.int64), state.wall_s, state.t_step, step)  # fmt: skip
        return partial(status, message, stepper, record.upto(float(record.t[rows - 1])))

    def step(limit: int) -> tuple[int, float, float]:
        status, t_new, h, ends_k[0] = rodas.advance_dense(
            model, y, f, t, state.h, t_out, i_out, Y, ends_t, ends, snap, settings.chunk, settings.rtol, settings.atol,
            settings.h_max, settings.h_min, settings.max_steps, state.stats, state.ctrl, *record.buffers(), limit, *method, *lin,
        )  # fmt: skip
        return status, t_new, h

    while state.i_out < t_out.size:
        start = time.perf_counter()
        if record.full:
            record.grow()
        status, t, state.h = step(limit)
        state.wall_s += time.perf_counter() - start
        made = int(i_out[0]) > state.i_out
        if made:
            _frames_done(Y, state, int(i_out[0]), t_out, ends_t, ends, ends_k[0], settings, layout, grid, tracker, as_of_last_frame)
        if status not in (rodas.OK, rodas.PAUSED, rodas.RECORD_FULL):
            shape_y, shape_f = layout.shape_part(y), layout.shape_part(f)
            raise SolverFailure(*_failure(partial, FAILED, _diagnosis(status, t, state.h, shape_y, shape_f, grid, layout.first)))
        if status == rodas.PAUSED:  # at step counts of the problem's, not the clock's
            _check_valid(y, f"t={t:.6g} (last step h={state.h:.3g}), between outputs", settings, layout, grid, as_of_last_frame)
        if status == rodas.PAUSED and time.perf_counter() - last_poll >= POLL_S:
            tracker.on_pause(t)
        elif not made:
            continue
        last_poll = time.perf_counter()
        reason = tracker.should_stop()
        if reason is not None and state.i_out < t_out.size:  # back to the last frame, from where a resume continues
            raise SolverFailure(*_failure(as_of_last_frame, INTERRUPTED, f"run interrupted at t={t_out[state.i_out - 1]:.6g} ({reason})"))
    return t


def _frames_done(
    Y: np.ndarray, state: StepperState, done: int, t_out: np.ndarray, ends_t: np.ndarray, ends: np.ndarray, k: int,
    settings: SolverSettings, layout: Layout, grid: Grid, tracker: Tracker, partial: Callable[[str, str], Trajectory],
) -> None:  # fmt: skip
    """A dense batch of frames, state.i_out .. done - 1: checked (the run fails at the first invalid
    one, the frames before it kept), then the stepper state's view of the last steps (none if the
    last frame is a step end), then each reported to the tracker."""
    first = state.i_out
    if _validity(layout.shape_part(Y[first:done]), settings, grid, layout.first) is not None:
        for i in range(first, done):
            state.i_out = i  # the frames before the first invalid one are kept
            _check_valid(Y[i], f"t={t_out[i]:.6g}", settings, layout, grid, partial)
    at_step_end = ends_t[k - 1] == t_out[done - 1]
    state.t_step = None if at_step_end else tuple(ends_t[:k].tolist())
    state.step = None if at_step_end else ends[: 2 * k]
    state.i_out = done
    for i in range(first, done):
        tracker.on_output(float(t_out[i]), i + 1, t_out.size, partial)


def _record_entry(y: np.ndarray, f: np.ndarray, coef: np.ndarray, grid: Grid, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """(v, Omega) at u = 0 and the shape channels with rates of state y (rate f): a record row."""
    v, Omega = spectral.node_velocities(y, coef, grid) if grid.spectral else node_velocities(y, coef, grid, end_table(params))
    G = np.empty(2 * len(SHAPE_CHANNELS))
    shape_channels_into(y, f, shape_channel_weights(grid, params), G)
    return np.concatenate([v[0], Omega[0]]), G


def integrate(
    params: Params,
    grid: Grid,
    y0: np.ndarray,
    t_out: np.ndarray,
    settings: SolverSettings = SolverSettings(),
    progress: Callable[[float], None] | None = None,
    table: CoefficientTable | None = None,
    resume: tuple[np.ndarray, StepperState, StepRecord] | None = None,
    checkpoint: Callable[[Trajectory], None] | None = None,
    checkpoint_every: float | None = None,
    should_stop: Callable[[], str | None] | None = None,
    tracker: Tracker | None = None,
    reuse: rodas.Reuse | None = None,
) -> Trajectory:
    """Integrate from y0 at t_out[0] and return the states at all of ``t_out``.

    table: per-node, possibly time-dependent coefficients (default: uniform, from ``params``;
    see :mod:`shapeflow.model.coefficients`). resume: frames done (i_out, 6 (N-1)), the stepper
    state and the step record of an earlier partial run, continued exactly.
    tracker: watches the run (:class:`shapeflow.solve.tracking.Tracker`: progress, checkpoints,
    stop requests), polled after each output and, between outputs, whenever ``POLL_S`` seconds of
    wall time have passed since the last poll (the stepper returns to Python that often); a stop
    request stops the run, which is returned as of its last output (exactly resumable). The hooks
    progress(t), checkpoint(partial trajectory) at the first output at or after every multiple of
    ``checkpoint_every`` [T] and should_stop() -> reason or None are adapted to trackers
    (:func:`shapeflow.solve.tracking.tracker_of`) and join ``tracker``. reuse: when to make a
    new Jacobian and factorisation (default: the method's, :func:`shapeflow.numerics.rodas.default_reuse`;
    for measurements); a W-method keeps them across outputs, and a resumed run makes them anew, so
    that it continues a W-method run to the tolerance rather than bit for bit (a RODAS method's
    resume is exact), except with flow or gravity, where they are made anew at every output (the
    W-method is then the default, and its resume exact). Raises
    :class:`SolverFailure` (carrying the partial trajectory) when the stepper fails, the state
    leaves the model's validity, or the run is stopped. With ``params.hydro == 'sbt'`` the run is
    scipy's BDF with a dense Jacobian instead (``_integrate_sbt``; docs/theory.md, "Slender-body theory in the integrator").
    """
    t_out = np.asarray(t_out, dtype=float)
    if t_out.ndim != 1 or t_out.size < 2 or np.any(np.diff(t_out) <= 0):
        raise ParameterError("output times must be a strictly increasing 1-D array of >= 2 values")
    tracker = tracker_of(progress, checkpoint, checkpoint_every, should_stop, settings.chunk, tracker)
    table = CoefficientTable(params.coefficients(grid.n + 1)) if table is None else table
    if params.hydro == "sbt":
        with _one_blas_thread():
            return _integrate_sbt(params, grid, y0, t_out, settings, table, resume, tracker)
    layout = Layout.of(grid, params)
    n_unknowns = layout.n_unknowns
    Y = np.full((t_out.size, n_unknowns), np.nan)
    if resume is None:
        y = np.array(y0, dtype=float, copy=True)
        if y.shape != (n_unknowns,):
            raise ParameterError(f"initial state has shape {y.shape}; expected ({n_unknowns},) for these ends")
        Y[0] = y
        state = StepperState(h=float(settings.h0))
        state.stats[rodas.S_RHS] = 1
        record = StepRecord()
    else:
        done, state, record = resume
        Y[: state.i_out] = done
        y = Y[state.i_out - 1].copy()
    _warm_up(grid.discretisation)
    tableau = rodas.ALL_METHODS[settings.method]
    reuse = rodas.default_reuse(tableau) if reuse is None else reuse
    method = _method(tableau, reuse)
    t = float(t_out[state.i_out - 1])
    model = _model(table, grid, t, params)  # its coefficients: a working copy the stepper rewrites
    f = _rate(model, y, grid)
    if resume is None:
        record.append(t, *_record_entry(y, f, model.coef, grid, params))
    tracker.on_start(t)
    no_tangent, limit, lin = np.empty((0, y.size)), step_limit(y.size), _workspace(y, grid)
    last_poll = time.perf_counter()

    def partial(status: str, message: str, stepper: StepperState | None = None, rec: StepRecord | None = None) -> Trajectory:
        """The run so far (as of ``stepper`` and ``rec``, default the live ones)."""
        at, i = stepper or state, state.i_out
        t_reached = t if stepper is None else float(t_out[i - 1])
        return Trajectory(t_out[:i].copy(), Y[:i].copy(), t_out, at, _stats(at, t_reached, tableau, reuse, grid.spectral), status, message,
                          record if rec is None else rec)  # fmt: skip

    if settings.dense_output and not layout.base:  # (a base frame's rotation vector is wrapped at every frame)
        t = _dense_loop(model, y, f, t_out, Y, state, record, settings, method, lin, tracker, layout, grid, partial)
        return Trajectory(t_out.copy(), Y, t_out, state, _stats(state, t, tableau, reuse, grid.spectral), record=record)

    def step(limit: int) -> tuple[int, float, float]:
        t_stop = float(t_out[state.i_out])
        return rodas.advance(
            model, y, f, t, state.h, t_stop, t_stop, settings.rtol, settings.atol, settings.h_max, settings.h_min,
            settings.max_steps, state.stats, state.ctrl, *record.buffers(), no_tangent, False, limit, *method, *lin,
        )  # fmt: skip

    while state.i_out < t_out.size:
        start = time.perf_counter()
        at_output = (state.h, state.ctrl.copy(), state.stats.copy(), len(record))
        if params.has_fields:  # a W-method's Jacobian made anew at each output: resumes continue bit for bit
            lin[2][0] = 0.0
        status = rodas.PAUSED
        while status in (rodas.RECORD_FULL, rodas.PAUSED):
            if record.full:
                record.grow()
            status, t, state.h = step(limit)
            if status == rodas.PAUSED:  # at step counts of the problem's, not the clock's
                _check_valid(y, f"t={t:.6g} (last step h={state.h:.3g}), between outputs", settings, layout, grid, partial)
            if status == rodas.PAUSED and time.perf_counter() - last_poll >= POLL_S:
                last_poll = time.perf_counter()
                tracker.on_pause(t)
                reason = tracker.should_stop()
                if reason is not None:  # back to the last output, from where a resume continues (exactly: see integrate)
                    state.wall_s += time.perf_counter() - start
                    state.h, state.ctrl, state.stats = at_output[0], at_output[1], at_output[2]
                    record.truncate(at_output[3])
                    t = float(t_out[state.i_out - 1])
                    raise SolverFailure(*_failure(partial, INTERRUPTED, f"run interrupted at t={t:.6g} ({reason})"))
        state.wall_s += time.perf_counter() - start
        if status != rodas.OK:
            shape_y, shape_f = layout.shape_part(y), layout.shape_part(f)
            raise SolverFailure(*_failure(partial, FAILED, _diagnosis(status, t, state.h, shape_y, shape_f, grid, layout.first)))
        _check_valid(y, f"t={t:.6g}", settings, layout, grid, partial)
        if layout.base and wrap_rotation(y[3:6]):  # between steps: the same pose, |theta| <= pi
            f[:] = rhs(y, model.coef, grid.dm, grid.dn, model.ends)
        Y[state.i_out] = y
        state.i_out += 1
        tracker.on_output(t, state.i_out, t_out.size, partial)
        reason = tracker.should_stop()
        last_poll = time.perf_counter()
        if reason is not None and state.i_out < t_out.size:
            raise SolverFailure(*_failure(partial, INTERRUPTED, f"run interrupted at t={t:.6g} ({reason})"))
    return Trajectory(t_out.copy(), Y, t_out, state, _stats(state, t, tableau, reuse, grid.spectral), record=record)


def tangent_flow(
    params: Params,
    grid: Grid,
    y0: np.ndarray,
    times: np.ndarray,
    W: np.ndarray,
    settings: SolverSettings = SolverSettings(),
    table: CoefficientTable | None = None,
    tangent_error: bool = False,
    reuse: rodas.Reuse | None = None,
) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
    """Integrate the trajectory from y0 at times[0] together with the tangent vectors W (p, 6 (N-1))
    of the variational equation w' = J(y) w, by the same Rosenbrock method (exact analytic
    Jacobian; :func:`shapeflow.numerics.rodas.advance`). Yields (t, y, W) at each of times[1:]; the caller
    may rescale or orthonormalise W in place before the next. Step sizes follow y alone (the
    trajectory is then that of a plain run), or y and w if ``tangent_error``. A W-method keeps the
    augmented Jacobian [[J, 0], [J'(y)[w], J]] over steps as it keeps J (its order holds for any
    matrix); reuse as for :func:`integrate`. Raises
    :class:`SolverFailure` if the stepper fails."""
    if grid.spectral:
        raise ParameterError("tangent vectors (Lyapunov exponents) need discretisation='finite-volume'; the spectral model has no J'(y)[w]")
    if params.has_fields:
        raise ParameterError(
            "the variational equation needs the exact Jacobian; with flow/gravity the stepper's leaves out the "
            "fields' pose terms (docs/theory.md, 'Flows and gravity'): not available"
        )
    times = np.asarray(times, dtype=float)
    if params.hydro != "local":
        raise ParameterError(f"tangent vectors need hydro='local' (the Rosenbrock stepper's exact Jacobian); got hydro={params.hydro!r}")
    table = CoefficientTable(params.coefficients(grid.n + 1)) if table is None else table
    y = np.array(y0, dtype=float, copy=True)
    if W.ndim != 2 or W.shape[1] != y.size or not W.flags.c_contiguous:
        raise ParameterError(f"tangent vectors must be a C-contiguous array (p, {y.size}); got {W.shape}")
    _warm_up()
    tableau = rodas.ALL_METHODS[settings.method]
    reuse = rodas.default_reuse(tableau) if reuse is None else reuse
    t, state = float(times[0]), StepperState(h=float(settings.h0))
    model = rod(table, grid, t, params, channels=False)
    f = rhs(y, model.coef, grid.dm, grid.dn, model.ends)
    no_record, lin = StepRecord(0).buffers(), rodas.workspace(y.size)
    for k in range(1, times.size):
        status, t, state.h = rodas.advance(
            model, y, f, t, state.h, float(times[k]), float(times[k]), settings.rtol, settings.atol, settings.h_max, settings.h_min,
            settings.max_steps, state.stats, state.ctrl, *no_record, W, tangent_error, 0, *_method(tableau, reuse),
            *lin,
        )  # fmt: skip
        if status != rodas.OK:
            message = _diagnosis(status, t, state.h, y, f, grid, Layout.of(grid, params).first)
            stopped = Trajectory(np.array([t]), y[None].copy(), times, state, _stats(state, t, tableau, reuse), FAILED, message)
            raise SolverFailure(message, stopped)
        yield t, y, W


def _failure(partial: Callable[[str, str], Trajectory], status: str, message: str) -> tuple[str, Trajectory]:
    return message, partial(status, message)


# ----------------------------------------------------------------------------
# Slender-body drag (docs/theory.md, "Slender-body theory in the integrator"): the
# mobility couples all nodes, so the Jacobian is dense; BDF reuses it and its LU
# over many steps, where the Rosenbrock methods need more LUs (the measurements).
# ----------------------------------------------------------------------------

SBT_METHOD = "BDF (scipy, orders 1-5, dense output), analytic dense Jacobian, dense LU"
#: Thread-count setters of the OpenBLAS builds that numpy and scipy bundle (as threadpoolctl finds them).
_BLAS_THREADS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads")


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    """Run the dense LU of the SBT path on one BLAS thread: on the shared 2-core machine a
    multithreaded OpenBLAS spun on the 174 x 174 solves of N = 30 (solver 16 s against 0.43 s)."""
    setters, getters = [], []
    maps = Path("/proc/self/maps")
    loaded = {line.split()[-1] for line in maps.read_text().splitlines() if "openblas" in line} if maps.exists() else set()
    for path in sorted(loaded):
        lib = ctypes.CDLL(path)
        for name in _BLAS_THREADS:
            if hasattr(lib, name) and hasattr(lib, name.replace("set", "get")):
                setters.append(getattr(lib, name))
                getters.append(getattr(lib, name.replace("set", "get")))
                break
    saved = [get() for get in getters]
    for set_threads in setters:
        set_threads(1)
    try:
        yield
    finally:
        for set_threads, n in zip(setters, saved):
            set_threads(n)


def _integrate_sbt(
    params: Params,
    grid: Grid,
    y0: np.ndarray,
    t_out: np.ndarray,
    settings: SolverSettings,
    table: CoefficientTable,
    resume: tuple[np.ndarray, StepperState, StepRecord] | None,
    tracker: Tracker,
) -> Trajectory:
    """:func:`integrate` for ``params.hydro == 'sbt'``: scipy's BDF on the model of
    :mod:`shapeflow.model.sbt` with its analytic dense Jacobian (:func:`shapeflow.model.sbt.timed_jacobian`), frames from BDF's dense output, the
    step record after every accepted step. A resumed run restarts BDF at its last frame, and so does a
    run with a base frame (flow or gravity) at an output where its rotation vector is wrapped to
    |theta| <= pi (:func:`shapeflow.model.fields.wrap_rotation`)."""
    model = sbt.slender(table, grid, float(t_out[0]), params)
    layout = Layout.of(grid, params)
    n = 6 * model.n_blocks
    Y = np.full((t_out.size, n), np.nan)
    if resume is None:
        state, record, y = StepperState(h=float(settings.h0)), StepRecord(), np.array(y0, dtype=float, copy=True)
        if y.shape != (n,):
            raise ParameterError(f"initial state has shape {y.shape}; expected ({n},) for these ends")
        Y[0] = y
    else:
        done, state, record = resume
        Y[: state.i_out] = done
        y = Y[state.i_out - 1].copy()
    t = float(t_out[state.i_out - 1])
    fun = sbt.timed_rate(model)
    sbt.warm_up()  # compiles (or loads) the kernels before the clock starts
    # the record up to the restart (a file of an older version may hold BDF's steps past its last
    # frame), then an entry at it: strictly increasing times across the resume
    record.truncate(int(np.searchsorted(record.t, t, side="right")))
    if len(record) == 0 or record.t[-1] < t:
        record.append(t, *sbt.record_entry(model, y, fun(t, y)))
    tracker.on_start(t)
    start = last_poll = time.perf_counter()
    solver = _SbtSolver(model, t, y, float(t_out[-1]), settings, state)

    def partial(status: str, message: str) -> Trajectory:
        i = state.i_out  # resumable from the last frame: the record ends there too (BDF steps past it)
        return Trajectory(t_out[:i].copy(), Y[:i].copy(), t_out, state, solver.stats(), status, message, record.upto(t_out[i - 1]))

    while state.i_out < t_out.size:
        message = solver.bdf.step()
        state.stats[rodas.S_STEPS] += 1
        bdf = solver.bdf
        if time.perf_counter() - last_poll >= POLL_S:  # between outputs too, as the Rosenbrock path
            last_poll = time.perf_counter()
            tracker.on_pause(float(bdf.t))
            reason = tracker.should_stop()
            if reason is not None:  # back to the last output, from where a resume continues
                state.wall_s += time.perf_counter() - start
                last = float(t_out[state.i_out - 1])
                raise SolverFailure(*_failure(partial, INTERRUPTED, f"run interrupted at t={last:.6g} ({reason})"))
        if bdf.status == "failed" or state.stats[rodas.S_STEPS] >= settings.max_steps:
            state.wall_s += time.perf_counter() - start
            why = f"BDF failed: {message}" if bdf.status == "failed" else f"the step budget (max_steps={settings.max_steps}) was exhausted"
            raise SolverFailure(*_failure(partial, FAILED, f"solver failed at t={bdf.t:.6g}: {why}"))
        record.append(bdf.t, *sbt.record_entry(model, bdf.y, fun(bdf.t, bdf.y)))
        if not np.all(np.isfinite(bdf.y)):
            raise SolverFailure(*_failure(partial, FAILED, f"solver failed at t={bdf.t:.6g}: the solution became non-finite"))
        dense = bdf.dense_output()
        while state.i_out < t_out.size and t_out[state.i_out] <= bdf.t:
            i = state.i_out
            Y[i] = dense(t_out[i]) if t_out[i] < bdf.t else bdf.y
            _check_valid(Y[i], f"t={t_out[i]:.6g}", settings, layout, grid, partial)
            wrapped = layout.base and wrap_rotation(Y[i, 3:6])  # the same pose, |theta| <= pi
            state.i_out += 1
            state.wall_s += time.perf_counter() - start
            start = time.perf_counter()
            tracker.on_output(float(t_out[i]), state.i_out, t_out.size, partial)
            reason = tracker.should_stop()
            if reason is not None and state.i_out < t_out.size:
                raise SolverFailure(*_failure(partial, INTERRUPTED, f"run interrupted at t={t_out[i]:.6g} ({reason})"))
            if wrapped and state.i_out < t_out.size:  # BDF's history holds the unwrapped theta
                solver.restart(float(t_out[i]), Y[i])
                break
        state.h = float(solver.bdf.h_abs)
    state.wall_s += time.perf_counter() - start
    return Trajectory(t_out.copy(), Y, t_out, state, solver.stats(), record=record)


class _SbtSolver:
    """scipy's BDF on the SBT model from (t, y) to t_end, restartable; its evaluation counts
    accumulate in ``state.stats`` over the restarts (and over a resumed run's earlier part)."""

    def __init__(self, model: sbt.Slender, t: float, y: np.ndarray, t_end: float, settings: SolverSettings, state: StepperState):
        self.t_end, self.settings, self.state = t_end, settings, state
        self.fun, self.jac = sbt.timed_rate(model), sbt.timed_jacobian(model)
        self.done = state.stats[list(_SBT_COUNTS)].copy()  # the counts of the solvers before this one
        self.bdf = self._new(t, y)

    def _new(self, t: float, y: np.ndarray):
        from scipy.integrate import BDF

        s = self.settings
        return BDF(self.fun, t, y, self.t_end, jac=self.jac, rtol=s.rtol, atol=s.atol, max_step=s.h_max,
                   first_step=min(s.h0, self.t_end - t))  # fmt: skip

    def restart(self, t: float, y: np.ndarray) -> None:
        """A new BDF from (t, y), the counts so far kept."""
        self.stats()
        self.done = self.state.stats[list(_SBT_COUNTS)].copy()
        self.bdf = self._new(t, y)

    def stats(self) -> dict[str, object]:
        """The run's statistics (keys as :func:`_stats`)."""
        return _sbt_stats(self.state, self.bdf, self.done)


#: The counters of ``StepperState.stats`` that an SBT run fills from BDF's own (nfev, njev, nlu).
_SBT_COUNTS = (rodas.S_RHS, rodas.S_JAC, rodas.S_LU)


def _sbt_stats(state: StepperState, solver, done: np.ndarray) -> dict[str, object]:
    """The statistics of an SBT run (keys as :func:`_stats`): this BDF's own evaluation counts added
    to ``done``, those of the solvers before it (restarts, a resumed run's earlier part)."""
    st = state.stats
    st[list(_SBT_COUNTS)] = done + np.array([solver.nfev, solver.njev, solver.nlu])
    return {
        "solver_wall_s": state.wall_s, "n_steps": int(st[rodas.S_STEPS]), "n_rejected": 0,
        "n_rhs_evals": int(st[rodas.S_RHS]), "n_jac_evals": int(st[rodas.S_JAC]), "n_lu": int(st[rodas.S_LU]), "n_solves": 0,
        "last_step": float(solver.h_abs), "t_reached": float(solver.t), "method": SBT_METHOD,
    }  # fmt: skip
