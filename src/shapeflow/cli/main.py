"""The ``shapeflow`` command line (also ``python -m shapeflow``); exit codes in :mod:`shapeflow.cli.common`."""

from __future__ import annotations

import json
import math
import signal
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from shapeflow._version import __version__
from shapeflow.cli import drag as cli_drag
from shapeflow.cli import profiles as cli_profiles
from shapeflow.cli import reconstruct as cli_reconstruct
from shapeflow.cli import stability as cli_stability
from shapeflow.cli import steady as cli_steady
from shapeflow.cli import sweep as cli_sweep
from shapeflow.cli import viz as cli_viz
from shapeflow.cli.common import (
    DENSE_OUTPUT_HELP,
    DISCRETISATION_HELP,
    EXIT_SOLVER,
    FLOW_HELP,
    GRAVITY_HELP,
    METHOD_HELP,
    OVERWRITE_HELP,
    SIGNS,
    THERMAL_SCHEME_HELP,
    check_drag_law,
    check_output,
    fail,
    parse_expression,
    parse_flow,
    parse_numbers,
    refuse_bad_input,
    refuse_redraw_if_active,
)
from shapeflow.cli.defaults import FIELDS_METHOD, METHOD, PRESET_T_END, T_END
from shapeflow.model.params import ACTIVITIES, ASPECT_RANGE, PRESETS, ParameterError

NUMBER_OR_EXPRESSION = "A number or an expression in u [L], t [T]."

app = typer.Typer(
    help="Shape-space dynamics of nonreciprocal active rods.",
    no_args_is_help=True,
    rich_markup_mode=None,  # help texts are plain: units in [brackets] are shown, not read as markup
    pretty_exceptions_enable=False,
    add_completion=False,
)

def _version(value: bool) -> None:
    if value:
        typer.echo(f"shapeflow {__version__}")
        raise typer.Exit()


@app.callback()
def main_options(
    version: Annotated[
        Optional[bool], typer.Option("--version", callback=_version, is_eager=True, help="Print the version.")
    ] = None,
) -> None:
    """Shape-space dynamics of nonreciprocal active rods."""


#: Least wall time [s] between two plain progress lines (stderr not a terminal).
PROGRESS_LINE_S = 1.0


