"""``shapeflow reproduce``: the paper's figures, movies and stated numbers, regenerated.

Two registries drive it. :data:`PANELS` lists every figure panel (main-text Figs. 2-4, SM
Figs. S1-S3), movie (SM Movies 1-3) and interactive viewer: a key, the paper's number, a caption
and a function ``draw(ctx, key) -> [files]``. :data:`CLAIMS` lists the numbers the paper states,
each with how to compute it and its tolerance (by default half a unit in the last digit the
paper prints). A panel or claim whose ``requires`` (``"module"`` or ``"module:attribute"``) is
missing is reported as pending, not failed; any other error is reported as failed and the
rest goes on. Simulations are shared through :class:`Context` (run once, saved under runs/).

Output (``--out DIR``): ``index.html`` and ``README.md`` (every figure, movie and viewer, and
the table of stated against computed numbers), ``numbers.json``, ``figures/``, ``movies/``,
``viewers/``, ``runs/`` (the NetCDF trajectories).
"""

from __future__ import annotations

import html
import importlib
import json
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr
from scipy.optimize import brentq

from shapeflow.analysis.summary import summary
from shapeflow.io.runfile import params_of, save
from shapeflow.model.grid import Grid
from shapeflow.model.params import Params
from shapeflow.solve.simulate import simulate
from shapeflow.viz import animate, plot, viewer

# ----------------------------------------------------------------------------
# Profiles
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Profile:
    """How hard ``reproduce`` works. n: grid intervals; t_fixed, t_cycle, t_chaos [T]: run
    lengths of the fixed-point, limit-cycle and chaos regimes; cycle_dt, chaos_dt [T]: their
    output spacing (fine enough to reconstruct the rotation); alpha_sweep, delta_sweep: the
    simulations over the steady branches of Figs. 2f, 2j (which end at their largest value);
    phase_alpha x phase_beta: the sweep grid of Fig. 3g; movie_frames;
    formats: figure files; minutes: the expected wall time on 2 cores."""

    name: str
    n: int
    t_fixed: float
    t_cycle: float
    t_chaos: float
    cycle_dt: float
    chaos_dt: float
    alpha_sweep: tuple[float, ...]
    delta_sweep: tuple[float, ...]
    phase_alpha: tuple[float, ...]
    phase_beta: tuple[float, ...]
    movie_frames: int
    formats: tuple[str, ...]
    minutes: float


QUICK = Profile(
    name="quick", n=50, t_fixed=0.6, t_cycle=0.4, t_chaos=0.12, cycle_dt=2.5e-4, chaos_dt=1e-4,
    alpha_sweep=(42.0, 50.0, 60.0, 70.0),
    delta_sweep=(8.0, 9.5, 10.0, 11.0),
    phase_alpha=tuple(np.linspace(20.0, 160.0, 8)), phase_beta=tuple(np.linspace(0.0, 8.0, 5)),
    movie_frames=60, formats=(".png",), minutes=3.0,
)  # fmt: skip
FULL = Profile(
    name="full", n=100, t_fixed=0.8, t_cycle=0.5, t_chaos=0.3, cycle_dt=1e-4, chaos_dt=5e-5,
    alpha_sweep=tuple(np.linspace(42.0, 100.0, 12)), delta_sweep=tuple(np.linspace(7.5, 11.0, 8)),
    phase_alpha=tuple(np.linspace(0.0, 160.0, 33)), phase_beta=tuple(np.linspace(0.0, 8.0, 17)),
    movie_frames=240, formats=(".png", ".pdf"), minutes=15.0,
)  # fmt: skip

#: Rotations of the steady hairpin shown in its close-up run, snapshots and movie.
HAIRPIN_TURNS = 3
#: Periods of the limit cycle in its movie and viewer; time span of the chaos movie [T].
CYCLE_PERIODS = 3
CHAOS_SPAN = 0.012
#: Frames saved per hairpin turn in its close-up run.
FRAMES_PER_TURN = 60


# ----------------------------------------------------------------------------
# Shared runs
# ----------------------------------------------------------------------------


