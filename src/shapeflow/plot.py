"""Figures of a run: curvature kymograph and profiles, midpoint curvature, PCA modes and
projections, and the rod in 3D as a tube shaded by its scalar curvature.

matplotlib's object API throughout (``matplotlib.figure.Figure`` on the Agg canvas, no pyplot
state), so the functions are safe in scripts and worker processes. Every ``ax=None`` function
draws into new axes and returns the axes it drew in. :data:`KINDS` names the figures that
``shapeflow plot --kind K`` draws; :func:`figure` and :func:`save_figure` make and write them.

Units: u in L, t in T, curvature in 1/L, positions in L (see :mod:`shapeflow.model`).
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
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from . import reconstruct

#: Colour map of the scalar curvature, in every figure, movie and the viewer.
CMAP = "viridis"

#: Tube radius of the drawn rod [L] and the number of facets around it.
TUBE_RADIUS = 0.025
TUBE_SIDES = 16

#: Default length of centre-of-mass path covered by the snapshots of :func:`rod_snapshots` [L].
SNAPSHOT_SPAN = 3.0

#: Relative peak-to-peak variation below which the midpoint curvature counts as constant.
OSCILLATION_FLOOR = 1e-6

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


def new_figure(figsize: tuple[float, float] = (4.5, 3.2)) -> Figure:
    """A Figure [inches] with constrained layout on the Agg canvas, in :data:`STYLE`."""
    with mpl.rc_context(STYLE):
        fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _axes(ax: Axes | None, projection: str | None = None) -> Axes:
    if ax is not None:
        return ax
    with mpl.rc_context(STYLE):
        return new_figure().add_subplot(projection=projection)


def run_label(ds: xr.Dataset, tex: bool = True) -> str:
    """The run's nonzero activities, e.g. "alpha=100, beta=5" (as matplotlib mathtext if ``tex``)."""
    names = {"alpha": r"\alpha", "beta": r"\beta", "delta": r"\delta", "eps": r"\epsilon"}
    values = {name: ds.attrs[f"param_{name}"] for name in names}
    active = [rf"${names[n]}={v:g}$" if tex else f"{n}={v:g}" for n, v in values.items() if v != 0]
    return ", ".join(active) or "passive rod"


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


def curvature_profiles(ds: xr.Dataset, ax: Axes | None = None, n_curves: int = 8) -> Axes:
    """kappa(u) at ``n_curves`` evenly spaced saved times, coloured by time (paper Figs. 2d, 2h)."""
    ax = _axes(ax)
    picks = np.unique(np.linspace(0, ds.sizes["t"] - 1, n_curves).astype(int))
    t = ds["t"].values
    norm = Normalize(t[picks[0]], t[picks[-1]] if picks.size > 1 else t[picks[0]] + 1.0)
    cmap = mpl.colormaps["plasma"]
    for k in picks:
        ax.plot(ds["u"], ds["kappa"][k], color=cmap(0.9 * norm(t[k])))
    ax.figure.colorbar(mpl.cm.ScalarMappable(norm, mpl.colors.ListedColormap(cmap(np.linspace(0, 0.9, 256)))), ax=ax, label="t [T]")
    ax.set(xlabel="u [L]", ylabel=r"$\kappa$ [1/L]", title=run_label(ds))
    return ax


def midpoint_traces(ds: xr.Dataset, ax: Axes | None = None) -> Axes:
    """Pi2 and Pi3 at the node nearest u = L/2 against t (paper Figs. 3a, 4a)."""
    ax = _axes(ax)
    mid = midpoint(ds)
    ax.plot(ds["t"], mid["Pi"].sel(component=2), label=r"$\Pi_2$")
    ax.plot(ds["t"], mid["Pi"].sel(component=3), label=r"$\Pi_3$")
    ax.set(xlabel="t [T]", ylabel=r"midpoint curvature [1/L]", title=run_label(ds))
    ax.legend(loc="upper right")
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


@dataclass(frozen=True)
class PCA:
    """Principal components of one curvature component Pi_c(u, t) over the saved times t >= t_min.

    modes (k, N+1): orthonormal vectors over the nodes (Euclidean, as for the paper's uniform
    grid); amplitudes (n_t, k) [1/L]: projections of Pi_c - mean on the modes; mean (N+1,) [1/L]: the time
    average; explained (k,): fraction of the variance each mode carries; t (n_t,) [T].
    """

    modes: np.ndarray
    amplitudes: np.ndarray
    mean: np.ndarray
    explained: np.ndarray
    t: np.ndarray
    u: np.ndarray
    component: int