def _progress_bar(t_end: float, quiet: bool):
    """A context manager yielding progress(t) for the integrator (called every ~0.2 s of wall
    time): a rich bar on a terminal stderr, removed when the run ends or fails (no stale line);
    otherwise plain lines "t = ... / ... T (..%), ... s" at most every PROGRESS_LINE_S, for logs."""
    import time
    from contextlib import contextmanager

    from rich.console import Console
    from rich.progress import (
        BarColumn,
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
        if not sys.stderr.isatty():
            start, last = time.monotonic(), [-math.inf]

            def line(t: float) -> None:
                now = time.monotonic()
                if now - last[0] >= PROGRESS_LINE_S:
                    last[0] = now
                    print(f"t = {t:.6g} / {t_end:.6g} T ({100 * t / t_end:.1f}%), {now - start:.0f} s", file=sys.stderr, flush=True)

            yield line
            return
        columns = (
            TextColumn("integrating"),
            BarColumn(),
            TextColumn("t = {task.completed:.4g} / {task.total:.4g}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        )
        with Progress(*columns, console=Console(stderr=True), transient=True) as progress:
            task = progress.add_task("run", total=t_end)
            yield lambda t: progress.update(task, completed=t)

    return bar()


def _load_writer() -> None:
    """Import the file writer's whole chain now (xarray's NetCDF backend loads h5py and dask on
    its first write, about a second), so that a run stopped by a signal is written at once."""
    import io

    import xarray as xr

    from shapeflow.io.runfile import ENGINE

    xr.Dataset({"x": ("i", [0.0])}).to_netcdf(io.BytesIO(), engine=ENGINE)


#: Options of ``run`` named otherwise than their Params field.
FLAGS = {"p": "--tangential-force"}


def _flag(name: str) -> str:
    """The option of ``run`` that sets the Params field ``name``."""
    return FLAGS.get(name, f"--{name.replace('_', '-')}")


def _split_activities(activities: dict[str, str | None], profile: list[str]) -> tuple[dict[str, float], dict[str, object]]:
    """Numbers become parameters, anything else an expression profile; NAME=EXPR adds profiles.
    Expressions are parsed here (errors name the option); a field given twice is refused."""
    numbers, profiles = {}, {}
    for name, text in activities.items():
        if text is None:
            continue
        try:
            numbers[name] = float(text)
        except ValueError:
            profiles[name] = parse_expression(_flag(name), text)
            continue
        if not math.isfinite(numbers[name]):
            shown = text if len(text) <= 24 else f"{text[:12]}... ({len(text)} characters)"
            raise ParameterError(f"{_flag(name)}: {shown} is not a finite number ({name} must be finite)")
    for item in profile:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not text.strip():
            raise ParameterError(f"--profile {item!r}: expected NAME=EXPR, e.g. alpha='50 + 20*sin(2*pi*t/0.1)'")
        if name in numbers or name in profiles:
            given = _flag(name) if name in activities and activities[name] is not None else f"--profile {name}=..."
            raise ParameterError(f"{given} and --profile {name}=...: both set {name}; give one of them")
        profiles[name] = parse_expression(f"--profile {name}", text)
    return numbers, profiles


#: Options of ``run`` that the run file fixes: refused with --resume (by name).
FIXED_BY_THE_FILE = (
    "preset", "alpha", "beta", "delta", "eps", "profile", "n", "spacing", "discretisation", "rtol", "atol", "method",
    "n_out", "dt_out", "ic", "seed", "max_steps", "temperature", "thermal_scheme", "left", "right", "tip_force", "tip_torque",
    "tip_load", "tangential_force", "drag_ratio", "rot_drag_ratio", "flow", "gravity", "dense_output",
)  # fmt: skip

#: Help of the options of ``run`` for the ends, the tip loads and the drag anisotropy
#: (docs/theory.md, "Ends and loads"); unset, they keep the preset's value or the paper's.
END_HELP = (
    "End condition at u = {u}: free (stress-free), clamped (position and frame fixed in the lab) "
    "or hinged (position fixed, torque-free) [default: free, or the preset's]."
)
LOAD_HELP = {
    "tip_force": "Compressive tip force f at u = L [kR_perp/L^2], any sign (negative pulls); needs --right free, "
    "and with --tip-load dead a clamped or hinged --left [default: 0, or the preset's].",
    "tip_torque": "Twisting tip torque at u = L [kR_perp/L], about the tip's tangent (follower) or the clamp's (dead); "
    "needs --right free [default: 0, or the preset's].",
    "tip_load": "Direction of the tip force and torque: follower (along the tip's tangent) or dead "
    "(fixed in the lab, along the clamp's tangent) [default: follower, or the preset's].",
    "tangential_force": "Tangential active force density p [kR_perp/L^3]: f = p e1 + ...; either sign "
    f"[default: 0, or the preset's]. {NUMBER_OR_EXPRESSION}",
    "drag_ratio": "g_par/g_perp of the translational drag (> 0; 1: isotropic, the paper's; 0.5: resistive force "
    "theory) [default: 1, or the preset's].",
    "rot_drag_ratio": "g_par/g_perp of the rotational drag (> 0; 1: isotropic, the paper's) [default: 1, or the preset's].",
    "flow": FLOW_HELP,
    "gravity": GRAVITY_HELP,
}



#: Help of the options of ``run`` for the drag law (docs/theory.md, "Slender-body theory in the integrator");
#: with --resume the file fixes them.
HYDRO_HELP = {
    "hydro": "Drag law: local (the paper's resistive drag gT, gR) or sbt (slender-body theory for the translation, "
    "8 pi mu = gT (c + 1), c = 2 ln(1/aspect); rotation local); sbt needs free ends, no --temperature and no "
    "--drag-ratio [default: local].",
    "aspect": f"Aspect ratio radius/length at the middle of the rod, in [{ASPECT_RANGE[0]:g}, {ASPECT_RANGE[1]:g}] (as drag "
    "--aspect); needs --hydro sbt [default: 0.01].",
    "radius_profile": "Radius a(u) of --hydro sbt: uniform (a = aspect L) or spheroid (a = 2 aspect sqrt(u (L - u))) "
    "[default: uniform].",
}
FIXED_BY_THE_FILE += tuple(HYDRO_HELP)


def _given(ctx: typer.Context, names: tuple[str, ...]) -> list[str]:
    """The options among ``names`` given on the command line (not left at their defaults)."""
    sources = {name: ctx.get_parameter_source(name) for name in names}
    return [name for name, source in sources.items() if source is not None and source.name != "DEFAULT"]


#: Options of ``run`` that a stepper does not read: (the case, the options, what runs instead).
UNUSED_BY = (
    (
        lambda params: params.temperature > 0.0, ("method", "rtol", "atol", "max_steps", "dense_output"),
        "a thermal run (--temperature > 0) takes fixed steps, at most 1e-4 T and dividing the output interval, "
        "with the --thermal-scheme stepper, without error control or a step budget",
    ),
    (
        lambda params: params.hydro == "sbt", ("method", "dense_output"),
        "--hydro sbt runs scipy's BDF with an analytic dense Jacobian, as the mobility couples every node "
        "(--rtol, --atol and --max-steps apply to it)",
    ),
    (
        lambda params: params.has_fields, ("dense_output",),
        "a run with --flow or --gravity ends a step at every frame (its base frame's rotation vector is wrapped there)",
    ),
)


def _refuse_unused_solver_options(ctx: typer.Context, params) -> None:
    """Refuse (ParameterError, exit 2) the solver options given on the command line that the run's
    stepper would silently ignore (:data:`UNUSED_BY`), naming them and what runs instead."""
    for applies, names, why in UNUSED_BY:
        given = _given(ctx, names)
        if given and applies(params):
            options = ", ".join(_flag(name) for name in given)
            raise ParameterError(f"{options}: not used by this run: {why}; leave {'it' if len(given) == 1 else 'them'} out")



class StopOnSignal:
    """Context manager: SIGINT/SIGTERM set ``reason`` (polled by the integrator) instead of killing."""

    EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}

    def __init__(self) -> None:
        self.reason: str | None = None

    def __enter__(self) -> "StopOnSignal":
        self._saved = {sig: signal.signal(sig, self._handle) for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)

    def _handle(self, signum: int, frame) -> None:
        self.reason = signal.Signals(signum).name

    def __call__(self) -> str | None:
        return self.reason


@app.command()
@refuse_bad_input
def run(
    ctx: typer.Context,
    preset: Annotated[
        Optional[str], typer.Option(help=f"Preset: the paper's regimes or a clamped rod (cilium, column): {', '.join(PRESETS)}.")
    ] = None,
    alpha: Annotated[Optional[str], typer.Option(help=f"Apolar active force alpha [kR_perp/L^2]; {SIGNS['alpha']}. {NUMBER_OR_EXPRESSION}")] = None,
    beta: Annotated[Optional[str], typer.Option(help=f"Polar active torque beta [kR_perp/L]; {SIGNS['beta']}. {NUMBER_OR_EXPRESSION}")] = None,
    delta: Annotated[Optional[str], typer.Option(help=f"Chiral active torque delta [kR_perp/L]; {SIGNS['delta']}. {NUMBER_OR_EXPRESSION}")] = None,
    eps: Annotated[Optional[str], typer.Option(help=f"Odd (polar chiral) active force eps [kR_perp/L^2]; {SIGNS['eps']}. {NUMBER_OR_EXPRESSION}")] = None,
    left: Annotated[Optional[str], typer.Option(help=END_HELP.format(u="0"), show_default=False)] = None,
    right: Annotated[Optional[str], typer.Option(help=END_HELP.format(u="L"), show_default=False)] = None,
    tip_force: Annotated[Optional[float], typer.Option(help=LOAD_HELP["tip_force"])] = None,
    tip_torque: Annotated[Optional[float], typer.Option(help=LOAD_HELP["tip_torque"])] = None,
    tip_load: Annotated[Optional[str], typer.Option(help=LOAD_HELP["tip_load"])] = None,
    tangential_force: Annotated[Optional[str], typer.Option(help=LOAD_HELP["tangential_force"])] = None,
    drag_ratio: Annotated[Optional[float], typer.Option(help=LOAD_HELP["drag_ratio"])] = None,
    rot_drag_ratio: Annotated[Optional[float], typer.Option(help=LOAD_HELP["rot_drag_ratio"])] = None,
    hydro: Annotated[Optional[str], typer.Option(help=HYDRO_HELP["hydro"])] = None,
    aspect: Annotated[Optional[float], typer.Option(help=HYDRO_HELP["aspect"])] = None,
    radius_profile: Annotated[Optional[str], typer.Option(help=HYDRO_HELP["radius_profile"])] = None,
    flow: Annotated[Optional[str], typer.Option(help=LOAD_HELP["flow"])] = None,
    gravity: Annotated[Optional[str], typer.Option(help=LOAD_HELP["gravity"])] = None,
    n: Annotated[int, typer.Option(help="Grid intervals N.")] = 100,
    spacing: Annotated[str, typer.Option(help="Grid spacing: uniform or clustered.")] = "uniform",
    discretisation: Annotated[str, typer.Option(help=DISCRETISATION_HELP)] = "finite-volume",
    rtol: Annotated[float, typer.Option(help="Relative tolerance.")] = 1e-6,
    atol: Annotated[float, typer.Option(help="Absolute tolerance.")] = 1e-9,
    method: Annotated[
        Optional[str], typer.Option(help=f"{METHOD_HELP} [default: {METHOD}; {FIELDS_METHOD} with --flow or --gravity]; not with --hydro sbt (BDF).")
    ] = None,
    dense_output: Annotated[
        bool, typer.Option(help=DENSE_OUTPUT_HELP)
    ] = False,
    t_end: Annotated[
        Optional[float],
        typer.Option(
            help=f"Final time [T] [default: {T_END:g}; "
            + ", ".join(f"{name} {t:g}" for name, t in PRESET_T_END.items())
            + "]; with --resume a later one extends the run."
        ),
    ] = None,
    n_out: Annotated[Optional[int], typer.Option(help="Number of output intervals [default: 200].")] = None,
    dt_out: Annotated[Optional[float], typer.Option(help="Output interval [T] (instead of --n-out).")] = None,
    ic: Annotated[str, typer.Option(help="Initial condition: paper or random.")] = "paper",
    seed: Annotated[int, typer.Option(help="Seed (>= 0) of the random initial condition and of the thermal noise.")] = 0,
    temperature: Annotated[
        float, typer.Option(help="kB T [kR_perp/L] (>= 0; persistence length kR_perp/kB T); 0: the deterministic model. Experimental: equipartition per field holds to ~1%, but at strong noise (persistence length <~ 5 L) the tangent correlation decays too fast with the default stepper (l_p = 0.65 L for L at N = 100; summary notes it); for a passive rod use --thermal-scheme midpoint-redraw (docs: Thermal fluctuations).")
    ] = 0.0,
    thermal_scheme: Annotated[
        Optional[str],
        typer.Option(help=f"{THERMAL_SCHEME_HELP} Needs --temperature > 0."),
    ] = None,
    max_steps: Annotated[int, typer.Option(help="Step budget of the whole run.")] = 5_000_000,
    out: Annotated[Optional[Path], typer.Option(help="Output NetCDF file [default: run.nc, or the resumed file].")] = None,
    overwrite: Annotated[bool, typer.Option(help=OVERWRITE_HELP)] = False,
    checkpoint_every: Annotated[
        Optional[float], typer.Option(help="Write the run so far to --out every DT of simulated time [T].")
    ] = None,
    resume: Annotated[
        Optional[Path],
        typer.Option(help="Continue an interrupted run file (the file defines the run; a later --t-end extends it)."),
    ] = None,
    profile: Annotated[
        Optional[list[str]],
        typer.Option(help="NAME=EXPR: any stiffness, drag or activity as an expression in u [L] and t [T]; repeatable."),
    ] = None,
    reconstruct: Annotated[bool, typer.Option(help="Add the rod in space (r, frames) to the file.")] = False,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Simulate the rod and write the trajectory to a NetCDF file.

    SIGINT/SIGTERM stop the run cleanly: the frames so far are written, flagged
    interrupted (resume with --resume FILE), and the exit code is 130/143. After the
    last frame, the complete run is written first (the reconstruction finished, or
    skipped if not begun), with the same exit code.
    """
    from shapeflow.io.runfile import load, save
    from shapeflow.model.grid import Grid
    from shapeflow.numerics.stepping import (
        SolverFailure,
        SolverSettings,
        default_method,
        intervals_of,
    )

    if resume is not None:
        fixed = _given(ctx, FIXED_BY_THE_FILE)
        if fixed:
            options = ", ".join(f"--{name.replace('_', '-')}" for name in fixed)
            raise ParameterError(f"--resume continues the stored run, which fixes {options}; do not give them with it")
        previous = load(resume)
        reconstruct = reconstruct or "r" in previous  # an extended run keeps its reconstruction, redone over all frames
        if _given(ctx, ("t_end",)):
            from shapeflow.io.runfile import extend_schedule

            previous = extend_schedule(previous, t_end)
        out = check_output(resume if out is None else out, overwrite, own=resume)
        t_total = float(json.loads(previous.attrs["config_json"])["schedule"]["t_end"])

        def start(**hooks):
            from shapeflow.solve.simulate import resume as resume_run

            return resume_run(previous, **hooks)
    else:
        from shapeflow.model.coefficients import Profiles
        from shapeflow.model.params import Params

        if seed < 0:
            raise ParameterError(f"--seed {seed}: must be an integer >= 0")
        if not (math.isfinite(temperature) and temperature >= 0.0):
            raise ParameterError(f"--temperature {temperature}: must be finite and >= 0 (kB T in units of kR_perp/L)")
        if thermal_scheme is not None:
            from shapeflow.numerics.stochastic import SCHEMES

            if thermal_scheme not in SCHEMES:
                raise ParameterError(f"--thermal-scheme {thermal_scheme}: allowed: {', '.join(SCHEMES)}")
            if temperature == 0.0:
                raise ParameterError("--thermal-scheme needs --temperature > 0 (the deterministic model has no thermal stepper)")
        if _given(ctx, ("seed",)) and ic == "paper" and temperature == 0.0:
            raise ParameterError(
                f"--seed {seed} has no effect: the run is deterministic (--temperature 0) from the paper's initial "
                "condition; it needs --ic random or --temperature > 0"
            )
        check_drag_law(ctx, hydro, aspect)  # as ``drag``'s: one range, one message
        activities = {"alpha": alpha, "beta": beta, "delta": delta, "eps": eps, "p": tangential_force}
        numbers, profiles = _split_activities(activities, profile or [])
        ends = {"left": left, "right": right, "tip_force": tip_force, "tip_torque": tip_torque, "tip_load": tip_load}
        fields = {"flow": None if flow is None else parse_flow(flow), "gravity": None if gravity is None else parse_numbers("--gravity", gravity, 3)}
        given = numbers | {k: v for k, v in (ends | {"drag_ratio": drag_ratio, "rot_drag_ratio": rot_drag_ratio} | fields).items() if v is not None}
        given |= {k: v for k, v in {"hydro": hydro, "aspect": aspect, "radius_profile": radius_profile}.items() if v is not None}
        params = Params.preset(preset, **given) if preset else Params(**given)
        t_end = PRESET_T_END.get(preset, T_END) if t_end is None else t_end
        params = params.replace(temperature=temperature) if temperature > 0.0 else params
        _refuse_unused_solver_options(ctx, params)
        active = {name: getattr(params, name) for name in (*ACTIVITIES, "p") if getattr(params, name) != 0.0}
        ratios = {_flag(name): getattr(params, name) for name in ("drag_ratio", "rot_drag_ratio") if getattr(params, name) != 1.0}
        refuse_redraw_if_active(thermal_scheme, {_flag(name): value for name, value in active.items()}, ratios)
        grid = Grid(n=n, spacing=spacing, discretisation=discretisation)
        chosen = default_method(params.has_fields) if method is None else method
        settings = SolverSettings(rtol=rtol, atol=atol, max_steps=max_steps, method=chosen, dense_output=dense_output)
        if not (math.isfinite(t_end) and t_end > 0):
            raise ParameterError(f"t_end={t_end} must be finite and > 0")
        if dt_out is not None:
            intervals_of(t_end, dt_out, ("--dt-out", "--t-end", "--n-out"))
        out = check_output(Path("run.nc") if out is None else out, overwrite)
        table = Profiles(profiles)
        table.table(params, grid, t_end)  # every profile checked (finite, positive) before the progress bar; cached
        t_total = t_end

        def start(**hooks):
            from shapeflow.solve.simulate import simulate

            return simulate(
                params, t_end, n_out=n_out, dt_out=dt_out, grid=grid, settings=settings, y0=ic, seed=seed,
                profiles=table, thermal_scheme=thermal_scheme, **hooks,
            )  # fmt: skip

    _load_writer()
    with StopOnSignal() as stop:  # also over the reconstruction and the final write: a signal there waits for them
        with _progress_bar(t_total, quiet) as progress:
            try:
                ds = start(
                    progress=progress,
                    checkpoint=lambda partial: save(partial, out),
                    checkpoint_every=checkpoint_every,
                    should_stop=stop,
                )
            except SolverFailure as failure:
                save(failure.dataset, out)
                code = StopOnSignal.EXIT_CODES.get(stop.reason, EXIT_SOLVER)
                fail(f"{failure}; partial trajectory written to {out}", code)
        skipped = reconstruct and stop.reason is not None  # stopped after the last frame: write what is done
        if reconstruct and not skipped:
            from shapeflow.analysis.reconstruct import reconstruct_dataset

            ds = reconstruct_dataset(ds)
        save(ds, out)
    if not quiet:
        typer.echo(f"wrote {out} ({ds.sizes['t']} frames, solver {ds.attrs['stat_solver_wall_s']:.3g} s)", err=True)
    if stop.reason is not None:
        later = f"; without the reconstruction (add it with: shapeflow reconstruct {out})" if skipped else ""
        typer.echo(f"stopped by {stop.reason} after the last frame: the complete run is written to {out}{later}", err=True)
        raise typer.Exit(StopOnSignal.EXIT_CODES[stop.reason])


@app.command()
@refuse_bad_input
def summary(
    path: Annotated[Path, typer.Argument(help="A run file written by 'shapeflow run'.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    no_lyapunov: Annotated[
        bool, typer.Option("--no-lyapunov", help="Skip the Lyapunov exponent of aperiodic runs (computed by default).")
    ] = False,
    lyapunov_t: Annotated[
        Optional[float],
        typer.Option(help="Length [T] of the Lyapunov run; by default it runs until its 95% interval is within +-15% (at most 8 T)."),
    ] = None,
    lyapunov_spectrum: Annotated[
        int, typer.Option(help="Also the leading K Lyapunov exponents (QR of K tangent vectors), 0: none.")
    ] = 0,
    floquet: Annotated[
        int, typer.Option(help="Also the leading K Floquet multipliers of a limit cycle, 0: none.")
    ] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress lines on stderr.")] = False,
) -> None:
    """Print the observables of a run (speed, rotation, curvature, solver cost, attractor); the
    progress of a long computation (the Lyapunov run) goes to stderr, one line every 0.25 T."""
    from shapeflow.analysis.summary import THERMAL_UNITS, UNITS, extended_summary
    from shapeflow.io.runfile import load

    if not quiet:
        _progress_lines_on_stderr()

    if lyapunov_t is not None and not (math.isfinite(lyapunov_t) and lyapunov_t > 0):
        raise ParameterError(f"--lyapunov-t={lyapunov_t} must be finite and > 0")
    for name, k in (("--lyapunov-spectrum", lyapunov_spectrum), ("--floquet", floquet)):
        if not 0 <= k <= 64:
            raise ParameterError(f"{name}={k} must be in [0, 64]")
    result = extended_summary(load(path), not no_lyapunov, lyapunov_t, lyapunov_spectrum, floquet)
    if as_json:
        typer.echo(json.dumps(result))
        return
    # "thermal" (an active thermal run's statistics) is shown as its thermal.* rows, or not at all when None
    rows = [(key, _shown(value, UNITS.get(key))) for key, value in result.items() if not isinstance(value, dict) and key != "thermal"]
    rows += [(key, _describe(key, result[key])) for key in ("lyapunov", "lyapunov_spectrum", "floquet", "equipartition") if isinstance(result.get(key), dict)]
    rows += [(f"thermal.{key}", _shown(value, THERMAL_UNITS.get(key))) for key, value in (result.get("thermal") or {}).items()]  # an active thermal run's statistics
    width = max(len(key) for key, _ in rows)  # one column for every key, the longest (thermal.*) included
    for key, text in rows:
        typer.echo(f"{key:>{width}}  {text}")


def _shown(value: object, unit: str | None = None) -> str:
    """A value of the plain-text summary: floats (alone or in a list) to 6 digits, then the unit (none for None)."""
    if isinstance(value, float):
        text = f"{value:.6g}"
    elif isinstance(value, list) and value and all(isinstance(x, float) for x in value):
        text = "[" + ", ".join(f"{x:.6g}" for x in value) + "]"
    else:
        text = f"{value}"
    return text if unit is None or value is None else f"{text} {unit}"


def _progress_lines_on_stderr() -> None:
    """Show the package's INFO log lines (progress of long analyses) on stderr, once."""
    import logging

    log = logging.getLogger("shapeflow")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(handler)
    log.setLevel(logging.INFO)


def _describe(key: str, d: dict) -> str:
    """One line for the Lyapunov / Floquet / equipartition results of the summary."""
    if key == "equipartition":
        return ", ".join(f"{field} {ratio:.3f} +- {err:.3f}" for field, (ratio, err) in d.items()) + " (energy / its equipartition value)"
    if key == "lyapunov":
        lo, hi = d["ci"]
        return f"{d['exponent']:.4g} 1/T, 95% interval [{lo:.4g}, {hi:.4g}] ({d['method']}, run {d['t_run']:.3g} T)"
    if key == "lyapunov_spectrum":
        return ", ".join(f"{x:.4g}" for x in d["exponents"]) + f" 1/T (run {d['t_run']:.3g} T)"
    return ", ".join(f"{abs(complex(*m)):.4g}" for m in d["multipliers"]) + f" (|multipliers| over {d['period']:.4g} T)"


#: The demo's runs: preset and final time [T].
DEMO_RUNS = {"u-shape": 0.5, "hairpin": 0.6, "limit-cycle": 0.5, "chaos": 0.1}


@app.command()
@refuse_bad_input
def demo(
    out: Annotated[Path, typer.Option(help="Folder for the runs, figures and summaries.")] = Path("results"),
    quiet: Annotated[bool, typer.Option(help="No progress bars.")] = False,
    overwrite: Annotated[bool, typer.Option(help=OVERWRITE_HELP)] = False,
) -> None:
    """Simulate the paper's four regimes (N = 100) and write runs, figures and a summary table."""
    from shapeflow.cli.common import check_output_folder

    check_output_folder(out)
    if out.is_dir():  # every file the demo writes, checked before minutes of work
        for name in [f"{preset}{suffix}" for preset in DEMO_RUNS for suffix in (".nc", ".png")] + ["summary.json"]:
            check_output(out / name, overwrite)
    from shapeflow.analysis.summary import summary as compute_summary
    from shapeflow.io.runfile import save
    from shapeflow.model.params import Params
    from shapeflow.solve.simulate import simulate
    from shapeflow.viz.plot import overview

    out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for preset, t_end in DEMO_RUNS.items():
        with _progress_bar(t_end, quiet) as progress:
            ds = simulate(Params.preset(preset), t_end, n_out=400, progress=progress)
        save(ds, out / f"{preset}.nc")
        overview(ds, out / f"{preset}.png")
        rows[preset] = compute_summary(ds)
    (out / "summary.json").write_text(json.dumps(rows, indent=2))
    typer.echo(f"{'preset':>12} {'speed':>9} {'|Omega|':>9} {'kappa_bar':>9} {'dkappa/dt':>9} {'steps':>7} {'solver s':>8}")
    for preset, r in rows.items():
        typer.echo(
            f"{preset:>12} {r['speed_mean']:9.4g} {r['angular_speed_mean']:9.4g} {r['kappa_bar']:9.4g} "
            f"{r['dkappa_dt_mean']:9.3g} {r['n_steps']:7d} {r['solver_wall_s']:8.3f}"
        )
    typer.echo(f"runs (*.nc), figures (*.png) and summary.json are in {out}/")


cli_reconstruct.register(app)
cli_steady.register(app)
cli_viz.register(app)
cli_sweep.register(app)
cli_drag.register(app)
cli_profiles.register(cli_stability.app)
app.add_typer(cli_stability.app, name="stability")


def main() -> None:
    """Entry point of the console script."""
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
