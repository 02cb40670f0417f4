"""Thermal ensembles (issue 17): seed and temperature axes of sweeps with ensemble means and
standard errors in the store, and the speed, rotation-rate and curvature distributions of
active thermal rods from the pose the stepper carries."""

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
from shapeflow.analysis import thermal
from shapeflow.model.params import ParameterError
from shapeflow.sweep import driver as sw

#: A tiny thermal sweep: a passive rod at N = 12, 0.05 T of 500 steps, 3 seeds, 2 temperatures.
TINY = ["--temperature", "0.05:0.1:2", "--seeds", "3", "--t-end", "0.05", "--n", "12", "--n-out", "200"]


def _shapeflow(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shapeflow", *args], check=False, capture_output=True, text=True, cwd=cwd, timeout=600)


def _records(store) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((store / sw.POINTS).glob("*.json"))]


def test_cli_thermal_sweep_stores_each_seed_and_the_ensemble_mean_and_error(tmp_path):
    store = tmp_path / "thermal.zarr"
    args = ["sweep", *TINY, "--store", str(store), "--workers", "0", "--quiet", "--json"]
    first = _shapeflow(*args)
    assert first.returncode == 0, first.stderr
    assert json.loads(first.stdout)["report"]["computed"] == 6
    records = _records(store)
    assert sorted((r["params"]["temperature"], r["seed"]) for r in records) == [(t, s) for t in (0.05, 0.1) for s in range(3)]
    view = xr.open_zarr(store).load()
    outcomes = [f"equipartition_{f}" for f in thermal.DOF] + ["persistence_length"]
    for temperature in (0.05, 0.1):
        mine = [r for r in records if r["params"]["temperature"] == temperature]
        at = view.isel(point=np.flatnonzero(view["temperature"].values == temperature))
        assert set(at["n_seeds"].values) == {3} and sorted(at["seed"].values) == [0, 1, 2]
        for name in outcomes:
            values = [r[name] for r in mine]
            assert len(set(values)) == 3  # the seeds differ
            np.testing.assert_allclose(at[f"{name}_mean"].values, statistics.fmean(values), rtol=1e-12)
            np.testing.assert_allclose(at[f"{name}_sem"].values, statistics.stdev(values) / math.sqrt(3), rtol=1e-12)
            np.testing.assert_allclose(sorted(at[name].values), sorted(values), rtol=0)
    # a record is the run and summary of the same seed, by the run command
    one = next(r for r in records if r["params"]["temperature"] == 0.1 and r["seed"] == 2)
    run = _shapeflow("run", "--temperature", "0.1", "--seed", "2", "--t-end", "0.05", "--n", "12", "--n-out", "200",
                     "--out", str(tmp_path / "one.nc"), "--quiet")  # fmt: skip
    assert run.returncode == 0, run.stderr
    summary = json.loads(_shapeflow("summary", str(tmp_path / "one.nc"), "--json").stdout)
    assert summary["persistence_length"] == one["persistence_length"]
    assert [summary["equipartition"][f][0] for f in thermal.DOF] == [one[f"equipartition_{f}"] for f in thermal.DOF]
    # the resumed sweep adds nothing and rewrites no point
    stamps = {p.name: p.stat().st_mtime_ns for p in (store / sw.POINTS).glob("*.json")}
    again = _shapeflow(*args)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["report"] == {**json.loads(first.stdout)["report"], "skipped": 6, "computed": 0,
                                                  "wall_s": json.loads(again.stdout)["report"]["wall_s"]}  # fmt: skip
    assert {p.name: p.stat().st_mtime_ns for p in (store / sw.POINTS).glob("*.json")} == stamps


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--seeds", "0"], "--seeds"),
        (["--temperature", "-0.1"], "temperature"),
        (["--param", "colour=1"], "--param"),
        (["--param", "p=2", "--temperature", "0.1"], "temperature > 0 needs the paper's rod"),
    ],
)
def test_cli_refuses_bad_thermal_axes(tmp_path, extra, message):
    store = tmp_path / "bad.zarr"
    done = _shapeflow("sweep", "--t-end", "0.05", "--n", "12", "--n-out", "100", *extra, "--store", str(store), "--workers", "0", "--quiet")
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr
    assert not store.exists()


def test_seeds_repeat_thermal_points_only_and_keep_deterministic_keys():
    settings = sw.SweepSettings(t_end=0.05, n=12, n_out=100)
    points = sw.with_seeds(sw.grid_points({"alpha": [50.0], "temperature": [0.0, 0.1]}), 3)
    assert [(p.get("temperature", 0.0), p["seed"]) for p in points] == [(0.0, 0), (0.1, 0), (0.1, 1), (0.1, 2)]
    cold = {k: v for k, v in points[0].items() if k != "seed"}
    assert sw.point_key(points[0], settings) == sw.point_key(cold, settings) == sw.point_key({**cold, "seed": 7}, settings)
    assert len({sw.point_key(p, settings) for p in points[1:]}) == 3
    with pytest.raises(ParameterError, match="sweep axes"):
        sw.grid_points({"left": [1.0]})


