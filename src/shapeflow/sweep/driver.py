"""Parameter sweeps: grid specs, one pure function per point, a loss-free store, executors.

``run_point(params, settings) -> record`` simulates one point and classifies its attractor
(:mod:`shapeflow.analysis.attractors`); any executor maps it: :class:`LocalExecutor` (a pool of worker
processes, one per core) or :class:`DaskExecutor` (an existing Dask distributed cluster).
:func:`run_sweep` commits every finished point at once, retries a failed point once, and on a
rerun computes only what the store lacks.

Store layout (a directory, conventionally ``*.zarr``):

- ``sweep.json``: the manifest (schema, the sweep settings and their key); one store holds the
  points of one settings only;
- ``points/<key>.json``: one record per finished point, written atomically (temporary file,
  fsync, ``os.replace``); ``key`` hashes the point's parameters and the settings;
- ``zarr.json`` and one folder per variable: the zarr view of all points (dimension ``point``),
  rebuilt from the point files by :meth:`SweepStore.write_view` (``xarray.open_zarr(path)``).
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import shutil
import socket
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import xarray as xr

from shapeflow.analysis import thermal
from shapeflow.analysis.attractors import (
    Attractor,
    ClassifierSettings,
    classify,
    largest_lyapunov,
    paper_classification,
)
from shapeflow.analysis.observables import window
from shapeflow.analysis.reconstruct import reconstruct_dataset, rigid_motion
from shapeflow.io.runfile import FileFormatError, write_atomic
from shapeflow.model.grid import Grid
from shapeflow.model.params import ACTIVITIES, CHOICES, VECTORS, ParameterError, Params
from shapeflow.numerics.stepping import METHOD_0_1_0, SolverFailure, SolverSettings, check_n_out
from shapeflow.numerics.stochastic import SCHEMES
from shapeflow.solve.brownian import DEFAULT_SCHEME, BrownianFailure
from shapeflow.solve.simulate import simulate

SCHEMA_VERSION = 1
MANIFEST = "sweep.json"
POINTS = "points"
#: Attempts per point: a failed point is recorded, then retried once (unless its record says
#: ``retryable: false``: a thermal step failure, which the same seed and dt repeat).
MAX_ATTEMPTS = 2
#: Restarts of a broken local pool (a worker process died) without a point finishing in between.
MAX_POOL_RESTARTS = 3
#: Seconds between checks of the executor while waiting (keeps Ctrl-C responsive).
POLL_S = 0.5
#: Most points of one sweep (a larger grid is refused before anything is allocated or written).
MAX_POINTS = 100_000
#: Entries every point record has.
RECORD_KEYS = ("key", "settings_key", "params", "status", "attempts", "run")


# ----------------------------------------------------------------------------
# Grid specs
# ----------------------------------------------------------------------------


def spec_count(spec: str, name: str = "value") -> int:
    """How many values ``spec`` ("a:b:k" or "x") stands for, checked, without building them."""
    return _parse_spec(spec, name)[2]


def parse_values(spec: str, name: str = "value") -> np.ndarray:
    """``"a:b:k"`` -> k evenly spaced values from a to b inclusive; ``"x"`` -> [x]."""
    a, b, k = _parse_spec(spec, name)
    if k > MAX_POINTS:
        raise ParameterError(f"--{name} {spec!r}: {k} values; allowed: at most {MAX_POINTS} points in a sweep")
    return np.linspace(a, b, k)


def _parse_spec(spec: str, name: str) -> tuple[float, float, int]:
    parts = str(spec).split(":")
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"--{name} {spec!r}: expected a number or a:b:k (k values from a to b)") from None
    if not all(math.isfinite(x) for x in numbers):
        raise ParameterError(f"--{name} {spec!r}: values must be finite")
    if len(numbers) == 1:
        return numbers[0], numbers[0], 1
    if len(numbers) != 3 or numbers[2] != int(numbers[2]) or numbers[2] < 1:
        raise ParameterError(f"--{name} {spec!r}: expected a:b:k with an integer count k >= 1")
    a, b, k = numbers[0], numbers[1], int(numbers[2])
    if k == 1 and a != b:
        raise ParameterError(f"--{name} {spec!r}: one value from a to b needs a = b")
    return a, b, k


def check_size(counts: Mapping[str, int]) -> int:
    """The number of points of a grid of ``counts`` (activity -> number of values);
    ParameterError beyond :data:`MAX_POINTS`."""
    count = math.prod(counts.values())
    if count > MAX_POINTS:
        sizes = " x ".join(f"{k} {name}" for name, k in counts.items() if k > 1)
        raise ParameterError(f"the sweep has {count} points ({sizes}); allowed: at most {MAX_POINTS}")
    return count


#: Params fields a sweep may take as axes: every numeric one (the activities, temperature,
#: stiffnesses, drags, length, p, drag ratios, tip loads).
AXES = tuple(f.name for f in fields(Params) if f.name not in CHOICES and f.name not in VECTORS)  # numbers only
#: Params fields that are not numbers (ends, tip load, drag law, flow, gravity): never axes, but a
#: coordinate of the view where a store's points differ in them (points of sweeps with other
#: --preset, --left, --hydro, --flow ... added to one store), so that they are not taken for one point.
WORDS = tuple(f.name for f in fields(Params) if f.name not in AXES)


def grid_points(axes: Mapping[str, Sequence[float]], base: Params | None = None) -> list[dict[str, float]]:
    """Full parameter dicts of the Cartesian product of ``axes`` (a numeric Params field of
    :data:`AXES` -> values) over ``base`` (default: :class:`Params` defaults)."""
    unknown = set(axes) - set(AXES)
    if unknown:
        raise ParameterError(f"sweep axes {sorted(unknown)}; allowed: {', '.join(AXES)}")
    check_size({name: len(values) for name, values in axes.items()})
    base = Params() if base is None else base
    names = list(axes)
    combos = itertools.product(*axes.values())
    return [base.replace(**dict(zip(names, map(float, combo), strict=True))).as_dict() for combo in combos]


def with_seeds(points: Sequence[Mapping[str, float]], seeds: int) -> list[dict[str, Any]]:
    """Each point once per noise seed 0 .. seeds-1 (its ``seed`` entry); a point at temperature 0
    is deterministic and kept once (seed 0), so that ``seeds`` > 1 repeats only thermal points."""
    if isinstance(seeds, bool) or int(seeds) != seeds or seeds < 1:
        raise ParameterError(f"--seeds {seeds}: must be an integer >= 1 (the seeds 0 .. K-1)")
    check_size({"point": len(points), "seed": int(seeds)})
    return [{**p, "seed": s} for p in points for s in range(int(seeds) if float(p.get("temperature", 0.0)) > 0.0 else 1)]


def split_seed(point: Mapping[str, Any]) -> tuple[dict[str, Any], int]:
    """A point's parameters and its noise seed (0 when absent, and always 0 at temperature 0)."""
    params = {k: v for k, v in point.items() if k != "seed"}
    seed = int(point.get("seed", 0)) if float(params.get("temperature", 0.0)) > 0.0 else 0
    return params, seed


