"""``shapeflow stability ...``: linear stability of the straight rod on the slow manifold.

Every command prints a short table, or JSON with ``--json``. Bad input (non-finite numbers,
sizes or counts out of range) prints the parameter and its allowed range and exits with code 2.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from shapeflow.cli.common import OVERWRITE_HELP, SIGNS, check_output, refuse_bad_input
from shapeflow.cli.defaults import MAX_SIZE, MIN_SIZE
from shapeflow.cli.defaults import STABILITY_SIZE as DEFAULT_SIZE

app = typer.Typer(
    help="Linear stability of the straight rod: spectra of L = -d4 - mu d3 - nu d2, thresholds, "
    "exceptional point, Hopf points and the (alpha, beta) stability boundaries.",
    no_args_is_help=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
    add_completion=False,
)

Size = Annotated[int, typer.Option(help=f"Galerkin basis size ({MIN_SIZE}..{MAX_SIZE}).")]
Json = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]


Left = Annotated[str, typer.Option(help="End at u = 0: free, clamped or hinged (v = 0, torque-free).")]
Right = Annotated[str, typer.Option(help="End at u = L: free, clamped or hinged; a tip load needs free.")]
TipLoad = Annotated[
    str | None,
    typer.Option(
        help="Tip force kind at u = L: follower (along the tangent) or dead (fixed in the lab; "
        "needs --left clamped or hinged)."
    ),
]
DragRatio = Annotated[
    float, typer.Option(help="g_par / g_perp of the translational drag (> 0; 1/2: resistive force theory).")
]
Tangential = Annotated[float, typer.Option(help="Tangential active force density p [kR_perp/L^3] (along e1).")]


def _ends_dict(params: Any) -> dict[str, Any]:
    """The ends and loads of ``params`` as the JSON output's ``ends``."""
    names = ("left", "right", "tip_load", "drag_ratio")
    return {**{name: getattr(params, name) for name in names}, "tangential_force": params.p}


def _emit(as_json: bool, data: dict[str, Any], table: list[str]) -> None:
    typer.echo(json.dumps(data, indent=2) if as_json else "\n".join(table))


def _ends(left: str, right: str, tip_load: str | None, drag_ratio: float, tangential_force: float, **activities: float):
    """The Params of these ends and loads, or None for the paper's free rod (all options at their defaults)."""
    from shapeflow.model.params import Params

    if (left, right, tip_load, drag_ratio, tangential_force) == ("free", "free", None, 1.0, 0.0):
        return None
    return Params(
        left=left, right=right, tip_load=tip_load or "follower", drag_ratio=drag_ratio, p=tangential_force, **activities
    )


