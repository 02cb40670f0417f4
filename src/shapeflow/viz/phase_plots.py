"""The classified parameter plane of a sweep, with the linear-stability curves over it (Fig. 3g).

matplotlib's object API (``Figure`` on the Agg canvas, no pyplot state). The input is a sweep
view (:meth:`shapeflow.sweep.driver.SweepStore.view`): one entry per point along ``point``, the
activities as coordinates and ``classification`` (a class of :data:`shapeflow.analysis.attractors.CLASSES`
or ``"failed"``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from shapeflow.analysis.attractors import CLASSES
from shapeflow.model.params import ACTIVITIES, ParameterError
from shapeflow.solve.stability import Boundaries, Box, stability_boundaries
from shapeflow.viz.style import new_figure, save_figure

#: Classes drawn, in legend order, with their colours (failed points in black).
LABELS = (*CLASSES, "failed")
COLORS = ("#e0e0e0", "#6a9fd4", "#d9534f", "#f0ad4e", "#8e6bbf", "#fff3a0", "#000000")


def class_counts(view: xr.Dataset) -> dict[str, int]:
    """Number of points of each class (all of :data:`LABELS`, zeros included)."""
    values = list(view["classification"].values)
    return {label: values.count(label) for label in LABELS}


def plane_axes(view: xr.Dataset, x: str, y: str) -> None:
    """Refuse a plane whose other activities vary (they would be drawn on top of each other)."""
    for name in (x, y):
        if name not in ACTIVITIES:
            raise ParameterError(f"axis {name!r}; allowed: {', '.join(ACTIVITIES)}")
    if x == y:
        raise ParameterError(f"the two axes must differ (both {x!r})")
    varying = [a for a in ACTIVITIES if a not in (x, y) and np.unique(view[a].values).size > 1]
    if varying:
        raise ParameterError(f"the store also varies {', '.join(varying)}: a ({x}, {y}) plane needs them fixed")


def _symbol(name: str) -> str:
    return r"$\epsilon$" if name == "eps" else rf"$\{name}$"


def cell_edges(values: np.ndarray) -> np.ndarray:
    """Edges (m+1,) of the cells of sorted points (m,): halfway between neighbours, and the outer
    points themselves, so that no cell reaches beyond the computed points."""
    return np.concatenate([values[:1], 0.5 * (values[1:] + values[:-1]), values[-1:]])


def plot_phase_diagram(ax: Axes, view: xr.Dataset, x: str = "alpha", y: str = "beta") -> None:
    """Points of the (x, y) plane as cells coloured by class (a full grid as a mesh of
    :func:`cell_edges`, kept to the computed points, else squares)."""
    plane_axes(view, x, y)
    codes = np.array([LABELS.index(c) for c in view["classification"].values])
    xs, ys = view[x].values, view[y].values
    ux, uy = np.unique(xs), np.unique(ys)
    cmap = ListedColormap(COLORS)
    if ux.size * uy.size == codes.size and ux.size > 1 and uy.size > 1:
        grid = np.full((uy.size, ux.size), np.nan)
        grid[np.searchsorted(uy, ys), np.searchsorted(ux, xs)] = codes
        ax.pcolormesh(cell_edges(ux), cell_edges(uy), grid, cmap=cmap, vmin=-0.5, vmax=len(LABELS) - 0.5)
        ax.set(xlim=(ux[0], ux[-1]), ylim=(uy[0], uy[-1]))
    else:
        ax.scatter(xs, ys, c=codes, cmap=cmap, vmin=-0.5, vmax=len(LABELS) - 0.5, marker="s", s=60, edgecolors="0.4")
    present = [i for i, label in enumerate(LABELS) if np.any(codes == i)]
    handles = [Patch(facecolor=COLORS[i], edgecolor="0.4", label=LABELS[i].replace("_", " ")) for i in present]
    ax.legend(handles=handles, fontsize=8, loc="lower right", framealpha=0.9)
    ax.set(xlabel=_symbol(x), ylabel=_symbol(y))


def stability_curves(view: xr.Dataset) -> Boundaries | None:
    """The (alpha, beta) linear-stability curves of :mod:`shapeflow.solve.stability`, traced in a box
    holding both the sweep and the exceptional point; None unless delta = eps = 0 in the sweep."""
    if any(float(np.abs(view[a]).max()) > 0 for a in ("delta", "eps")):
        return None
    default = Box()
    return stability_boundaries(
        box=Box(max(float(view["alpha"].max()), default.alpha_max), max(float(view["beta"].max()), default.beta_max))
    )


def plot_boundaries_over(ax: Axes, boundaries: Boundaries) -> None:
    """The (alpha, beta) linear-stability curves of :mod:`shapeflow.solve.stability` over the plane drawn
    in ``ax``, kept to its extent and legend."""
    from shapeflow.viz.stability_plots import plot_boundaries

    limits = ax.get_xlim(), ax.get_ylim()
    legend = ax.get_legend()
    plot_boundaries(ax, boundaries)
    ax.set(xlim=limits[0], ylim=limits[1], xlabel=_symbol("alpha"), ylabel=_symbol("beta"))
    ax.add_artist(legend)


def phase_diagram_figure(
    view: xr.Dataset, path: str | Path, x: str = "alpha", y: str = "beta", boundaries: Boundaries | None = None
) -> Path:
    """Draw the classified (x, y) plane into ``path`` (PNG, SVG, PDF by suffix), with the
    (alpha, beta) stability ``boundaries`` over it if given."""
    fig = new_figure((7.0, 5.0))
    ax = fig.add_subplot()
    plot_phase_diagram(ax, view, x, y)
    if boundaries is not None:
        plot_boundaries_over(ax, boundaries)
    s = json.loads(view.attrs["settings_json"])
    ax.set_title(f"attractors of {view.sizes['point']} points (N = {s['n']}, t = {s['t_end']:g} T)", fontsize=10)
    return save_figure(fig, path)