# ----------------------------------------------------------------------------
# Settings and the point function
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepSettings:
    """Everything but the parameters that decides a point's record (one per store).

    t_end [T]: run length; n: grid intervals; n_out: output intervals; solver: time stepping;
    classifier: attractor thresholds; kymograph_t, kymograph_u: size of the stored kappa(t, u)
    sample over the classifier's window; lyapunov_t [T]: run length of the Lyapunov exponent
    continued from t_end (0: not computed); spacing, discretisation: the grid's
    (:class:`shapeflow.model.grid.Grid`); thermal_scheme: the stepper of the thermal points
    (:data:`shapeflow.numerics.stochastic.SCHEMES`).
    """

    t_end: float = 0.5
    n: int = 100
    n_out: int = 2000
    solver: SolverSettings = field(default_factory=SolverSettings)
    classifier: ClassifierSettings = field(default_factory=ClassifierSettings)
    kymograph_t: int = 64
    kymograph_u: int = 21
    lyapunov_t: float = 0.0
    spacing: str = "uniform"
    discretisation: str = "finite-volume"
    thermal_scheme: str = DEFAULT_SCHEME
    #: Solver fields kept off the keys: those that the store's manifest lacks, made before they
    #: existed (:meth:`from_dict`); not compared, not in :meth:`as_dict`.
    key_omits: tuple[str, ...] = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_end) and self.t_end > 0):
            raise ParameterError(f"t_end={self.t_end} must be finite and > 0")
        if not (math.isfinite(self.lyapunov_t) and self.lyapunov_t >= 0):
            raise ParameterError(f"lyapunov_t={self.lyapunov_t} must be finite and >= 0")
        if 0 < self.lyapunov_t and not _lyapunov_blocks_fit(self.lyapunov_t):
            raise ParameterError(
                f"lyapunov_t={self.lyapunov_t} (--lyapunov-t): too short for the exponent's confidence interval; "
                f"allowed: 0 (none) or >= {lyapunov_t_min():g} T"
            )
        check_n_out(self.n_out, 2)  # as a run's: at most MAX_OUTPUTS (each point's run would fail beyond)
        for name in ("kymograph_t", "kymograph_u"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 2:
                raise ParameterError(f"{name}={getattr(self, name)} must be an integer >= 2")
        self.grid()  # validates n, spacing and discretisation
        if self.thermal_scheme not in SCHEMES:
            raise ParameterError(f"thermal_scheme={self.thermal_scheme!r}; allowed: {', '.join(SCHEMES)}")

    def grid(self) -> Grid:
        """The grid of every point's run."""
        return Grid(self.n, spacing=self.spacing, discretisation=self.discretisation)

    def as_dict(self) -> dict[str, Any]:
        """The fields, the solver's by :meth:`SolverSettings.as_dict`; a field added later enters
        only away from its default (``_LATER_DEFAULTS``), so the keys of the stores made
        before it stay."""
        d = {**asdict(self), "solver": self.solver.as_dict()}
        del d["key_omits"]
        d["solver"] = {k: v for k, v in d["solver"].items() if k not in self.key_omits}
        return {k: v for k, v in d.items() if _LATER_DEFAULTS.get(k, ...) != v}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SweepSettings:
        """The settings of :meth:`as_dict`. A solver without ``method`` is a store of 0.1.0, made
        when RODAS4 was the one stepper: its method is rodas4, kept off the keys as it was."""
        nested = {"solver": SolverSettings, "classifier": ClassifierSettings}
        kw = {f.name: d[f.name] for f in fields(cls) if f.name in d and f.name != "key_omits"}
        kw.update({k: t(**d[k]) for k, t in nested.items() if k in d})
        if "solver" in d and "method" not in d["solver"]:
            kw.update(solver=replace(kw["solver"], method=METHOD_0_1_0), key_omits=("method",))
        return cls(**kw)

    def key(self) -> str:
        return _digest(self.as_dict())


def _lyapunov_defaults() -> dict[str, Any]:
    import inspect

    return {k: v.default for k, v in inspect.signature(largest_lyapunov).parameters.items()}


def _lyapunov_blocks_fit(t_run: float) -> bool:
    """Whether a Lyapunov run of ``t_run`` [T] by :func:`largest_lyapunov` at its defaults (renormalised
    every tau, the first ``discard`` of the intervals dropped) makes its ``n_blocks`` blocks of >= 2
    intervals: a shorter one fails at every point, after the point's run."""
    d = _lyapunov_defaults()
    m = round(t_run / d["tau"])
    return m - round(d["discard"] * m) >= 2 * d["n_blocks"]


def lyapunov_t_min() -> float:
    """The shortest ``lyapunov_t`` [T], a whole number of renormalisation intervals, that ``_lyapunov_blocks_fit``."""
    tau = _lyapunov_defaults()["tau"]
    return next(m * tau for m in itertools.count(1) if _lyapunov_blocks_fit(m * tau))


#: The fields of :class:`SweepSettings` added after stores existed, with their defaults.
_LATER_DEFAULTS = {"spacing": "uniform", "discretisation": "finite-volume", "thermal_scheme": DEFAULT_SCHEME}


def _digest(obj: object) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:24]


