"""The one style and the one way to save of every figure of the package: :data:`STYLE`,
:func:`new_figure` (constrained layout on the Agg canvas, no pyplot state) and :func:`save_figure`
(one resolution, :data:`DPI`). Sizes in inches; a single-axes panel is :data:`PANEL_SIZE`."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

import matplotlib as mpl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from shapeflow.model.params import ParameterError

#: Style of every figure of the package (publication sizes: 8-9 pt text).
STYLE = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 7,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.2,
}

#: File types :func:`save_figure` writes, by suffix.
FORMATS = (".png", ".pdf", ".svg")

#: Resolution of every PNG [pixels per inch].
DPI = 200

#: Size of a single-axes panel [inches] (width, height).
PANEL_SIZE = (4.5, 3.4)


def style():
    """Context manager: draw in :data:`STYLE` (text sizes are read when artists are made)."""
    return mpl.rc_context(STYLE)


def styled(draw: Callable[..., Figure]) -> Callable[..., Figure]:
    """Decorator: a function that makes a Figure, run in :data:`STYLE` (whoever calls it)."""

    @functools.wraps(draw)
    def wrapper(*args, **kwargs) -> Figure:
        with style():
            return draw(*args, **kwargs)

    return wrapper


def new_figure(figsize: tuple[float, float] = PANEL_SIZE) -> Figure:
    """A Figure [inches] with constrained layout on the Agg canvas, in :data:`STYLE`."""
    with style():
        fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path`` (.png at ``dpi``, or vector .pdf / .svg), creating its folder."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ParameterError(f"figure file {path.name!r}: the suffix must be one of {', '.join(FORMATS)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with style():
        fig.savefig(path, dpi=dpi)
    return path
