"""Stiff time integration of the shape-space system: settings, output schedule, failures.

:func:`integrate` advances the interior state y of :mod:`shapeflow.dynamics` with the
compiled Rosenbrock stepper (:mod:`shapeflow.rodas`, RODAS5 by default) from one output time to the next,
calling an optional ``progress(t)`` every ``chunk`` outputs. A failing solver raises
:class:`SolverFailure`, which carries the trajectory computed so far.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from . import rodas
from .coefficients import CoefficientTable, Profiles
from .dynamics import node_velocities, rhs
from .grid import Grid
from .model import ParameterError, Params


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name}={value!r} is not a number")
    return float(value)


def _count(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or value != value:
        raise ParameterError(f"{name}={value!r} must be an integer >= 1")
    if not (math.isfinite(value) and int(value) == value and value >= 1):
        raise ParameterError(f"{name}={value!r} must be an integer >= 1")
    return int(value)


@dataclass(frozen=True)
class SolverSettings:
    """Time-integration settings (times in T = gT L^4 / kR_perp).

    rtol, atol: local error tolerances (per component: atol + rtol max(|y_n|, |y_n+1|), RMS norm).
    h0: first step; h_max: largest step (default: no limit); h_min: step-collapse limit.
    max_steps: step budget (accepted + rejected) for the whole run.
    max_strain: largest |h - e1| component accepted at an output (beyond it the harmonic
        elasticity of the model is meaningless and the run stops as failed).
    chunk: outputs between progress reports.
    method: the Rosenbrock method, one of :data:`shapeflow.rodas.METHODS`.
    """

    rtol: float = 1e-6
    atol: float = 1e-9
    h0: float = 1e-7
    h_max: float = math.inf
    h_min: float = 1e-14
    max_steps: int = 5_000_000
    max_strain: float = 0.5
    chunk: int = 20
    method: str = "rodas5"

    def __post_init__(self) -> None:
        for name in ("rtol", "atol", "h0", "h_max", "h_min", "max_strain"):
            object.__setattr__(self, name, _real(name, getattr(self, name)))
        for name in ("max_steps", "chunk"):
            object.__setattr__(self, name, _count(name, getattr(self, name)))
        if not (np.isfinite(self.rtol) and 1e-13 <= self.rtol <= 1e-1):
            raise ParameterError(f"rtol={self.rtol} must be in [1e-13, 0.1]")
        if not (np.isfinite(self.atol) and 0.0 < self.atol <= 1.0):
            raise ParameterError(f"atol={self.atol} must be in (0, 1]")
        if not (np.isfinite(self.h0) and self.h0 > 0):
            raise ParameterError(f"h0={self.h0} must be finite and > 0")
        if not (self.h_max > 0):
            raise ParameterError(f"h_max={self.h_max} must be > 0")
        if not (np.isfinite(self.h_min) and 0 < self.h_min < self.h0):
            raise ParameterError(f"h_min={self.h_min} must be in (0, h0={self.h0})")
        if self.method not in rodas.METHODS:
            raise ParameterError(f"method={self.method!r} is not known; allowed: {', '.join(rodas.METHODS)}")
        if not (np.isfinite(self.max_strain) and self.max_strain > 0):
            raise ParameterError(f"max_strain={self.max_strain} must be finite and > 0")

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass
class StepperState:
    """What the stepper needs to continue a run exactly where it stopped.

    i_out: number of output frames done; h: proposed next step; ctrl (2,): step-size
    controller memory; stats (rodas.N_STATS,) int64 counters; wall_s: integration time so far.
    """

    i_out: int = 1
    h: float = 0.0
    ctrl: np.ndarray = field(default_factory=lambda: np.zeros(2))
    stats: np.ndarray = field(default_factory=lambda: np.zeros(rodas.N_STATS, dtype=np.int64))
    wall_s: float = 0.0

    def as_dict(self) -> dict[str, object]:
        return {"i_out": self.i_out, "h": self.h, "ctrl": self.ctrl.tolist(), "stats": self.stats.tolist(), "wall_s": self.wall_s}

    @classmethod
    def from_dict(cls, d: dict) -> "StepperState":
        return cls(int(d["i_out"]), float(d["h"]), np.array(d["ctrl"], float), np.array(d["stats"], np.int64), float(d["wall_s"]))


class StepRecord:
    """The solver's own record of the rod's base: t and (v, Omega) at u = 0 after every accepted
    step (exact, not interpolated), for reconstructing the rigid motion between saved frames.
    Grows as needed; ``t`` (k,), ``V`` (k, 6) are the entries so far."""

    def __init__(self, capacity: int = 4096, t: np.ndarray | None = None, V: np.ndarray | None = None):
        k = 0 if t is None else len(t)
        self._t = np.empty(max(capacity, 2 * k))
        self._V = np.empty((self._t.size, 6))
        self._n = np.array([k], dtype=np.int64)
        if k:
            self._t[:k], self._V[:k] = t, V

    def append(self, t: float, V: np.ndarray) -> None:
        if self.full:
            self.grow()
        self._t[self._n[0]], self._V[self._n[0]] = t, V
        self._n[0] += 1

    def grow(self) -> None:
        k = int(self._n[0])
        t, V = self._t[:k], self._V[:k]
        self._t = np.empty(2 * self._t.size)
        self._V = np.empty((self._t.size, 6))
        self._t[:k], self._V[:k] = t, V

    @property
    def full(self) -> bool:
        return int(self._n[0]) == self._t.size

    def buffers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rec_t, rec_v, rec_n) for :func:`shapeflow.rodas.advance`."""
        return self._t, self._V, self._n

    @property
    def t(self) -> np.ndarray:
        return self._t[: self._n[0]].copy()

    @property
    def V(self) -> np.ndarray:
        return self._V[: self._n[0]].copy()