def point_key(params: Mapping[str, Any], settings: SweepSettings) -> str:
    """The store key of a point: a hash of its full parameters and the settings, and of its
    noise seed for a thermal point (a deterministic point's key is the one it always had)."""
    values, seed = split_seed(params)
    body: dict[str, Any] = {"params": Params(**values).as_dict(), "settings": settings.as_dict()}
    if Params(**values).temperature > 0.0:
        body["seed"] = seed
    return _digest(body)


def _kymograph(ds: xr.Dataset, settings: SweepSettings) -> dict[str, list]:
    """kappa (kymograph_t, kymograph_u) [1/L] sampled over the classifier's window."""
    sel = ds.isel(t=window(ds, settings.classifier.window))
    frames = np.unique(np.linspace(0, sel.sizes["t"] - 1, settings.kymograph_t).round().astype(int))
    u = np.linspace(0.0, float(ds["u"].values[-1]), settings.kymograph_u)
    kappa = np.array([np.interp(u, ds["u"].values, k) for k in sel["kappa"].values[frames]])
    return {"t": sel["t"].values[frames].tolist(), "u": u.tolist(), "kappa": kappa.tolist()}


def _rigid_motion(ds: xr.Dataset, attractor: Attractor, settings: SweepSettings) -> dict[str, float]:
    """Centre-of-mass speed [L/T] and rotation rate [1/T] of the best rigid fit over the window,
    trimmed to whole periods for a limit cycle (reconstruction of the window only)."""

    frames = window(ds, settings.classifier.window)
    if attractor.period is not None:
        t = ds["t"].values
        span = attractor.period.period * attractor.period.n_periods
        frames = slice(int(np.searchsorted(t, t[-1] - span - 1e-12 * t[-1])), None)
    motion = rigid_motion(reconstruct_dataset(ds.isel(t=frames)), slice(None))
    return {
        "speed": float(np.linalg.norm(motion.velocity)),
        "rotation_rate": float(np.linalg.norm(motion.angular_velocity)),
    }


def _solver_stats(ds: xr.Dataset | None) -> dict[str, Any] | None:
    """The solver's counters (deterministic; its wall time goes to the record's ``run``; None for
    those the stepper does not keep: a thermal run has fixed steps, no rejections)."""
    if ds is None:
        return None
    stats = json.loads(ds.attrs["config_json"])["stats"]
    return {k: stats.get(k) for k in SOLVER_STATS}


def run_point(params: Mapping[str, float], settings: SweepSettings, attempt: int = 1) -> dict[str, Any]:
    """Simulate and classify one point; a JSON-able record. Pure: the same inputs give the same
    record (``run`` holds the only machine-dependent entries: wall and CPU time, host, process,
    warnings).
    A solver failure gives ``status = "failed"`` with the solver's diagnosis in ``message``; a
    thermal step that failed after its halvings (:class:`shapeflow.solve.brownian.BrownianFailure`)
    also ``retryable = False``: a retry, with the same seed and dt, would fail the same way, and
    another seed or dt would change the ensemble."""
    start, cpu = time.perf_counter(), time.process_time()
    values, seed = split_seed(params)
    p = Params(**values)
    record: dict[str, Any] = {
        "key": point_key({**p.as_dict(), "seed": seed}, settings),
        "settings_key": settings.key(),
        "params": p.as_dict(),
        "seed": seed,
        "attempts": attempt,
        "history": [],
    }
    ds = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            ds = simulate(p, settings.t_end, n_out=settings.n_out, grid=settings.grid(), settings=settings.solver, seed=seed,
                          thermal_scheme=settings.thermal_scheme if p.temperature > 0.0 else None)  # fmt: skip
            if p.temperature > 0.0:
                record.update(status="ok", message="ok", **_thermal_outcome(ds, settings))
            else:
                lyapunov = largest_lyapunov(ds, settings.lyapunov_t) if settings.lyapunov_t > 0 else None
                attractor = classify(ds, settings=settings.classifier, lyapunov=lyapunov)
                record.update(status="ok", message="ok", **_outcome(ds, attractor, settings))
        except SolverFailure as failure:
            ds = getattr(failure, "dataset", ds)
            record.update(status="failed", message=str(failure), classification=None)
            if isinstance(failure.__cause__, BrownianFailure):
                record["retryable"] = False
    record["solver"] = _solver_stats(ds)
    record["run"] = {
        "wall_s": time.perf_counter() - start,
        "cpu_s": time.process_time() - cpu,
        "solver_wall_s": None if ds is None else json.loads(ds.attrs["config_json"])["stats"]["solver_wall_s"],
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "warnings": sorted({str(w.message) for w in caught}),
    }
    return record