def test_ensemble_statistics_group_the_seeds_of_a_point():
    records = [{"params": {"alpha": a}, "status": s, "speed": v} for a, s, v in
               [(1.0, "ok", 2.0), (1.0, "ok", 4.0), (1.0, "failed", 100.0), (2.0, "ok", 5.0), (2.0, "ok", None)]]  # fmt: skip
    stats = sw.ensemble_statistics(records, ["speed"])
    np.testing.assert_array_equal(stats["n_seeds"], [2, 2, 2, 2, 2])
    np.testing.assert_allclose(stats["speed_mean"], [3.0, 3.0, 3.0, 5.0, 5.0])
    np.testing.assert_allclose(stats["speed_sem"][:3], 1.0)
    assert np.isnan(stats["speed_sem"][3:]).all()  # one defined value: no error


def test_displacement_fit_separates_drift_from_diffusion():
    """Drift v and diffusion D of a synthetic path (crossover 6 D / v^2 = 30 steps, fit over 100
    lags), six paths of 50 T: the means within 3% and 2% (single paths scatter by ~2% and ~0.5%)."""
    dt, v, D = 1e-3, 10.0, 0.5
    fits = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        steps = rng.normal(0.0, math.sqrt(2 * D * dt), (50000, 3)) + np.array([v * dt, 0.0, 0.0])
        fits.append(thermal.displacement_fit(np.cumsum(steps, axis=0), dt, 100))
    a, b = np.mean(fits, axis=0)
    assert a == pytest.approx(v, rel=0.03) and b / 6 == pytest.approx(D, rel=0.02)


@pytest.fixture(scope="module")
def u_shape_20():
    """The steady U-shape at alpha = 50, N = 20 (deterministic, from the paper's start)."""
    return sf.simulate(sf.Params(alpha=50.0), 0.6, n_out=300, grid=sf.Grid(20))


def _thermal_u(u_shape_20, temperature: float, seed: int, t_end: float) -> xr.Dataset:
    return sf.simulate(sf.Params(alpha=50.0, temperature=temperature), t_end, n_out=int(2000 * t_end), grid=sf.Grid(20),
                       y0=u_shape_20["state"].values, seed=seed)  # fmt: skip


def test_summary_of_an_active_thermal_run_reports_its_distributions(u_shape_20, tmp_path):
    """A thermal U-shape at kB T = 0.005 (l_p = 200 L) swims at the deterministic speed; its mean
    curvature is raised by the thermal bending."""
    path = tmp_path / "u.nc"
    sf.save(_thermal_u(u_shape_20, 0.005, 0, 0.25), path)
    s = json.loads(_shapeflow("summary", str(path), "--json").stdout)
    a = s["thermal"]
    assert s["speed_mean"] is None and s["persistence_length"] is None  # the drift speed stays unmeasured
    deterministic = sf.summary(u_shape_20)
    # the lag: 100 diffusive crossovers or the fits' 10 frames, far below the time the rod needs to turn
    assert a["lag"] == pytest.approx(min(thermal.FIT_LAGS * 5e-4, max(5e-4, round(100 * a["crossover"] / 5e-4) * 5e-4)))
    assert a["translational_diffusion"] > 0.005  # kB T / (gT L) at least (activity adds to it)
    assert a["speed_fit"] == pytest.approx(deterministic["com_speed"], rel=0.03)
    assert a["speed_mean"] == pytest.approx(a["speed_fit"], rel=0.02)
    assert a["speed_quantiles"][0] < a["speed_mean"] < a["speed_quantiles"][2]
    assert deterministic["kappa_bar"] < a["kappa_bar_mean"] < 1.2 * deterministic["kappa_bar"] and a["kappa_bar_std"] > 0
    # the U-shape translates without turning: its rotation samples over the lag are diffusion,
    # so the rotation-rate distribution is refused with a note; the fits remain
    assert a["rotation_rate_mean"] is None and "diffusion dominates" in a["rotation_rate_note"]
    assert a["rotational_diffusion_trace"] > 0
    assert a["rotation_rate_fit"] ** 2 * a["lag"] < thermal.MIN_LAG_CROSSOVERS * 2 * a["rotational_diffusion_trace"]
    text = _shapeflow("summary", str(path)).stdout  # the plain summary shows them too
    assert f"thermal.speed_mean  {a['speed_mean']:.6g}" in text


