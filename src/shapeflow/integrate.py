"""Stiff time integration of the shape-space system: settings, output schedule, failures.

:func:`integrate` advances the interior state y of :mod:`shapeflow.dynamics` with the
compiled RODAS4 stepper (:mod:`shapeflow.rodas`) from one output time to the next,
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
from .dynamics import rhs
from .grid import Grid
from .model import ParameterError, Params


@dataclass(frozen=True)
class SolverSettings:
    """Time-integration settings (times in T = gT L^4 / kR_perp).

    rtol, atol: local error tolerances (per component: atol + rtol |y|).
    h0: first step; h_max: largest step (default: no limit); h_min: step-collapse limit.
    max_steps: step budget (accepted + rejected) for the whole run.
    chunk: outputs between progress reports.
    """

    rtol: float = 1e-6
    atol: float = 1e-9
    h0: float = 1e-7
    h_max: float = math.inf
    h_min: float = 1e-14
    max_steps: int = 5_000_000
    chunk: int = 20

    def __post_init__(self) -> None:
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
        if isinstance(self.max_steps, bool) or int(self.max_steps) != self.max_steps or self.max_steps < 1:
            raise ParameterError(f"max_steps={self.max_steps} must be an integer >= 1")
        if isinstance(self.chunk, bool) or int(self.chunk) != self.chunk or self.chunk < 1:
            raise ParameterError(f"chunk={self.chunk} must be an integer >= 1")

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass
class Trajectory:
    """States Y (n_t, 6 (N-1)) at times t (n_t,), with solver statistics."""

    t: np.ndarray
    Y: np.ndarray
    stats: dict[str, float] = field(default_factory=dict)
    complete: bool = True
    message: str = "ok"


class SolverFailure(RuntimeError):
    """The integrator stopped before t_end; ``.trajectory`` holds what was computed."""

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


def _diagnosis(status: int, t: float, h: float, y: np.ndarray, f: np.ndarray, grid: Grid) -> str:
    names = ("h1-1", "h2", "h3", "Pi1", "Pi2", "Pi3")
    bad = ~np.isfinite(y) | ~np.isfinite(f)
    score = np.where(bad, np.inf, np.abs(f))
    idx = int(np.argmax(score)) if score.size else 0
    node = idx // 6 + 1
    return (
        f"solver failed at t={t:.6g} (last step h={h:.3g}): {rodas.STATUS_TEXT[status]}; "
        f"worst field {names[idx % 6]} at node {node} (u={grid.u[node]:.4g}): "
        f"value {y[idx]:.3g}, rate {f[idx]:.3g}"
    )


@functools.cache
def _warm_up() -> None:
    """Compile (or load from numba's cache) the stepper on a tiny problem, so that the timed
    integration (``solver_wall_s``) excludes compilation."""
    grid = Grid(8)
    coef = Params(alpha=1.0).coefficients(grid.n + 1)
    y = np.full(grid.n_unknowns, 1e-6)
    f = rhs(y, coef, grid.dm, grid.dn)
    stats = np.zeros(rodas.N_STATS, dtype=np.int64)
    rodas.advance(y, f, 0.0, 1e-6, 1e-5, coef, grid.dm, grid.dn, 1e-6, 1e-9, math.inf, 1e-14, 100, stats, np.zeros(2))


def integrate(
    params: Params,
    grid: Grid,
    y0: np.ndarray,
    t_out: np.ndarray,
    settings: SolverSettings = SolverSettings(),
    progress: Callable[[float], None] | None = None,
    coef: np.ndarray | None = None,
) -> Trajectory:
    """Integrate from y0 at t_out[0] and return the states at all of ``t_out``.

    ``coef`` (10, N+1) overrides the per-node coefficients built from ``params``.
    Raises :class:`SolverFailure` (with the partial trajectory) when the stepper fails.
    """
    t_out = np.asarray(t_out, dtype=float)
    if t_out.ndim != 1 or t_out.size < 2 or np.any(np.diff(t_out) <= 0):
        raise ParameterError("output times must be a strictly increasing 1-D array of >= 2 values")
    y = np.array(y0, dtype=float, copy=True)
    if y.shape != (grid.n_unknowns,):
        raise ParameterError(f"initial state has shape {y.shape}; expected ({grid.n_unknowns},)")
    coef = params.coefficients(grid.n + 1) if coef is None else np.ascontiguousarray(coef, dtype=float)
    Y = np.full((t_out.size, y.size), np.nan)
    Y[0] = y
    _warm_up()
    f = rhs(y, coef, grid.dm, grid.dn)
    stats = np.zeros(rodas.N_STATS, dtype=np.int64)
    stats[rodas.S_RHS] = 1
    ctrl = np.zeros(2)
    t, h = float(t_out[0]), float(settings.h0)
    status = rodas.OK
    wall = 0.0
    i_out = 1
    while i_out < t_out.size:
        start = time.perf_counter()
        status, t, h = rodas.advance(
            y, f, t, h, float(t_out[i_out]), coef, grid.dm, grid.dn,
            settings.rtol, settings.atol, settings.h_max, settings.h_min, settings.max_steps, stats, ctrl,
        )  # fmt: skip
        wall += time.perf_counter() - start
        if status != rodas.OK:
            break
        Y[i_out] = y
        i_out += 1
        if progress is not None and (i_out % settings.chunk == 0 or i_out == t_out.size):
            progress(t)
    info = {
        "solver_wall_s": wall,
        "n_steps": int(stats[rodas.S_STEPS]),
        "n_rejected": int(stats[rodas.S_REJECT]),
        "n_rhs_evals": int(stats[rodas.S_RHS]),
        "n_jac_evals": int(stats[rodas.S_JAC]),
        "n_lu": int(stats[rodas.S_LU]),
        "n_solves": int(stats[rodas.S_SOLVE]),
        "last_step": h,
        "t_reached": t,
        "method": "RODAS4 (Rosenbrock 4(3), analytic block-tridiagonal Jacobian)",
    }
    if status != rodas.OK:
        message = _diagnosis(status, t, h, y, f, grid)
        partial = Trajectory(t_out[:i_out].copy(), Y[:i_out].copy(), info, complete=False, message=message)
        raise SolverFailure(message, partial)
    return Trajectory(t_out.copy(), Y, info)