class Context:
    """The runs shared by panels and claims (simulated on first use, kept and saved under
    ``out/runs``), the profile and the output folders."""

    def __init__(self, profile: Profile, out: Path) -> None:
        self.profile, self.out = profile, Path(out)
        self.grid = Grid(n=profile.n)
        self._runs: dict[str, xr.Dataset] = {}
        self._cache: dict[str, object] = {}

    def simulate(self, params: Params, t_end: float, **kwargs) -> xr.Dataset:
        """:func:`shapeflow.solve.simulate` on the profile's grid."""
        return simulate(params, t_end, grid=self.grid, **kwargs)

    def run(self, name: str) -> xr.Dataset:
        """The named run of :data:`RUNS`."""
        if name not in self._runs:
            ds = RUNS[name](self)
            self._runs[name] = ds
            save(ds, self.folder("runs") / f"{name}.nc")
        return self._runs[name]

    def cached(self, key: str, compute: Callable[[], object]) -> object:
        """compute() once per key (sweeps, spectra shared by a panel and a claim)."""
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    def folder(self, name: str) -> Path:
        """The output subfolder ``name`` (created)."""
        path = self.out / name
        path.mkdir(parents=True, exist_ok=True)
        return path


def _continue(ds: xr.Dataset, ctx: Context, t_span: float, n_out: int) -> xr.Dataset:
    """The run ``ds`` continued from its final state for ``t_span`` [T], times shifted to follow on."""
    more = ctx.simulate(params_of(ds), t_span, n_out=n_out, y0=ds["state"].values)
    return more.assign_coords(t=more["t"] + float(ds["t"][-1]))


def _hairpin_turns(ctx: Context) -> xr.Dataset:
    ds = ctx.run("hairpin")
    omega = float(summary(ds)["angular_speed_mean"])
    return _continue(ds, ctx, HAIRPIN_TURNS * 2 * math.pi / omega, HAIRPIN_TURNS * FRAMES_PER_TURN)


def _tail(ds: xr.Dataset, span: float) -> xr.Dataset:
    """The last ``span`` [T] of a run."""
    t = ds["t"].values
    return ds.isel(t=slice(int(np.searchsorted(t, t[-1] - span)), None))


def cycle_period(ctx: Context) -> float:
    """The period of the limit-cycle run [T] (:func:`shapeflow.viz.plot.oscillation_period`)."""
    return ctx.cached("cycle_period", lambda: plot.oscillation_period(ctx.run("limit-cycle")))


RUNS: dict[str, Callable[[Context], xr.Dataset]] = {
    "straight": lambda c: c.simulate(Params.preset("straight"), c.profile.t_fixed, n_out=100),
    "u-shape": lambda c: c.simulate(Params.preset("u-shape"), c.profile.t_fixed, n_out=200),
    "hairpin": lambda c: c.simulate(Params.preset("hairpin"), c.profile.t_fixed, n_out=200),
    "hairpin-turns": _hairpin_turns,
    "limit-cycle": lambda c: c.simulate(Params.preset("limit-cycle"), c.profile.t_cycle, dt_out=c.profile.cycle_dt),
    "limit-cycle-window": lambda c: _tail(c.run("limit-cycle"), CYCLE_PERIODS * cycle_period(c)),
    "chaos": lambda c: c.simulate(Params.preset("chaos"), c.profile.t_chaos, dt_out=c.profile.chaos_dt),
    "chaos-window": lambda c: _tail(c.run("chaos"), CHAOS_SPAN),
}


# ----------------------------------------------------------------------------
# Sweeps of Figs. 2f, 2j, 3g (shapeflow.viz.steady_plots, shapeflow.sweep.driver)
# ----------------------------------------------------------------------------


def simulated_points(ctx: Context, parameter: str, values: tuple[float, ...]) -> dict[str, np.ndarray]:
    """:func:`shapeflow.viz.steady_plots.simulated_points` of runs to 2 t_fixed at ``parameter`` = values."""
    from shapeflow.viz.steady_plots import simulated_points as simulate_points

    return ctx.cached(f"sim-{parameter}", lambda: simulate_points(Params(), parameter, np.array(values), 2 * ctx.profile.t_fixed))