#: Run status values: finished, stopped by the solver, stopped by a signal or a caller.
COMPLETE, FAILED, INTERRUPTED = "complete", "failed", "interrupted"


@dataclass
class Trajectory:
    """States Y (n_t, 6 (N-1)) at times t (n_t,) of the schedule ``t_out``, with solver statistics.

    For a run that stopped early (``status`` failed or interrupted) t and Y hold the frames
    done so far and ``stepper`` the state to resume from.
    """

    t: np.ndarray
    Y: np.ndarray
    t_out: np.ndarray
    stepper: StepperState
    stats: dict[str, object] = field(default_factory=dict)
    status: str = COMPLETE
    message: str = "ok"
    record: "StepRecord | None" = None

    @property
    def complete(self) -> bool:
        return self.status == COMPLETE


class SolverFailure(RuntimeError):
    """The run stopped before t_end; ``.trajectory`` holds what was computed
    (``trajectory.status`` says whether the solver failed or the run was interrupted)."""

    def __init__(self, message: str, trajectory: Trajectory):
        super().__init__(message)
        self.trajectory = trajectory


def output_times(t_end: float, n_out: int | None = None, dt_out: float | None = None) -> np.ndarray:
    """Output schedule on [0, t_end]: ``n_out`` intervals, or spacing ``dt_out`` (default 200 intervals)."""
    if not (np.isfinite(t_end) and t_end > 0):
        raise ParameterError(f"t_end={t_end} must be finite and > 0")
    if n_out is not None and dt_out is not None:
        raise ParameterError("give either n_out or dt_out, not both")
    if dt_out is not None:
        if not (np.isfinite(dt_out) and 0 < dt_out <= t_end):
            raise ParameterError(f"dt_out={dt_out} must be in (0, t_end={t_end}]")
        n_out = max(1, int(round(t_end / dt_out)))
    n_out = 200 if n_out is None else n_out
    if isinstance(n_out, bool) or int(n_out) != n_out or not 1 <= n_out <= 10_000_000:
        raise ParameterError(f"n_out={n_out} must be an integer in [1, 1e7]")
    return np.linspace(0.0, t_end, int(n_out) + 1)


