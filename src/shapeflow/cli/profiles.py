"""``shapeflow stability profile``: the straight rod's spectrum when coefficients vary along it.

Register on the ``stability`` app with ``register(app)``. Every coefficient option takes a number
or an expression in u [L] (and t, frozen at ``--time``); bad input exits with code 2 and the
offending text pointed at.
"""

from __future__ import annotations

import json
from typing import Annotated

import typer

from shapeflow.cli.common import parse_expression, refuse_bad_input
from shapeflow.cli.defaults import MAX_SIZE, MIN_SIZE
from shapeflow.cli.defaults import PROFILE_SIZE as DEFAULT_SIZE

Coefficient = Annotated[str | None, typer.Option(help="A number or an expression in u, t (e.g. '60*step(u-0.5)').")]


def _scaled(profiles: dict[str, str], scale: float) -> dict[str, str]:
    """The activity profiles multiplied by ``scale`` (stiffness and drag unchanged)."""
    from shapeflow.model.params import ACTIVITIES

    return {name: f"{float(scale)!r}*({text})" if name in ACTIVITIES else text for name, text in profiles.items()}


def profile(
    alpha: Coefficient = None,
    beta: Coefficient = None,
    delta: Coefficient = None,
    eps: Coefficient = None,
    kR_perp: Annotated[str | None, typer.Option("--kR-perp", help="Bending stiffness kR_perp(u) (> 0).")] = None,
    gT: Annotated[str | None, typer.Option("--gT", help="Translational drag gT(u) (> 0).")] = None,
    time: Annotated[float, typer.Option(help="Time t [T] at which t-dependent profiles are frozen.")] = 0.0,
    k: Annotated[int, typer.Option(help="Number of leading eigenvalues.")] = 6,
    size: Annotated[int, typer.Option(help=f"Galerkin basis size ({MIN_SIZE}..{MAX_SIZE}).")] = DEFAULT_SIZE,
    threshold: Annotated[
        float | None,
        typer.Option(
            help="Also find the factor s in (0, S] scaling all activities at which the leading eigenvalue crosses zero."
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """Leading eigenvalues zeta [1/T] of the straight rod linearised on the slow manifold with
    alpha(u), beta(u), delta(u), eps(u), kR_perp(u), gT(u), each with its change at a second size."""
    import numpy as np

    from shapeflow.solve.stability import second_resolution
    from shapeflow.solve.stability_profiles import profile_spectrum, profile_threshold

    given = {"alpha": alpha, "beta": beta, "delta": delta, "eps": eps, "kR_perp": kR_perp, "gT": gT}
    profiles = {name: text for name, text in given.items() if text is not None}
    for name, text in profiles.items():
        try:
            float(text)
        except ValueError:
            parse_expression(f"--{name.replace('_', '-')}", text)  # refused here, naming the option
    zeta = profile_spectrum(profiles, size=size, k=k, t=time)
    check = profile_spectrum(profiles, size=second_resolution(size), k=min(2 * k, second_resolution(size)), t=time)
    change = [float(np.min(np.abs(check - z)) / max(1.0, abs(z))) for z in zeta]
    data: dict[str, object] = {
        "profiles": profiles,
        "time": time,
        "eigenvalues": [[z.real, z.imag] for z in zeta],
        "change": change,
        "size": size,
        "check_size": second_resolution(size),
    }
    described = ", ".join(f"{name} = {text}" for name, text in profiles.items()) or "no profiles"
    table = [
        f"{described}; size {size}, checked at {second_resolution(size)}",
        f"{'n':>3} {'Re zeta':>22} {'Im zeta':>22} {'rel. change':>12}",
    ]
    table += [
        f"{n:>3} {z.real:>22.14g} {z.imag:>22.14g} {e:>12.1e}"
        for n, (z, e) in enumerate(zip(zeta, change, strict=True), 1)
    ]
    if threshold is not None:
        found = profile_threshold(lambda s: _scaled(profiles, s), 0.0, threshold, size=size, steps=32)
        data["threshold"] = {"scale": found.amplitude, "zeta": [found.zeta.real, found.zeta.imag]}
        table.append(f"threshold: activities x {found.amplitude:.12g} (zeta there {found.zeta:.6g})")
    typer.echo(json.dumps(data, indent=2) if as_json else "\n".join(table))


def register(app: typer.Typer) -> None:
    """Add ``profile`` to ``app`` (the ``stability`` sub-app)."""
    app.command("profile")(refuse_bad_input(profile))