def phase_store(ctx: Context):
    """The (alpha, beta) sweep of Fig. 3g at delta = eps = 0, runs to t = 0.5 on the profile's
    grid (:func:`shapeflow.sweep.driver.run_sweep`, a local process pool; resumable in out/sweeps/)."""
    from shapeflow.sweep.driver import (
        LocalExecutor,
        SweepSettings,
        SweepStore,
        grid_points,
        run_sweep,
    )

    def compute():
        store = SweepStore(ctx.folder("sweeps") / f"phase-{ctx.profile.name}.zarr", SweepSettings(t_end=0.5, n=ctx.profile.n))
        with LocalExecutor() as executor:
            run_sweep(store, grid_points({"alpha": ctx.profile.phase_alpha, "beta": ctx.profile.phase_beta}), executor)
        return store

    return ctx.cached("phase", compute)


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


def _speed_figure(ctx: Context, path: Path) -> Path:
    from shapeflow.viz.steady_plots import speed_figure

    alpha = ctx.profile.alpha_sweep
    return speed_figure(path, "full", max(alpha), simulated_points(ctx, "alpha", alpha))


def _rotation_figure(ctx: Context, path: Path) -> Path:
    from shapeflow.viz.steady_plots import rotation_figure

    delta = ctx.profile.delta_sweep
    return rotation_figure(path, "full", max(delta), simulated_points(ctx, "delta", delta))


def _mode_shapes_figure(ctx: Context, path: Path) -> Path:
    from shapeflow.viz.steady_plots import mode_shapes_figure

    return mode_shapes_figure(path)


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
        return [plot.save_figure(fig, ctx.folder("figures") / f"{key}{suffix}") for suffix in ctx.profile.formats]

    return draw


def _external(write: Callable[[Context, Path], Path]) -> Callable[[Context, str], list[Path]]:
    """A panel drawer from a function of another module that writes its figure to a path."""
    return lambda ctx, key: [write(ctx, ctx.folder("figures") / f"{key}{suffix}") for suffix in ctx.profile.formats]


def _of_run(
    run: str, draw_axes: Callable, projection: str | None = None, size=(4.5, 3.2), **kwargs
) -> Callable[[Context, str], list[Path]]:
    """A panel drawing one axes-level plot function of :mod:`shapeflow.viz.plot` for a named run."""

    def make(ctx: Context) -> object:
        fig = plot.new_figure(size)
        draw_axes(ctx.run(run), fig.add_subplot(projection=projection), **kwargs)
        return fig

    return _figure(make)


def _stability(draw_axes: Callable[..., None], n_axes: int = 1, size=(4.5, 3.4)) -> Callable[[Context, str], list[Path]]:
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
        ("shapeflow.viz.stability_plots",),
    ),
    Panel(
        "fig2f_speed_alpha",
        "Fig. 2(f)",
        "U-shape speed: the steady branch (full model; solid stable), simulations, the weakly nonlinear law.",
        _external(_speed_figure),
        ("shapeflow.viz.steady_plots:speed_figure",),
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
        ("shapeflow.viz.stability_plots",),
    ),
    Panel(
        "fig2j_rotation_delta",
        "Fig. 2(j)",
        "Hairpin rotation rate: the steady branch through its fold (the jump at delta_c) and simulations.",
        _external(_rotation_figure),
        ("shapeflow.viz.steady_plots:rotation_figure",),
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
        ("shapeflow.analysis.attractors:pca",),
    ),
    Panel(
        "fig3d_leading_pair_beta5",
        "Fig. 3(d)",
        "Real and imaginary parts of the two leading eigenvalues at beta = 5.",
        _stability(_stability_plot("plot_leading_pair"), 2, (8.0, 3.4)),
        ("shapeflow.viz.stability_plots",),
    ),
    Panel(
        "fig3e_limit-cycle_snapshots",
        "Fig. 3(e)",
        "Snapshots over one limit cycle.",
        _figure(lambda ctx: plot.cycle_snapshots(ctx.run("limit-cycle"), period=cycle_period(ctx))),
        ("shapeflow.analysis.attractors:classify",),
    ),
    Panel(
        "fig3f_limit-cycle_pca_projection",
        "Fig. 3(f)",
        "Pi2 dynamics on the two dominant PCA modes.",
        _of_run("limit-cycle", plot.pca_projection, size=(4.2, 3.6)),
        ("shapeflow.analysis.attractors:pca",),
    ),
    Panel(
        "fig3g_boundaries",
        "Fig. 3(g) lines",
        "Linear stability boundaries and the exceptional point.",
        _stability(_boundaries_only, size=(6.0, 4.5)),
        ("shapeflow.viz.stability_plots",),
    ),
    Panel(
        "fig3g_phase_diagram",
        "Fig. 3(g)",
        "Phase diagram of the polar achiral rod: simulations to t = 0.5 classified by the SM rule, with the linear boundaries.",
        _external(_phase_figure("paper")),
        ("shapeflow.sweep.driver:run_sweep", "shapeflow.viz.phase_plots:phase_diagram_figure"),
    ),
    Panel(
        "fig3g_phase_diagram_invariants",
        "Fig. 3(g) (shape invariants)",
        "The same sweep classified by shape invariants (shapeflow.analysis.attractors.classify).",
        _external(_phase_figure("invariant")),
        ("shapeflow.sweep.driver:run_sweep", "shapeflow.viz.phase_plots:phase_diagram_figure"),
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
        ("shapeflow.analysis.attractors:pca",),
    ),
    Panel("fig4e_chaos_snapshots", "Fig. 4(e1-e4)", "Snapshots of the chaotic rod.", _figure(_snapshots_4e)),
    Panel(
        "figS1_S3_mode_shapes",
        "Fig. S1, Fig. S3",
        "Critical curvature profiles and shapes at the thresholds: U- and S-modes in alpha (S1), the first two in delta (S3).",
        _external(_mode_shapes_figure),
        ("shapeflow.viz.steady_plots:mode_shapes_figure",),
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
        ("shapeflow.analysis.attractors:classify",),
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
        ("shapeflow.analysis.attractors:classify",),
        kind="viewer",
    ),
    Panel("viewer_chaos", "Movie 3 (interactive)", "Interactive 3D viewer: chaos.", _viewer("chaos-window"), kind="viewer"),
]


