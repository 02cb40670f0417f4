"""The ``shapeflow reconstruct`` command: add the rod in physical space to a run file."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from shapeflow.cli.common import OVERWRITE_HELP, check_output


class Scheme(str, Enum):
    """Reconstruction schemes (see :mod:`shapeflow.analysis.reconstruct`)."""

    magnus4 = "magnus4"
    lie_euler = "lie-euler"


def reconstruct(
    path: Annotated[Path, typer.Argument(help="A run file written by 'shapeflow run'.")],
    scheme: Annotated[Scheme, typer.Option(help="Lie-group scheme in t and u.")] = Scheme.magnus4,
    out: Annotated[Optional[Path], typer.Option(help="Output file [default: rewrite PATH in place, atomically].")] = None,
    overwrite: Annotated[bool, typer.Option(help=OVERWRITE_HELP)] = False,
) -> None:
    """Reconstruct the centreline r and directors e_i in physical space and store them in the run file."""
    from shapeflow.analysis.reconstruct import reconstruct_dataset
    from shapeflow.cli.common import fail
    from shapeflow.io.runfile import FileFormatError, load, save
    from shapeflow.model.params import ParameterError

    try:
        run = load(path)
        target = check_output(path if out is None else out, overwrite, own=path)
        ds = reconstruct_dataset(run, scheme=scheme.value)
    except (ParameterError, FileFormatError) as exc:
        fail(str(exc))
    target = save(ds, target)
    typer.echo(f"wrote r and frames ({scheme.value}) to {target}", err=True)


def register(app: typer.Typer) -> None:
    """Add the ``reconstruct`` command to ``app``."""
    app.command("reconstruct")(reconstruct)
