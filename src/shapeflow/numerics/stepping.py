"""Solver settings and the data a stepping run produces: state to resume from, trajectory
(with the model's step record, :class:`shapeflow.model.rod.StepRecord` for the rod), failures,
output schedule. Plain data; the integration loop is
:mod:`shapeflow.solve.integrate`."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from shapeflow.model.params import ParameterError
from shapeflow.numerics import rodas

if TYPE_CHECKING:
    from shapeflow.model.rod import StepRecord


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
    max_strain: largest |h - e1| component accepted at an output and at the stepper's pauses
        between outputs (beyond it the harmonic elasticity of the model is meaningless and the run
        stops as failed).
    chunk: outputs between progress reports.
    method: the Rosenbrock method, one of :data:`shapeflow.numerics.rodas.ALL_METHODS` (the W-methods
        ros34pw2, ros34pw3 keep a Jacobian over several steps, :func:`shapeflow.numerics.rodas.default_reuse`).
        Settings made without settings given pick it by :func:`default_method` (ros34pw2 with
        flow or gravity); settings given keep theirs.
    dense_output: frames interpolated within the steps, so that the frames no longer limit the
        steps (the Hermite polynomial of degree 5 through the last two steps' ends, by the
        function :func:`shapeflow.numerics.rodas.hermite`); False: every frame is a step end. Runs
        with a base frame (flow, gravity) and the SBT drag step to every frame either way.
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
    dense_output: bool = False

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
        if self.method not in rodas.ALL_METHODS:
            raise ParameterError(f"method={self.method!r} is not known; allowed: {', '.join(rodas.ALL_METHODS)}")
        if not isinstance(self.dense_output, (bool, np.bool_)):
            raise ParameterError(f"dense_output={self.dense_output!r} must be True or False")
        object.__setattr__(self, "dense_output", bool(self.dense_output))
        if not (np.isfinite(self.max_strain) and self.max_strain > 0):
            raise ParameterError(f"max_strain={self.max_strain} must be finite and > 0")

    def as_dict(self) -> dict[str, object]:
        """The fields; dense_output only when True (the keys of stores made before it existed stay)."""
        d = asdict(self)
        if not self.dense_output:
            del d["dense_output"]
        return d


#: The method that runs a model with flow or gravity when the caller chose none (``simulate``
#: without settings, ``run`` without --method): the stepper's Jacobian leaves out the fields' pose
#: terms, which a W-method's order tolerates and RODAS's does not (docs/theory.md, "Flows and gravity";
#: benchmarks/bench_flows.py: 8.7e-7 rad in shear at rtol 1e-6, against RODAS5's 3.0e-4).
FIELDS_METHOD = "ros34pw2"
#: The one stepper of 0.1.0, before ``SolverSettings.method`` existed: the method of its run files
#: and sweep stores, whose solver settings have none (the default has been rodas5 since).
METHOD_0_1_0 = "rodas4"


def default_method(has_fields: bool) -> str:
    """The method of a run whose caller chose none: :data:`FIELDS_METHOD` with flow or gravity
    (``Params.has_fields``), else ``SolverSettings().method`` (RODAS5)."""
    return FIELDS_METHOD if has_fields else SolverSettings.method


@dataclass
class StepperState:
    """What the stepper needs to continue a run exactly where it stopped.

    i_out: number of output frames done; h: proposed next step; ctrl (2,): step-size
    controller memory; stats (rodas.N_STATS,) int64 counters; wall_s: integration time so far.
    With dense output the stepper may be ahead of its last frame: then t_step holds the ends of its
    last two steps in time order (the start of the one before, if any; the last step's start; its end,
    the stepper's time) and step (2 len(t_step), n) the states and rates there, (y, f) per end, from
    where a resume continues (and interpolates); t_step None: the stepper is at the last frame.
    """

    i_out: int = 1
    h: float = 0.0
    ctrl: np.ndarray = field(default_factory=lambda: np.zeros(2))
    stats: np.ndarray = field(default_factory=lambda: np.zeros(rodas.N_STATS, dtype=np.int64))
    wall_s: float = 0.0
    t_step: tuple[float, ...] | None = None
    step: np.ndarray | None = None

    def as_dict(self) -> dict[str, object]:
        """The scalars (JSON); ``step`` is stored beside them (the run file's ``stepper_step``)."""
        d = {"i_out": self.i_out, "h": self.h, "ctrl": self.ctrl.tolist(), "stats": self.stats.tolist(), "wall_s": self.wall_s}
        return d if self.t_step is None else {**d, "t_step": list(self.t_step)}

    @classmethod
    def from_dict(cls, d: dict, step: np.ndarray | None = None) -> "StepperState":
        """The state of :meth:`as_dict`, with ``step`` where ``t_step`` is given."""
        stats = np.zeros(rodas.N_STATS, dtype=np.int64)
        stored = np.array(d["stats"], np.int64)  # a file written before a counter was added has fewer
        stats[: stored.size] = stored
        t_step = None if d.get("t_step") is None else tuple(float(x) for x in d["t_step"])
        if (t_step is None) != (step is None) or (step is not None and step.shape[0] != 2 * len(t_step)):
            raise ParameterError("the stepper's state ahead of its last frame is incomplete (t_step and step go together)")
        return cls(int(d["i_out"]), float(d["h"]), np.array(d["ctrl"], float), stats, float(d["wall_s"]), t_step, step)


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
    record: "StepRecord | None" = None  # shapeflow.model.rod.StepRecord

    @property
    def complete(self) -> bool:
        return self.status == COMPLETE


class SolverFailure(RuntimeError):
    """The run stopped before t_end; ``.trajectory`` holds what was computed
    (``trajectory.status`` says whether the solver failed or the run was interrupted)."""

    def __init__(self, message: str, trajectory: Trajectory):
        super().__init__(message)
        self.trajectory = trajectory


#: Most output intervals of a run (and of each run of a sweep).
MAX_OUTPUTS = 10_000_000


def check_n_out(n_out: object, least: int = 1) -> int:
    """``n_out`` if it is an integer in [least, MAX_OUTPUTS], else ParameterError naming it and the range:
    the one check of a run's output intervals (``run --n-out``; a sweep's, with least = 2)."""
    if isinstance(n_out, bool) or int(n_out) != n_out or not least <= n_out <= MAX_OUTPUTS:
        raise ParameterError(f"n_out={n_out} must be an integer in [{least}, {MAX_OUTPUTS:.0e}]".replace("e+0", "e"))
    return int(n_out)


def intervals_of(t_end: float, dt_out: float, names: tuple[str, str, str] = ("dt_out", "t_end", "n_out")) -> int:
    """The number of output intervals of spacing dt_out in [0, t_end], or ParameterError (naming
    ``names``, the options of dt_out, t_end and n_out) unless dt_out divides t_end (to 1e-9 relative)
    into at most :data:`MAX_OUTPUTS` intervals: a schedule is never silently rounded."""
    dt_name, t_name, n_name = names
    sep = " " if dt_name.startswith("--") else "="  # command-line options or Python arguments
    given = f"{dt_name}{sep}{dt_out:g}"
    if not (np.isfinite(dt_out) and 0 < dt_out <= t_end):
        raise ParameterError(f"{given}: must be in (0, {t_name}{sep}{t_end:g}]")
    count = t_end / dt_out
    if count > MAX_OUTPUTS:
        raise ParameterError(f"{given}: {count:.3g} output intervals; allowed: at most {MAX_OUTPUTS:.0e} "
                             f"({dt_name} >= {t_end / MAX_OUTPUTS:.3g})".replace("e+0", "e").replace("e+", "e"))  # fmt: skip
    n = max(1, int(round(count)))
    if abs(count - n) > 1e-9 * count:
        raise ParameterError(
            f"{given} does not divide {t_name}{sep}{t_end:g} ({count:.6g} intervals; frames are never silently moved): "
            f"give a divisor, e.g. {t_end / n:.6g} ({n} intervals), or {n_name}"
        )
    return n


def output_times(t_end: float, n_out: int | None = None, dt_out: float | None = None) -> np.ndarray:
    """Output schedule on [0, t_end]: ``n_out`` intervals, or spacing ``dt_out``, which must divide
    t_end (:func:`intervals_of`; default 200 intervals)."""
    if not (np.isfinite(t_end) and t_end > 0):
        raise ParameterError(f"t_end={t_end} must be finite and > 0")
    if n_out is not None and dt_out is not None:
        raise ParameterError("give either n_out or dt_out, not both")
    if dt_out is not None:
        n_out = intervals_of(t_end, dt_out)
    n_out = 200 if n_out is None else n_out
    return np.linspace(0.0, t_end, check_n_out(n_out) + 1)
