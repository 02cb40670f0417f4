"""The ``shapeflow drag`` command: the resistance of the straight rigid rod, slender-body theory
(docs/theory.md, "Slender-body theory") or the local drag of the model."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from shapeflow.cli.common import check_drag_law, refuse_bad_input
from shapeflow.model.params import ASPECT_RANGE

KEYS = ("translation_parallel", "translation_perpendicular", "rotation_perpendicular", "drag_ratio")
#: Drag laws: the model's local (resistive) drag or slender-body theory.
HYDRO = ("local", "sbt")


def _values(resistance) -> dict[str, float]:
    """The printed numbers of a :class:`shapeflow.model.hydro.Resistance`."""
    return {key: getattr(resistance, key) for key in KEYS}


@refuse_bad_input
def drag(
    ctx: typer.Context,
    hydro: Annotated[str, typer.Option(help="Drag law: sbt (slender-body theory) or local (the model's drag gT).")] = "sbt",
    aspect: Annotated[float, typer.Option(help="Aspect ratio eps = radius / length at the middle, in "
                                                  f"[{ASPECT_RANGE[0]:g}, {ASPECT_RANGE[1]:g}] (as run --aspect).")] = 0.01,
    radius_profile: Annotated[
        str, typer.Option(help="Radius a(s): uniform (a = eps L) or spheroid (a = 2 eps sqrt(s (L - s))).")
    ] = "uniform",
    n: Annotated[int, typer.Option(help="Grid intervals N of the slender-body computation, in [8, 1000].")] = 200,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Print the resistance of the straight rigid rod: force per unit velocity along and across
    its axis [mu L] and torque per unit angular velocity about a perpendicular axis [mu L^3]
    (sbt; mu the viscosity), or the local drag's gT_par L, gT L, gT L^3 / 12 [gT L, gT L^3] (local)."""
    from shapeflow.model.params import RADIUS_PROFILES, ParameterError, Params

    if hydro not in HYDRO:
        raise ParameterError(f"--hydro {hydro!r}: must be one of {', '.join(HYDRO)}")
    if radius_profile not in RADIUS_PROFILES:
        raise ParameterError(f"--radius-profile {radius_profile!r}: must be one of {', '.join(RADIUS_PROFILES)}")
    check_drag_law(ctx, hydro, aspect)  # as ``run``'s: one range, one message
    from shapeflow.model.hydro import (  # after the checks: a refusal does not wait for scipy
        N_MAX,
        N_MIN,
        local_sbt,
        prolate_spheroid,
        rigid_resistance,
    )

    if not N_MIN <= n <= N_MAX:
        raise ParameterError(f"--n {n}: the number of grid intervals must be in [{N_MIN}, {N_MAX}]")
    if hydro == "local":
        params = Params()
        result: dict[str, object] = {
            "hydro": "local", "units": {"translation": "gT L", "rotation": "gT L^3"},
            "translation_parallel": params.gT_par * params.L, "translation_perpendicular": params.gT * params.L,
            "rotation_perpendicular": params.gT * params.L**3 / 12.0, "drag_ratio": params.drag_ratio,
        }  # fmt: skip
    else:
        result = {
            "hydro": "sbt", "aspect": aspect, "radius_profile": radius_profile, "n": n,
            "units": {"translation": "mu L", "rotation": "mu L^3"},
            **_values(rigid_resistance(n, aspect, radius_profile)),
            "resistive_force_theory": _values(local_sbt(aspect)),
        }  # fmt: skip
        if radius_profile == "spheroid":
            result["prolate_spheroid_exact"] = _values(prolate_spheroid(aspect))
    if as_json:
        typer.echo(json.dumps(result))
        return
    units = result["units"]
    columns = [("computed", result)] + [(name, result[name]) for name in ("resistive_force_theory", "prolate_spheroid_exact") if name in result]
    typer.echo(f"{'':>26}" + "".join(f"{name:>24}" for name, _ in columns))
    for key in KEYS:
        unit = units["rotation"] if key.startswith("rotation") else "" if key == "drag_ratio" else units["translation"]
        typer.echo(f"{key:>26}" + "".join(f"{values[key]:24.6g}" for _, values in columns) + (f"  [{unit}]" if unit else ""))


def register(app: typer.Typer) -> None:
    """Add the ``drag`` command to ``app``."""
    app.command("drag")(drag)