FIELD_NAMES = ("h1-1", "h2", "h3", "Pi1", "Pi2", "Pi3")


def _worst(values: np.ndarray, grid: Grid) -> str:
    """Name, node and value of the largest-magnitude (or first non-finite) entry of a state-like vector."""
    score = np.where(np.isfinite(values), np.abs(values), np.inf)
    idx = int(np.argmax(score))
    node = idx // 6 + 1
    return f"{FIELD_NAMES[idx % 6]} at node {node} (u={grid.u[node]:.4g}): {values[idx]:.3g}"


def _diagnosis(status: int, t: float, h: float, y: np.ndarray, f: np.ndarray, grid: Grid) -> str:
    return (
        f"solver failed at t={t:.6g} (last step h={h:.3g}): {rodas.STATUS_TEXT[status]}; "
        f"worst rate {_worst(f, grid)}; worst field {_worst(y, grid)}"
    )


def _validity(y: np.ndarray, settings: SolverSettings, grid: Grid) -> str | None:
    """A message if the strain |h - e1| exceeds ``settings.max_strain`` (outside the model's validity)."""
    strain = y.reshape(-1, 6).copy()
    strain[:, 3:] = 0.0  # only the strain fields h - e1 count
    if np.all(np.abs(strain) <= settings.max_strain):
        return None
    return f"the state left the model's validity (strain |h - e1| > max_strain={settings.max_strain:g}): {_worst(strain.reshape(-1), grid)}"


@functools.cache
def _warm_up() -> None:
    """Compile (or load from numba's cache) the stepper on a tiny problem, so that the timed
    integration (``solver_wall_s``) excludes compilation."""
    grid = Grid(8)
    coef = Params(alpha=1.0).coefficients(grid.n + 1)
    y = np.full(grid.n_unknowns, 1e-6)
    f = rhs(y, coef, grid.dm, grid.dn)
    stats = np.zeros(rodas.N_STATS, dtype=np.int64)
    for table in (CoefficientTable(coef), Profiles({"alpha": "1 + t"}).table(Params(), grid, 1.0, n_knots=3)):
        work = table.at(0.0)
        rodas.advance(
            y.copy(), f.copy(), 0.0, 1e-6, 1e-5, work, table.rows, table.knots, table.poly, grid.dm, grid.dn,
            1e-6, 1e-9, math.inf, 1e-14, 100, stats, np.zeros(2), *StepRecord(4).buffers(), *_method(rodas.RODAS4),
        )  # fmt: skip


def _method(tableau: rodas.Tableau) -> tuple:
    """The trailing arguments of :func:`shapeflow.rodas.advance` for a method."""
    return tableau.gamma, tableau.a, tableau.C, tableau.c, tableau.d, tableau.order


