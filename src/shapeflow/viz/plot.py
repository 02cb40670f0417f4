"""Figures of a run: curvature kymograph and profiles, midpoint curvature, PCA modes and
projections, and the rod in 3D as a tube shaded by its scalar curvature.

matplotlib's object API throughout (``matplotlib.figure.Figure`` on the Agg canvas, no pyplot
state), so the functions are safe in scripts and worker processes. Every ``ax=None`` function
draws into new axes and returns the axes it drew in. :data:`KINDS` names the figures that
``shapeflow plot --kind K`` draws; :func:`figure` and :func:`save_figure` make and write them.

Units: u in L, t in T, curvature in 1/L, positions in L (see :mod:`shapeflow.model.params`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import matplotlib as mpl
import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from shapeflow.analysis import attractors, reconstruct
from shapeflow.model.params import EXTENSIONS, ParameterError
from shapeflow.viz.style import PANEL_SIZE, new_figure, save_figure, style

#: Colour map of the scalar curvature, in every figure, movie and the viewer.
CMAP = "viridis"

#: Tube radius of the drawn rod [L] and the number of facets around it.
TUBE_RADIUS = 0.025
TUBE_SIDES = 16

#: Half width of the square wall drawn at a clamped end [L], radius of the ball at a hinged end [L].
WALL_HALF_WIDTH = 0.15
HINGE_RADIUS = 2.0 * TUBE_RADIUS

#: Default length of centre-of-mass path covered by the snapshots of :func:`rod_snapshots` [L].
SNAPSHOT_SPAN = 3.0

#: Zoom of the axis-free 3D panels of :func:`snapshot_row` (1: matplotlib's default margins).
SNAPSHOT_ZOOM = 1.4

def _axes(ax: Axes | None, projection: str | None = None) -> Axes:
    if ax is not None:
        return ax
    with style():
        return new_figure().add_subplot(projection=projection)


def run_label(ds: xr.Dataset, tex: bool = True) -> str:
    """The run's nonzero activities, e.g. "alpha=100, beta=5" (as matplotlib mathtext if ``tex``),
    then its ends, loads and drag ratios where not the paper's, e.g. "left=clamped, tip_force=45"."""
    names = {"alpha": r"\alpha", "beta": r"\beta", "delta": r"\delta", "eps": r"\epsilon"}
    values = {name: ds.attrs[f"param_{name}"] for name in names}
    active = [rf"${names[n]}={v:g}$" if tex else f"{n}={v:g}" for n, v in values.items() if v != 0]
    extended = {n: ds.attrs[f"param_{n}"] for n in EXTENSIONS if f"param_{n}" in ds.attrs}
    active += [f"{n}={v}" if isinstance(v, str) else f"{n}={_numbers(v)}" for n, v in extended.items()]
    return ", ".join(active) or "passive rod"


def _numbers(value: object) -> str:
    """A number as %g, a vector (a flow, gravity) as "(a b c)"."""
    flat = np.ravel(value)
    return f"{flat[0]:g}" if np.ndim(value) == 0 else "(" + " ".join(f"{x:g}" for x in flat) + ")"


def midpoint(ds: xr.Dataset) -> xr.Dataset:
    """The run at the node nearest u = L/2 (dims t, component)."""
    return ds.sel(u=float(ds["u"][-1]) / 2, method="nearest")


# ----------------------------------------------------------------------------
# Shape space
# ----------------------------------------------------------------------------


def kymograph(ds: xr.Dataset, ax: Axes | None = None) -> Axes:
    """Scalar curvature kappa(u, t) as a colour map, t across and u up (paper Figs. 2c, 2g, 3b, 4b)."""
    ax = _axes(ax)
    mesh = ax.pcolormesh(ds["t"], ds["u"], ds["kappa"].T, shading="auto", cmap=CMAP, rasterized=True)
    ax.figure.colorbar(mesh, ax=ax, label=r"$\kappa$ [1/L]")
    ax.set(xlabel="t [T]", ylabel="u [L]", title=run_label(ds))
    return ax


def evolution_indices(ds: xr.Dataset, n: int = 8) -> np.ndarray:
    """Up to n saved-time indices that show how the shape forms: the first times at which the
    total curvature int kappa du reaches n evenly spaced levels between its first and largest
    values (so a quick transient gets as many curves as a slow one), and the last time."""
    total = np.trapezoid(ds["kappa"].values, ds["u"].values, axis=1)
    levels = np.linspace(total[0], total.max(), n - 1)
    first = [int(np.argmax(total >= level)) for level in levels]
    return np.unique(np.append(first, ds.sizes["t"] - 1))


