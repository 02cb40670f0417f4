"""``shapeflow sweep`` and ``shapeflow phase-diagram``: parameter sweeps and their classified plane.

Exit codes (as :mod:`shapeflow.cli.common`): 0 every point computed, 2 refused input (nothing
computed), 3 some points are recorded as failed (their diagnoses are in the store), 130/143
interrupted by SIGINT/SIGTERM (every finished point is stored; rerun the same command to go on).
"""

from __future__ import annotations

import json
import math
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from shapeflow.cli.common import (
    DENSE_OUTPUT_HELP,
    DISCRETISATION_HELP,
    EXIT_SOLVER,
    FLOW_HELP,
    GRAVITY_HELP,
    METHOD_HELP,
    OVERWRITE_HELP,
    THERMAL_SCHEME_HELP,
    check_output,
    fail,
    parse_flow,
    parse_numbers,
    refuse_bad_input,
    refuse_redraw_if_active,
)
from shapeflow.cli.defaults import FIELDS_METHOD, METHOD, PRESET_T_END, T_END

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}

Spec = Annotated[
    str | None, typer.Option(help="A value, or a:b:k for k evenly spaced values from a to b inclusive [default: 0, or the preset's].")
]
#: Help of the options that set a non-numeric field of every point (``run``'s, fixed over the sweep).
CHOICE_HELP = {
    "preset": "Every point's parameters before the axes: one of the presets of run (e.g. hairpin, cilium) [default: the paper's defaults].",
    "hydro": "Drag law of every point: local or sbt (slender-body theory; --param aspect=... as an axis) [default: local, or the preset's].",
    "radius_profile": "Radius profile of --hydro sbt: uniform or spheroid [default: uniform].",
    "left": "End condition at u = 0 of every point: free, clamped or hinged [default: free, or the preset's].",
    "right": "End condition at u = L of every point [default: free, or the preset's].",
    "tip_load": "Direction of the tip force and torque: follower or dead [default: follower, or the preset's].",
}


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived during a sweep (a BaseException, like KeyboardInterrupt, so that
    no handler of task errors records it as a point's failure)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def _stop_on_signals() -> Iterator[None]:
    """SIGINT/SIGTERM raise :class:`Interrupted` in the driver (the workers ignore SIGINT)."""

    def handle(signum: int, frame: object) -> None:
        raise Interrupted(signum)

    saved = {sig: signal.signal(sig, handle) for sig in EXIT_CODES}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _progress(quiet: bool):
    """A context manager yielding progress(report) for :func:`shapeflow.sweep.driver.run_sweep`: a rich
    bar on stderr with points done, failed and the estimated time left."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    @contextmanager
    def bar():
        if quiet:
            yield None
            return
        columns = (
            TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("failed {task.fields[failed]}"),
            TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
        )  # fmt: skip
        with Progress(*columns, console=Console(stderr=True)) as progress:
            task = progress.add_task("points", total=None, failed=0)

            def update(report) -> None:
                progress.update(
                    task, total=report.total - report.skipped, completed=report.computed, failed=report.failed
                )

            yield update

    return bar()


def _counts_table(counts: dict[str, int]) -> str:
    rows = [("class", "points"), *counts.items(), ("total", sum(counts.values()))]
    return "\n".join(f"{name:<16}{n:>8}" for name, n in rows)


@refuse_bad_input
def sweep(
    store: Annotated[Path, typer.Option(help="The sweep's store (a directory, e.g. sweep.zarr).")],
    alpha: Spec = None,
    beta: Spec = None,
    delta: Spec = None,
    eps: Spec = None,
    temperature: Annotated[
        str | None, typer.Option(help="kB T [kR_perp/L] (>= 0): a value, or a:b:k [default: 0]. Points at temperature > 0 run "
                                 "the thermal model (experimental; docs: Thermal fluctuations), once per seed.")
    ] = None,
    preset: Annotated[str | None, typer.Option(help=CHOICE_HELP["preset"])] = None,
    hydro: Annotated[str | None, typer.Option(help=CHOICE_HELP["hydro"])] = None,
    radius_profile: Annotated[str | None, typer.Option(help=CHOICE_HELP["radius_profile"])] = None,
    left: Annotated[str | None, typer.Option(help=CHOICE_HELP["left"])] = None,
    right: Annotated[str | None, typer.Option(help=CHOICE_HELP["right"])] = None,
    tip_load: Annotated[str | None, typer.Option(help=CHOICE_HELP["tip_load"])] = None,
    flow: Annotated[str | None, typer.Option(help=f"Every point's {FLOW_HELP[0].lower()}{FLOW_HELP[1:]}")] = None,
    gravity: Annotated[str | None, typer.Option(help=f"Every point's {GRAVITY_HELP[0].lower()}{GRAVITY_HELP[1:]}")] = None,
    seeds: Annotated[
        int, typer.Option(help="Noise seeds per thermal point: the seeds 0 .. K-1, each its own record; the store's view "
                          "adds each outcome's mean and standard error over them (<name>_mean, <name>_sem, n_seeds).")
    ] = 1,
    param: Annotated[
        list[str] | None,
        typer.Option(help="NAME=SPEC: another numeric parameter as an axis (a value or a:b:k), e.g. gR=1e-4:1e-3:3 or "
                     "drag_ratio=0.5; repeatable."),
    ] = None,
    t_end: Annotated[
        float | None,
        typer.Option(help=f"Run length per point [T] [default: {T_END:g}; as run's with --preset: "
                     + ", ".join(f"{name} {t:g}" for name, t in PRESET_T_END.items()) + "]."),
    ] = None,
    n: Annotated[int, typer.Option(help="Grid intervals N.")] = 100,
    n_out: Annotated[int, typer.Option(help="Output intervals per run (the classifier's time resolution).")] = 2000,
    rtol: Annotated[float, typer.Option(help="Relative tolerance.")] = 1e-6,
    atol: Annotated[float, typer.Option(help="Absolute tolerance.")] = 1e-9,
    max_steps: Annotated[int, typer.Option(help="Step budget per run.")] = 5_000_000,
    spacing: Annotated[str, typer.Option(help="Grid spacing: uniform or clustered.")] = "uniform",
    discretisation: Annotated[str, typer.Option(help=DISCRETISATION_HELP)] = "finite-volume",
    method: Annotated[str | None, typer.Option(help=f"{METHOD_HELP} [default: {METHOD}; {FIELDS_METHOD} with --flow or --gravity].")] = None,
    dense_output: Annotated[bool, typer.Option(help=DENSE_OUTPUT_HELP)] = False,
    thermal_scheme: Annotated[str | None, typer.Option(help=f"{THERMAL_SCHEME_HELP} Needs a point at --temperature > 0.")] = None,
    lyapunov_t: Annotated[
        float, typer.Option(help="Run length of the Lyapunov exponent per deterministic point [T] (0: none; not for the thermal points).")
    ] = 0.0,
    workers: Annotated[
        int | None, typer.Option(help="Local worker processes [default: one per core]; 0: in this process.")
    ] = None,
    scheduler: Annotated[str | None, typer.Option(help="Run on this Dask cluster (tcp://HOST:PORT).")] = None,
    retry_failed: Annotated[bool, typer.Option(help="Also recompute points stored as failed.")] = False,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the counts as one JSON object.")] = False,
) -> None:
    """Run every point of the grid (the Cartesian product of the four activities, the temperature
    and any --param axes), storing each point's attractor, period, speed, rotation rate, kappa_bar,
    kymograph and solver statistics as it finishes. A thermal point (temperature > 0) runs once
    per seed (--seeds K: seeds 0 .. K-1), each a record of its own, and stores the equipartition
    ratio per field, the persistence length (passive rod) or the distributions of speed, rotation
    rate and kappa_bar (active rod); its class is undetermined. Rerunning the same command
    computes only what the store lacks."""
    from shapeflow.model.params import ParameterError, Params
    from shapeflow.numerics.stepping import SolverSettings
    from shapeflow.sweep.driver import (
        DaskExecutor,
        InlineExecutor,
        LocalExecutor,
        SweepSettings,
        SweepStore,
        check_size,
        grid_points,
        parse_values,
        point_key,
        run_sweep,
        spec_count,
        with_seeds,
    )
    from shapeflow.viz.phase_plots import class_counts

    t_end = PRESET_T_END.get(preset or "", T_END) if t_end is None else t_end  # as run's
    choices = {"hydro": hydro, "radius_profile": radius_profile, "left": left, "right": right, "tip_load": tip_load,
               "flow": None if flow is None else parse_flow(flow), "gravity": None if gravity is None else parse_numbers("--gravity", gravity, 3)}  # fmt: skip
    choices = {name: value for name, value in choices.items() if value is not None}
    base = Params.preset(preset, **choices) if preset else Params(**choices)
    given = {"alpha": alpha, "beta": beta, "delta": delta, "eps": eps, "temperature": temperature}
    specs = {name: spec for name, spec in given.items() if spec is not None} | _param_specs(param or [], base.hydro == "sbt")
    counts = {name: spec_count(spec, name) for name, spec in specs.items()}
    check_size({**counts, "seeds": max(seeds, 1)})  # before any value is built
    axes = {name: parse_values(spec, name) for name, spec in specs.items()}
    chosen = (FIELDS_METHOD if base.has_fields else None) if method is None else method  # as run's default
    solver = SolverSettings(rtol=rtol, atol=atol, max_steps=max_steps, dense_output=dense_output, **({} if chosen is None else {"method": chosen}))
    settings = SweepSettings(
        t_end=t_end, n=n, n_out=n_out, solver=solver, lyapunov_t=lyapunov_t, spacing=spacing, discretisation=discretisation,
        **({} if thermal_scheme is None else {"thermal_scheme": thermal_scheme}),
    )  # fmt: skip
    if scheduler and workers is not None:
        raise ParameterError("give --workers (local pool) or --scheduler (Dask cluster), not both")
    points = with_seeds(grid_points(axes, base), seeds)
    if seeds > 1 and not any(float(p.get("temperature", 0.0)) > 0.0 for p in points):
        raise ParameterError(
            f"--seeds {seeds} has no effect: no point is thermal (every --temperature is 0), and a deterministic point "
            "runs once; give --temperature > 0 or leave --seeds out"
        )
    extending = SweepStore.check(store, settings)  # nothing is written before every check has passed
    _refuse_unsupported(points, settings, method is not None, thermal_scheme is not None, extending)
    if scheduler:
        executor = DaskExecutor(scheduler)
    else:
        executor = InlineExecutor() if workers == 0 else LocalExecutor(workers)
    target = SweepStore(store, settings)  # before a signal can arrive: the message below reads it
    try:
        with _stop_on_signals(), executor, _progress(quiet) as progress:
            report = run_sweep(target, points, executor, progress, retry_failed)
    except Interrupted as stop:
        keys = {point_key(p, target.settings) for p in points}  # this sweep's points, not the whole store's
        kept = len(keys & target.records().keys())
        fail(
            f"sweep interrupted ({stop}) with {kept} of {len(keys)} points stored in {store}: "
            "rerun the same command to go on",
            EXIT_CODES[stop.signum],
        )
    view = target.write_view()
    counts = class_counts(view)
    if as_json:
        typer.echo(json.dumps({"report": report.as_dict(), "counts": counts, "store": str(store)}))
    else:
        typer.echo(_counts_table(counts))
        typer.echo(
            f"{report.total} points: {report.skipped} already stored, {report.computed} computed "
            f"({report.failed} failed, {report.retried} retries) in {report.wall_s:.1f} s; store {store}"
        )
    if report.failed:
        fail(f"{report.failed} points failed; their diagnoses are in {store} (message, history)", EXIT_SOLVER)


def _refuse_unsupported(
    points: list[dict[str, float]], settings, method_given: bool, scheme_given: bool, extending: bool = False
) -> None:
    """Refuse (ParameterError) the stepper options that a point's model would ignore or refuse:
    --method and --dense-output with thermal points (fixed steps), --thermal-scheme without one or
    a redrawing scheme with an active one, --discretisation spectral with a point that the spectral
    model does not cover (:func:`shapeflow.model.spectral.check_supported`). With ``extending`` (the
    store exists with these settings) an option that these points would only ignore is the store's,
    needed to open it: not refused (a midpoint-redraw store takes its temperature-0 points)."""
    from shapeflow.model import spectral
    from shapeflow.model.params import ACTIVITIES, ParameterError, Params
    from shapeflow.sweep.driver import split_seed

    thermal = [split_seed(p)[0] for p in points if float(p.get("temperature", 0.0)) > 0.0]
    given = [flag for flag, on in (("--method", method_given), ("--dense-output", settings.solver.dense_output)) if on]
    if given and thermal and not extending:
        raise ParameterError(
            f"{', '.join(given)}: not used by the thermal points (--temperature > 0), which take fixed steps with the "
            "thermal stepper; leave them out, or sweep the deterministic points (--temperature 0) on their own"
        )
    if settings.solver.dense_output and not extending and any(Params(**split_seed(p)[0]).has_fields for p in points):
        raise ParameterError(
            "--dense-output: not used with --flow or --gravity, which end a step at every frame (the base frame's "
            "rotation vector is wrapped there); leave it out"
        )
    if given and not extending and any(p.get("hydro") == "sbt" for p in points):
        raise ParameterError(
            f"{', '.join(given)}: not used by --hydro sbt, which runs scipy's BDF with an analytic dense Jacobian "
            "(--rtol, --atol and --max-steps apply to it); leave them out"
        )
    if settings.lyapunov_t > 0 and len(thermal) == len(points) and not extending:
        raise ParameterError(
            f"--lyapunov-t {settings.lyapunov_t:g}: not used by the thermal points (--temperature > 0), whose classes "
            "and exponents are undetermined; every point of this sweep is thermal: leave it out"
        )
    if scheme_given and not thermal and not extending:
        raise ParameterError("--thermal-scheme needs a point at --temperature > 0 (the deterministic model has no thermal stepper)")
    for values in thermal:
        active = {f"--{k}" if k in ACTIVITIES else f"--param {k}=": v for k, v in values.items() if k in (*ACTIVITIES, "p") and v != 0.0}
        ratios = {f"--param {k}=": v for k, v in values.items() if k in ("drag_ratio", "rot_drag_ratio") and v != 1.0}
        refuse_redraw_if_active(settings.thermal_scheme, active, ratios)
    if settings.grid().spectral:
        for point in points:
            try:
                spectral.check_supported(Params(**split_seed(point)[0]))
            except ParameterError as refused:
                raise ParameterError(f"--discretisation spectral, a point of the sweep: {refused}") from None


def _param_specs(items: list[str], sbt: bool) -> dict[str, str]:
    """--param NAME=SPEC items -> {name: spec}: numeric Params fields other than the activities and
    the temperature (they have their own options), each once. The slender-body drag's aspect ratio
    only with --hydro sbt (``sbt``): the local drag has no radius."""
    from shapeflow.model.params import ACTIVITIES, HYDRO_FIELDS, ParameterError
    from shapeflow.sweep.driver import AXES

    allowed = [name for name in AXES if name not in (*ACTIVITIES, "temperature") and (sbt or name not in HYDRO_FIELDS)]
    specs: dict[str, str] = {}
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        if name in HYDRO_FIELDS and not sbt:
            raise ParameterError(
                f"--param {item!r}: {name} sets the slender-body drag, and these points run the local drag (it has no "
                f"radius); give --hydro sbt, or one of {', '.join(allowed)}"
            )
        if not sep or name not in allowed:
            raise ParameterError(f"--param {item!r}: expected NAME=SPEC with NAME one of {', '.join(allowed)}")
        if name in specs:
            raise ParameterError(f"--param {name}=...: given twice")
        specs[name] = spec.strip()
    return specs


@refuse_bad_input
def phase_diagram(
    store: Annotated[Path, typer.Argument(help="A store written by 'shapeflow sweep'.")],
    out: Annotated[Path, typer.Option(help="Figure file (PNG, SVG, PDF by suffix).")] = Path("phase.png"),
    overwrite: Annotated[bool, typer.Option(help=OVERWRITE_HELP)] = False,
    x: Annotated[str, typer.Option(help="Horizontal axis: an activity, temperature or another swept parameter.")] = "alpha",
    y: Annotated[str, typer.Option(help="Vertical axis: an activity, temperature or another swept parameter.")] = "beta",
    quantity: Annotated[
        str | None,
        typer.Option(help="Colour the plane by this outcome's mean over the seeds (<NAME>_mean, one cell per point), "
                     "e.g. speed, rotation_rate, kappa_bar, persistence_length, instead of the attractor class."),
    ] = None,
    boundaries: Annotated[
        bool, typer.Option(help="Draw the linear-stability curves ((alpha, beta), delta = eps = 0).")
    ] = True,
    as_json: Annotated[bool, typer.Option("--json", help="Print the counts as one JSON object.")] = False,
) -> None:
    """Draw the classified plane of a sweep (with the linear-stability curves of the (alpha, beta)
    plane over it, like Fig. 3g) and print the number of points of each class; with --quantity,
    the plane coloured by an outcome's ensemble mean (thermal sweeps: seeds merged), whose cells
    (mean, standard error, seeds) are printed too."""
    from shapeflow.sweep.driver import SweepStore
    from shapeflow.viz.phase_plots import (
        NO_CURVES,
        class_counts,
        phase_diagram_figure,
        plane_axes,
        plane_quantity,
        stability_curves,
    )

    check_output(out, overwrite)
    view = SweepStore.open(store).write_view()
    if view.sizes["point"] == 0:
        fail(f"{store} holds no points yet")
    plane_axes(view, x, y)
    cells = None if quantity is None else plane_quantity(view, x, y, quantity)
    why = f"{NO_CURVES}; this sweep's fixed parameters: {view.attrs['params_json']}"
    try:
        curves = stability_curves(view) if boundaries and (x, y) == ("alpha", "beta") else None
    except ValueError as untraced:  # the continuation's steps scale with the box: a box far beyond Fig. 3g loses the curves
        curves, why = None, f"not traced in a box this large ({untraced})"
    path = phase_diagram_figure(view, out, x, y, curves, quantity)
    counts = class_counts(view)
    if as_json:
        body = {"counts": counts, "figure": str(path), "boundaries": curves is not None}
        if cells is not None:
            body["quantity"] = {"name": quantity, "axes": [x, y], **{k: [_finite_or_none(v) for v in vs] for k, vs in cells.items()}}
        typer.echo(json.dumps(body))
        return
    typer.echo(_counts_table(counts))
    if cells is not None:
        typer.echo(_cells_table(cells, x, y, quantity))
    missing = boundaries and curves is None
    typer.echo(
        f"figure: {path}"
        + (f" (no stability curves: {why})" if missing else "")
    )


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN: an undefined mean or error is null."""
    return value if math.isfinite(value) else None


def _cells_table(cells: dict[str, list], x: str, y: str, name: str) -> str:
    rows = [f"{x:>12} {y:>12} {name + ' mean':>20} {'sem':>10} {'seeds':>6}"]
    rows += [f"{a:12.6g} {b:12.6g} {m:20.6g} {e:10.3g} {k:6d}" for a, b, m, e, k in zip(*cells.values(), strict=True)]
    return "\n".join(rows)


def register(app: typer.Typer) -> None:
    """Add the ``sweep`` and ``phase-diagram`` commands to ``app``."""
    app.command("sweep")(sweep)
    app.command("phase-diagram")(phase_diagram)
