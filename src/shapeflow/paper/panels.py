"""The report's panels: every figure panel (main-text Figs. 2-4, SM Figs. S1-S3), movie (SM
Movies 1-3) and interactive viewer (:data:`PANELS`), each drawn from the shared runs of
:mod:`shapeflow.paper.runs`; and the steady-shape figures of ``shapeflow steady figures``
(:func:`steady_figures`). The computations (branches, simulations, sweeps) are done here; the
figures are drawn by :mod:`shapeflow.viz` and saved by :func:`shapeflow.viz.style.save_figure`."""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from shapeflow.model.params import Params
from shapeflow.paper.runs import CHAOS_SPAN, FRAMES_PER_TURN, Context, branch_simulations, cycle_period, phase_store, simulated_points
from shapeflow.viz import animate, plot, viewer
from shapeflow.viz.style import PANEL_SIZE, save_figure


def _phase_figure(rule: str) -> Callable[[Context, Path], Path]:
    """Fig. 3g drawn by :func:`shapeflow.viz.phase_plots.phase_diagram_figure` with the linear
    boundaries, the points classified by the SM's rule (``rule="paper"``) or by shape invariants."""

    def write(ctx: Context, path: Path) -> Path:
        from shapeflow.solve.stability import stability_boundaries
        from shapeflow.sweep.driver import sweep_dataset
        from shapeflow.viz.phase_plots import phase_diagram_figure

        store = phase_store(ctx)
        records = list(store.records().values())
        if rule == "paper":
            records = [dict(r, classification=r.get("classification_paper")) for r in records]
        boundaries = ctx.cached("boundaries", stability_boundaries)
        return phase_diagram_figure(sweep_dataset(records, store.settings), path, boundaries=boundaries)

    return write


def _speed_figure(ctx: Context) -> object:
    """Fig. 2(f): the full model's U-branch from alpha_c to the largest simulated alpha, with the simulations."""
    from shapeflow.solve import steady
    from shapeflow.viz.steady_plots import speed_figure

    alpha = ctx.profile.alpha_sweep
    return speed_figure(steady.branch_from_threshold(Params(), "u", max(alpha), "full"), branch_simulations(ctx, "alpha", alpha))


def _rotation_figure(ctx: Context) -> object:
    """Fig. 2(j): the full model's hairpin branch from delta_c to the largest simulated delta, with the simulations."""
    from shapeflow.solve import steady
    from shapeflow.viz.steady_plots import rotation_figure

    delta = ctx.profile.delta_sweep
    return rotation_figure(steady.branch_from_threshold(Params(), "hairpin", max(delta), "full"), branch_simulations(ctx, "delta", delta))


def _mode_shapes_figure(ctx: Context) -> object:
    from shapeflow.viz.steady_plots import mode_shapes_figure

    return mode_shapes_figure()


def steady_figures(outdir: Path, model: str = "full", sim_points: int = 6) -> list[Path]:
    """Figs. 2(f), 2(j), S1/S3 as PNGs into ``outdir`` (``shapeflow steady figures``): the branches
    traced in ``model``, with ``sim_points`` simulations over each."""
    from shapeflow.solve import steady
    from shapeflow.viz.steady_plots import mode_shapes_figure, rotation_figure, speed_figure

    outdir = Path(outdir)
    sims_u = simulated_points(Params(), "alpha", np.linspace(45.0, 100.0, sim_points)) if sim_points else None
    sims_h = simulated_points(Params(), "delta", np.linspace(7.5, 11.0, sim_points)) if sim_points else None
    u_branch = steady.branch_from_threshold(Params(), "u", 100.0, model)
    hairpin = steady.branch_from_threshold(Params(), "hairpin", 11.0, model)
    return [
        save_figure(speed_figure(u_branch, sims_u), outdir / "fig2f_u_speed.png"),
        save_figure(rotation_figure(hairpin, sims_h), outdir / "fig2j_hairpin_rotation.png"),
        save_figure(mode_shapes_figure(), outdir / "figS1_S3_mode_shapes.png"),
    ]



# ----------------------------------------------------------------------------
# SM Fig. S2
# ----------------------------------------------------------------------------