def curvature_profiles(ds: xr.Dataset, ax: Axes | None = None, n_curves: int = 8) -> Axes:
    """kappa(u) at the :func:`evolution_indices` of the run, in time order from dark to light,
    each labelled with its time (paper Figs. 2d, 2h)."""
    ax = _axes(ax)
    picks = evolution_indices(ds, n_curves)
    colours = mpl.colormaps["plasma"](np.linspace(0.0, 0.85, picks.size))
    for colour, k in zip(colours, picks):
        ax.plot(ds["u"], ds["kappa"][k], color=colour, label=f"{float(ds['t'][k]):.3g}")
    ax.set(xlabel="u [L]", ylabel=r"$\kappa$ [1/L]", title=run_label(ds))
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), title="t [T]")
    return ax


def midpoint_traces(ds: xr.Dataset, ax: Axes | None = None) -> Axes:
    """Pi2 and Pi3 at the node nearest u = L/2 against t (paper Figs. 3a, 4a)."""
    ax = _axes(ax)
    mid = midpoint(ds)
    ax.plot(ds["t"], mid["Pi"].sel(component=2), label=r"$\Pi_2$")
    ax.plot(ds["t"], mid["Pi"].sel(component=3), label=r"$\Pi_3$")
    ax.set(xlabel="t [T]", ylabel=r"midpoint curvature [1/L]", title=run_label(ds))
    ax.legend(loc="best")
    return ax


def midpoint_plane(ds: xr.Dataset, ax: Axes | None = None) -> Axes:
    """The midpoint's path in the (Pi2, Pi3) plane, coloured by time (paper Fig. 4c)."""
    ax = _axes(ax)
    mid = midpoint(ds)
    x, y = mid["Pi"].sel(component=2).values, mid["Pi"].sel(component=3).values
    points = np.stack([x, y], axis=-1)
    segments = np.stack([points[:-1], points[1:]], axis=1)
    lines = mpl.collections.LineCollection(segments, cmap="plasma", norm=Normalize(ds["t"][0], ds["t"][-1]), linewidths=0.8)
    lines.set_array(ds["t"].values[:-1])
    ax.add_collection(lines)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.figure.colorbar(lines, ax=ax, label="t [T]")
    ax.set(xlabel=r"$\Pi_2(L/2)$ [1/L]", ylabel=r"$\Pi_3(L/2)$ [1/L]", title=run_label(ds))
    return ax


# ----------------------------------------------------------------------------
# Principal components of the curvature field
# ----------------------------------------------------------------------------


def principal_components(ds: xr.Dataset, k: int, components: tuple[int, ...] = (2,)) -> xr.Dataset:
    """:func:`shapeflow.analysis.attractors.pca` of Pi_components over the second half of the run (past
    the transient): mode_shape (mode, u, component), amplitude (t, mode), variance_fraction."""
    t = ds["t"].values
    start = int(np.searchsorted(t, 0.5 * (t[0] + t[-1])))
    return attractors.pca(ds, components=components, n_modes=min(k, ds.sizes["t"] - start), t_index=slice(start, None))


def _pi_label(components: tuple[int, ...]) -> str:
    return ", ".join(rf"$\Pi_{c}$" for c in components)


def pca_modes(ds: xr.Dataset, ax: Axes | None = None, k: int = 3, components: tuple[int, ...] = (2,)) -> Axes:
    """The k leading PCA modes of Pi_components against u, with their variance shares (paper Fig. 3c)."""
    ax = _axes(ax)
    p = principal_components(ds, k, components)
    styles = ("-", "--", ":")
    for n in range(p.sizes["mode"]):
        share = 100 * float(p["variance_fraction"][n])
        for j, c in enumerate(components):
            ax.plot(
                p["u"], p["mode_shape"][n, :, j], styles[j % 3], color=f"C{n}", label=rf"mode {n + 1} ({share:.1f}%), $\Pi_{c}$"
            )
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(xlabel="u [L]", ylabel=r"PCA mode [L$^{-1/2}$]", title=f"{run_label(ds)}: PCA of {_pi_label(components)}")
    ax.legend(loc="best")
    return ax