@app.command()
@refuse_bad_input
def spectrum(
    alpha: Annotated[float, typer.Option(help="Apolar achiral active force alpha [kR_perp/L^2]; " + SIGNS["alpha"] + ".")] = 0.0,
    beta: Annotated[float, typer.Option(help="Polar achiral active torque beta [kR_perp/L]; " + SIGNS["beta"] + ".")] = 0.0,
    delta: Annotated[float, typer.Option(help="Apolar chiral active torque delta [kR_perp/L]; " + SIGNS["delta"] + ".")] = 0.0,
    eps: Annotated[float, typer.Option(help="Polar chiral active force eps [kR_perp/L^2]; " + SIGNS["eps"] + ".")] = 0.0,
    k: Annotated[int, typer.Option(help="Number of leading eigenvalues (>= 1, at most the resolved ones).")] = 6,
    size: Size = DEFAULT_SIZE,
    as_json: Json = False,
    left: Left = "free",
    right: Right = "free",
    tip_load: TipLoad = None,
    tip_force: Annotated[float, typer.Option(help="Compressive tip force f at u = L [kR_perp/L^2].")] = 0.0,
    drag_ratio: DragRatio = 1.0,
    tangential_force: Tangential = 0.0,
) -> None:
    """Leading eigenvalues zeta [1/T] of L (mu = beta + i delta, nu = alpha - i eps), each checked
    against a second resolution; with --left/--right/--tip-load/--tip-force/--drag-ratio/
    --tangential-force, of the slow-manifold operator of that rod (docs/theory.md, "Ends and
    loads: the slow manifold")."""
    import numpy as np

    from shapeflow.model.params import ParameterError
    from shapeflow.solve import stability

    mu, nu = stability.complex_activities(alpha, beta, delta, eps)
    activities = {"alpha": alpha, "beta": beta, "delta": delta, "eps": eps}
    params = _ends(left, right, tip_load, drag_ratio, tangential_force, **activities)
    if params is None and tip_force != 0.0:
        raise ParameterError("--tip-force needs --tip-load (follower or dead) and the ends it acts on")
    try:
        with np.errstate(all="ignore"):
            if params is None:
                result = stability.converged_spectrum(mu, nu, k=k, size=size)
            else:
                from shapeflow.solve import stability_ends

                result = stability_ends.converged_spectrum_ends(params.replace(tip_force=tip_force), k=k, size=size)
        finite = bool(np.all(np.isfinite(result.zeta)) and np.all(np.isfinite(result.error)))
    except ParameterError:
        raise
    except (ValueError, np.linalg.LinAlgError):  # a matrix with inf or NaN entries
        finite = False
    if not finite:
        raise ParameterError(
            f"the spectrum at mu = {mu:.3g}, nu = {nu:.3g} is not finite (activities too large for double "
            "precision); give smaller --alpha, --beta, --delta, --eps"
        )
    data = {
        "eigenvalues": [[z.real, z.imag] for z in result.zeta],
        "error": result.error.tolist(),
        "mu": [mu.real, mu.imag],
        "nu": [nu.real, nu.imag],
        "size": result.size,
        "check_size": result.check_size,
    }
    if params is not None:
        data["ends"] = {**_ends_dict(params), "tip_force": tip_force}
    table = [
        f"mu = {mu}, nu = {nu}; size {result.size}, checked at {result.check_size}",
        f"{'n':>3} {'Re zeta':>22} {'Im zeta':>22} {'rel. change':>12}",
    ]
    table += [
        f"{n:>3} {z.real:>22.14g} {z.imag:>22.14g} {e:>12.1e}"
        for n, (z, e) in enumerate(zip(result.zeta, result.error, strict=True), 1)
    ]
    _emit(as_json, data, table)


@app.command()
@refuse_bad_input
def thresholds(
    size: Size = DEFAULT_SIZE,
    as_json: Json = False,
    left: Left = "free",
    right: Right = "free",
    tip_load: TipLoad = None,
    drag_ratio: DragRatio = 1.0,
    tangential_force: Tangential = 0.0,
) -> None:
    """alpha_c, alpha_S, delta_c and the U-mode alphas by root finding on the spectrum, against the
    SM's characteristic equations (the paper's free rod). With --left/--right/--tip-load/
    --drag-ratio/--tangential-force also the tip force at which that rod first loses stability:
    tip_force_flutter and flutter_frequency [1/T] (a complex pair), or tip_force_buckling (a real
    eigenvalue)."""
    from shapeflow.solve import stability

    params = _ends(left, right, tip_load, drag_ratio, tangential_force)
    ends = None
    if params is not None:
        from shapeflow.solve import stability_ends

        ends = stability_ends.load_threshold(params, size)
    numeric = stability.thresholds(size).as_dict()
    analytic = stability.analytic_thresholds().as_dict()
    data = {**numeric, "analytic": analytic}
    rows = [(name, numeric[name], analytic[name]) for name in ("alpha_c", "alpha_S", "delta_c")]
    rows += [
        (f"alpha_U[{n}]", a, b) for n, (a, b) in enumerate(zip(numeric["alpha_U"], analytic["alpha_U"], strict=True), 1)
    ]
    table = [f"{'threshold':<12} {'spectrum':>20} {'characteristic eq.':>20} {'rel. diff':>10}"]
    table += [f"{name:<12} {a:>20.14g} {b:>20.14g} {abs(a - b) / abs(b):>10.1e}" for name, a, b in rows]
    if ends is not None:
        extra = {"tip_force_flutter": ends.tip_force, "flutter_frequency": ends.frequency}
        if ends.kind == "buckling":
            extra = {"tip_force_buckling": ends.tip_force}
        data.update(extra, ends=_ends_dict(params))
        table.append(f"{params.left}-{params.right} rod, {params.tip_load} tip load ({ends.kind}):")
        table += [f"{name:<18} {value:>20.14g}" for name, value in extra.items()]
    _emit(as_json, data, table)


