"""The commands ``plot``, ``animate``, ``view`` and ``reproduce`` (figures, movies, the viewer,
the paper's report); :func:`register` adds them to the ``shapeflow`` app. Exit codes as in
:mod:`shapeflow.cli.common`; ``reproduce`` exits 1 when a panel failed or a number is off."""

from __future__ import annotations

from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from shapeflow.cli.common import OVERWRITE_HELP, check_output, check_output_folder, refuse_bad_input


class Camera(str, Enum):
    follow = "follow"
    fixed = "fixed"


Run = Annotated[Path, typer.Argument(help="A run file written by 'shapeflow run'.")]
Overwrite = Annotated[bool, typer.Option(help=OVERWRITE_HELP)]


@contextmanager
def _bar(label: str, quiet: bool):
    """A rich progress bar on stderr; yields update(description, done, total) (or None if quiet)."""
    if quiet:
        yield None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True)) as progress:
        task = progress.add_task("", total=None)
        yield lambda description, done, total: progress.update(task, description=description, completed=done, total=total)


@refuse_bad_input
def plot_command(
    path: Run,
    kind: Annotated[
        str,
        typer.Option(
            help="Figure: kymograph, profiles, midpoint, midpoint-plane, pca-modes, pca-2d, pca-3d, rod-3d, cycle, "
            "overview (shapeflow.viz.plot.KINDS; an unknown kind is refused with the list)."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Output figure: .png, .pdf or .svg.")],
    dpi: Annotated[int, typer.Option(help="Resolution of a .png [pixels per inch].", min=20, max=1200)] = 200,
    overwrite: Overwrite = False,
) -> None:
    """Draw one figure of a run (3D kinds reconstruct the rod when the file has no r)."""
    from shapeflow.io.runfile import load
    from shapeflow.viz.plot import figure, save_figure

    check_output(out, overwrite)
    target = save_figure(figure(load(path), kind), out, dpi)
    typer.echo(f"wrote {target}", err=True)


@refuse_bad_input
def animate_command(
    path: Run,
    out: Annotated[Path, typer.Option(help="Output movie: .mp4 (H.264) or .gif.")],
    fps: Annotated[int, typer.Option(help="Frames per second.", min=1, max=120)] = 25,
    camera: Annotated[Camera, typer.Option(help="follow: centred on the centre of mass; fixed: the whole path.")] = Camera.follow,
    frames: Annotated[
        int | None, typer.Option(help="Frames (evenly spaced saved times; default: every saved time).", min=1)
    ] = None,
    workers: Annotated[int | None, typer.Option(help="Processes rendering frames (default: the CPUs).", min=1)] = None,
    dpi: Annotated[int, typer.Option(help="Text scale of the 1024x448 frames [dots per inch].", min=40, max=300)] = 100,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
    overwrite: Overwrite = False,
) -> None:
    """Movie of a run: the rod in 3D shaded by curvature beside its kymograph with a moving time line."""
    from shapeflow.io.runfile import load
    from shapeflow.viz.animate import MovieSettings, animate

    check_output(out, overwrite)
    settings = MovieSettings(fps=fps, camera=camera.value, n_frames=frames, workers=workers, dpi=dpi)
    with _bar("rendering", quiet) as progress:
        report = (lambda done, total: progress("frames", done, total)) if progress else None
        target = animate(load(path), out, settings, report)
    typer.echo(f"wrote {target}", err=True)


@refuse_bad_input
def view_command(
    path: Run,
    out: Annotated[Path, typer.Option(help="Output page (.html, self-contained, works offline).")],
    max_frames: Annotated[int, typer.Option(help="Most frames put into the page (evenly spaced).", min=2)] = 600,
    overwrite: Overwrite = False,
) -> None:
    """Write an interactive 3D viewer of a run: orbit, zoom, play/pause, time slider, kymograph, parameters."""
    from shapeflow.io.runfile import load
    from shapeflow.viz.viewer import write_viewer

    check_output(out, overwrite)
    target = write_viewer(load(path), out, max_frames=max_frames)
    typer.echo(f"wrote {target} ({target.stat().st_size / 1e6:.1f} MB)", err=True)


@refuse_bad_input
def reproduce_command(
    out: Annotated[Path, typer.Option(help="Report folder (index.html, README.md, figures/, movies/, viewers/, runs/).")] = Path(
        "report"
    ),
    quick: Annotated[bool, typer.Option(help="Coarse grids and a coarse phase diagram (a few minutes).")] = False,
    only: Annotated[
        list[str] | None, typer.Option(help="Only panels whose key starts with this (repeatable), e.g. fig2 or movie.")
    ] = None,
    numbers: Annotated[bool, typer.Option(help="Compute the table of the paper's stated numbers.")] = True,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Regenerate the paper's Figs. 2-4, S1-S3 and Movies 1-3 and the table of its stated numbers."""
    from shapeflow.paper.reproduce import FULL, QUICK, reproduce

    check_output_folder(out)
    profile = QUICK if quick else FULL
    typer.echo(
        f"reproduce ({profile.name}, N = {profile.n}): expected ~{profile.minutes:g} min on 2 cores; writing {out}/", err=True
    )
    with _bar("reproducing", quiet) as progress:
        report = reproduce(out, profile, tuple(only) if only else None, numbers, progress)
    typer.echo(numbers_table(report.rows))
    bad = [p for p in report.panels if p.status != "ok"]
    for p in bad:
        typer.echo(f"{p.status:>24}  {p.panel.key}")
    typer.echo(f"report: {out / 'index.html'} and {out / 'README.md'} ({report.seconds / 60:.1f} min)", err=True)
    if not report.ok:
        raise typer.Exit(1)


def _cell(value: object, digits: str = ".6g") -> str:
    """A table cell: a number with ``digits``, text as it is, '-' for nothing."""
    if value is None or value == "":
        return "-"
    return format(value, digits) if isinstance(value, (int, float)) else str(value)


def numbers_table(rows: list) -> str:
    """The reproduce report's rows as a text table with a header: quantity, paper, computed,
    difference (relative), tolerance, status."""
    head = ("quantity", "paper", "computed", "difference", "tolerance", "status")
    body = [
        (r.quantity, _cell(r.paper), _cell(r.computed), _cell(r.rel_diff, ".2g"), _cell(r.tolerance), r.status)
        for r in rows
    ]
    widths = [max(len(line[i]) for line in (head, *body)) for i in range(len(head))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(line, widths, strict=True)).rstrip() for line in (head, *body)]
    return "\n".join([lines[0], "  ".join("-" * w for w in widths), *lines[1:]])


def register(app: typer.Typer) -> None:
    """Add ``plot``, ``animate``, ``view`` and ``reproduce`` to ``app``."""
    app.command("plot")(plot_command)
    app.command("animate")(animate_command)
    app.command("view")(view_command)
    app.command("reproduce")(reproduce_command)