def _outcome(ds: xr.Dataset, attractor: Attractor, settings: SweepSettings) -> dict[str, Any]:
    period = attractor.period
    return {
        "classification": attractor.classification,
        "reason": attractor.reason,
        "classification_paper": paper_classification(ds, settings.classifier),
        "period": None if period is None else period.period,
        "frame_period": None if period is None else period.frame_period,
        "phase_shift": None if period is None else period.phase_shift,
        "amplitude": attractor.amplitude,
        "kappa_bar": attractor.kappa_bar,
        "growth_rate": attractor.growth_rate,
        "drift": attractor.drift,
        "lyapunov": None if attractor.lyapunov is None else attractor.lyapunov.as_dict(),
        **_rigid_motion(ds, attractor, settings),
        "kymograph": _kymograph(ds, settings),
    }


#: What a thermal point stores of its run besides kappa_bar, speed and rotation_rate (the
#: means of its distributions): the equipartition ratio per field, the persistence length of a
#: passive rod, and for an active rod the rest of :func:`shapeflow.analysis.thermal.active_statistics`.
THERMAL_SCALARS = (
    *(f"equipartition_{field}" for field in thermal.DOF), "persistence_length", "speed_std", "speed_fit",
    "translational_diffusion", "rotation_rate_std", "rotation_rate_fit", "rotational_diffusion_trace",
    "kappa_bar_std", "lag",
)  # fmt: skip


def _thermal_outcome(ds: xr.Dataset, settings: SweepSettings) -> dict[str, Any]:
    """A thermal point's outcomes (:data:`THERMAL_SCALARS`; None where not defined): the
    attractor classes are the deterministic dynamics', so its classification is ``undetermined``."""
    from shapeflow.analysis.summary import thermal_summary

    s = thermal_summary(ds)
    active = s["thermal"] or thermal.kappa_bar_distribution(ds)  # a passive rod has no pose statistics, but its curvature
    out: dict[str, Any] = dict.fromkeys(("period", "frame_period", "phase_shift", "amplitude", "growth_rate", "drift", "lyapunov"))
    out |= {
        "classification": "undetermined", "reason": "thermal run: the classes are those of the deterministic dynamics",
        "classification_paper": "undetermined", "kappa_bar": active.get("kappa_bar_mean"),
        "speed": active.get("speed_mean"), "rotation_rate": active.get("rotation_rate_mean"),
        **{name: active.get(name) for name in THERMAL_SCALARS},
        **{f"equipartition_{f}": None if s["equipartition"] is None else s["equipartition"][f][0] for f in thermal.DOF},
        "persistence_length": s["persistence_length"], "thermal_stats_note": s.get("thermal_stats_note"),
        "kymograph": _kymograph(ds, settings),
    }  # fmt: skip
    return out


def failed_record(params: Mapping[str, Any], settings: SweepSettings, attempt: int, message: str) -> dict[str, Any]:
    """The record of a point whose task itself failed (a worker error, not a solver failure)."""
    values, seed = split_seed(params)
    p = Params(**values).as_dict()
    return {
        "key": point_key({**p, "seed": seed}, settings), "settings_key": settings.key(), "params": p, "seed": seed,
        "attempts": attempt,
        "history": [], "status": "failed", "message": message, "classification": None, "solver": None,
        "run": {"wall_s": 0.0, "cpu_s": 0.0, "solver_wall_s": None, "host": socket.gethostname(), "pid": os.getpid(),
                "warnings": []},
    }  # fmt: skip


# ----------------------------------------------------------------------------
# The store
# ----------------------------------------------------------------------------


def _write_atomic(path: Path, text: str) -> None:
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))