def tan_roots(count: int) -> np.ndarray:
    """The first ``count`` positive roots of x/2 = tan(x/2) (SM Fig. S2), one in each
    (2 pi k, 2 pi k + pi), k = 1, 2, ...: zeros of 2 sin(x/2) - x cos(x/2)."""

    def f(x: float) -> float:
        return 2.0 * math.sin(x / 2) - x * math.cos(x / 2)

    return np.array([brentq(f, 2 * math.pi * k + 1e-9, 2 * math.pi * k + math.pi - 1e-9) for k in range(1, count + 1)])


def _fig_s2(ctx: Context) -> object:
    roots = tan_roots(4)
    x = np.linspace(0.0, roots[-1] + 2.0, 4000)
    y = np.tan(x / 2)
    y[np.abs(np.cos(x / 2)) < 0.02] = np.nan  # break the curve at the poles
    fig = plot.new_figure((5.0, 3.4))
    ax = fig.add_subplot()
    ax.plot(x, y, label=r"$\tan(\xi/2)$")
    ax.plot(x, x / 2, "--", label=r"$\xi/2$")
    ax.plot(roots, roots / 2, "o", color="k", ms=4, label="roots: " + ", ".join(f"{r:.4f}" for r in roots))
    ax.set(xlabel=r"$\xi$", ylim=(-5, 20), title=r"roots of $\xi/2 = \tan(\xi/2)$: $\alpha_S = \xi_1^2$, $\delta_c = \xi_1$")
    ax.legend(loc="upper left")
    return fig


# ----------------------------------------------------------------------------
# Panels
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Panel:
    """A figure, movie or viewer of the report: draw(ctx) writes files named from ``key`` and
    returns them; ``paper``: the paper's number ("Fig. 2c", "Movie 1"); ``requires``: modules
    (or "module:attribute") without which it is pending."""

    key: str
    paper: str
    caption: str
    draw: Callable[[Context, str], list[Path]]
    requires: tuple[str, ...] = ()
    kind: str = "figure"


def _figure(make: Callable[[Context], object]) -> Callable[[Context, str], list[Path]]:
    """A panel drawer from a function returning a Figure: saved in every format of the profile."""

    def draw(ctx: Context, key: str) -> list[Path]:
        with plot.style():
            fig = make(ctx)
        return [save_figure(fig, ctx.folder("figures") / f"{key}{suffix}") for suffix in ctx.profile.formats]

    return draw


def _external(write: Callable[[Context, Path], Path]) -> Callable[[Context, str], list[Path]]:
    """A panel drawer from a function of another module that writes its figure to a path."""
    return lambda ctx, key: [write(ctx, ctx.folder("figures") / f"{key}{suffix}") for suffix in ctx.profile.formats]


def _of_run(
    run: str, draw_axes: Callable, projection: str | None = None, size=PANEL_SIZE, **kwargs
) -> Callable[[Context, str], list[Path]]:
    """A panel drawing one axes-level plot function of :mod:`shapeflow.viz.plot` for a named run."""

    def make(ctx: Context) -> object:
        fig = plot.new_figure(size)
        draw_axes(ctx.run(run), fig.add_subplot(projection=projection), **kwargs)
        return fig

    return _figure(make)


def _stability(draw_axes: Callable[..., None], n_axes: int = 1, size=PANEL_SIZE) -> Callable[[Context, str], list[Path]]:
    def make(ctx: Context) -> object:
        fig = plot.new_figure(size)
        draw_axes(*fig.subplots(1, n_axes, squeeze=False)[0])
        return fig

    return _figure(make)


def _movie(run: str, camera: str = "follow") -> Callable[[Context, str], list[Path]]:
    def draw(ctx: Context, key: str) -> list[Path]:
        settings = animate.MovieSettings(camera=camera, n_frames=ctx.profile.movie_frames)
        return [animate.animate(ctx.run(run), ctx.folder("movies") / f"{key}.mp4", settings)]

    return draw


def _viewer(run: str) -> Callable[[Context, str], list[Path]]:
    return lambda ctx, key: [viewer.write_viewer(ctx.run(run), ctx.folder("viewers") / f"{key}.html")]