# ----------------------------------------------------------------------------
# Stated numbers
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Claim:
    """A number (or class) the paper states, beside the computed one.

    stated: the paper's words; paper: its value (a number, a formula evaluated, a class name, or
    a function of ctx where it depends on a run);
    compute(ctx): the computed value; relation: "=" (|computed - paper| <= tolerance), "<" or ">"
    (an inequality the paper implies), "info" (no paper value); rtol: relative tolerance (None:
    half a unit in the last digit of ``stated``); discrepancy: why the row is expected to be
    outside its tolerance (a slip in the paper), or ""."""

    quantity: str
    source: str
    stated: str
    paper: float | str | None | Callable[[Context], float]
    compute: Callable[[Context], float | str]
    relation: str = "="
    rtol: float | None = None
    discrepancy: str = ""
    requires: tuple[str, ...] = ()


def stated_tolerance(stated: str) -> float:
    """Half a unit in the last digit of the first number in ``stated`` ("~ 8.99" -> 0.005,
    "77" -> 0.5, "80" -> 5: trailing zeros of an integer are not significant)."""
    numbers = re.findall(r"\d+(?:\.\d+)?", stated)
    if not numbers:
        raise ValueError(f"no number in {stated!r}")
    text = numbers[0]
    if "." in text:
        return 0.5 * 10.0 ** -len(text.split(".")[1])
    return 0.5 * 10.0 ** (len(text) - len(text.rstrip("0")) if text.rstrip("0") else 0)


def _thresholds(ctx: Context):
    from shapeflow.solve.stability import thresholds

    return ctx.cached("thresholds", thresholds)


def _ep(ctx: Context):
    from shapeflow.solve.stability import exceptional_point

    return ctx.cached("ep", exceptional_point)


def _hopf5(ctx: Context):
    from shapeflow.solve.stability import hopf_point

    return ctx.cached("hopf5", lambda: hopf_point(5.0))


def _speed_constant(ctx: Context) -> float:
    from shapeflow.solve.weakly_nonlinear import amplitude_equation

    return ctx.cached("wnl", amplitude_equation).speed_constant


