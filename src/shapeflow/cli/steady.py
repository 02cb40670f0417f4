"""``shapeflow steady`` and ``shapeflow continue``: steady shapes and their branches.

``register(app)`` adds both commands to a Typer app. Exit codes as in :mod:`shapeflow.cli.common`:
0 success, 2 refused input, 3 no convergence or no such steady shape (message on stderr, with
the residual reached and a hint).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Optional, TypeVar

import typer

from shapeflow.cli.common import EXIT_SOLVER, OVERWRITE_HELP, check_output, fail, refuse_bad_input
from shapeflow.cli.defaults import SHAPES, STEADY_SIZE
from shapeflow.model.params import ParameterError, Params

F = TypeVar("F", bound=Callable[..., Any])

Shape = Annotated[str, typer.Option(help=f"Steady shape: {', '.join(SHAPES)} (U in alpha, hairpin in delta).")]
Model = Annotated[str, typer.Option(help="full (six-field model on the grid) or filament (Chebyshev BVP).")]
Intervals = Annotated[int, typer.Option(help="Grid intervals N of the full model.")]
Size = Annotated[int, typer.Option(help="Chebyshev intervals of the filament model.")]
Json = Annotated[bool, typer.Option("--json", help="Print one JSON object.")]

#: The preset each shape defaults to.
PRESET = {"u": "u-shape", "hairpin": "hairpin"}


def _guarded(command: F) -> F:
    """Bad input -> exit 2 (:func:`shapeflow.cli.common.refuse_bad_input`); no convergence or no
    such shape -> exit 3; 'error: ...' on stderr, no traceback."""

    @functools.wraps(command)
    def run(*args: Any, **kwargs: Any) -> Any:
        from shapeflow.solve import steady

        try:
            return command(*args, **kwargs)
        except (steady.ConvergenceError, steady.NoSteadyShape) as error:
            fail(str(error), EXIT_SOLVER)

    return refuse_bad_input(run)  # type: ignore[return-value]


def _params(shape: str, alpha: float | None, delta: float | None) -> Params:
    """The shape's preset with its parameter (alpha for u, delta for hairpin) overridden."""
    from shapeflow.solve import steady

    if shape not in steady.SHAPES:
        raise ParameterError(f"shape={shape!r}; allowed: {', '.join(steady.SHAPES)}")
    own = steady.SHAPES[shape][0]
    other = {"alpha": alpha, "delta": delta}
    stray = [name for name, value in other.items() if value is not None and name != own]
    if stray:
        raise ParameterError(f"--{stray[0]} does not apply to shape {shape!r} (its branch is in {own})")
    return Params.preset(PRESET[shape], **{own: other[own]})


def _range(text: str | None, name: str) -> tuple[float, float]:
    """'A:B' -> (A, B), finite."""
    try:
        a, b = (float(part) for part in (text or "").split(":"))
    except ValueError:
        raise ParameterError(f"--{name}={text!r}: give a range START:END, e.g. 40:100") from None
    if not (math.isfinite(a) and math.isfinite(b)) or a == b:
        raise ParameterError(f"--{name}={text!r}: START and END must be finite and different")
    return a, b


def check_steps(ds: float, ds_max: float, max_points: int) -> None:
    """Refuse continuation steps that are not finite and > 0, ds_max < ds, or fewer than 2 points."""
    if not (math.isfinite(ds) and ds > 0):
        raise ParameterError(f"--ds {ds}: the first step must be finite and > 0")
    if not (math.isfinite(ds_max) and ds_max >= ds):
        raise ParameterError(f"--ds-max {ds_max}: the largest step must be finite and >= --ds ({ds})")
    if max_points < 2:
        raise ParameterError(f"--max-points {max_points}: a branch needs at least 2 points")


def steady_command(
    ctx: typer.Context,
    shape: Shape = "u",
    alpha: Annotated[Optional[float], typer.Option(help="alpha [kR_perp/L^2] (shape u; default 50).")] = None,
    delta: Annotated[Optional[float], typer.Option(help="delta [kR_perp/L] (shape hairpin; default 10).")] = None,
    model: Model = "full",
    n: Intervals = 100,
    size: Size = STEADY_SIZE,
    start: Annotated[Optional[Path], typer.Option(help="Start Newton from the last frame of this run file.")] = None,
    stability: Annotated[bool, typer.Option(help="Compute the leading eigenvalues.")] = True,
    as_json: Json = False,
) -> None:
    """The steady shape (speed, rotation rate, curvature, stability) as a fixed point of the
    shape dynamics, reached along its branch from the straight rod's threshold or from --start."""
    if ctx.invoked_subcommand is not None:
        return
    from shapeflow.io.runfile import load
    from shapeflow.solve import steady

    run = load(start) if start is not None else None  # a missing or foreign file: exit 2
    found = steady.steady_state(_params(shape, alpha, delta), shape, model, n, size, run, stability)
    data = {"shape": shape, **found.as_dict()}
    if as_json:
        typer.echo(json.dumps(data))
        return
    for key in ("shape", "model", found.parameter, "speed", "rotation_rate", "kappa_bar", "kappa_max", "drift", "residual", "stable"):
        value = data.get(key)
        typer.echo(f"{key:>14}  {value:.8g}" if isinstance(value, float) else f"{key:>14}  {value}")