def _stability_plot(name: str) -> Callable:
    """A function of :mod:`shapeflow.viz.stability_plots` (imported when the panel is drawn)."""
    return lambda *axes: getattr(importlib.import_module("shapeflow.viz.stability_plots"), name)(*axes)


def _snapshots_4e(ctx: Context) -> object:
    ds = ctx.run("chaos")
    t = ds["t"].values
    indices = np.searchsorted(t, np.linspace(t[-1] - 4 * CHAOS_SPAN, t[-1], 4))
    fig = plot.snapshot_row(ds, indices)
    fig.suptitle(f"{plot.run_label(ds)}: snapshots (each seen from its centre of mass)", fontsize=9)
    return fig


def _boundaries_only(ax) -> None:
    from shapeflow.solve.stability import stability_boundaries

    _stability_plot("plot_boundaries")(ax, stability_boundaries())


PANELS: list[Panel] = [
    Panel(
        "fig2a_u-shape_rod",
        "Fig. 2(a)",
        "Self-propelling U-shape (alpha = 50), shaded by curvature, with its centre-of-mass path.",
        _of_run("u-shape", plot.rod_snapshots, "3d", (5.0, 4.6)),
    ),
    Panel(
        "fig2b_hairpin_rod",
        "Fig. 2(b)",
        "Rotating hairpin (delta = 10) over one turn.",
        _of_run(
            "hairpin-turns", plot.rod_snapshots, "3d", (5.0, 4.6), indices=np.arange(0, FRAMES_PER_TURN, FRAMES_PER_TURN // 4)
        ),
    ),
    Panel("fig2c_u-shape_kymograph", "Fig. 2(c)", "Curvature kymograph, alpha = 50.", _of_run("u-shape", plot.kymograph)),
    Panel(
        "fig2d_u-shape_profiles",
        "Fig. 2(d)",
        "Evolution of the curvature profile, alpha = 50.",
        _of_run("u-shape", plot.curvature_profiles),
    ),
    Panel(
        "fig2e_spectrum_alpha",
        "Fig. 2(e)",
        "Leading eigenvalues of the linearisation against alpha.",
        _stability(_stability_plot("plot_spectrum_vs_alpha")),
    ),
    Panel(
        "fig2f_speed_alpha",
        "Fig. 2(f)",
        "U-shape speed: the steady branch (full model; solid stable), simulations, the weakly nonlinear law.",
        _figure(_speed_figure),
    ),
    Panel("fig2g_hairpin_kymograph", "Fig. 2(g)", "Curvature kymograph, delta = 10.", _of_run("hairpin", plot.kymograph)),
    Panel(
        "fig2h_hairpin_profiles",
        "Fig. 2(h)",
        "Evolution of the curvature profile, delta = 10.",
        _of_run("hairpin", plot.curvature_profiles),
    ),
    Panel(
        "fig2i_spectrum_delta",
        "Fig. 2(i)",
        "Leading eigenvalues of the linearisation against delta.",
        _stability(_stability_plot("plot_spectrum_vs_delta")),
    ),
    Panel(
        "fig2j_rotation_delta",
        "Fig. 2(j)",
        "Hairpin rotation rate: the steady branch through its fold (the jump at delta_c) and simulations.",
        _figure(_rotation_figure),
    ),
    Panel(
        "fig3a_limit-cycle_midpoint",
        "Fig. 3(a)",
        "Midpoint Pi2, Pi3 against t, alpha = 100, beta = 5.",
        _of_run("limit-cycle", plot.midpoint_traces),
    ),
    Panel(
        "fig3b_limit-cycle_kymograph",
        "Fig. 3(b)",
        "Curvature kymograph of the limit cycle.",
        _of_run("limit-cycle", plot.kymograph),
    ),
    Panel(
        "fig3c_limit-cycle_pca_modes",
        "Fig. 3(c)",
        "Dominant Pi2 PCA modes.",
        _of_run("limit-cycle", plot.pca_modes),
    ),
    Panel(
        "fig3d_leading_pair_beta5",
        "Fig. 3(d)",
        "Real and imaginary parts of the two leading eigenvalues at beta = 5.",
        _stability(_stability_plot("plot_leading_pair"), 2, (8.0, 3.4)),
    ),
    Panel(
        "fig3e_limit-cycle_snapshots",
        "Fig. 3(e)",
        "Snapshots over one limit cycle.",
        _figure(lambda ctx: plot.cycle_snapshots(ctx.run("limit-cycle"), period=cycle_period(ctx))),
    ),
    Panel(
        "fig3f_limit-cycle_pca_projection",
        "Fig. 3(f)",
        "Pi2 dynamics on the two dominant PCA modes.",
        _of_run("limit-cycle", plot.pca_projection, size=(4.2, 3.6)),
    ),
    Panel(
        "fig3g_boundaries",
        "Fig. 3(g) lines",
        "Linear stability boundaries and the exceptional point.",
        _stability(_boundaries_only, size=(6.0, 4.5)),
    ),
    Panel(
        "fig3g_phase_diagram",
        "Fig. 3(g)",
        "Phase diagram of the polar achiral rod: simulations to t = 0.5 classified by the SM rule, with the linear boundaries.",
        _external(_phase_figure("paper")),
    ),
    Panel(
        "fig3g_phase_diagram_invariants",
        "Fig. 3(g) (shape invariants)",
        "The same sweep classified by shape invariants (shapeflow.analysis.attractors.classify).",
        _external(_phase_figure("invariant")),
    ),
    Panel(
        "fig4a_chaos_midpoint",
        "Fig. 4(a)",
        "Midpoint curvature against t, delta = 15, beta = 3.5.",
        _of_run("chaos", plot.midpoint_traces),
    ),
    Panel("fig4b_chaos_kymograph", "Fig. 4(b)", "Curvature kymograph of the chaotic rod.", _of_run("chaos", plot.kymograph)),
    Panel(
        "fig4c_chaos_midpoint_plane",
        "Fig. 4(c)",
        "Midpoint in the (Pi2, Pi3) plane.",
        _of_run("chaos", plot.midpoint_plane, size=(4.0, 3.6)),
    ),
    Panel(
        "fig4d_chaos_pca_3d",
        "Fig. 4(d)",
        "Chaotic attractor on the three dominant PCA modes.",
        _of_run("chaos", plot.pca_projection, "3d", (4.8, 4.2), k=3),
    ),
    Panel("fig4e_chaos_snapshots", "Fig. 4(e1-e4)", "Snapshots of the chaotic rod.", _figure(_snapshots_4e)),
    Panel(
        "figS1_S3_mode_shapes",
        "Fig. S1, Fig. S3",
        "Critical curvature profiles and shapes at the thresholds: U- and S-modes in alpha (S1), the first two in delta (S3).",
        _figure(_mode_shapes_figure),
    ),
    Panel("figS2_tan_roots", "Fig. S2", "Roots of xi/2 = tan(xi/2).", _figure(_fig_s2)),
    Panel(
        "movie1_u-shape",
        "Movie 1",
        "Fixed point: the U-shape forming and self-propelling (camera follows the centre of mass).",
        _movie("u-shape"),
        kind="movie",
    ),
    Panel("movie1_hairpin", "Movie 1", "Fixed point: the rotating hairpin.", _movie("hairpin-turns"), kind="movie"),
    Panel(
        "movie2_limit-cycle",
        "Movie 2",
        "Limit cycle: three periods of the gait.",
        _movie("limit-cycle-window"),
        kind="movie",
    ),
    Panel("movie3_chaos", "Movie 3", "Chaos: the end of the chaotic run.", _movie("chaos-window"), kind="movie"),
    Panel("viewer_u-shape", "Movie 1 (interactive)", "Interactive 3D viewer: U-shape.", _viewer("u-shape"), kind="viewer"),
    Panel("viewer_hairpin", "Movie 1 (interactive)", "Interactive 3D viewer: hairpin.", _viewer("hairpin-turns"), kind="viewer"),
    Panel(
        "viewer_limit-cycle",
        "Movie 2 (interactive)",
        "Interactive 3D viewer: limit cycle.",
        _viewer("limit-cycle-window"),
        kind="viewer",
    ),
    Panel("viewer_chaos", "Movie 3 (interactive)", "Interactive 3D viewer: chaos.", _viewer("chaos-window"), kind="viewer"),
]