def _speed_constant_fit(model: str) -> Callable[[Context], float]:
    """C from a quadratic fit of v^2 = C^2 (alpha - alpha_c) + O((alpha - alpha_c)^2) over the first
    points of the steady U-branch from its threshold (:func:`shapeflow.solve.steady.trace_from_threshold`;
    the full model on the profile's grid)."""

    def compute(ctx: Context) -> float:
        from shapeflow.solve import steady

        problem, branch, alpha_c = steady.trace_from_threshold(
            steady.make_model(Params(), "alpha", model, n=ctx.profile.n), ds=0.02, ds_max=0.2, max_points=14, with_stability=False
        )
        shapes = [problem.shape(q.x, q.p) for q in branch.points[1:]]
        excess = np.array([shape.p for shape in shapes]) - alpha_c
        return math.sqrt(np.polyfit(excess, np.array([shape.speed for shape in shapes]) ** 2, 2)[1])

    return lambda ctx: ctx.cached(f"C-fit-{model}", lambda: compute(ctx))


def _speed_relation(ctx: Context) -> tuple[float, float]:
    """(2 alpha sin(kappa_bar / 2), centre-of-mass speed) of the U-shape run [L/T]."""
    s = summary(ctx.run("u-shape"))
    return 2 * ctx.run("u-shape").attrs["param_alpha"] * math.sin(s["kappa_bar"] / 2), s["com_speed"]


def _paper_class(run: str) -> Callable[[Context], str]:
    def compute(ctx: Context) -> str:
        from shapeflow.analysis.attractors import paper_classification

        return paper_classification(ctx.run(run))

    return compute


#: The paper's formula for C, evaluated (its quoted 14.676 is an arithmetic slip).
C_FORMULA = 4 * math.pi**2 / math.sqrt(35 / 8 + math.pi**2 / 3)
C_SLIP = f"the paper's arithmetic slip: its own formula 4 pi^2/sqrt(35/8 + pi^2/3) equals {C_FORMULA:.6g}, not 14.676"