class SweepStore:
    """A sweep's directory (see the module docstring). ``SweepStore(path, settings)`` creates it,
    or opens it if it holds the same settings (else raises ParameterError);
    ``SweepStore.open(path)`` opens an existing one with its own settings."""

    def __init__(self, path: str | os.PathLike, settings: SweepSettings):
        self.path = Path(path)
        self.settings = settings
        manifest = self.path / MANIFEST
        if self.check(self.path, settings):
            self.settings = _read_manifest(self.path)  # equal, and with the store's keys (key_omits)
        else:
            self.path.mkdir(parents=True, exist_ok=True)
            body = {"schema_version": SCHEMA_VERSION, "settings": settings.as_dict(), "settings_key": settings.key()}
            _write_atomic(manifest, json.dumps(body, indent=2))
        (self.path / POINTS).mkdir(exist_ok=True)

    @staticmethod
    def check(path: Path, settings: SweepSettings) -> bool:
        """Whether ``path`` holds a store of ``settings`` (True) or can become one (False: missing
        or an empty folder); ParameterError otherwise. Writes nothing."""
        if path.exists() and not path.is_dir():
            raise ParameterError(f"{path}: not a directory (a file); give a new or existing store folder")
        if (path / MANIFEST).exists():
            stored = _read_manifest(path)
            if stored != settings:
                a, b = _flat(asdict(stored)), _flat(asdict(settings))
                diff = ", ".join(f"{k}: stored {a[k]!r} vs given {b[k]!r}" for k in a if k != "key_omits" and a[k] != b[k])
                hint = f" (a store of 0.1.0: --method {METHOD_0_1_0} goes on with it)" if "method" in stored.key_omits else ""
                raise ParameterError(f"{path} holds a sweep with other settings ({diff}){hint}; use another --store")
            return True
        if path.exists() and any(path.iterdir()):
            raise ParameterError(f"{path} exists and is not a sweep store; use another --store")
        if not path.parent.is_dir():
            raise ParameterError(f"{path}: the folder {path.parent} does not exist (create it first)")
        return False

    @classmethod
    def open(cls, path: str | os.PathLike) -> SweepStore:
        if not Path(path).exists():
            raise FileFormatError(f"{path}: no such file or directory")
        return cls(path, _read_manifest(Path(path)))

    def point_path(self, key: str) -> Path:
        return self.path / POINTS / f"{key}.json"

    def commit(self, record: Mapping[str, Any]) -> Path:
        """Write one point's record atomically (refusing a record of other settings)."""
        if record["settings_key"] != self.settings.key():
            raise ParameterError(f"record {record['key']} was computed with other settings; not stored in {self.path}")
        path = self.point_path(record["key"])
        _write_atomic(path, json.dumps(record))
        return path

    def records(self) -> dict[str, dict[str, Any]]:
        """Every stored record by key (unreadable files are reported and left out: recomputed)."""
        out = {}
        for path in sorted((self.path / POINTS).glob("[!.]*.json")):
            try:
                record = json.loads(path.read_text())
            except (OSError, ValueError) as exc:
                warnings.warn(f"{path}: unreadable point file ({exc}); the point will be recomputed", stacklevel=2)
                continue
            if not isinstance(record, dict) or any(k not in record for k in RECORD_KEYS) or not isinstance(record["params"], dict):
                lacks = ", ".join(RECORD_KEYS) if not isinstance(record, dict) else ", ".join(k for k in RECORD_KEYS if k not in record)
                warnings.warn(f"{path}: damaged point file (not a record with {lacks}); the point will be recomputed", stacklevel=2)
                continue
            if record.get("settings_key") != self.settings.key() or record.get("key") != path.stem:
                warnings.warn(f"{path}: a point of other settings or another key; left out", stacklevel=2)
                continue
            out[path.stem] = record
        return out

    def view(self) -> xr.Dataset:
        """All stored points as one Dataset (dimension ``point``, sorted by the activities)."""
        return sweep_dataset(list(self.records().values()), self.settings)

    def write_view(self) -> xr.Dataset:
        """Rebuild the zarr view in the store from the point files; returns it. The new view is
        written aside (``.view-new-*``) and swapped in by renames, so that a failure or a kill
        while writing leaves the previous view whole (stale folders go at the next rebuild)."""
        ds = self.view()
        for stale in self.path.glob(".view-*"):
            shutil.rmtree(stale, ignore_errors=True)
        staging = Path(tempfile.mkdtemp(prefix=".view-new-", dir=self.path))
        trash = self.path / f".view-old-{staging.name[len('.view-new-'):]}"
        try:
            with warnings.catch_warnings():
                # zarr: strings and consolidated metadata are not in the v3 spec yet. Consolidated
                # metadata keeps readers from listing the folder.
                warnings.simplefilter("ignore", category=UserWarning)
                ds.to_zarr(staging, mode="w", consolidated=True)
            trash.mkdir()
            for entry in self.path.iterdir():
                if entry.name not in (MANIFEST, POINTS, "zarr.json") and not entry.name.startswith("."):
                    os.replace(entry, trash / entry.name)
            for entry in staging.iterdir():
                if entry.name != "zarr.json":
                    os.replace(entry, self.path / entry.name)
            os.replace(staging / "zarr.json", self.path / "zarr.json")
        finally:
            shutil.rmtree(staging, ignore_errors=True)
            shutil.rmtree(trash, ignore_errors=True)
        return ds


def _flat(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested dict as one level, the names dotted (solver.method)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, Mapping) else {f"{prefix}{k}": v})
    return out