def figures_command(
    out: Annotated[Path, typer.Option(help="Directory for the figures (created if missing).")],
    model: Model = "full",
    sim_points: Annotated[int, typer.Option(help="Simulations overlaid on each branch.")] = 6,
) -> None:
    """Write Figs. 2(f), 2(j) and S1/S3 (steady shapes) as PNGs."""
    from shapeflow.paper.panels import steady_figures

    for path in steady_figures(out, model, sim_points):
        typer.echo(str(path))


def continue_command(
    shape: Shape = "u",
    alpha: Annotated[Optional[str], typer.Option(help="alpha range START:END (shape u), e.g. 40:100.")] = None,
    delta: Annotated[Optional[str], typer.Option(help="delta range START:END (shape hairpin), e.g. 10:5.")] = None,
    model: Model = "full",
    n: Intervals = 100,
    size: Size = STEADY_SIZE,
    ds: Annotated[float, typer.Option(help="First continuation step (L2 norm of dPi, plus d parameter).")] = 0.1,
    ds_max: Annotated[float, typer.Option(help="Largest continuation step.")] = 1.0,
    max_points: Annotated[int, typer.Option(help="Most points on the branch.")] = 200,
    out: Annotated[Path, typer.Option(help="Output NetCDF file of the branch.")] = Path("branch.nc"),
    overwrite: Annotated[bool, typer.Option(help=OVERWRITE_HELP)] = False,
    plot: Annotated[Optional[Path], typer.Option(help="Also draw the branch with simulated points to this image.")] = None,
    sim_points: Annotated[int, typer.Option(help="Simulations overlaid on the plot.")] = 5,
    as_json: Json = False,
) -> None:
    """Trace the shape's branch from START to END of its parameter's range (pseudo-arclength,
    stability of every point, folds / branch points / Hopf points detected) and write it."""
    import numpy as np

    from shapeflow.io.runfile import save
    from shapeflow.solve import steady

    check_steps(ds, ds_max, max_points)
    out = check_output(out, overwrite)
    if plot is not None:
        check_output(plot, overwrite, "--plot")
    own = steady.SHAPES[shape][0] if shape in steady.SHAPES else None
    text = {"alpha": alpha, "delta": delta}.get(own)
    if own is None or text is None:
        raise ParameterError(f"shape {shape!r} needs its range: --alpha START:END for u, --delta START:END for hairpin")
    first, last = _range(text, own)
    params = _params(shape, first if own == "alpha" else None, first if own == "delta" else None)
    result = steady.branch(params, shape, last, model, n, size, ds, ds_max, max_points)
    save(steady.branch_dataset(result, shape), out)
    summary = {
        "out": str(out),
        "points": len(result.shapes),
        "parameter": own,
        "range": [float(result.p[0]), float(result.p[-1])],
        "end": result.end,
        "events": [e.as_dict() for e in result.events],
        "stable_points": int(result.stable.sum()),
    }
    if plot is not None:
        from shapeflow.paper.runs import simulated_points
        from shapeflow.viz.steady_plots import branch_figure
        from shapeflow.viz.style import save_figure

        sims = simulated_points(params, own, np.linspace(result.p.min(), result.p.max(), sim_points)) if sim_points else None
        summary["plot"] = str(save_figure(branch_figure(result, shape, sims), plot))
    if as_json:
        typer.echo(json.dumps(summary))
        return
    typer.echo(f"{summary['points']} points, {own} from {summary['range'][0]:.6g} to {summary['range'][1]:.6g}: {result.end}")
    for e in result.events:
        typer.echo(f"  {e.kind:<14} at {own} = {e.p:.8g}")
    typer.echo(f"wrote {out}" + (f" and {summary['plot']}" if plot is not None else ""))


def register(app: typer.Typer) -> None:
    """Add ``steady`` (with its ``figures`` subcommand) and ``continue`` to ``app``."""
    group = typer.Typer(help="Steady shapes: fixed points of the shape dynamics.", add_completion=False, rich_markup_mode=None)
    group.callback(invoke_without_command=True)(_guarded(steady_command))
    group.command("figures")(_guarded(figures_command))
    app.add_typer(group, name="steady")
    app.command("continue")(_guarded(continue_command))