def pca_projection(ds: xr.Dataset, ax: Axes | None = None, k: int = 2, components: tuple[int, ...] = (2,)) -> Axes:
    """The trajectory projected on the k = 2 (paper Fig. 3f) or k = 3 (3D axes; paper Fig. 4d)
    leading PCA modes of Pi_components, drawn as a line coloured by time."""
    if k not in (2, 3):
        raise ParameterError(f"k={k}: the projection is drawn on 2 or 3 modes")
    ax = _axes(ax, "3d" if k == 3 else None)
    p = principal_components(ds, k, components)
    a, t = p["amplitude"].values, p["t"].values
    norm = Normalize(t[0], t[-1])
    labels = [rf"$a_{n + 1}$ [L$^{{-1/2}}$]" for n in range(k)]
    if k == 2:
        art = mpl.collections.LineCollection(np.stack([a[:-1, :2], a[1:, :2]], axis=1), cmap="plasma", norm=norm, linewidths=0.9)
        art.set_array(t[:-1])
        ax.add_collection(art)
        ax.autoscale_view()
        ax.set(xlabel=labels[0], ylabel=labels[1])
    else:
        art = Line3DCollection(np.stack([a[:-1, :3], a[1:, :3]], axis=1), cmap="plasma", norm=norm, linewidths=0.7)
        art.set_array(t[:-1])
        ax.add_collection3d(art)
        ax.set(xlim=_padded(a[:, 0]), ylim=_padded(a[:, 1]), zlim=_padded(a[:, 2]))
        ax.set(xlabel=labels[0], ylabel=labels[1], zlabel=labels[2])
        ax.set_box_aspect(None, zoom=0.85)  # room for the z label inside the canvas
    ax.figure.colorbar(art, ax=ax, label="t [T]", shrink=0.7, pad=0.12 if k == 3 else 0.05)
    ax.set_title(f"{run_label(ds)}: {_pi_label(components)} on {k} PCA modes")
    return ax


# ----------------------------------------------------------------------------
# The rod in space
# ----------------------------------------------------------------------------


def _padded(x: np.ndarray, pad: float = 0.05) -> tuple[float, float]:
    """Axis limits holding x with a margin of ``pad`` of its range."""
    lo, hi = float(np.min(x)), float(np.max(x))
    margin = pad * (hi - lo) or 1.0
    return lo - margin, hi + margin


def frame_rotation(ds: xr.Dataset) -> float:
    """Typical rotation between saved times [rad]: the median over t of max_u |Omega| dt
    (the median skips the fast initial relaxation, which no output spacing resolves)."""
    omega = np.linalg.norm(ds["Omega"].values, axis=-1).max(axis=-1)
    return float(np.median(omega[:-1] * np.diff(ds["t"].values))) if ds.sizes["t"] > 1 else 0.0