CLAIMS: list[Claim] = [
    Claim("alpha_c (first U-mode)", "main text, Eq. (7)", "4 pi^2", 4 * math.pi**2, lambda c: _thresholds(c).alpha_c, rtol=1e-9),
    Claim(
        "second U-mode alpha_2",
        "SM, linear stability",
        "4 pi^2 n^2, n = 2",
        16 * math.pi**2,
        lambda c: _thresholds(c).alpha_U[1],
        rtol=1e-9,
    ),
    Claim("S-mode alpha_S", "SM, linear stability", "alpha ~ 80", 80.0, lambda c: _thresholds(c).alpha_S),
    Claim("S-mode xi = sqrt(alpha_S)", "SM, linear stability", "xi ~ 9", 9.0, lambda c: math.sqrt(_thresholds(c).alpha_S)),
    Claim("delta_c (helical buckling)", "main text", "delta_c ~ 8.99", 8.99, lambda c: _thresholds(c).delta_c),
    Claim(
        "C in v = C sqrt(alpha - alpha_c), formula",
        "SM, weakly nonlinear",
        "4 pi^2 / sqrt(35/8 + pi^2/3)",
        C_FORMULA,
        _speed_constant,
        rtol=1e-6,
        requires=("shapeflow.solve.weakly_nonlinear",),
    ),
    Claim(
        "C, value the SM quotes",
        "SM, weakly nonlinear",
        "~ 14.676",
        14.676,
        _speed_constant,
        discrepancy=C_SLIP,
        requires=("shapeflow.solve.weakly_nonlinear",),
    ),
    Claim(
        "C, value the main text quotes",
        "main text, Fig. 2(f)",
        "v ~ 14.7 sqrt(alpha - 4 pi^2)",
        14.7,
        _speed_constant,
        discrepancy=C_SLIP,
        requires=("shapeflow.solve.weakly_nonlinear",),
    ),
    *(
        Claim(
            f"C, fit of v^2 = C^2 (alpha - alpha_c) on the steady U-branch ({model} model)",
            "(steady shapes, shapeflow.solve.steady)",
            "4 pi^2 / sqrt(35/8 + pi^2/3)",
            C_FORMULA,
            _speed_constant_fit(model),
            rtol=1e-3,
            requires=("shapeflow.solve.steady:trace_from_threshold",),
        )
        for model in ("filament", "full")
    ),
    Claim(
        "v = 2 alpha sin(kappa_bar/2) at alpha = 50",
        "main text, Eq. (8)",
        "exact (filament limit); paper value = 2 alpha sin(kappa_bar/2) of the run",
        lambda c: _speed_relation(c)[0],
        lambda c: _speed_relation(c)[1],
        rtol=1e-3,
    ),
    Claim("exceptional point alpha", "main text, Fig. 3(g)", "alpha ~ 77", 77.0, lambda c: _ep(c).alpha),
    Claim("exceptional point beta", "main text, Fig. 3(g)", "beta ~ 3", 3.0, lambda c: _ep(c).beta),
    Claim(
        "Hopf onset alpha_H at beta = 5 (linear)",
        "main text, Fig. 3(d)",
        "below 100 (limit cycle at alpha = 100, beta = 5)",
        100.0,
        lambda c: _hopf5(c).alpha,
        relation="<",
    ),
    Claim(
        "Hopf frequency at beta = 5 [1/T]",
        "main text",
        "a complex-conjugate pair crosses",
        0.0,
        lambda c: _hopf5(c).omega,
        relation=">",
    ),
    Claim(
        "mean |d kappa/dt| of the alpha = 100, beta = 5 run",
        "SM rule (>= 1: limit cycle)",
        ">= 1",
        1.0,
        lambda c: summary(c.run("limit-cycle"))["dkappa_dt_mean"],
        relation=">",
    ),
    Claim(
        "class of the alpha = 30 run",
        "main text, Fig. 2(e)",
        "straight (alpha < alpha_c)",
        "straight",
        _paper_class("straight"),
        requires=("shapeflow.analysis.attractors:paper_classification",),
    ),
    Claim(
        "class of the alpha = 50 run",
        "main text, Fig. 2",
        "fixed point (U-shape)",
        "fixed_point",
        _paper_class("u-shape"),
        requires=("shapeflow.analysis.attractors:paper_classification",),
    ),
    Claim(
        "class of the alpha = 100, beta = 5 run",
        "main text, Fig. 3",
        "limit cycle",
        "limit_cycle",
        _paper_class("limit-cycle"),
        requires=("shapeflow.analysis.attractors:paper_classification",),
    ),
    Claim(
        "limit-cycle period of Pi2, Pi3 [T]",
        "(not stated)",
        "-",
        None,
        cycle_period,
        relation="info",
        requires=("shapeflow.analysis.attractors:classify",),
    ),
    Claim(
        "limit-cycle period of the shape (modulo rotation about e1) [T]",
        "(not stated)",
        "-",
        None,
        lambda c: importlib.import_module("shapeflow.analysis.attractors").classify(c.run("limit-cycle")).period.period,
        relation="info",
        requires=("shapeflow.analysis.attractors:classify",),
    ),
    Claim(
        "hairpin rotation rate at delta = 10 [1/T]",
        "(Fig. 2(j), not stated)",
        "-",
        None,
        lambda c: summary(c.run("hairpin"))["angular_speed_mean"],
        relation="info",
    ),
    Claim(
        "U-shape speed at alpha = 50 [L/T]",
        "(Fig. 2(f), not stated)",
        "-",
        None,
        lambda c: _speed_relation(c)[1],
        relation="info",
    ),
]


@dataclass
class Row:
    """One line of the numbers table."""

    quantity: str
    source: str
    stated: str
    paper: float | str | None = None
    computed: float | str | None = None
    rel_diff: float | None = None
    tolerance: str = ""
    status: str = ""
    note: str = ""


def missing(requires: tuple[str, ...]) -> list[str]:
    """The entries of ``requires`` ("module" or "module:attribute") that cannot be imported."""
    absent = []
    for item in requires:
        module, _, attribute = item.partition(":")
        try:
            found = importlib.import_module(module)
        except ImportError:
            absent.append(module)
            continue
        if attribute and not hasattr(found, attribute):
            absent.append(item)
    return absent