def _hairpin_rates(n: int, temperatures: tuple[float, ...], t_end: float = 0.1) -> tuple[float, list[dict]]:
    """The deterministic hairpin's rotation rate (delta = 10, N = n) and the active statistics of
    thermal runs from it at each temperature (seed 1, frames 2.5e-4 T apart: 0.5 rad of turn)."""
    hairpin = sf.simulate(sf.Params(delta=10.0), 0.6, n_out=3000, grid=sf.Grid(n))
    runs = [sf.simulate(sf.Params(delta=10.0, temperature=t), t_end, n_out=int(4000 * t_end), grid=sf.Grid(n),
                        y0=hairpin["state"].values, seed=1) for t in temperatures]  # fmt: skip
    return sf.summary(hairpin)["rotation_rate"], [thermal.active_statistics(ds) for ds in runs]


def test_thermal_hairpin_rotates_at_the_deterministic_rate():
    """The hairpin (delta = 10, N = 20) at kB T = 0.005 turns at the rate of the thermal scheme
    without noise (kB T = 1e-6) within 1%, and its centre of mass barely moves; that rate is the
    deterministic model's up to the gradient form's O(N^-2) difference (2% at N = 20; see the
    slow test below)."""
    deterministic, (cold, warm) = _hairpin_rates(20, (1e-6, 0.005))
    for a in (warm["rotation_rate_fit"], warm["rotation_rate_mean"]):
        assert a == pytest.approx(cold["rotation_rate_fit"], rel=0.01)
    # its centre of mass barely drifts: the speed distribution is diffusion, refused with a note
    assert warm["speed_mean"] is None and "diffusion dominates" in warm["speed_note"]
    assert warm["speed_fit"] < 0.01 * deterministic  # L/T, against the tip speed ~ rate L
    assert cold["rotation_rate_fit"] == pytest.approx(deterministic, rel=0.03)


@pytest.mark.slow
def test_thermal_schemes_hairpin_rate_meets_the_deterministic_one_at_second_order():
    """Without noise, the thermal scheme's hairpin (gradient form: averages of products) turns at
    the deterministic model's rate (products of averages) up to a difference that falls ~4x from
    N = 20 to 40."""
    gaps = []
    for n in (20, 40):
        deterministic, (cold,) = _hairpin_rates(n, (1e-6,), 0.05)
        gaps.append(abs(cold["rotation_rate_fit"] / deterministic - 1))
    assert 3.0 < gaps[0] / gaps[1] < 5.5


@pytest.mark.slow
def test_thermal_u_shape_speed_tends_to_the_deterministic_speed_as_the_temperature_drops(u_shape_20):
    """Four seeds of 1 T at kB T = 0.04 and 0.005: the mean speed is the zero-noise speed within
    3 standard errors at both, and the seeds' deviations from it shrink (~ sqrt(T)); the
    zero-noise speed (the scheme at kB T = 1e-6) is the deterministic model's within its
    gradient-form discretisation difference."""
    v0 = thermal.active_statistics(_thermal_u(u_shape_20, 1e-6, 0, 0.3))["speed_mean"]
    assert v0 == pytest.approx(sf.summary(u_shape_20)["com_speed"], rel=0.005)
    rms = {}
    for temperature in (0.04, 0.005):
        v = np.array([thermal.active_statistics(_thermal_u(u_shape_20, temperature, s, 1.0))["speed_mean"] for s in range(4)])
        assert abs(v.mean() - v0) < 3 * v.std(ddof=1) / 2
        rms[temperature] = np.sqrt(np.mean((v - v0) ** 2))
    assert rms[0.005] < rms[0.04] / 2


@pytest.mark.parametrize(("temperature", "scheme", "advice"), [(1.0, None, "midpoint-redraw"), (0.1, None, None), (1.0, "midpoint-redraw", "N >= 50")])
def test_summary_of_a_passive_thermal_run_gives_the_persistence_length_with_its_error(tmp_path, temperature, scheme, advice):
    """A passive thermal run through the CLI: the summary gives l_p with its block standard error
    and the equilibrium kR_perp / kB T beside it, and notes each stepper's known bias at l_p = L
    (below 5 L; the default's advice is the other stepper), none at 10 L."""
    path = tmp_path / "p.nc"
    extra = [] if scheme is None else ["--thermal-scheme", scheme]
    run = _shapeflow("run", "--alpha", "0", "--temperature", str(temperature), "--n", "12", "--t-end", "0.1",
                     "--n-out", "200", "--out", str(path), *extra)  # fmt: skip
    assert run.returncode == 0, run.stderr
    s = json.loads(_shapeflow("summary", str(path), "--json").stdout)
    assert s["persistence_length_expected"] == pytest.approx(1.0 / temperature, rel=1e-12)
    assert 0.0 < s["persistence_length_error"] < 0.5 * s["persistence_length"]
    assert ("persistence_length_note" in s) == (advice is not None)
    if advice:
        assert advice in s["persistence_length_note"]
    if scheme is None and advice is None:  # the plain table: the passive rod's "thermal" (active-rod statistics) is None, not shown
        keys = [line.split()[0] for line in _shapeflow("summary", str(path)).stdout.splitlines() if line.strip()]
        assert "persistence_length" in keys and "thermal" not in keys and s["thermal"] is None
