"""Thermal sweeps' outcomes (issue 17): the phase-diagram plane of a thermal sweep coloured by an
outcome's ensemble mean (temperature as an axis, seeds merged), and the fate of a Brownian
point whose step keeps failing (the sweep driver's retry)."""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import shapeflow as sf
from shapeflow.numerics.stepping import SolverFailure
from shapeflow.solve import brownian
from shapeflow.sweep import driver as sw
from shapeflow.viz import phase_plots
from shapeflow.viz.style import new_figure

#: A tiny active thermal sweep: 2 activities x 2 temperatures x 2 seeds at N = 12, 0.05 T.
TINY = ["--alpha", "20:40:2", "--temperature", "0.01:0.02:2", "--seeds", "2", "--t-end", "0.05", "--n", "12", "--n-out", "200"]


def _shapeflow(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shapeflow", *args], check=False, capture_output=True, text=True, timeout=600)


@pytest.mark.slow  # 10-25 s: runs in CI's slow stage
def test_phase_diagram_of_a_thermal_sweep_colours_the_plane_by_the_mean_over_seeds(tmp_path):
    """The plane coloured by the mean curvature over the seeds (these straight active rods do not
    swim: their speed distributions are refused, thermal.MIN_LAG_CROSSOVERS)."""
    store, figure = tmp_path / "thermal.zarr", tmp_path / "kappa.png"
    done = _shapeflow("sweep", *TINY, "--store", str(store), "--workers", "0", "--quiet")
    assert done.returncode == 0, done.stderr
    records = [json.loads(p.read_text()) for p in (store / sw.POINTS).glob("*.json")]
    drawn = _shapeflow("phase-diagram", str(store), "--x", "temperature", "--y", "alpha", "--quantity", "kappa_bar",
                       "--out", str(figure), "--json")  # fmt: skip
    assert drawn.returncode == 0, drawn.stderr
    body = json.loads(drawn.stdout)
    assert body["counts"]["undetermined"] == 8 and figure.stat().st_size > 0
    cells = body["quantity"]
    assert cells["name"] == "kappa_bar" and cells["axes"] == ["temperature", "alpha"]
    assert list(zip(cells["y"], cells["x"], strict=True)) == [(a, t) for a in (20.0, 40.0) for t in (0.01, 0.02)]
    view = xr.open_zarr(store).load()
    for t, a, mean, sem, n in zip(*(cells[k] for k in ("x", "y", "mean", "sem", "n_seeds")), strict=True):
        values = [r["kappa_bar"] for r in records if (r["params"]["temperature"], r["params"]["alpha"]) == (t, a)]
        at = view.isel(point=np.flatnonzero((view["temperature"].values == t) & (view["alpha"].values == a)))
        assert n == 2 and len(set(values)) == 2  # one cell per point, its two seeds merged
        np.testing.assert_allclose(at["kappa_bar_mean"].values, mean, rtol=1e-15)  # the store's _mean, as plotted
        np.testing.assert_allclose(mean, statistics.fmean(values), rtol=1e-12)  # round-off of the mean
        np.testing.assert_allclose(sem, statistics.stdev(values) / math.sqrt(2), rtol=1e-12)
    # the drawn mesh holds those means: rows alpha, columns temperature
    ax = new_figure((4.0, 3.0)).add_subplot()
    phase_plots.plot_quantity(ax, phase_plots.plane_quantity(view, "temperature", "alpha", "kappa_bar"), "temperature", "alpha", "kappa_bar")
    np.testing.assert_array_equal(np.asarray(ax.collections[0].get_array()).reshape(2, 2), np.reshape(cells["mean"], (2, 2)))
    # an outcome the sweep does not define, and a plane across a varying temperature: refused by name
    bad = _shapeflow("phase-diagram", str(store), "--x", "temperature", "--y", "alpha", "--quantity", "period",
                     "--out", str(tmp_path / "bad.png"))  # fmt: skip
    assert bad.returncode == 2 and "'period' is not stored" in bad.stderr and "allowed: kappa_bar, " in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "bad.png").exists()
    across = _shapeflow("phase-diagram", str(store), "--out", str(tmp_path / "ab.png"))
    assert across.returncode == 2 and "varies temperature" in across.stderr


def test_a_failed_brownian_point_is_recorded_once_with_its_diagnosis_and_not_retried(tmp_path, monkeypatch):
    """A thermal step whose Newton iteration keeps failing (the compiled stepper patched to fail
    from its 4th call: after 3 outputs of 5 steps, t = 1.5e-3) is halved MAX_HALVINGS times, then the
    run stops: simulate raises a SolverFailure from the BrownianFailure with the run to its last
    output, and the sweep records the point failed once, with that diagnosis, not retryable (the
    same seed and dt fail the same way); only --retry-failed reruns it, once."""
    calls, real = [0], brownian.run_steps

    def failing(*args):
        calls[0] += 1
        return real(*args) if calls[0] <= 3 else -1  # -1: the chunk's first step failed

    monkeypatch.setattr(brownian, "run_steps", failing)
    with pytest.raises(SolverFailure) as info:
        sf.simulate(sf.Params(temperature=0.1), 0.05, n_out=100, grid=sf.Grid(12), seed=0)
    assert isinstance(info.value.__cause__, brownian.BrownianFailure)
    assert info.value.dataset.sizes["t"] == 4 and info.value.dataset.attrs["thermal_dt"] == pytest.approx(1e-4)
    message = str(info.value)
    assert f"t=0.0015 failed after {brownian.MAX_HALVINGS} halvings (down to dt=1.5625e-06)" in message  # 1e-4 / 2^6
    assert calls[0] == 3 + 1 + brownian.MAX_HALVINGS  # the chunk, then the first half at each depth
    calls[0] = 0
    store = sw.SweepStore(tmp_path / "s.zarr", sw.SweepSettings(t_end=0.05, n=12, n_out=100))
    points = sw.with_seeds(sw.grid_points({"temperature": [0.1]}), 1)
    report = sw.run_sweep(store, points, sw.InlineExecutor())
    assert (report.computed, report.failed, report.retried) == (1, 1, 0) and calls[0] == 3 + 1 + brownian.MAX_HALVINGS
    (record,) = store.records().values()
    assert record["status"] == "failed" and record["attempts"] == 1 and record["retryable"] is False
    assert record["message"] == message and record["history"] == [] and record["solver"]["n_steps"] == 15
    again = sw.run_sweep(store, points, sw.InlineExecutor())
    assert (again.skipped, again.computed) == (1, 0)  # final: a rerun of the same sweep leaves it
    forced = sw.run_sweep(store, points, sw.InlineExecutor(), retry_failed=True)
    assert (forced.computed, forced.failed, forced.retried) == (1, 1, 0)
    (record,) = store.records().values()
    assert record["attempts"] == 2 and record["history"] == [f"attempt 1: {message}"]