def _read_manifest(path: Path) -> SweepSettings:
    try:
        body = json.loads((path / MANIFEST).read_text())
        return SweepSettings.from_dict(body["settings"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise FileFormatError(f"{path}: not a sweep store ({type(exc).__name__}: {exc})") from None


SCALARS = (
    "period",
    "frame_period",
    "phase_shift",
    "amplitude",
    "kappa_bar",
    "growth_rate",
    "drift",
    "speed",
    "rotation_rate",
)
SOLVER_STATS = ("n_steps", "n_rejected", "n_rhs_evals", "n_jac_evals", "t_reached")
RUN_STATS = ("wall_s", "cpu_s", "solver_wall_s")


def _number(value: object) -> float:
    return math.nan if value is None else float(value)


def _param(record: Mapping[str, Any], name: str) -> float:
    """A record's value of the numeric Params field ``name`` (as_dict leaves out defaults)."""
    return float(record["params"].get(name, Params.__dataclass_fields__[name].default))


def _word(record: Mapping[str, Any], name: str) -> str:
    """A record's value of the non-numeric Params field ``name`` as text (a vector as JSON)."""
    value = record["params"].get(name, Params.__dataclass_fields__[name].default)
    return value if isinstance(value, str) else json.dumps([float(x) for x in value])


def _sort_key(record: Mapping[str, Any]) -> tuple:
    """Activities first (as before seeds and other axes existed), then the other fields, then the seed."""
    others = [name for name in AXES if name not in ACTIVITIES]
    return (*(_param(record, a) for a in (*ACTIVITIES, *others)), str(record["params"]), record.get("seed", 0))


def ensemble_statistics(records: Sequence[Mapping[str, Any]], names: Sequence[str]) -> dict[str, np.ndarray]:
    """Per record (in the given order), the statistics of its ensemble, the records with the same
    parameters (all seeds): ``n_seeds`` (its records with status ok) and, for every outcome in
    ``names``, ``<name>_mean`` and ``<name>_sem`` (the standard error of the mean, std (ddof 1) /
    sqrt(n)) over the ok records where the outcome is defined; NaN where it is nowhere defined
    (the sem also with a single value)."""
    groups: dict[str, list[int]] = {}
    for i, r in enumerate(records):
        groups.setdefault(json.dumps(r["params"], sort_keys=True), []).append(i)
    out = {"n_seeds": np.zeros(len(records), dtype=np.int64)}
    out |= {f"{name}_{stat}": np.full(len(records), np.nan) for name in names for stat in ("mean", "sem")}
    for members in groups.values():
        ok = [i for i in members if records[i]["status"] == "ok"]
        out["n_seeds"][members] = len(ok)
        for name in names:
            x = np.array([_number(records[i].get(name)) for i in ok], dtype=float)
            x = x[np.isfinite(x)]
            if x.size:
                out[f"{name}_mean"][members] = x.mean()
            if x.size > 1:
                out[f"{name}_sem"][members] = x.std(ddof=1) / math.sqrt(x.size)
    return out


def sweep_dataset(records: Sequence[Mapping[str, Any]], settings: SweepSettings) -> xr.Dataset:
    """The records as a Dataset over ``point`` (one per record: a thermal point once per seed):
    the activities, ``temperature``, ``seed`` and any other Params field that varies as
    coordinates, ``classification`` ("failed" for failed points), ``status``, ``message``, the
    scalars (:data:`SCALARS`, :data:`THERMAL_SCALARS`), the Lyapunov exponent and its interval,
    solver statistics, the kymographs (point, kt, ku), and per point the statistics of its
    ensemble over the seeds (:func:`ensemble_statistics` of every scalar: ``<name>_mean``,
    ``<name>_sem``, ``n_seeds``; the same values on each of its seeds' points); NaN where not defined."""
    records = sorted(records, key=_sort_key)
    n = len(records)
    kt, ku = settings.kymograph_t, settings.kymograph_u
    kymo = np.full((n, kt, ku), np.nan)
    for i, r in enumerate(records):
        if r.get("kymograph"):
            k = np.array(r["kymograph"]["kappa"])
            kymo[i, : k.shape[0]] = k
    lyap = [r.get("lyapunov") or {"exponent": None, "ci": (None, None)} for r in records]

    def text(name: str, missing: str = "") -> tuple[str, np.ndarray]:
        return ("point", np.array([r.get(name) or missing for r in records], dtype=object))

    data = {
        "classification": text("classification", "failed"),
        "reason": text("reason"),
        "classification_paper": text("classification_paper", "failed"),
        "status": text("status"),
        "message": text("message"),
        "attempts": ("point", np.array([r["attempts"] for r in records], dtype=np.int64)),
        **{name: ("point", np.array([_number(r.get(name)) for r in records])) for name in (*SCALARS, *THERMAL_SCALARS)},
        **{name: ("point", values) for name, values in ensemble_statistics(records, (*SCALARS, *THERMAL_SCALARS)).items()},
        "lyapunov": ("point", np.array([_number(d["exponent"]) for d in lyap])),
        "lyapunov_lo": ("point", np.array([_number(d["ci"][0]) for d in lyap])),
        "lyapunov_hi": ("point", np.array([_number(d["ci"][1]) for d in lyap])),
        **{
            name: ("point", np.array([_number((r.get("solver") or {}).get(name)) for r in records]))
            for name in SOLVER_STATS
        },
        **{name: ("point", np.array([_number(r["run"].get(name)) for r in records])) for name in RUN_STATS},
        "kymograph": (("point", "kt", "ku"), kymo, {"long_name": "kappa over the classifier's window", "units": "1/L"}),
    }
    varying = [a for a in AXES if a not in (*ACTIVITIES, "temperature") and len({_param(r, a) for r in records}) > 1]
    coords = {a: ("point", np.array([_param(r, a) for r in records], dtype=float)) for a in (*ACTIVITIES, "temperature", *varying)}
    words = [w for w in WORDS if len({_word(r, w) for r in records}) > 1]
    coords |= {w: ("point", np.array([_word(r, w) for r in records], dtype=object)) for w in words}
    coords["seed"] = ("point", np.array([r.get("seed", 0) for r in records], dtype=np.int64))
    coords["key"] = ("point", np.array([r["key"] for r in records], dtype=object))
    sample = next((r["kymograph"] for r in records if r.get("kymograph")), None)
    if sample is not None:
        coords["kt"] = ("kt", np.pad(np.array(sample["t"]), (0, kt - len(sample["t"])), constant_values=np.nan))
        coords["ku"] = ("ku", np.array(sample["u"]))
    attrs = {"settings_json": json.dumps(settings.as_dict()), "settings_key": settings.key(), "params_json": json.dumps(common_params(records))}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def common_params(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The Params fields away from their defaults with the same value at every record's point
    (the ends, drag law, fields or stiffnesses that the whole sweep ran with; a view's ``params_json``)."""
    if not records:
        return {}
    defaults = {f.name: list(f.default) if isinstance(f.default, tuple) else f.default for f in fields(Params)}
    first = records[0]["params"]
    return {k: v for k, v in first.items() if v != defaults.get(k, ...) and all(r["params"].get(k, ...) == v for r in records)}


# ----------------------------------------------------------------------------
# Executors
# ----------------------------------------------------------------------------


class Executor(Protocol):
    """What :func:`run_sweep` needs of an executor."""

    def submit(self, params: Mapping[str, float], settings: SweepSettings, attempt: int) -> Any: ...

    def wait(self, futures: Iterable[Any], timeout: float) -> set[Any]: ...

    def lost(self, error: BaseException) -> bool: ...

    def restart(self) -> None: ...


class InlineExecutor:
    """Runs the points one at a time in this process, each when the driver waits for it, so that
    each is committed before the next starts (debugging, profiling, tests)."""

    def __init__(self) -> None:
        self._pending: dict[concurrent.futures.Future, tuple] = {}

    def submit(self, params: Mapping[str, float], settings: SweepSettings, attempt: int) -> concurrent.futures.Future:
        future: concurrent.futures.Future = concurrent.futures.Future()
        self._pending[future] = (params, settings, attempt)
        return future

    def wait(self, futures: Iterable[Any], timeout: float) -> set[Any]:
        futures = list(futures)
        future = next((f for f in futures if f in self._pending), None)
        if future is not None:
            try:
                future.set_result(run_point(*self._pending.pop(future)))
            except Exception as error:  # delivered through the future, as a pool would
                future.set_exception(error)
        return {f for f in futures if f.done()}

    def lost(self, error: BaseException) -> bool:
        return False

    def restart(self) -> None:
        pass

    def close(self) -> None:
        self._pending.clear()

    def __enter__(self) -> InlineExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _worker_init(parent: int) -> None:
    """In a pool worker: exit when the driver is gone (e.g. killed with -9), and leave Ctrl-C to it."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


#: Threads of the numerical libraries in a pool worker (one worker per core, one thread each),
#: unless set by the user.
WORKER_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def cores() -> int:
    """CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


class LocalExecutor:
    """A local pool of ``workers`` processes (default: one per core), started by spawning; the
    workers' numerical libraries run single-threaded (:data:`WORKER_THREADS`)."""

    def __init__(self, workers: int | None = None):
        self.workers = cores() if workers is None else int(workers)
        if self.workers < 1:
            raise ParameterError(f"workers={workers} must be >= 1")
        self._env = [name for name in WORKER_THREADS if name not in os.environ]
        os.environ.update(dict.fromkeys(self._env, "1"))  # inherited by the workers when they spawn
        self._start()

    def _start(self) -> None:
        self.pool = concurrent.futures.ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )

    def _stop(self) -> None:
        # the pool's processes (public as ProcessPoolExecutor.terminate_workers in Python >= 3.14)
        processes = list(getattr(self.pool, "_processes", {}).values())
        self.pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=5.0)

    def submit(self, params: Mapping[str, float], settings: SweepSettings, attempt: int) -> concurrent.futures.Future:
        return self.pool.submit(run_point, dict(params), settings, attempt)

    def wait(self, futures: Iterable[Any], timeout: float) -> set[Any]:
        return concurrent.futures.wait(list(futures), timeout, return_when=concurrent.futures.FIRST_COMPLETED).done

    def lost(self, error: BaseException) -> bool:
        return isinstance(error, BrokenProcessPool)

    def restart(self) -> None:
        self._stop()
        self._start()

    def close(self) -> None:
        self._stop()
        for name in self._env:
            os.environ.pop(name, None)
        self._env = []

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class DaskExecutor:
    """An existing Dask distributed cluster at ``address`` (e.g. ``tcp://HOST:PORT``); its workers
    need shapeflow importable. Tasks lost with a worker are rerun by the scheduler."""

    def __init__(self, address: str, timeout: float = 30.0):
        from distributed import Client
        from distributed.comm import parse_address
        from distributed.comm.registry import backends

        scheme = parse_address(address, strict=False)[0] if "://" in address else "tcp"
        if scheme not in backends:
            raise ParameterError(f"--scheduler {address}: unknown address scheme {scheme!r}; allowed: {', '.join(sorted(backends))}")
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, ValueError) as exc:
            raise ParameterError(f"--scheduler {address}: cannot connect ({exc})") from None

    def submit(self, params: Mapping[str, float], settings: SweepSettings, attempt: int) -> Any:
        key = f"shapeflow-point-{point_key(params, settings)}-{attempt}"
        return self.client.submit(run_point, dict(params), settings, attempt, key=key, pure=False)

    def wait(self, futures: Iterable[Any], timeout: float) -> set[Any]:
        from distributed import wait

        futures = list(futures)
        try:
            with self.client.as_current():
                return set(wait(futures, timeout=timeout, return_when="FIRST_COMPLETED").done)
        except TimeoutError:
            return {f for f in futures if f.done()}

    def lost(self, error: BaseException) -> bool:
        return False  # the scheduler reruns lost tasks itself; what still fails is a failure

    def restart(self) -> None:
        pass

    def close(self) -> None:
        self.client.close(timeout=10)

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ----------------------------------------------------------------------------
# The driver
# ----------------------------------------------------------------------------


@dataclass
class SweepReport:
    """Counts of a sweep run: points asked for, found in the store, computed now (committed),
    failed (recorded failed after their last attempt), retried; wall time [s]."""

    total: int
    skipped: int
    computed: int = 0
    failed: int = 0
    retried: int = 0
    wall_s: float = 0.0

    @property
    def remaining(self) -> int:
        return self.total - self.skipped - self.computed

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "remaining": self.remaining}