def pca(ds: xr.Dataset, k: int = 3, component: int = 2, t_min: float | None = None) -> PCA:
    """PCA (SVD) of Pi_component(u, t) over t >= t_min (default: the second half of the run,
    past the transient); mode signs fixed so that each mode's largest entry is positive."""
    t = ds["t"].values
    t_min = 0.5 * (t[0] + t[-1]) if t_min is None else t_min
    sel = ds.isel(t=np.flatnonzero(t >= t_min))
    X = sel["Pi"].sel(component=component).transpose("t", "u").values
    mean = X.mean(axis=0)
    _, s, vt = np.linalg.svd(X - mean, full_matrices=False)
    k = min(k, vt.shape[0])
    modes = vt[:k] * np.sign(vt[np.arange(k), np.argmax(np.abs(vt[:k]), axis=1)])[:, None]
    explained = s[:k] ** 2 / max(float(np.sum(s**2)), np.finfo(float).tiny)
    return PCA(modes, (X - mean) @ modes.T, mean, explained, sel["t"].values, ds["u"].values, component)


def pca_modes(ds: xr.Dataset, ax: Axes | None = None, k: int = 3, component: int = 2) -> Axes:
    """The k leading PCA modes of Pi_component against u, with their variance share (paper Fig. 3c)."""
    ax = _axes(ax)
    p = pca(ds, k, component)
    for n in range(p.modes.shape[0]):
        ax.plot(p.u, p.modes[n], label=rf"mode {n + 1} ({100 * p.explained[n]:.1f}%)")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(xlabel="u [L]", ylabel=rf"$\Pi_{component}$ PCA mode", title=run_label(ds))
    ax.legend(loc="best")
    return ax


def pca_projection(ds: xr.Dataset, ax: Axes | None = None, k: int = 2, component: int = 2) -> Axes:
    """The trajectory projected on the k = 2 (a line, coloured by time; paper Fig. 3f) or k = 3
    (a scatter in 3D axes; paper Fig. 4d) leading PCA modes of Pi_component."""
    if k not in (2, 3):
        raise ValueError(f"k={k}: the projection is drawn on 2 or 3 modes")
    ax = _axes(ax, "3d" if k == 3 else None)
    p = pca(ds, k, component)
    a = p.amplitudes
    norm = Normalize(p.t[0], p.t[-1])
    labels = [rf"$a_{n + 1}$" for n in range(k)]
    if k == 2:
        segments = np.stack([a[:-1, :2], a[1:, :2]], axis=1)
        art = mpl.collections.LineCollection(segments, cmap="plasma", norm=norm, linewidths=0.9)
        art.set_array(p.t[:-1])
        ax.add_collection(art)
        ax.autoscale_view()
        ax.set(xlabel=labels[0], ylabel=labels[1])
    else:
        art = ax.scatter(*a.T, c=p.t, cmap="plasma", norm=norm, s=2, depthshade=False)
        ax.set(xlabel=labels[0], ylabel=labels[1], zlabel=labels[2])
    ax.figure.colorbar(art, ax=ax, label="t [T]", shrink=0.7)
    ax.set_title(rf"{run_label(ds)}: $\Pi_{component}$ on {k} PCA modes")
    return ax


# ----------------------------------------------------------------------------
# The rod in space
# ----------------------------------------------------------------------------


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
    if frame_rotation(ds) > reconstruct.MAX_FRAME_ROTATION:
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
    set_cube(ax, *bounding_cube(ds["r"].values[indices]))
    label_axes_3d(ax)
    curvature_colorbar(ax, norm)
    t = ds["t"].values[indices]
    ax.set_title(f"{run_label(ds)}: t = {t[0]:.3g} ... {t[-1]:.3g} T")
    ax.legend(loc="upper left")
    return ax


def period_estimate(ds: xr.Dataset, t_min: float | None = None) -> float:
    """Oscillation period [T] from the mean spacing of upward crossings of its time mean by
    the midpoint's Pi2 over t >= t_min (default: second half of the run); NaN without two
    crossings or when Pi2 is constant to :data:`OSCILLATION_FLOOR` (a fixed point)."""
    t = ds["t"].values
    t_min = 0.5 * (t[0] + t[-1]) if t_min is None else t_min
    keep = t >= t_min
    raw = midpoint(ds)["Pi"].sel(component=2).values[keep]
    x, t = raw - raw.mean(), t[keep]
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    if up.size < 2 or np.ptp(x) <= OSCILLATION_FLOOR * max(1.0, float(np.max(np.abs(raw)))):
        return float("nan")
    crossings = t[up] - x[up] * (t[up + 1] - t[up]) / (x[up + 1] - x[up])
    return float(np.mean(np.diff(crossings)))