def with_rod(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with the centreline ``r`` and ``frames`` (reconstructed if absent). Warns when the
    saved times are too sparse for the rotation (more than pi/2 between frames)."""
    if "r" in ds and "frames" in ds:
        return ds
    if reconstruct.carried_pose(ds) is None and frame_rotation(ds) > reconstruct.MAX_FRAME_ROTATION:  # stepped in t
        warnings.warn(
            f"the rod turns ~{frame_rotation(ds):.3g} rad between saved times: rerun with a finer output spacing "
            "(--n-out) to draw it in space faithfully",
            stacklevel=2,
        )
    return reconstruct.reconstruct_dataset(ds)


def rod_arrays(ds: xr.Dataset, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centreline r (N+1, 3) [L] and the directors e2, e3 (N+1, 3) at saved time index k."""
    frame = ds.isel(t=k)
    e = frame["frames"].transpose("u", "director", "xyz").values
    return frame["r"].transpose("u", "xyz").values, e[:, 1], e[:, 2]


def tube_mesh(r: np.ndarray, e2: np.ndarray, e3: np.ndarray, radius: float = TUBE_RADIUS, sides: int = TUBE_SIDES) -> np.ndarray:
    """Vertices (N+1, sides + 1, 3) [L] of a tube of ``radius`` around the centreline r (N+1, 3),
    its cross-sections spanned by the directors e2, e3 (N+1, 3); the ring closes on itself."""
    theta = np.linspace(0.0, 2.0 * np.pi, sides + 1)
    ring = np.cos(theta)[None, :, None] * e2[:, None] + np.sin(theta)[None, :, None] * e3[:, None]
    return r[:, None] + radius * ring


def draw_rod(
    ax: Axes, r: np.ndarray, e2: np.ndarray, e3: np.ndarray, kappa: np.ndarray, norm: Normalize, radius: float = TUBE_RADIUS
) -> Poly3DCollection:
    """Draw the rod into 3D axes as a shaded tube coloured by kappa (N+1,) [1/L] under ``norm``."""
    X = tube_mesh(r, e2, e3, radius)
    colours = mpl.colormaps[CMAP](norm(0.5 * (kappa[:-1] + kappa[1:])))
    facecolors = np.repeat(np.vstack([colours, colours[-1:]])[:, None], X.shape[1], axis=1)
    return ax.plot_surface(
        *np.moveaxis(X, -1, 0), facecolors=facecolors, rstride=1, cstride=1, linewidth=0, antialiased=False, shade=True
    )


def set_cube(ax: Axes, centre: np.ndarray, half_width: float) -> None:
    """Equal scales on the three axes: a cube of ``half_width`` [L] around ``centre`` (3,)."""
    for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        set_lim(c - half_width, c + half_width)
    ax.set_box_aspect((1.0, 1.0, 1.0))


def bounding_cube(points: np.ndarray, pad: float = 0.1) -> tuple[np.ndarray, float]:
    """Centre (3,) and half width [L] of a cube holding ``points`` (..., 3), padded by ``pad`` L."""
    flat = points.reshape(-1, 3)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    return 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + pad


@dataclass(frozen=True)
class Support:
    """A clamped or hinged end as drawn, fixed in the lab: end ("left" at u = 0, "right" at
    u = L), kind ("clamped" or "hinged"), point (3,) [L]; for a clamp, ``corners`` (4, 3) [L]
    of the wall, a square of half width :data:`WALL_HALF_WIDTH` through the point, normal to
    the clamped tangent e1 and spanned by e2, e3 (for a hinge, None)."""

    end: str
    kind: str
    point: np.ndarray
    corners: np.ndarray | None

    def as_dict(self) -> dict[str, object]:
        """JSON-ready: end, kind, point, corners (a list of 4 points, or None)."""
        corners = None if self.corners is None else self.corners.tolist()
        return {"end": self.end, "kind": self.kind, "point": self.point.tolist(), "corners": corners}


def supports(ds: xr.Dataset) -> list[Support]:
    """The clamped and hinged ends of a run with ``r`` and ``frames``, at its first saved time
    (the reconstruction holds them there: :func:`shapeflow.analysis.reconstruct.anchor`); the
    end conditions are the run's parameters (none for a free-free rod)."""
    out = []
    for end, kind, node in zip(("left", "right"), reconstruct.end_conditions(ds), (0, -1)):
        if kind == "free":
            continue
        point = ds["r"].transpose("t", "u", "xyz").values[0, node]
        e = ds["frames"].transpose("t", "u", "director", "xyz").values[0, node]
        signs = np.array([(1, 1), (-1, 1), (-1, -1), (1, -1)], dtype=float)
        corners = point + WALL_HALF_WIDTH * (signs[:, :1] * e[1] + signs[:, 1:] * e[2]) if kind == "clamped" else None
        out.append(Support(end, kind, point, corners))
    return out


def draw_supports(ax: Axes, ds: xr.Dataset, offset: np.ndarray | None = None) -> list[object]:
    """Draw the :func:`supports` of ``ds`` into 3D axes, shifted by ``offset`` (3,) [L]: a grey wall
    at a clamped end, a dark ball at a hinged one; returns the artists, gid "wall-left",
    "hinge-right", ... (nothing for a free-free rod)."""
    shift = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
    artists = []
    for support in supports(ds):
        if support.corners is not None:
            art = Poly3DCollection([support.corners + shift], facecolor="0.7", edgecolor="0.35", alpha=0.6, linewidth=0.6)
            ax.add_collection3d(art)
        else:
            theta, phi = np.meshgrid(np.linspace(0.0, np.pi, 9), np.linspace(0.0, 2.0 * np.pi, 13))
            ball = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
            X = support.point[:, None, None] + shift[:, None, None] + HINGE_RADIUS * ball
            art = ax.plot_surface(*X, color="0.25", linewidth=0, shade=True)
        art.set_gid(f"{'wall' if support.kind == 'clamped' else 'hinge'}-{support.end}")
        artists.append(art)
    return artists


def curvature_norm(ds: xr.Dataset) -> Normalize:
    """The curvature colour scale of a run: 0 to the largest kappa saved [1/L]."""
    return Normalize(0.0, max(float(ds["kappa"].max()), np.finfo(float).tiny))


def curvature_colorbar(ax: Axes, norm: Normalize) -> None:
    ax.figure.colorbar(mpl.cm.ScalarMappable(norm, CMAP), ax=ax, label=r"$\kappa$ [1/L]", shrink=0.6, pad=0.08)


def label_axes_3d(ax: Axes) -> None:
    """Axis labels [L] and compact ticks of 3D axes."""
    ax.set(xlabel="x [L]", ylabel="y [L]", zlabel="z [L]")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(mpl.ticker.MaxNLocator(4))
    ax.tick_params(labelsize=7, pad=0)


def snapshot_indices(ds: xr.Dataset, n: int = 4, span: float = SNAPSHOT_SPAN) -> np.ndarray:
    """n saved-time indices evenly spaced over the end of the run in which the centre of mass
    travels at most ``span`` [L] (all of the run for a rod rotating in place)."""
    com = reconstruct.centre_of_mass(ds).values
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(com, axis=0), axis=1))])
    start = int(np.searchsorted(travelled, travelled[-1] - span))
    return np.unique(np.linspace(start, ds.sizes["t"] - 1, n).round().astype(int))