def evaluate(claim: Claim, ctx: Context) -> Row:
    """The table row of a claim: computed value, relative difference, status (ok, FAIL, flagged,
    UNEXPECTED AGREEMENT, info, pending: ..., error: ...)."""
    row = Row(claim.quantity, claim.source, claim.stated, note=claim.discrepancy)
    absent = missing(claim.requires)
    if absent:
        row.status = "pending: " + ", ".join(absent)
        return row
    try:
        row.paper = claim.paper(ctx) if callable(claim.paper) else claim.paper
        row.computed = claim.compute(ctx)
    except Exception as exc:  # noqa: BLE001 -- a failing computation is reported, the rest goes on
        row.status = f"error: {type(exc).__name__}: {exc}"
        return row
    if claim.relation == "info":
        row.status = "info"
        return row
    if isinstance(row.paper, str):
        agree = row.computed == row.paper
        row.tolerance = "same class"
    elif claim.relation in "<>":
        agree = row.computed < row.paper if claim.relation == "<" else row.computed > row.paper
        row.tolerance = f"{claim.relation} {row.paper:g}"
    else:
        rtol = claim.rtol if claim.rtol is not None else stated_tolerance(claim.stated) / abs(row.paper)
        row.rel_diff = abs(row.computed - row.paper) / abs(row.paper)
        agree = row.rel_diff <= rtol
        row.tolerance = f"{rtol:.2g}" + (" (stated digits)" if claim.rtol is None else "")
    if claim.discrepancy:
        row.status = "flagged" if not agree else "UNEXPECTED AGREEMENT"
    else:
        row.status = "ok" if agree else "FAIL"
    return row


#: Statuses of a healthy report (a flagged row is a confirmed slip of the paper).
GOOD = ("ok", "flagged", "info")


# ----------------------------------------------------------------------------
# The report
# ----------------------------------------------------------------------------


@dataclass
class PanelResult:
    panel: Panel
    files: list[Path] = field(default_factory=list)
    status: str = ""
    seconds: float = 0.0


@dataclass
class Report:
    """What ``reproduce`` made: panel results, table rows, profile, wall time [s], output folder."""

    panels: list[PanelResult]
    rows: list[Row]
    profile: Profile
    seconds: float
    out: Path

    @property
    def ok(self) -> bool:
        """No panel failed and every table row is ok, flagged, info or pending."""
        return all(not p.status.startswith("failed") for p in self.panels) and all(
            r.status in GOOD or r.status.startswith("pending") for r in self.rows
        )


def draw_panel(panel: Panel, ctx: Context) -> PanelResult:
    result = PanelResult(panel)
    absent = missing(panel.requires)
    if absent:
        result.status = "pending: " + ", ".join(absent)
        return result
    start = time.perf_counter()
    try:
        result.files = panel.draw(ctx, panel.key)
        result.status = "ok"
    except Exception as exc:  # noqa: BLE001 -- one failing panel is reported, the rest goes on
        result.status = f"failed: {type(exc).__name__}: {exc}"
    result.seconds = time.perf_counter() - start
    return result


def reproduce(
    out: str | Path,
    profile: Profile = QUICK,
    only: tuple[str, ...] | None = None,
    claims: bool = True,
    progress: Callable[[str, int, int], None] | None = None,
) -> Report:
    """Regenerate the panels (those whose key starts with one of ``only``, or all) and the table
    of stated numbers (unless ``claims`` is False) into ``out``; write index.html, README.md and
    numbers.json; progress(label, done, total) is called after each step."""
    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(profile, out)
    panels = [p for p in PANELS if only is None or p.key.startswith(tuple(only))]
    todo = len(panels) + (len(CLAIMS) if claims else 0)
    results, rows = [], []
    for panel in panels:
        results.append(draw_panel(panel, ctx))
        if progress:
            progress(panel.key, len(results), todo)
    for claim in CLAIMS if claims else []:
        rows.append(evaluate(claim, ctx))
        if progress:
            progress(claim.quantity, len(results) + len(rows), todo)
    report = Report(results, rows, profile, time.perf_counter() - start, out)
    write_report(report)
    return report


def _fmt(value: float | str | None) -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    return f"{value:.6g}"


def _table(rows: list[Row]) -> list[list[str]]:
    head = ["quantity", "paper says", "paper value", "computed", "rel. diff.", "tolerance", "status", "where / note"]
    body = [
        [
            r.quantity,
            r.stated,
            _fmt(r.paper),
            _fmt(r.computed),
            "-" if r.rel_diff is None else f"{r.rel_diff:.2g}",
            r.tolerance or "-",
            r.status,
            "; ".join(x for x in (r.source, r.note) if x),
        ]
        for r in rows
    ]
    return [head, *body]


def _relative(report: Report, path: Path) -> str:
    return path.relative_to(report.out).as_posix()


