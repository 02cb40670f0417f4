"""Pieces shared by every command module: exit codes, clean refusals.

Exit codes: 0 success, 2 refused input (nothing written), 3 solver failure (the
partial result is written, flagged), 130/143 interrupted by SIGINT/SIGTERM.
"""

from __future__ import annotations

import functools
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import typer

from shapeflow.cli.defaults import FIELDS_METHOD

EXIT_REFUSED = 2
EXIT_SOLVER = 3

F = TypeVar("F", bound=Callable[..., Any])


def fail(message: str, code: int = EXIT_REFUSED) -> None:
    """Print ``error: message`` to stderr and exit with ``code``."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def refuse_bad_input(command: F) -> F:
    """Turn a ParameterError or FileFormatError raised by a command into a clean refusal (exit 2)."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from shapeflow.io.runfile import FileFormatError
        from shapeflow.model.params import ParameterError

        try:
            return command(*args, **kwargs)
        except (ParameterError, FileFormatError) as exc:
            fail(str(exc))

    return wrapper  # type: ignore[return-value]


def parse_expression(option: str, text: str):
    """``text`` parsed as an expression (:class:`~shapeflow.model.coefficients.Expression`); a
    bad one is refused naming ``option`` (ParameterError, exit 2), e.g. "--alpha: unknown name 'abc'"."""
    from shapeflow.model.coefficients import Expression, ExpressionError
    from shapeflow.model.params import ParameterError

    try:
        return Expression.parse(text)
    except ExpressionError as exc:
        raise ParameterError(f"{option}: {exc}") from None