def rod_snapshots(ds: xr.Dataset, ax: Axes | None = None, n: int = 4, indices: np.ndarray | None = None) -> Axes:
    """The rod at n saved times (default :func:`snapshot_indices`) as tubes shaded by curvature,
    with the centre-of-mass path (paper Figs. 2a, 2b, 4e); reconstructs ``r`` if needed."""
    ds = with_rod(ds)
    ax = _axes(ax, "3d")
    indices = snapshot_indices(ds, n) if indices is None else np.asarray(indices)
    norm = curvature_norm(ds)
    com = reconstruct.centre_of_mass(ds).values
    shown = slice(int(indices[0]), int(indices[-1]) + 1)
    ax.plot(*com[shown].T, color="0.35", lw=0.9, ls="--", label="centre of mass")
    for k in indices:
        draw_rod(ax, *rod_arrays(ds, int(k)), ds["kappa"].values[k], norm)
    draw_supports(ax, ds)
    set_cube(ax, *bounding_cube(ds["r"].values[indices]))
    label_axes_3d(ax)
    curvature_colorbar(ax, norm)
    t = ds["t"].values[indices]
    ax.set_title(f"{run_label(ds)}: t = {t[0]:.3g} ... {t[-1]:.3g} T")
    ax.legend(loc="upper left")
    return ax


def snapshot_row(
    ds: xr.Dataset, indices: np.ndarray, fig: Figure | None = None, label: Callable[[float], str] | None = None
) -> Figure:
    """The rod at saved-time ``indices``, one 3D panel each, seen from its centre of mass with
    the same camera and a grey guide plane below; ``label(t)`` titles each panel."""
    ds = with_rod(ds)
    indices = np.asarray(indices, dtype=int)
    fig = fig if fig is not None else new_figure((1.9 * indices.size, 2.6))
    t = ds["t"].values
    label = label or (lambda time: f"t = {time:.4g} T")
    com = reconstruct.centre_of_mass(ds).values
    rel = ds["r"].values[indices] - com[indices, None]
    half = bounding_cube(rel, pad=TUBE_RADIUS)[1]
    norm = curvature_norm(ds)
    axes = [fig.add_subplot(1, indices.size, j + 1, projection="3d") for j in range(indices.size)]
    lo, hi = rel[..., :2].min(axis=(0, 1)), rel[..., :2].max(axis=(0, 1))
    X, Y = np.meshgrid([lo[0], hi[0]], [lo[1], hi[1]])  # the guide plane: the rods' footprint
    for ax, k, shape in zip(axes, indices, rel):
        ax.plot_surface(X, Y, np.full_like(X, -half), color="0.85", alpha=0.5, shade=False)
        _, e2, e3 = rod_arrays(ds, int(k))
        draw_rod(ax, shape, e2, e3, ds["kappa"].values[k], norm)
        draw_supports(ax, ds, -com[k])
        set_cube(ax, np.zeros(3), half)
        ax.set_box_aspect((1.0, 1.0, 1.0), zoom=SNAPSHOT_ZOOM)
        ax.set_axis_off()
        ax.set_title(label(t[k]), fontsize=8)
    fig.colorbar(mpl.cm.ScalarMappable(norm, CMAP), ax=axes, label=r"$\kappa$ [1/L]", shrink=0.6)
    return fig