def write_report(report: Report) -> tuple[Path, Path]:
    """index.html, README.md and numbers.json of the report, in its folder."""
    table = _table(report.rows)
    (report.out / "numbers.json").write_text(json.dumps([r.__dict__ for r in report.rows], indent=1, default=str))
    return _write_markdown(report, table), _write_html(report, table)


def _header(report: Report) -> str:
    p = report.profile
    return (
        f"shapeflow reproduce, profile '{p.name}' (N = {p.n}), {time.strftime('%Y-%m-%d %H:%M')}, "
        f"{report.seconds / 60:.1f} min; overall: {'OK' if report.ok else 'PROBLEMS (see status)'}"
    )


def _write_markdown(report: Report, table: list[list[str]]) -> Path:
    lines = ["# Paper reproduction report", "", _header(report), "", "## Stated numbers", ""]
    lines += ["| " + " | ".join(table[0]) + " |", "|" + "---|" * len(table[0])]
    lines += ["| " + " | ".join(cell.replace("|", "/") for cell in row) + " |" for row in table[1:]]
    lines += ["", "## Panels", "", "| paper | panel | status | files | caption |", "|---|---|---|---|---|"]
    for r in report.panels:
        files = ", ".join(f"[{f.name}]({_relative(report, f)})" for f in r.files) or "-"
        lines.append(f"| {r.panel.paper} | {r.panel.key} | {r.status} | {files} | {r.panel.caption} |")
    lines += ["", "## Figures", ""]
    for r in report.panels:
        for f in r.files:
            if f.suffix == ".png":
                lines += [f"**{r.panel.paper}** {r.panel.caption}", "", f"![{r.panel.key}]({_relative(report, f)})", ""]
    path = report.out / "README.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _media(report: Report, result: PanelResult) -> str:
    parts = []
    for f in result.files:
        src = html.escape(_relative(report, f))
        if f.suffix == ".png":
            parts.append(f'<img src="{src}" alt="{html.escape(result.panel.key)}">')
        elif f.suffix == ".mp4":
            parts.append(f'<video src="{src}" controls loop muted></video>')
        elif f.suffix == ".html":
            parts.append(f'<a href="{src}">open the interactive viewer</a>')
        else:
            parts.append(f'<a href="{src}">{html.escape(f.name)}</a>')
    return "".join(parts)


def _write_html(report: Report, table: list[list[str]]) -> Path:
    def cls(status: str) -> str:
        return status.split(":")[0].split(" ")[0].lower()

    rows = "".join(
        "<tr>"
        + "".join(f"<td>{html.escape(c)}</td>" for c in row[:-2])
        + f'<td class="{cls(row[-2])}">{html.escape(row[-2])}</td><td>{html.escape(row[-1])}</td></tr>'
        for row in table[1:]
    )
    cards = "".join(
        f"<figure><figcaption><b>{html.escape(r.panel.paper)}</b> {html.escape(r.panel.caption)} "
        f'<span class="{cls(r.status)}">[{html.escape(r.status)}]</span></figcaption>{_media(report, r)}</figure>'
        for r in report.panels
    )
    page = f"""<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>shapeflow: paper reproduction</title>
<style>body{{font-family:sans-serif;margin:1.5em;color:#222}}table{{border-collapse:collapse;font-size:.85em}}
td,th{{border:1px solid #ddd;padding:.25em .5em;text-align:left}}th{{background:#f3f3f3}}
.ok{{color:#1a7f37}}.flagged{{color:#b35900;font-weight:bold}}.fail,.failed,.unexpected,.error{{color:#c62828;font-weight:bold}}.pending{{color:#777}}
figure{{display:inline-block;vertical-align:top;margin:.6em;max-width:48%}}figure img,figure video{{max-width:100%}}figcaption{{font-size:.85em;margin-bottom:.3em}}</style>
</head><body><h1>Paper reproduction</h1><p>{html.escape(_header(report))}</p>
<h2>Stated numbers</h2><table><tr>{"".join(f"<th>{html.escape(h)}</th>" for h in table[0])}</tr>{rows}</table>
<h2>Figures, movies and viewers</h2>{cards}</body></html>"""
    path = report.out / "index.html"
    path.write_text(page)
    return path
