"""The classified parameter plane of a sweep, with the linear-stability curves over it (Fig. 3g),
or the plane coloured by an outcome's ensemble mean (thermal sweeps: one cell per point, seeds merged).

matplotlib's object API (``Figure`` on the Agg canvas, no pyplot state). The input is a sweep
view (:meth:`shapeflow.sweep.driver.SweepStore.view`): one entry per record along ``point``, the
swept parameters as coordinates (activities, ``temperature``, ``seed``, any other axis),
``classification`` (a class of :data:`shapeflow.analysis.attractors.CLASSES` or ``"failed"``) and
the outcomes' ``<name>_mean``, ``<name>_sem``, ``n_seeds``.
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
from shapeflow.sweep.driver import AXES, SCALARS, THERMAL_SCALARS, WORDS
from shapeflow.viz.style import new_figure, save_figure

#: Classes drawn, in legend order, with their colours (failed points in black).
LABELS = (*CLASSES, "failed")
COLORS = ("#e0e0e0", "#6a9fd4", "#d9534f", "#f0ad4e", "#8e6bbf", "#fff3a0", "#000000")


def class_counts(view: xr.Dataset) -> dict[str, int]:
    """Number of points of each class (all of :data:`LABELS`, zeros included)."""
    values = list(view["classification"].values)
    return {label: values.count(label) for label in LABELS}


def plane_axes(view: xr.Dataset, x: str, y: str) -> None:
    """Refuse a plane whose other swept parameters vary, numbers or words (ends, drag law, flow:
    the points would be drawn on top of each other); the axes are swept parameters of the view (activities, ``temperature``, ``--param``
    axes). The seeds are merged, not an axis."""
    allowed = [a for a in AXES if a in view.variables]
    for name in (x, y):
        if name not in allowed:
            raise ParameterError(f"axis {name!r}; allowed: {', '.join(allowed)}")
    if x == y:
        raise ParameterError(f"the two axes must differ (both {x!r})")
    varying = [a for a in allowed if a not in (x, y) and np.unique(view[a].values).size > 1]
    varying += [w for w in WORDS if w in view.variables and np.unique(view[w].values.astype(str)).size > 1]
    if varying:
        raise ParameterError(f"the store also varies {', '.join(varying)}: a ({x}, {y}) plane needs them fixed")


def _symbol(name: str) -> str:
    symbols = {"eps": r"$\epsilon$", "temperature": r"$k_B T$ [$k_{R\perp}/L$]"}
    return symbols.get(name, rf"$\{name}$" if name in ACTIVITIES else name)


def quantity_names(view: xr.Dataset) -> list[str]:
    """The outcomes (:data:`shapeflow.sweep.driver.SCALARS`, :data:`shapeflow.sweep.driver.THERMAL_SCALARS`)
    whose ensemble mean is defined at some point of the view."""
    return [name for name in (*SCALARS, *THERMAL_SCALARS) if np.isfinite(view[f"{name}_mean"].values).any()]


def plane_quantity(view: xr.Dataset, x: str, y: str, name: str) -> dict[str, list]:
    """One cell per point of the (x, y) plane, its seeds merged: ``x``, ``y``, the ensemble
    ``mean`` and ``sem`` of the outcome ``name`` (NaN where not defined) and ``n_seeds``, sorted
    by (y, x). Raises ParameterError naming the stored outcomes when ``name`` is not one."""
    plane_axes(view, x, y)
    stored = quantity_names(view)
    if name not in stored:
        raise ParameterError(f"--quantity {name!r} is not stored in this sweep; allowed: {', '.join(stored) or 'none'}")
    xs, ys = view[x].values, view[y].values
    first = {}
    for i, cell in enumerate(zip(ys.tolist(), xs.tolist(), strict=True)):
        first.setdefault(cell, i)  # every seed of a point carries the same ensemble statistics
    rows = [first[cell] for cell in sorted(first)]
    return {
        "x": xs[rows].tolist(), "y": ys[rows].tolist(), "mean": view[f"{name}_mean"].values[rows].tolist(),
        "sem": view[f"{name}_sem"].values[rows].tolist(), "n_seeds": view["n_seeds"].values[rows].tolist(),
    }  # fmt: skip


def cell_edges(values: np.ndarray) -> np.ndarray:
    """Edges (m+1,) of the cells of sorted points (m,): halfway between neighbours, and the outer
    points themselves, so that no cell reaches beyond the computed points."""
    return np.concatenate([values[:1], 0.5 * (values[1:] + values[:-1]), values[-1:]])


def _draw_cells(ax: Axes, xs: np.ndarray, ys: np.ndarray, values: np.ndarray, **style):
    """Points (xs, ys) as cells coloured by ``values`` (a full grid as a mesh of :func:`cell_edges`,
    kept to the computed points, else squares); returns the mappable."""
    ux, uy = np.unique(xs), np.unique(ys)
    if ux.size * uy.size == values.size and ux.size > 1 and uy.size > 1:
        grid = np.full((uy.size, ux.size), np.nan)
        grid[np.searchsorted(uy, ys), np.searchsorted(ux, xs)] = values
        mesh = ax.pcolormesh(cell_edges(ux), cell_edges(uy), grid, **style)
        ax.set(xlim=(ux[0], ux[-1]), ylim=(uy[0], uy[-1]))
        return mesh
    return ax.scatter(xs, ys, c=values, marker="s", s=60, edgecolors="0.4", **style)


def plot_phase_diagram(ax: Axes, view: xr.Dataset, x: str = "alpha", y: str = "beta") -> None:
    """Points of the (x, y) plane as cells coloured by class."""
    plane_axes(view, x, y)
    codes = np.array([LABELS.index(c) for c in view["classification"].values])
    style = {"cmap": ListedColormap(COLORS), "vmin": -0.5, "vmax": len(LABELS) - 0.5}
    _draw_cells(ax, view[x].values, view[y].values, codes, **style)
    present = [i for i, label in enumerate(LABELS) if np.any(codes == i)]
    handles = [Patch(facecolor=COLORS[i], edgecolor="0.4", label=LABELS[i].replace("_", " ")) for i in present]
    ax.legend(handles=handles, fontsize=8, loc="lower right", framealpha=0.9)
    ax.set(xlabel=_symbol(x), ylabel=_symbol(y))


def plot_quantity(ax: Axes, cells: dict[str, list], x: str, y: str, name: str) -> None:
    """The cells of :func:`plane_quantity` coloured by their ensemble mean of ``name`` (blank where
    not defined), with a colour bar."""
    mappable = _draw_cells(ax, np.array(cells["x"]), np.array(cells["y"]), np.array(cells["mean"], dtype=float), cmap="viridis")
    ax.figure.colorbar(mappable, ax=ax, label=f"{name.replace('_', ' ')} (mean over seeds)")
    ax.set(xlabel=_symbol(x), ylabel=_symbol(y))


#: Why :func:`stability_curves` draws none: the curves are the paper's free rod's at delta = eps = 0.
NO_CURVES = "not the (alpha, beta) plane of the paper's rod at delta = eps = 0"


def stability_curves(view: xr.Dataset) -> Boundaries | None:
    """The (alpha, beta) linear-stability curves of :mod:`shapeflow.solve.stability`, traced in a box
    holding both the sweep and the exceptional point; None unless delta = eps = 0 in the sweep and
    every other parameter is the paper's default (its ``params_json``: no clamped end, other drag
    law, stiffness, field or temperature, for which the curves would be another rod's)."""
    if any(float(np.abs(view[a]).max()) > 0 for a in ("delta", "eps")):
        return None
    other = set(json.loads(view.attrs.get("params_json", "{}"))) - {"alpha", "beta"}
    if other:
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
    if legend is not None:
        ax.add_artist(legend)


def phase_diagram_figure(
    view: xr.Dataset,
    path: str | Path,
    x: str = "alpha",
    y: str = "beta",
    boundaries: Boundaries | None = None,
    quantity: str | None = None,
) -> Path:
    """Draw the classified (x, y) plane, or with ``quantity`` the plane coloured by that outcome's
    ensemble mean (:func:`plane_quantity`), into ``path`` (PNG, SVG, PDF by suffix), with the
    (alpha, beta) stability ``boundaries`` over it if given."""
    fig = new_figure((7.0, 5.0))
    ax = fig.add_subplot()
    s = json.loads(view.attrs["settings_json"])
    if quantity is None:
        plot_phase_diagram(ax, view, x, y)
        title = f"attractors of {view.sizes['point']} points"
    else:
        cells = plane_quantity(view, x, y, quantity)
        plot_quantity(ax, cells, x, y, quantity)
        title = f"{quantity.replace('_', ' ')} at {len(cells['x'])} points ({view.sizes['point']} runs)"
    if boundaries is not None:
        plot_boundaries_over(ax, boundaries)
    ax.set_title(f"{title} (N = {s['n']}, t = {s['t_end']:g} T)", fontsize=10)
    return save_figure(fig, path)