def _stats(state: StepperState, t: float, tableau: rodas.Tableau) -> dict[str, object]:
    st = state.stats
    return {
        "solver_wall_s": state.wall_s,
        "n_steps": int(st[rodas.S_STEPS]),
        "n_rejected": int(st[rodas.S_REJECT]),
        "n_rhs_evals": int(st[rodas.S_RHS]),
        "n_jac_evals": int(st[rodas.S_JAC]),
        "n_lu": int(st[rodas.S_LU]),
        "n_solves": int(st[rodas.S_SOLVE]),
        "last_step": state.h,
        "t_reached": t,
        "method": f"{tableau.name} (Rosenbrock {tableau.order}({tableau.order - 1}), analytic block-tridiagonal Jacobian)",
    }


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
) -> Trajectory:
    """Integrate from y0 at t_out[0] and return the states at all of ``t_out``.

    table: per-node, possibly time-dependent coefficients (default: uniform, from ``params``;
    see :mod:`shapeflow.coefficients`). resume: frames done (i_out, 6 (N-1)), the stepper
    state and the step record of an earlier partial run, continued exactly.
    checkpoint(partial trajectory) is called at the first output at or after every multiple of
    ``checkpoint_every`` [T]. should_stop() is polled after each output; a non-None reason
    stops the run. Raises :class:`SolverFailure` (carrying the partial trajectory) when the
    stepper fails, the state leaves the model's validity, or the run is stopped.
    """
    t_out = np.asarray(t_out, dtype=float)
    if t_out.ndim != 1 or t_out.size < 2 or np.any(np.diff(t_out) <= 0):
        raise ParameterError("output times must be a strictly increasing 1-D array of >= 2 values")
    if checkpoint_every is not None and not (np.isfinite(checkpoint_every) and checkpoint_every > 0):
        raise ParameterError(f"checkpoint_every={checkpoint_every} must be finite and > 0")
    table = CoefficientTable(params.coefficients(grid.n + 1)) if table is None else table
    Y = np.full((t_out.size, grid.n_unknowns), np.nan)
    if resume is None:
        y = np.array(y0, dtype=float, copy=True)
        if y.shape != (grid.n_unknowns,):
            raise ParameterError(f"initial state has shape {y.shape}; expected ({grid.n_unknowns},)")
        Y[0] = y
        state = StepperState(h=float(settings.h0))
        state.stats[rodas.S_RHS] = 1
        record = StepRecord()
    else:
        done, state, record = resume
        Y[: state.i_out] = done
        y = Y[state.i_out - 1].copy()
    _warm_up()
    tableau = rodas.METHODS[settings.method]
    method = _method(tableau)
    t = float(t_out[state.i_out - 1])
    coef = table.at(t)  # working copy: the stepper rewrites its time-dependent rows
    f = rhs(y, coef, grid.dm, grid.dn)
    if resume is None:
        v, Omega = node_velocities(y, coef, grid)
        record.append(t, np.concatenate([v[0], Omega[0]]))
    next_checkpoint = None if checkpoint_every is None else (np.floor(t / checkpoint_every) + 1) * checkpoint_every

    def partial(status: str, message: str) -> Trajectory:
        i = state.i_out
        return Trajectory(t_out[:i].copy(), Y[:i].copy(), t_out, state, _stats(state, t, tableau), status, message, record)

    while state.i_out < t_out.size:
        start = time.perf_counter()
        status = rodas.RECORD_FULL
        while status == rodas.RECORD_FULL:
            if record.full:
                record.grow()
            status, t, state.h = rodas.advance(
                y, f, t, state.h, float(t_out[state.i_out]), coef, table.rows, table.knots, table.poly,
                grid.dm, grid.dn, settings.rtol, settings.atol, settings.h_max, settings.h_min,
                settings.max_steps, state.stats, state.ctrl, *record.buffers(), *method,
            )  # fmt: skip
        state.wall_s += time.perf_counter() - start
        if status != rodas.OK:
            raise SolverFailure(*_failure(partial, FAILED, _diagnosis(status, t, state.h, y, f, grid)))
        invalid = _validity(y, settings, grid)
        if invalid is not None:
            raise SolverFailure(*_failure(partial, FAILED, f"solver stopped at t={t:.6g}: {invalid}"))
        Y[state.i_out] = y
        state.i_out += 1
        if progress is not None and (state.i_out % settings.chunk == 0 or state.i_out == t_out.size):
            progress(t)
        reason = should_stop() if should_stop is not None else None
        if reason is not None and state.i_out < t_out.size:
            raise SolverFailure(*_failure(partial, INTERRUPTED, f"run interrupted at t={t:.6g} ({reason})"))
        if next_checkpoint is not None and t >= next_checkpoint * (1 - 1e-12) and state.i_out < t_out.size:
            checkpoint(partial(INTERRUPTED, f"checkpoint at t={t:.6g}; resume to continue"))
            next_checkpoint = (np.floor(t / checkpoint_every * (1 + 1e-12)) + 1) * checkpoint_every
    return Trajectory(t_out.copy(), Y, t_out, state, _stats(state, t, tableau), record=record)


def _failure(partial: Callable[[str, str], Trajectory], status: str, message: str) -> tuple[str, Trajectory]:
    return message, partial(status, message)