def oscillation_period(ds: xr.Dataset) -> float:
    """The period [T] of a full cycle of the frame components Pi2, Pi3 (the shape's period when
    the frame drifts quasi-periodically), from :func:`shapeflow.analysis.attractors.classify`."""
    found = attractors.classify(ds).period
    if found is None:
        raise ParameterError(
            "no oscillation period found in the run: the cycle figure needs a limit cycle; run longer (shapeflow run "
            "--t-end), or in Python give cycle_snapshots(ds, period=...)"
        )
    return found.frame_period if found.frame_period is not None else found.period


def cycle_snapshots(ds: xr.Dataset, fig: Figure | None = None, n: int = 6, period: float | None = None) -> Figure:
    """n snapshots over the last period of the run (default :func:`oscillation_period`) (paper Fig. 3e)."""
    period = oscillation_period(ds) if period is None else period
    t = ds["t"].values
    if not 0 < period <= t[-1] - t[0]:
        raise ParameterError(f"period={period} must be in (0, {t[-1] - t[0]}] (the run's duration)")
    start = t[-1] - period
    indices = np.searchsorted(t, start + period * np.arange(n) / n)
    fig = snapshot_row(ds, indices, fig, lambda time: f"t = {(time - start) / period:.2f} P")
    fig.suptitle(f"{run_label(ds)}: one cycle, period P = {period:.4g} T", fontsize=9)
    return fig


# ----------------------------------------------------------------------------
# Named figures (``shapeflow plot --kind``)
# ----------------------------------------------------------------------------


def overview_figure(ds: xr.Dataset, fig: Figure | None = None) -> Figure:
    """Kymograph, curvature profiles and midpoint traces side by side."""
    fig = fig if fig is not None else new_figure((13.5, 3.6))
    fig.get_layout_engine().set(wspace=0.06)  # the colour bar's and the legend's labels clear of the next panel
    axes = fig.subplots(1, 3)
    kymograph(ds, axes[0])
    curvature_profiles(ds, axes[1])
    midpoint_traces(ds, axes[2])
    return fig


def overview(ds: xr.Dataset, path: str | Path) -> Path:
    """Kymograph, curvature profiles and midpoint traces side by side, saved to ``path``."""
    return save_figure(overview_figure(ds), path)


@dataclass(frozen=True)
class Kind:
    """A named figure: draw(ds, fig) fills an empty Figure of size ``figsize`` [inches]."""

    draw: Callable[[xr.Dataset, Figure], object]
    figsize: tuple[float, float]
    help: str


def _in_axes(plot: Callable[..., Axes], projection: str | None = None, **kwargs) -> Callable[[xr.Dataset, Figure], Axes]:
    return lambda ds, fig: plot(ds, fig.add_subplot(projection=projection), **kwargs)


KINDS: dict[str, Kind] = {
    "kymograph": Kind(_in_axes(kymograph), PANEL_SIZE, "curvature kymograph kappa(u, t)"),
    "profiles": Kind(_in_axes(curvature_profiles), PANEL_SIZE, "curvature profiles kappa(u) over time"),
    "midpoint": Kind(_in_axes(midpoint_traces), PANEL_SIZE, "midpoint Pi2, Pi3 against t"),
    "midpoint-plane": Kind(_in_axes(midpoint_plane), (4.0, 3.6), "midpoint path in the (Pi2, Pi3) plane"),
    "pca-modes": Kind(_in_axes(pca_modes), PANEL_SIZE, "the 3 leading PCA modes of Pi2"),
    "pca-2d": Kind(_in_axes(pca_projection, k=2), (4.2, 3.6), "trajectory on the 2 leading PCA modes"),
    "pca-3d": Kind(_in_axes(pca_projection, "3d", k=3), (4.8, 4.2), "trajectory on the 3 leading PCA modes"),
    "rod-3d": Kind(_in_axes(rod_snapshots, "3d"), (5.0, 4.6), "3D snapshots of the rod with its centre-of-mass path"),
    "cycle": Kind(lambda ds, fig: cycle_snapshots(ds, fig), (11.4, 2.6), "snapshots over the last oscillation period"),
    "overview": Kind(overview_figure, (13.5, 3.6), "kymograph, profiles and midpoint traces"),
}


def figure(ds: xr.Dataset, kind: str) -> Figure:
    """The figure ``kind`` (a key of :data:`KINDS`) of the run ``ds``."""
    if kind not in KINDS:
        raise ParameterError(f"unknown plot kind {kind!r}; allowed: {', '.join(KINDS)}")
    spec = KINDS[kind]
    with style():
        fig = new_figure(spec.figsize)
        spec.draw(ds, fig)
    return fig