@dataclass
class Task:
    """One point to compute: its attempt number, the last attempt allowed in this run, the
    record of its previous (failed) attempt, and the pool generation it was submitted to."""

    params: dict[str, float]
    attempt: int
    last: int
    previous: dict[str, Any] | None = None
    generation: int = 0

    def retry(self, record: dict[str, Any]) -> Task:
        return Task(self.params, self.attempt + 1, self.last, record, self.generation)


def todo(store: SweepStore, points: Sequence[Mapping[str, float]], retry_failed: bool = False) -> list[Task]:
    """The points the store lacks: missing ones (up to :data:`MAX_ATTEMPTS` attempts), failed ones
    with attempts left, and with ``retry_failed`` every failed one (:data:`MAX_ATTEMPTS` more; one
    more for a failure that is not ``retryable``, which only a new attempt asked for reruns)."""
    stored = store.records()
    out: dict[str, Task] = {}
    for params in points:
        key = point_key(params, store.settings)
        previous = stored.get(key)
        if key in out or (previous is not None and previous["status"] != "failed"):
            continue
        done = 0 if previous is None else previous["attempts"]
        if previous is not None and not previous.get("retryable", True):
            last = done + 1 if retry_failed else done
        else:
            last = done + MAX_ATTEMPTS if retry_failed else MAX_ATTEMPTS
        if done < last:
            out[key] = Task(dict(params), done + 1, last, previous)
    return list(out.values())