def check_output(path: Path, overwrite: bool = False, option: str = "--out", own: Path | None = None) -> Path:
    """Refuse a destination file before any work (ParameterError, exit 2): a directory, a folder
    that does not exist or cannot be written (probed by creating a file there), or an existing
    file or symlink without ``overwrite`` (``own``, the file a command rewrites, is allowed)."""
    from shapeflow.model.params import ParameterError

    path = Path(path)
    if path.is_dir():
        raise ParameterError(f"{option} {path}: is a directory; give a file name")
    folder = path.parent
    if not folder.is_dir():
        raise ParameterError(f"{option} {path}: the folder {folder} does not exist (create it first)")
    try:
        fd, probe = tempfile.mkstemp(prefix=".shapeflow-probe.", dir=folder)
    except OSError as exc:
        raise ParameterError(f"{option} {path}: the folder {folder} is not writable ({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)
    exists = path.exists() or path.is_symlink()
    if exists and not overwrite and not (own is not None and path.resolve() == Path(own).resolve()):
        raise ParameterError(f"{option} {path}: the file exists; give --overwrite to replace it")
    return path


def check_output_folder(path: Path, option: str = "--out") -> Path:
    """Refuse an output folder that is a file, or whose parent does not exist (exit 2)."""
    from shapeflow.model.params import ParameterError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ParameterError(f"{option} {path}: is a file, not a folder")
    if not path.exists() and not path.parent.is_dir():
        raise ParameterError(f"{option} {path}: the folder {path.parent} does not exist (create it first)")
    return path


#: The ``--overwrite`` option of every command writing a file.
OVERWRITE_HELP = "Replace an existing output file (without it an existing file is refused)."


#: Help of ``--dense-output`` (run, sweep; docs/performance.md, "Dense output").
DENSE_OUTPUT_HELP = (
    "Interpolate the frames within the steps (Hermite, fifth order through the last two steps) instead of ending "
    "a step at every frame: fewer steps where the frames are denser than the steps need (the limit cycle's 1200 "
    "frames at --rtol 1e-3: 2.4x fewer). The frames' stiff strains then carry the interpolation error, and the "
    "stored velocities with them (U-shape at --rtol 1e-3: 5% against 0.005%; 3e-6 at the default --rtol). "
    "Not with --flow, --gravity, --hydro sbt or --temperature > 0, which step to every frame."
)

#: Help of ``--method`` (run, sweep), without its default.
METHOD_HELP = (
    "Time stepper: rodas5 (order 5), rodas4 (order 4), or the Rosenbrock-W methods ros34pw2 (order 3) and "
    "ros34pw3 (order 4, 3 with an old Jacobian), which keep the Jacobian over steps; not with --temperature > 0 "
    "(fixed steps)"
)

#: Help of ``--discretisation`` (run, sweep).
DISCRETISATION_HELP = (
    "Discretisation in u: finite-volume (second order) or spectral (Chebyshev collocation on N intervals, "
    "spectral accuracy for smooth shapes; free ends, uniform coefficients, local drag, temperature 0 only)."
)


#: Help of ``--thermal-scheme`` (run, sweep).
THERMAL_SCHEME_HELP = (
    "Stepper of the thermal model [default: shifted-euler: active rods; biased at persistence lengths <~ 5 L]; "
    "midpoint-redraw: the passive rod's Boltzmann distribution at strong noise (it erases the fast modes of an "
    "active shape: not for active rods)."
)


def _shown(options: dict[str, float]) -> str:
    """``--alpha 50, --param p=2``: options and their values (a flag ending in = takes it attached)."""
    return ", ".join(f"{flag}{value:g}" if flag.endswith("=") else f"{flag} {value:g}" for flag, value in options.items())


def refuse_redraw_if_active(scheme: str | None, active: dict[str, float], anisotropic: dict[str, float]) -> None:
    """Refuse (ParameterError) a thermal scheme that redraws the fast modes
    (:data:`shapeflow.numerics.stochastic.REDRAWN`) for an active rod or an anisotropic drag;
    ``active``, ``anisotropic``: its nonzero activities and its drag ratios other than 1, {the
    option that set it: value}."""
    from shapeflow.model.params import ParameterError
    from shapeflow.numerics.stochastic import REDRAWN

    if scheme not in REDRAWN:
        return
    if active:
        shown = _shown(active)
        raise ParameterError(
            f"--thermal-scheme {scheme} is for passive rods, and this one is active ({shown}): it redraws the fast "
            "modes from the passive Boltzmann distribution, erasing what an active shape has in them (docs: Thermal "
            "fluctuations); leave --thermal-scheme out (shifted-euler) for an active rod"
        )
    if anisotropic:
        shown = _shown(anisotropic)
        raise ParameterError(
            f"--thermal-scheme {scheme} needs an isotropic drag ({shown}): its pose correction after the redraw is "
            "the isotropic drag's; leave --thermal-scheme out (shifted-euler)"
        )


#: Help of ``--flow`` (run, sweep).
FLOW_HELP = (
    "Background flow u(x) = G x in the lab [1/T] (docs: theory, Flows and gravity): shear:RATE "
    "(u = RATE y e_x, vorticity -RATE e_z), extension:RATE (planar: u = RATE (x, -y, 0), stretching along x, "
    "compressing along y for RATE > 0) or nine numbers \"G11 G12 ... G33\" row by row (trace 0). The rod's first "
    "cell starts at the origin along x. The stepper's Jacobian leaves out the flow's pose terms, so a run with a flow "
    f"or gravity uses {FIELDS_METHOD} without --method (a W-method keeps its order: rigid motion to ~1e-6 at the "
    "default --rtol); rodas5 would need --rtol 1e-9 for that [default: none]."
)
#: Help of ``--gravity`` (run, sweep).
GRAVITY_HELP = "Uniform body force density \"gx gy gz\" in the lab [kR_perp/L^3] (force per length) [default: none]."

#: Named background flows of ``--flow KIND:RATE``: G (row by row) per unit rate.
FLOWS = {"shear": (0, 1, 0, 0, 0, 0, 0, 0, 0), "extension": (1, 0, 0, 0, -1, 0, 0, 0, 0)}


def parse_numbers(option: str, text: str, size: int) -> tuple[float, ...]:
    """``size`` finite numbers separated by spaces or commas, or ParameterError naming ``option``."""
    from shapeflow.model.params import ParameterError

    try:
        values = tuple(float(x) for x in text.replace(",", " ").split())
    except ValueError:
        values = ()
    if len(values) != size or not all(math.isfinite(x) for x in values):
        raise ParameterError(f"{option} {text!r}: {size} finite number{'s' if size > 1 else ''} required")
    return values


def parse_flow(text: str) -> tuple[float, ...]:
    """The velocity gradient (9,) of ``--flow``: shear:RATE, extension:RATE or nine numbers."""
    from shapeflow.model.params import ParameterError

    kind, colon, rate = text.partition(":")
    if not colon and kind.strip() in FLOWS:
        raise ParameterError(f"--flow {text!r}: the rate is missing; give {kind.strip()}:RATE (RATE in 1/T, a finite number)")
    if not colon:
        return parse_numbers("--flow", text, 9)
    if kind.strip() not in FLOWS:
        raise ParameterError(f"--flow {text!r}: allowed: {', '.join(f'{k}:RATE' for k in FLOWS)} or nine numbers G11 ... G33")
    (value,) = parse_numbers(f"--flow {kind}:RATE", rate, 1)
    return tuple(value * g for g in FLOWS[kind.strip()])


#: Sign conventions of the activities (docs/theory.md, "The model"): either sign is physical.
SIGNS = {
    "alpha": "f = e1 x (alpha Pi + ...); negative values are physical (the opposite force) and accepted",
    "beta": "m = ... + beta e1 x (Pi x e1); negative values are physical (the opposite polarity) and accepted",
    "delta": "m = e1 x (delta Pi + ...); negative values are physical (the opposite handedness) and accepted",
    "eps": "f = ... + eps e1 x (Pi x e1); negative values are physical (the opposite handedness) and accepted",
}


#: The options of the slender-body drag: they mean nothing to the local drag.
SBT_OPTIONS = ("aspect", "radius_profile")


def check_drag_law(ctx: typer.Context, hydro: str | None, aspect: float | None) -> None:
    """The one check of the slender-body options of ``run`` and ``drag`` (ParameterError, exit 2,
    naming the option): --aspect in :data:`shapeflow.model.params.ASPECT_RANGE`
    (:func:`~shapeflow.model.params.check_aspect`, the check of ``Params.aspect``), and --aspect or
    --radius-profile given on the command line only with --hydro sbt. None: not given."""
    from shapeflow.model.params import ParameterError, check_aspect

    if aspect is not None:
        check_aspect(aspect, "--aspect")
    given = [name for name in SBT_OPTIONS if ctx.get_parameter_source(name).name != "DEFAULT"]
    if given and hydro != "sbt":
        options = ", ".join(f"--{name.replace('_', '-')}" for name in given)
        raise ParameterError(
            f"{options}: only with --hydro sbt (hydro='sbt', the slender-body drag; the local drag has no radius; "
            "allowed: leave them out)"
        )
