"""The figure defects of issue 14 ("Figures"), each checked on the drawn artists: fig4d's
trajectory as a line with its z label inside the canvas, fig2f and fig2j at the size of the other
panels, fig2j's title naming which threshold is which, the phase diagram kept to its computed
points, the overview's legends clear of the curves, the limit-cycle snapshots filling their panels."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr
from matplotlib.collections import PathCollection, QuadMesh
from mpl_toolkits.mplot3d.art3d import Line3DCollection
from PIL import Image

import shapeflow as sf
from shapeflow.numerics.continuation import Event
from shapeflow.solve import stability
from shapeflow.solve.steady import BranchResult, SteadyShape
from shapeflow.viz import phase_plots, plot, steady_plots
from shapeflow.viz.style import save_figure


@pytest.fixture(scope="module")
def u_run():
    return sf.simulate(sf.Params.preset("u-shape"), 0.6, n_out=60, grid=sf.Grid(n=40))


@pytest.fixture(scope="module")
def cycle_run():
    return sf.simulate(sf.Params.preset("limit-cycle"), 0.4, dt_out=4e-4, grid=sf.Grid(n=40))


def _branch(parameter: str, p: np.ndarray, rate: np.ndarray, events: list[Event]) -> BranchResult:
    """A traced branch of made-up shapes (only what the figures read): p, speed = rotation_rate = rate."""
    u = np.linspace(0.0, 1.0, 5)
    zero = np.zeros((5, 3))
    shapes = [
        SteadyShape("full", parameter, sf.Params(**{parameter: float(q)}), u, zero, zero, zero, zero, float(r), float(r),
                    1.0, 1.0, 0.0, 0.0, np.array([-1.0 if k > 2 else 1.0]))
        for k, (q, r) in enumerate(zip(p, rate))
    ]  # fmt: skip
    return BranchResult(shapes, events, "reached")


def _hairpin_branch() -> BranchResult:
    p = np.array([8.9896, 8.9, 8.8, 8.75, 8.8, 9.5, 10.0, 11.0])
    return _branch("delta", p, np.array([0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 35.0, 40.0]), [Event("fold", 3, 8.75)])


def _u_branch() -> BranchResult:
    p = np.linspace(4 * np.pi**2, 60.0, 6)
    return _branch("alpha", p, 14.0 * np.sqrt(p - p[0]), [])


def _canvas(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def test_pca_3d_draws_the_trajectory_as_a_line_with_its_z_label_inside_the_canvas(cycle_run):
    fig = plot.figure(cycle_run, "pca-3d")
    renderer = _canvas(fig)
    ax = next(a for a in fig.axes if a.name == "3d")
    assert any(isinstance(c, Line3DCollection) for c in ax.collections)
    assert not any(isinstance(c, PathCollection) for c in ax.collections)  # no scattered dots
    label = ax.zaxis.label.get_window_extent(renderer)
    assert fig.bbox.x0 <= label.x0 and label.x1 <= fig.bbox.x1 and fig.bbox.y0 <= label.y0 and label.y1 <= fig.bbox.y1
    colorbar = next(a for a in fig.axes if a is not ax)
    assert not label.overlaps(colorbar.get_tightbbox(renderer))


def test_steady_panels_have_the_size_of_the_other_panels(tmp_path, u_run):
    sizes = {
        name: Image.open(save_figure(fig, tmp_path / f"{name}.png")).size
        for name, fig in {
            "fig2f": steady_plots.speed_figure(_u_branch()),
            "fig2j": steady_plots.rotation_figure(_hairpin_branch()),
            "kymograph": plot.figure(u_run, "kymograph"),
            "profiles": plot.figure(u_run, "profiles"),
        }.items()
    }
    assert len(set(sizes.values())) == 1, sizes


def test_rotation_figure_title_names_the_full_model_and_slow_manifold_thresholds():
    result = _hairpin_branch()
    fig = steady_plots.rotation_figure(result)
    title = fig.axes[0].get_title()
    assert f"{result.shapes[0].p:.5f} (full model)" in title
    assert f"{stability.delta_threshold():.5f} (slow manifold)" in title
    box = fig.axes[0].title.get_window_extent(_canvas(fig))
    assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1


def test_phase_diagram_cells_stay_within_the_computed_points(tmp_path):
    alpha, beta = np.meshgrid(np.linspace(20.0, 160.0, 8), np.linspace(0.0, 8.0, 5))
    classes = np.where(alpha.ravel() > 40.0, "fixed_point", "straight")
    zero = np.zeros(alpha.size)
    view = xr.Dataset(
        {"alpha": ("point", alpha.ravel()), "beta": ("point", beta.ravel()), "delta": ("point", zero), "eps": ("point", zero),
         "classification": ("point", classes)},
        attrs={"settings_json": json.dumps({"n": 40, "t_end": 0.5})},
    )  # fmt: skip
    fig = plot.new_figure()
    ax = fig.add_subplot()
    phase_plots.plot_phase_diagram(ax, view)
    mesh = next(c for c in ax.collections if isinstance(c, QuadMesh))
    corners = mesh.get_coordinates().reshape(-1, 2)
    assert corners[:, 0].min() >= 20.0 and corners[:, 0].max() <= 160.0
    assert corners[:, 1].min() >= 0.0 and corners[:, 1].max() <= 8.0
    assert ax.get_xlim() == (20.0, 160.0) and ax.get_ylim() == (0.0, 8.0)


def test_overview_legends_cover_no_curve_and_no_labels_collide(u_run):
    fig = plot.figure(u_run, "overview")
    renderer = _canvas(fig)
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        box = legend.get_window_extent(renderer)
        for line in ax.get_lines():
            xy = line.get_transform().transform(line.get_xydata())
            inside = (xy[:, 0] > box.x0) & (xy[:, 0] < box.x1) & (xy[:, 1] > box.y0) & (xy[:, 1] < box.y1)
            assert not inside.any(), f"the legend of {ax.get_title()!r} covers {line.get_label()!r}"
    texts = [t for ax in fig.axes for t in (ax.xaxis.label, ax.yaxis.label, ax.title) if t.get_text()]
    boxes = [t.get_window_extent(renderer) for t in texts] + [ax.get_legend().get_window_extent(renderer) for ax in fig.axes if ax.get_legend()]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.overlaps(b)


def test_cycle_snapshots_fill_their_panels(cycle_run):
    fig = plot.figure(cycle_run, "cycle")
    _canvas(fig)
    widths = []
    for ax in (a for a in fig.axes if a.name == "3d"):
        rod = max(ax.collections, key=lambda c: len(c.get_paths()))  # the tube, not the guide plane
        x = ax.transData.transform(np.concatenate([p.vertices for p in rod.get_paths()]))[:, 0]
        assert ax.bbox.x0 <= x.min() and x.max() <= ax.bbox.x1
        widths.append((x.max() - x.min()) / ax.bbox.width)
    assert np.mean(widths) > 0.55, widths