def _with_history(record: dict[str, Any], previous: Mapping[str, Any] | None) -> dict[str, Any]:
    if previous is not None and previous["status"] == "failed":
        record["history"] = [*previous.get("history", []), f"attempt {previous['attempts']}: {previous['message']}"]
    return record


def run_sweep(
    store: SweepStore,
    points: Sequence[Mapping[str, float]],
    executor: Executor,
    progress: Callable[[SweepReport], None] | None = None,
    retry_failed: bool = False,
) -> SweepReport:
    """Compute every point of ``points`` the store lacks (:func:`todo`) on ``executor``, committing
    each record as it arrives. A failed point is committed (recorded) and resubmitted until its
    last attempt, unless its record is not ``retryable``; a broken local pool is restarted (at most :data:`MAX_POOL_RESTARTS` times in a
    row) and what was in flight resubmitted. ``progress(report)`` at the start and after each point."""
    start = time.perf_counter()
    unique = {point_key(p, store.settings): p for p in points}
    work = todo(store, list(unique.values()), retry_failed)
    report = SweepReport(total=len(unique), skipped=len(unique) - len(work))
    if progress is not None:
        progress(report)
    in_flight: dict[Any, Task] = {}
    generation, restarts = 0, 0

    def submit(task: Task) -> None:
        task.generation = generation
        in_flight[executor.submit(task.params, store.settings, task.attempt)] = task

    for task in work:
        submit(task)
    while in_flight:
        for future in executor.wait(in_flight, POLL_S):
            task = in_flight.pop(future)
            try:
                record = future.result()
            except Exception as error:  # any task error is recorded, never dropped
                if executor.lost(error) and restarts < MAX_POOL_RESTARTS:
                    if task.generation == generation:
                        executor.restart()
                        generation, restarts = generation + 1, restarts + 1
                    submit(task)
                    continue
                record = failed_record(
                    task.params, store.settings, task.attempt, f"worker error: {type(error).__name__}: {error}"
                )
            restarts = 0
            store.commit(_with_history(record, task.previous))
            if record["status"] == "failed" and record.get("retryable", True) and task.attempt < task.last:
                report.retried += 1
                submit(task.retry(record))
                continue
            report.computed += 1
            report.failed += record["status"] == "failed"
            report.wall_s = time.perf_counter() - start
            if progress is not None:
                progress(report)
    report.wall_s = time.perf_counter() - start
    return report