@app.command("exceptional-point")
@refuse_bad_input
def exceptional_point(size: Size = DEFAULT_SIZE, as_json: Json = False) -> None:
    """The critical exceptional point in the (alpha, beta) plane (delta = eps = 0) where the two
    leading eigenvalues vanish together."""
    from shapeflow.solve import stability

    ep = stability.exceptional_point(size)
    table = [
        f"alpha = {ep.alpha:.12g}",
        f"beta  = {ep.beta:.12g}",
        f"zeta_1, zeta_2 = {ep.zeta[0]:.3g}, {ep.zeta[1]:.3g}",
        f"estimated error (alpha, beta) = ({ep.offset[0]:.1e}, {ep.offset[1]:.1e})",
    ]
    _emit(as_json, ep.as_dict(), table)


@app.command()
@refuse_bad_input
def hopf(
    beta: Annotated[float, typer.Option(help="Polar achiral active torque beta [kR_perp/L].")],
    alpha_max: Annotated[float, typer.Option(help="Largest alpha searched (> 0).")] = 400.0,
    size: Size = DEFAULT_SIZE,
    as_json: Json = False,
) -> None:
    """The first Hopf point in alpha at fixed beta (delta = eps = 0): alpha and the frequency omega [1/T]."""
    from shapeflow.solve import stability

    point = stability.hopf_point(beta, size, alpha_max)
    _emit(
        as_json,
        point.as_dict(),
        [f"beta  = {point.beta:g}", f"alpha = {point.alpha:.12g}", f"omega = {point.omega:.12g}"],
    )


@app.command()
@refuse_bad_input
def boundaries(
    out: Annotated[Path | None, typer.Option(help="Write the figure here (PNG, SVG, PDF by suffix).")] = None,
    overwrite: Annotated[bool, typer.Option(help=OVERWRITE_HELP)] = False,
    alpha_max: Annotated[float, typer.Option(help="Right edge of the (alpha, beta) box (> 0).")] = 160.0,
    beta_max: Annotated[float, typer.Option(help="Top edge of the (alpha, beta) box (> 0).")] = 8.0,
    size: Size = DEFAULT_SIZE,
    as_json: Json = False,
) -> None:
    """Stability boundaries in the (alpha, beta) plane at delta = eps = 0 (paper Fig. 3(g))."""
    from shapeflow.solve import stability

    if out is not None:
        check_output(out, overwrite)
    result = stability.stability_boundaries(size, stability.Box(alpha_max, beta_max))
    data = result.as_dict()
    if out is not None:
        from shapeflow.viz.stability_plots import boundaries_figure

        data["figure"] = str(boundaries_figure(result, out))
    table = [f"{'curve':<12} {'points':>6}   from -> to (alpha, beta)"]
    for name in ("first_zero", "second_zero", "collision", "hopf"):
        (a0, b0), (a1, b1) = (getattr(result, name)[i, :2] for i in (0, -1))
        table.append(f"{name:<12} {len(getattr(result, name)):>6}   ({a0:.4f}, {b0:.4f}) -> ({a1:.4f}, {b1:.4f})")
    table.append(f"exceptional point: alpha = {result.ep.alpha:.10g}, beta = {result.ep.beta:.10g}")
    if out is not None:
        table.append(f"figure: {data['figure']}")
    _emit(as_json, data, table)


@app.command()
@refuse_bad_input
def figures(
    out: Annotated[Path, typer.Option(help="Directory for the figures (created if missing).")],
    size: Size = DEFAULT_SIZE,
    as_json: Json = False,
) -> None:
    """Write Figs. 2(e), 2(i), 3(d) and 3(g) (linear stability) as PNGs."""

    from shapeflow.viz.stability_plots import stability_figures

    paths = [str(p) for p in stability_figures(out, size)]
    _emit(as_json, {"figures": paths}, paths)