def cycle_snapshots(ds: xr.Dataset, fig: Figure | None = None, n: int = 6, period: float | None = None) -> Figure:
    """n snapshots over the last period of the run (default :func:`period_estimate`), each seen
    from its centre of mass with the same camera and a grey guide plane (paper Fig. 3e)."""
    ds = with_rod(ds)
    fig = fig if fig is not None else new_figure((1.9 * n, 2.6))
    period = period_estimate(ds) if period is None else period
    t = ds["t"].values
    if not np.isfinite(period) or period > t[-1] - t[0]:
        raise ValueError("no oscillation period found in the run: give period= or a longer run")
    indices = np.searchsorted(t, t[-1] - period + period * np.arange(n) / n)
    com = reconstruct.centre_of_mass(ds).values
    rel = ds["r"].values[indices] - com[indices, None]
    half = bounding_cube(rel, pad=0.05)[1]
    norm = curvature_norm(ds)
    axes = [fig.add_subplot(1, n, j + 1, projection="3d") for j in range(n)]
    plane = np.array([[-half, -half], [half, half]])
    for ax, k, shape in zip(axes, indices, rel):
        X, Y = np.meshgrid(*plane.T)
        ax.plot_surface(X, Y, np.full_like(X, -half), color="0.85", alpha=0.5, shade=False)
        r, e2, e3 = rod_arrays(ds, int(k))
        draw_rod(ax, shape, e2, e3, ds["kappa"].values[k], norm)
        set_cube(ax, np.zeros(3), half)
        ax.set_axis_off()
        ax.set_title(f"t = {(t[k] - t[indices[0]]) / period:.2f} P", fontsize=8)
    fig.suptitle(f"{run_label(ds)}: one cycle, period P = {period:.4g} T", fontsize=9)
    fig.colorbar(mpl.cm.ScalarMappable(norm, CMAP), ax=axes, label=r"$\kappa$ [1/L]", shrink=0.6)
    return fig


# ----------------------------------------------------------------------------
# Named figures (``shapeflow plot --kind``)
# ----------------------------------------------------------------------------


def overview_figure(ds: xr.Dataset, fig: Figure | None = None) -> Figure:
    """Kymograph, curvature profiles and midpoint traces side by side."""
    fig = fig if fig is not None else new_figure((13.5, 3.6))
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
    "kymograph": Kind(_in_axes(kymograph), (4.5, 3.2), "curvature kymograph kappa(u, t)"),
    "profiles": Kind(_in_axes(curvature_profiles), (4.5, 3.2), "curvature profiles kappa(u) over time"),
    "midpoint": Kind(_in_axes(midpoint_traces), (4.5, 3.2), "midpoint Pi2, Pi3 against t"),
    "midpoint-plane": Kind(_in_axes(midpoint_plane), (4.0, 3.6), "midpoint path in the (Pi2, Pi3) plane"),
    "pca-modes": Kind(_in_axes(pca_modes), (4.5, 3.2), "leading PCA modes of Pi2"),
    "pca-2d": Kind(_in_axes(pca_projection, k=2), (4.2, 3.6), "trajectory on the 2 leading PCA modes"),
    "pca-3d": Kind(_in_axes(pca_projection, "3d", k=3), (4.8, 4.2), "trajectory on the 3 leading PCA modes"),
    "rod-3d": Kind(_in_axes(rod_snapshots, "3d"), (5.0, 4.6), "3D snapshots of the rod with its centre-of-mass path"),
    "cycle": Kind(lambda ds, fig: cycle_snapshots(ds, fig), (11.4, 2.6), "snapshots over the last oscillation period"),
    "overview": Kind(overview_figure, (13.5, 3.6), "kymograph, profiles and midpoint traces"),
}


def figure(ds: xr.Dataset, kind: str) -> Figure:
    """The figure ``kind`` (a key of :data:`KINDS`) of the run ``ds``."""
    if kind not in KINDS:
        raise ValueError(f"unknown plot kind {kind!r}; allowed: {', '.join(KINDS)}")
    spec = KINDS[kind]
    fig = new_figure(spec.figsize)
    with mpl.rc_context(STYLE):
        spec.draw(ds, fig)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 200) -> Path:
    """Write ``fig`` to ``path`` (.png at ``dpi``, or vector .pdf / .svg), creating its folder."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ValueError(f"figure file {path.name!r}: the suffix must be one of {', '.join(FORMATS)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with mpl.rc_context(STYLE):
        fig.savefig(path, dpi=dpi)
    return path
