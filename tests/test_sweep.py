"""Sweeps: grid specs, the pure point function, the loss-free store, the local pool, a real Dask
cluster on 127.0.0.1, the command line, and the layout of Fig. 3g against linear stability."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
import typer
import xarray as xr
from typer.testing import CliRunner

from shapeflow.analysis.attractors import CLASSES
from shapeflow.cli import sweep as cli_sweep
from shapeflow.io.runfile import FileFormatError
from shapeflow.model.params import ParameterError
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve import stability
from shapeflow.sweep import driver as sw

#: Tiny runs: a point costs ~0.05 s in this process.
FAST = sw.SweepSettings(t_end=0.05, n=16, n_out=100)
#: An activity that drives the strain past the model's validity within the first output.
BREAKING = {"alpha": 1e4}
#: Points of ~0.3 s each (limit-cycle side of the plane): slow enough to be mid-sweep when killing.
SLOW = sw.SweepSettings(t_end=0.1, n=24, n_out=400)
SLOW_ARGS = ["--t-end", "0.1", "--n", "24", "--n-out", "400"]
#: A driver process running the two commands (as ``python -m shapeflow`` will once cli.py registers them).
DRIVER = "import sys, typer; from shapeflow.cli import sweep as cli_sweep; app = typer.Typer(); cli_sweep.register(app); app()"


def _wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.1)


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.kill()
    process.wait(timeout=30)


def _app() -> typer.Typer:
    """A Typer app with the two commands registered (as shapeflow.cli.main does)."""
    app = typer.Typer()
    cli_sweep.register(app)
    return app


def deterministic(record: dict) -> dict:
    """A record without its machine-dependent part (wall time, host, process, warnings)."""
    return {k: v for k, v in record.items() if k != "run"}


def stored(store: sw.SweepStore) -> dict[str, dict]:
    return {k: deterministic(r) for k, r in store.records().items()}


def mtimes(store: sw.SweepStore) -> dict[str, int]:
    return {p.stem: p.stat().st_mtime_ns for p in (store.path / sw.POINTS).glob("*.json")}


def small_grid(n_alpha: int = 2, n_beta: int = 2) -> list[dict]:
    return sw.grid_points({"alpha": sw.parse_values(f"30:60:{n_alpha}"), "beta": sw.parse_values(f"0:2:{n_beta}")})


# ----------------------------------------------------------------------------
# Specs, keys, settings
# ----------------------------------------------------------------------------


def test_grid_specs():
    values = sw.parse_values("40:120:17")
    assert values.size == 17 and values[0] == 40.0 and values[-1] == 120.0
    np.testing.assert_allclose(np.diff(values), (120.0 - 40.0) / 16)
    np.testing.assert_array_equal(sw.parse_values("3.5"), [3.5])
    np.testing.assert_array_equal(sw.parse_values("2:2:1"), [2.0])
    points = sw.grid_points({"alpha": sw.parse_values("40:120:17"), "beta": sw.parse_values("0:6:13")})
    assert len(points) == 17 * 13 and all(set(p) >= {"alpha", "beta", "delta", "eps", "kR_perp"} for p in points)


@pytest.mark.parametrize("spec", ["a", "1:2", "1:2:0", "1:2:1.5", "nan", "1:inf:3", "1:2:1", "1:2:3:4"])
def test_bad_specs_are_refused(spec):
    with pytest.raises(ParameterError, match="--beta"):
        sw.parse_values(spec, "beta")


def test_keys_hash_parameters_and_settings():
    p = {"alpha": 50.0}
    key = sw.point_key(p, FAST)
    assert key == sw.point_key({"alpha": 50}, FAST)  # same point, however written
    assert key != sw.point_key({"alpha": 50.0, "beta": 1e-12}, FAST)
    assert key != sw.point_key(p, sw.SweepSettings(t_end=0.05, n=16, n_out=101))
    assert sw.SweepSettings.from_dict(json.loads(json.dumps(FAST.as_dict()))) == FAST


def test_the_keys_of_stores_made_before_a_solver_field_existed_stay():
    """Compatibility: the settings and point keys that the version before dense output wrote
    (commit 0b1c57d~1: ``sweep --alpha 0:40:2 --n 10 --t-end 0.05 --n-out 50``). A solver field
    added later, at its default, must not change them: a rerun would recompute every stored point."""
    settings = sw.SweepSettings(t_end=0.05, n=10, n_out=50)
    assert settings.key() == "268ac978dc9a2a7bf9077cd1"
    assert sw.point_key({"alpha": 0.0}, settings) == "d9aa5909b1d4cfa6190fb279"
    assert sw.point_key({"alpha": 40.0}, settings) == "38abcd779d43e94b240bbb90"
    dense = sw.SweepSettings(t_end=0.05, n=10, n_out=50, solver=SolverSettings(dense_output=True))
    assert dense.key() != settings.key() and sw.SweepSettings.from_dict(dense.as_dict()) == dense


#: The manifest's settings that 0.1.0 (4638f54) wrote for ``sweep --alpha 0:100:2 --n 12 --t-end 0.05
#: --n-out 50``: no solver method (RODAS4 was the one stepper), with the keys it gave.
SETTINGS_0_1_0 = {
    "t_end": 0.05, "n": 12, "n_out": 50,
    "solver": {"rtol": 1e-06, "atol": 1e-09, "h0": 1e-07, "h_max": float("inf"), "h_min": 1e-14, "max_steps": 5000000,
               "max_strain": 0.5, "chunk": 20},
    "classifier": {"window": 0.2, "kappa_straight": 0.0001, "steady_tol": 0.001, "recurrence_tol": 0.02, "max_multiplicity": 4,
                   "min_periods": 4, "min_samples": 8, "angle_tol": 0.02, "lyapunov_tol": 0.01, "paper_rate": 1.0},
    "kymograph_t": 64, "kymograph_u": 21, "lyapunov_t": 0.0,
}  # fmt: skip


def test_the_stores_of_0_1_0_keep_their_keys_and_their_stepper(tmp_path):
    """Compatibility: a store made before SolverSettings.method existed is RODAS4's, with the keys
    0.1.0 gave it; its points are found (none recomputed with --method rodas4, the phase diagram
    draws them), and the default RODAS5 is refused by name instead of recomputing every point
    beside the old records."""
    stored = sw.SweepSettings.from_dict(SETTINGS_0_1_0)
    assert stored.solver.method == "rodas4" and stored.key() == "b609082fb640fd0f7037e37e"
    assert sw.point_key({"alpha": 0.0}, stored) == "740633cc72034f916b5756e2"
    assert sw.point_key({"alpha": 100.0}, stored) == "a9a774fa806cff2c4a7d0e22"
    path = tmp_path / "old.zarr"
    (path / "points").mkdir(parents=True)
    (path / "sweep.json").write_text(json.dumps({"schema_version": 1, "settings": SETTINGS_0_1_0, "settings_key": stored.key()}))
    for alpha in (0.0, 100.0):
        key = sw.point_key({"alpha": alpha}, stored)
        record = {"key": key, "settings_key": stored.key(), "params": {"alpha": alpha}, "status": "ok", "attempts": 1, "run": {}}
        (path / "points" / f"{key}.json").write_text(json.dumps(record))
    given = sw.SweepSettings(t_end=0.05, n=12, n_out=50, solver=SolverSettings(method="rodas4"))
    store = sw.SweepStore(path, given)
    assert len(store.records()) == 2 and sw.todo(store, [{"alpha": 0.0}, {"alpha": 100.0}]) == []
    assert len(sw.SweepStore.open(path).records()) == 2
    with pytest.raises(ParameterError, match="solver.method: stored 'rodas4' vs given 'rodas5'.*--method rodas4"):
        sw.SweepStore(path, sw.SweepSettings(t_end=0.05, n=12, n_out=50))


def test_a_store_of_other_settings_is_refused_by_name_for_a_later_field(tmp_path):
    """A field kept off the keys at its default (spacing) is named when it differs, either way."""
    sw.SweepStore(tmp_path / "c.zarr", sw.SweepSettings(t_end=0.05, n=12, n_out=50, spacing="clustered"))
    with pytest.raises(ParameterError, match="spacing: stored 'clustered' vs given 'uniform'"):
        sw.SweepStore(tmp_path / "c.zarr", sw.SweepSettings(t_end=0.05, n=12, n_out=50))
    sw.SweepStore(tmp_path / "u.zarr", sw.SweepSettings(t_end=0.05, n=12, n_out=50))
    with pytest.raises(ParameterError, match="spacing: stored 'uniform' vs given 'clustered'"):
        sw.SweepStore(tmp_path / "u.zarr", sw.SweepSettings(t_end=0.05, n=12, n_out=50, spacing="clustered"))


def test_a_lyapunov_run_too_short_for_its_blocks_is_refused_up_front():
    """--lyapunov-t shorter than the exponent's ten blocks of two intervals failed at every point, after
    its run, as a worker error retried once (exit 3); the settings refuse it, naming the shortest."""
    shortest = sw.lyapunov_t_min()
    with pytest.raises(ParameterError, match=rf"--lyapunov-t.*>= {shortest:g} T"):
        sw.SweepSettings(t_end=0.05, n=12, n_out=50, lyapunov_t=0.01)
    record = sw.run_point({"alpha": 50.0}, sw.SweepSettings(t_end=0.05, n=12, n_out=50, lyapunov_t=shortest))
    assert record["status"] == "ok" and record["lyapunov"]["n_intervals"] >= 20


def test_run_point_is_pure():
    a, b = sw.run_point({"alpha": 50.0}, FAST), sw.run_point({"alpha": 50.0}, FAST)
    assert deterministic(a) == deterministic(b)
    assert a["status"] == "ok" and a["classification"] in CLASSES
    assert np.array(a["kymograph"]["kappa"]).shape[1] == FAST.kymograph_u


# ----------------------------------------------------------------------------
# The store and the driver (in this process)
# ----------------------------------------------------------------------------


def test_a_failing_point_is_recorded_with_its_diagnosis_and_retried_once(tmp_path):
    store = sw.SweepStore(tmp_path / "s.zarr", FAST)
    points = [{"alpha": 30.0}, BREAKING]
    report = sw.run_sweep(store, points, sw.InlineExecutor())
    assert (report.computed, report.failed, report.retried) == (2, 1, 1)
    failed = store.records()[sw.point_key(BREAKING, FAST)]
    assert failed["status"] == "failed" and failed["attempts"] == sw.MAX_ATTEMPTS
    assert "validity" in failed["message"] and failed["history"] and "validity" in failed["history"][0]
    again = sw.run_sweep(store, points, sw.InlineExecutor())
    assert again.computed == 0 and again.skipped == 2  # attempts used up: not silently retried forever
    forced = sw.run_sweep(store, points, sw.InlineExecutor(), retry_failed=True)
    assert forced.computed == 1 and store.records()[sw.point_key(BREAKING, FAST)]["attempts"] == 2 * sw.MAX_ATTEMPTS


def test_rerun_computes_only_what_is_missing(tmp_path):
    store = sw.SweepStore(tmp_path / "s.zarr", FAST)
    points = small_grid()
    assert sw.run_sweep(store, points, sw.InlineExecutor()).computed == len(points)
    before = mtimes(store)
    lost = sorted(before)[1]
    store.point_path(lost).unlink()
    report = sw.run_sweep(store, points, sw.InlineExecutor())
    assert (report.skipped, report.computed) == (len(points) - 1, 1)
    after = mtimes(store)
    assert {k: v for k, v in after.items() if k != lost} == {k: v for k, v in before.items() if k != lost}


def test_a_commit_is_all_or_nothing(tmp_path, monkeypatch):
    store = sw.SweepStore(tmp_path / "s.zarr", FAST)
    record = sw.run_point({"alpha": 30.0}, FAST)

    def crash(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        store.commit(record)
    assert list((store.path / sw.POINTS).iterdir()) == []  # neither the point nor a temporary file
    monkeypatch.undo()
    store.commit(record)
    assert store.records() == {record["key"]: record}


def test_a_store_holds_one_settings(tmp_path):
    path = tmp_path / "s.zarr"
    sw.SweepStore(path, FAST)
    with pytest.raises(ParameterError, match="n_out"):
        sw.SweepStore(path, sw.SweepSettings(t_end=0.05, n=16, n_out=200))
    other = sw.run_point({"alpha": 30.0}, sw.SweepSettings(t_end=0.05, n=16, n_out=50))
    with pytest.raises(ParameterError, match="other settings"):
        sw.SweepStore.open(path).commit(other)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "data.txt").write_text("x")
    with pytest.raises(ParameterError, match="not a sweep store"):
        sw.SweepStore(tmp_path / "busy", FAST)
    with pytest.raises(FileFormatError):
        sw.SweepStore.open(tmp_path / "busy")


def test_zarr_view_is_rebuilt_from_the_points(tmp_path):
    store = sw.SweepStore(tmp_path / "s.zarr", FAST)
    points = [*small_grid(), BREAKING]
    sw.run_sweep(store, points, sw.InlineExecutor())
    view = store.write_view()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the store's other files must not bother zarr readers
        on_disk = xr.open_zarr(store.path).load()
    assert on_disk.sizes["point"] == len(points)
    xr.testing.assert_identical(
        on_disk[["classification", "period", "kymograph"]], view[["classification", "period", "kymograph"]]
    )
    broken = view.where(view["alpha"] == BREAKING["alpha"], drop=True)
    assert list(broken["classification"].values) == ["failed"] and "validity" in str(broken["message"].values[0])
    keys = list(view["key"].values)
    for key, record in store.records().items():
        if record["status"] == "ok":
            assert view["kappa_bar"].values[keys.index(key)] == record["kappa_bar"]


# ----------------------------------------------------------------------------
# The local pool
# ----------------------------------------------------------------------------


def test_local_pool_gives_the_same_records_as_this_process(tmp_path):
    points = [*small_grid(), BREAKING]
    inline, pooled = sw.SweepStore(tmp_path / "a.zarr", FAST), sw.SweepStore(tmp_path / "b.zarr", FAST)
    sw.run_sweep(inline, points, sw.InlineExecutor())
    with sw.LocalExecutor(2) as pool:
        report = sw.run_sweep(pooled, points, pool)
    assert report.computed == len(points)
    assert stored(pooled) == stored(inline)
    assert len({r["run"]["pid"] for r in pooled.records().values()} - {os.getpid()}) >= 1


@pytest.mark.slow
def test_local_pool_survives_a_killed_worker(tmp_path):
    store = sw.SweepStore(tmp_path / "s.zarr", SLOW)
    points = sw.grid_points({"alpha": sw.parse_values("90:120:4"), "beta": [5.0]})
    killed = []

    def kill_a_worker(report: sw.SweepReport) -> None:
        if report.computed == 1 and not killed:
            killed.append(next(iter(store.records().values()))["run"]["pid"])
            os.kill(killed[0], signal.SIGKILL)

    with sw.LocalExecutor(2) as pool:
        report = sw.run_sweep(store, points, pool, progress=kill_a_worker)
    assert killed and report.computed == len(points) and report.failed == 0
    assert {r["status"] for r in store.records().values()} == {"ok"} and len(store.records()) == len(points)


# ----------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------


@pytest.mark.slow
def test_ctrl_c_stops_the_driver_keeping_every_finished_point(tmp_path):
    store = tmp_path / "sweep.zarr"
    argv = [
        "sweep",
        "--alpha",
        "90:120:6",
        "--beta",
        "5",
        *SLOW_ARGS,
        "--store",
        str(store),
        "--workers",
        "0",
        "--quiet",
    ]
    driver = subprocess.Popen(
        [sys.executable, "-c", DRIVER, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        _wait_for(lambda: len(list((store / sw.POINTS).glob("*.json"))) >= 1, 120, "a stored point")
        driver.send_signal(signal.SIGINT)
        _, err = driver.communicate(timeout=60)
    finally:
        _stop(driver)
    assert driver.returncode == 130 and "rerun the same command" in err
    kept = sw.SweepStore.open(store).records()
    assert 1 <= len(kept) < 6 and {r["status"] for r in kept.values()} == {"ok"}


@pytest.fixture(scope="module")
def cli() -> typer.Typer:
    return _app()


FAST_ARGS = ["--t-end", "0.05", "--n", "16", "--n-out", "100"]


def test_cli_sweep_then_phase_diagram(cli, tmp_path):
    runner = CliRunner()
    store = tmp_path / "sweep.zarr"
    args = [
        "sweep",
        "--alpha",
        "30:60:2",
        "--beta",
        "0:2:2",
        *FAST_ARGS,
        "--store",
        str(store),
        "--workers",
        "0",
        "--quiet",
    ]
    first = runner.invoke(cli, [*args, "--json"])
    assert first.exit_code == 0, first.output
    data = json.loads(first.stdout)
    assert data["report"]["computed"] == 4 and sum(data["counts"].values()) == 4
    again = runner.invoke(cli, [*args, "--json"])
    assert json.loads(again.stdout)["report"]["skipped"] == 4
    figure = tmp_path / "phase.png"
    drawn = runner.invoke(cli, ["phase-diagram", str(store), "--out", str(figure), "--no-boundaries"])
    assert drawn.exit_code == 0, drawn.output
    assert figure.stat().st_size > 0 and "straight" in drawn.stdout and "total" in drawn.stdout


def test_phase_diagram_draws_the_paper_rods_curves_over_the_paper_rods_plane_only(cli, tmp_path):
    """The linear-stability curves of Fig. 3g are the paper's free rod's: over an (alpha, beta)
    sweep of a clamped rod they would be another rod's. The view records the parameters that the
    whole sweep ran with away from the defaults (``params_json``), and phase-diagram draws no curves
    when there are any, saying why."""
    from shapeflow.viz.phase_plots import stability_curves

    runner = CliRunner()
    store = tmp_path / "clamped.zarr"
    args = ["sweep", "--left", "clamped", "--alpha", "30:60:2", "--beta", "0:2:2", *FAST_ARGS, "--store", str(store), "--workers", "0", "--quiet"]
    assert runner.invoke(cli, args).exit_code == 0
    view = sw.SweepStore.open(store).write_view()
    assert json.loads(view.attrs["params_json"]) == {"left": "clamped"}
    assert stability_curves(view) is None
    drawn = runner.invoke(cli, ["phase-diagram", str(store), "--out", str(tmp_path / "p.png"), "--json"])
    assert drawn.exit_code == 0 and json.loads(drawn.stdout)["boundaries"] is False
    told = runner.invoke(cli, ["phase-diagram", str(store), "--out", str(tmp_path / "q.png")])
    assert "no stability curves" in told.stdout and '{"left": "clamped"}' in told.stdout
    paper = sw.sweep_dataset([{**r, "params": {**r["params"], "left": "free"}} for r in sw.SweepStore.open(store).records().values()], FAST)
    assert json.loads(paper.attrs["params_json"]) == {}  # alpha and beta vary; every other field at its default


def test_an_interrupted_sweep_counts_its_own_points_not_the_whole_store(cli, tmp_path, monkeypatch):
    """The message of an interrupted sweep: the points of this command stored so far, out of its
    (distinct) points; a store holding other points too said '4 of 1 points stored'."""
    runner = CliRunner()
    store = tmp_path / "sweep.zarr"
    base = [*FAST_ARGS, "--store", str(store), "--workers", "0", "--quiet"]
    assert runner.invoke(cli, ["sweep", "--alpha", "30:60:2", "--beta", "0:2:2", *base]).exit_code == 0

    def interrupted(*args, **kwargs):
        raise cli_sweep.Interrupted(signal.SIGINT)

    monkeypatch.setattr(sw, "run_sweep", interrupted)
    stopped = runner.invoke(cli, ["sweep", "--alpha", "30:31:2", "--beta", "0", *base])
    assert stopped.exit_code == 130 and "with 1 of 2 points stored" in stopped.output, stopped.output


def test_cli_sweep_refuses_a_lyapunov_run_that_no_point_would_make(cli, tmp_path):
    """--lyapunov-t with thermal points only: run_point skips the exponent at temperature > 0, so the
    option was accepted and silently ignored; refused, with nothing written. With a deterministic
    point in the grid it is that point's."""
    runner = CliRunner()
    args = [*FAST_ARGS, "--lyapunov-t", "0.05", "--workers", "0", "--quiet"]
    store = tmp_path / "thermal.zarr"
    refused = runner.invoke(cli, ["sweep", "--temperature", "0.1", *args, "--store", str(store)])
    assert refused.exit_code == 2 and "--lyapunov-t" in refused.output and not store.exists(), refused.output
    mixed = runner.invoke(cli, ["sweep", "--temperature", "0:0.1:2", "--alpha", "50", *args, "--store", str(store)])
    assert mixed.exit_code == 0, mixed.output
    exponents = {r["params"].get("temperature", 0.0): r["lyapunov"] for r in sw.SweepStore.open(store).records().values()}
    assert exponents[0.1] is None and exponents[0.0]["exponent"] < 0


def test_cli_sweep_extends_a_store_with_points_that_ignore_its_stepper_options(cli, tmp_path):
    """A store of --thermal-scheme midpoint-redraw takes its temperature-0 points (without the option its
    settings differ; with it, 'needs a point at --temperature > 0' refused them), and a store of
    --method rodas4 its thermal points; a new store still refuses the options its points ignore."""
    runner = CliRunner()
    base = [*FAST_ARGS, "--workers", "0", "--quiet"]
    for first, then, flag in ((["--temperature", "0.1"], ["--alpha", "10"], ["--thermal-scheme", "midpoint-redraw"]),
                              (["--alpha", "10"], ["--temperature", "0.1"], ["--method", "rodas4"])):  # fmt: skip
        store = tmp_path / f"{flag[1]}.zarr"
        assert runner.invoke(cli, ["sweep", *first, *flag, *base, "--store", str(store)]).exit_code == 0
        added = runner.invoke(cli, ["sweep", *then, *flag, *base, "--store", str(store)])
        assert added.exit_code == 0, added.output
        assert len(sw.SweepStore.open(store).records()) == 2
        new = tmp_path / f"new-{flag[1]}.zarr"
        refused = runner.invoke(cli, ["sweep", *then, *flag, *base, "--store", str(new)])
        assert refused.exit_code == 2 and flag[0] in refused.output and not new.exists(), refused.output


def test_phase_diagram_of_a_plane_far_beyond_fig3g_draws_it_without_the_curves(cli, tmp_path):
    """An (alpha, beta) store reaching alpha = 1e4: the stability curves, traced in a box holding the
    sweep, found no exceptional point (a ValueError traceback, exit 1); the plane is drawn without
    them, and the reason printed."""
    runner = CliRunner()
    store = tmp_path / "wide.zarr"
    done = runner.invoke(cli, ["sweep", "--alpha", "0:1e4:2", *FAST_ARGS, "--store", str(store), "--workers", "0", "--quiet"])
    assert done.exit_code in (0, 3), done.output  # the alpha = 1e4 point breaks the model: recorded failed
    drawn = runner.invoke(cli, ["phase-diagram", str(store), "--out", str(tmp_path / "p.png")])
    assert drawn.exit_code == 0 and "no stability curves: not traced" in drawn.output, drawn.output
    assert (tmp_path / "p.png").stat().st_size > 0


def test_cli_sweep_of_a_preset_runs_as_long_as_run_does(cli, tmp_path):
    """sweep --preset column without --t-end ran 0.5 T, where run --preset column runs 6 T: the column,
    still straight at 0.5 T, was stored as a slow transient (undetermined) instead of its buckled
    fixed point; the sweep takes run's preset length (an explicit --t-end wins)."""
    runner = CliRunner()
    store = tmp_path / "column.zarr"
    done = runner.invoke(cli, ["sweep", "--preset", "column", "--n", "10", "--n-out", "200", "--store", str(store),
                               "--workers", "0", "--quiet"])  # fmt: skip
    assert done.exit_code == 0, done.output
    opened = sw.SweepStore.open(store)
    assert opened.settings.t_end == 6.0
    (record,) = opened.records().values()
    assert record["classification"] == "fixed_point"
    short = runner.invoke(cli, ["sweep", "--preset", "column", "--t-end", "0.5", "--n", "10", "--n-out", "200",
                                "--store", str(tmp_path / "short.zarr"), "--workers", "0", "--quiet"])  # fmt: skip
    assert short.exit_code == 0 and sw.SweepStore.open(tmp_path / "short.zarr").settings.t_end == 0.5


def test_cli_refuses_bad_input_and_reports_failures(cli, tmp_path):
    runner = CliRunner()
    store = tmp_path / "sweep.zarr"
    bad = runner.invoke(cli, ["sweep", "--alpha", "1:2", "--store", str(store)])
    assert bad.exit_code == 2 and "--alpha" in bad.output and not store.exists()
    both = runner.invoke(cli, ["sweep", "--store", str(store), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert both.exit_code == 2 and "not both" in both.output and not store.exists()
    broken = runner.invoke(
        cli,
        ["sweep", "--alpha", str(BREAKING["alpha"]), *FAST_ARGS, "--store", str(store), "--workers", "0", "--quiet"],
    )
    assert broken.exit_code == 3 and "failed" in broken.output
    other = runner.invoke(
        cli, ["sweep", "--alpha", "30", "--t-end", "0.1", "--n", "16", "--store", str(store), "--workers", "0"]
    )
    assert other.exit_code == 2 and "other settings" in other.output
    no_store = runner.invoke(cli, ["phase-diagram", str(tmp_path / "missing.zarr")])
    assert no_store.exit_code == 2


def test_cli_sweep_runs_the_spectral_grid_and_the_chosen_stepper_and_refuses_what_they_do_not_cover(cli, tmp_path):
    """--discretisation spectral --method ros34pw2 --dense-output reach every point's run: the
    U-shape's stored centre-of-mass speed at N = 16 agrees with the spectral run's at N = 24 to 1.3e-6
    (measured; the reconstruction's quadrature on 17 nodes), which the finite volumes at the same N
    miss by 6%; thermal points with --method or --dense-output,
    and points the spectral model does not cover, are refused before anything is written."""
    from shapeflow import Grid, Params, simulate
    from shapeflow.analysis.summary import summary

    runner = CliRunner()
    args = ["sweep", "--alpha", "50", "--t-end", "0.3", "--n", "16", "--n-out", "300", "--workers", "0", "--quiet", "--json"]
    chosen = ["--discretisation", "spectral", "--method", "ros34pw2", "--dense-output"]
    done = runner.invoke(cli, [*args, *chosen, "--store", str(tmp_path / "spectral.zarr")])
    assert done.exit_code == 0, done.output
    spectral_speed = float(xr.open_zarr(tmp_path / "spectral.zarr")["speed"].values.item())
    settings = json.loads(xr.open_zarr(tmp_path / "spectral.zarr").attrs["settings_json"])
    assert settings["discretisation"] == "spectral" and settings["solver"]["method"] == "ros34pw2" and settings["solver"]["dense_output"]
    fv = runner.invoke(cli, [*args, "--store", str(tmp_path / "fv.zarr")])
    assert fv.exit_code == 0, fv.output
    fv_speed = float(xr.open_zarr(tmp_path / "fv.zarr")["speed"].values.item())
    converged = summary(simulate(Params.preset("u-shape"), 0.3, n_out=300, grid=Grid(24, discretisation="spectral")))["com_speed"]
    assert abs(spectral_speed - converged) < 5e-6 * converged and abs(fv_speed - converged) > 0.05 * converged
    refused = {
        "--dense-output: not used by the thermal points": ["--temperature", "0:1:2", "--dense-output"],
        "--method: not used by the thermal points": ["--temperature", "0.5", "--method", "rodas4"],
        "--discretisation spectral, a point of the sweep: discretisation='spectral'": ["--temperature", "0:1:2", "--discretisation", "spectral"],
        "grid spacing='clustered' with discretisation='spectral'": ["--discretisation", "spectral", "--spacing", "clustered"],
    }
    for message, extra in refused.items():
        result = runner.invoke(cli, [*args, *extra, "--store", str(tmp_path / "refused.zarr")])
        assert result.exit_code == 2 and message in result.output, (extra, result.output)
        assert not (tmp_path / "refused.zarr").exists()


def test_cli_sweep_thermal_scheme_runs_that_stepper_for_the_thermal_points(cli, tmp_path):
    """sweep --thermal-scheme midpoint-redraw: the thermal point's stored equipartition is that of
    the Python run with that scheme (to the bit), not the default's; the option is refused without
    a thermal point, and with an active thermal point (the redraw erases an active shape's fast modes)."""
    from shapeflow import Grid, Params
    from shapeflow.analysis.summary import thermal_summary
    from shapeflow.numerics.stepping import output_times
    from shapeflow.solve.brownian import thermal_dataset
    from shapeflow.solve.simulate import initial_state

    runner = CliRunner()
    args = ["sweep", "--temperature", "0.5", "--t-end", "0.02", "--n", "12", "--n-out", "20", "--workers", "0", "--quiet"]
    stored = {}
    for scheme in ("midpoint-redraw", None):
        store = tmp_path / f"{scheme}.zarr"
        done = runner.invoke(cli, [*args, *([] if scheme is None else ["--thermal-scheme", scheme]), "--store", str(store)])
        assert done.exit_code == 0, done.output
        stored[scheme] = float(xr.open_zarr(store)["equipartition_bending"].values.item())
    params, grid = Params(temperature=0.5), Grid(12)
    run = thermal_dataset(params, grid, output_times(0.02, 20), initial_state(grid, "paper", 0, params=params), 0, SolverSettings(), scheme="midpoint-redraw")
    assert stored["midpoint-redraw"] == thermal_summary(run)["equipartition"]["bending"][0] != stored[None]
    for extra, message in ((["--temperature", "0"], "--thermal-scheme needs a point at --temperature > 0"),
                           (["--alpha", "0:50:2"], "is for passive rods, and this one is active (--alpha 50)"),
                           (["--param", "drag_ratio=0.5"], "needs an isotropic drag (--param drag_ratio=0.5)")):  # fmt: skip
        refused = runner.invoke(cli, [*args, *extra, "--thermal-scheme", "midpoint-redraw", "--store", str(tmp_path / "no.zarr")])
        assert refused.exit_code == 2 and message in refused.output, refused.output
        assert not (tmp_path / "no.zarr").exists()


def test_cli_sweep_starts_its_points_from_a_preset_and_the_chosen_ends_and_drag_law(cli, tmp_path):
    """--preset and the non-numeric fields (--hydro, --flow, ...) set every point before the axes:
    each stored record is the point function's on those parameters (the hairpin preset; a shear
    flow, with run's default stepper for it; the slender-body drag with the aspect ratio as an
    axis, whose speed moves with it); --param aspect without --hydro sbt, --dense-output with it or
    with a field, and a flow without its rate are refused before anything is written."""
    from shapeflow import Params

    runner = CliRunner()
    fast = ["--n", "20", "--t-end", "0.1", "--n-out", "200", "--workers", "0", "--quiet"]
    settings = sw.SweepSettings(t_end=0.1, n=20, n_out=200)
    fields = sw.SweepSettings(t_end=0.1, n=20, n_out=200, solver=SolverSettings(method="ros34pw2"))  # run's default with a flow
    cases = {
        "hairpin": (["--preset", "hairpin"], [Params.preset("hairpin")], settings),
        "shear": (["--flow", "shear:5", "--alpha", "50"], [Params(alpha=50.0, flow=(0, 5, 0, 0, 0, 0, 0, 0, 0))], fields),
        "sbt": (["--hydro", "sbt", "--alpha", "50", "--param", "aspect=0.01:0.05:2"],
                [Params(hydro="sbt", alpha=50.0, aspect=a) for a in (0.01, 0.05)], settings),
    }  # fmt: skip
    for name, (args, expected, chosen) in cases.items():
        store = tmp_path / f"{name}.zarr"
        done = runner.invoke(cli, ["sweep", *args, *fast, "--store", str(store)])
        assert done.exit_code == 0, done.output
        records = sw.SweepStore.open(store).records()
        for params in expected:
            assert stored_record(records, params) == deterministic(sw.run_point(params.as_dict(), chosen)), name
    speeds = [stored_record(records, p)["speed"] for p in cases["sbt"][1]]
    assert abs(speeds[1] - speeds[0]) > 1e-2 * speeds[0]  # the drag law reached the runs
    for args, message in ((["--param", "aspect=0.02"], "give --hydro sbt"), (["--hydro", "sbt", "--dense-output"], "not used by --hydro sbt"),
                          (["--gravity", "0 -1 0", "--dense-output"], "not used with --flow or --gravity"),
                          (["--flow", "shear"], "the rate is missing")):  # fmt: skip
        refused = runner.invoke(cli, ["sweep", "--alpha", "50", *args, *fast, "--store", str(tmp_path / "no.zarr")])
        assert refused.exit_code == 2 and message in refused.output, refused.output
        assert not (tmp_path / "no.zarr").exists()


def test_phase_diagram_refuses_a_store_whose_points_differ_in_their_ends(cli, tmp_path):
    """Two sweeps of one (alpha, beta) grid added to one store, free and clamped at the left (the
    same settings, so the store takes both): the view names the end (a coordinate ``left``) and the
    plane is refused, by name, instead of drawing each clamped point over the free one (and
    --quantity keeping one of the two)."""
    runner = CliRunner()
    store = tmp_path / "mixed.zarr"
    grid = ["--alpha", "0:40:2", "--beta", "0:2:2", *FAST_ARGS, "--store", str(store), "--workers", "0", "--quiet"]
    for ends in ([], ["--left", "clamped"]):
        done = runner.invoke(cli, ["sweep", *grid, *ends])
        assert done.exit_code == 0, done.output
    view = sw.SweepStore.open(store).view()
    assert sorted(set(view["left"].values)) == ["clamped", "free"] and "right" not in view.coords
    for extra in ([], ["--quantity", "speed"]):
        drawn = runner.invoke(cli, ["phase-diagram", str(store), "--out", str(tmp_path / "p.png"), "--no-boundaries", *extra])
        assert drawn.exit_code == 2 and "also varies left" in drawn.output, drawn.output
        assert not (tmp_path / "p.png").exists()


def stored_record(records: dict[str, dict], params) -> dict:
    """The stored record of ``params`` (a Params), without its machine-dependent part."""
    (found,) = [r for r in records.values() if r["params"] == params.as_dict()]
    return deterministic(found)


def test_cli_sweep_takes_other_parameters_as_axes_and_reads_records_without_seeds(cli, tmp_path):
    """--param axes; --seeds without a thermal point is refused by name (it would be ignored: a
    deterministic point runs once); a record without a seed entry reads as seed 0."""
    runner = CliRunner()
    store = tmp_path / "sweep.zarr"
    args = ["sweep", "--alpha", "50", "--param", "gR=1e-4:2e-4:2", *FAST_ARGS, "--store", str(store)]
    seeded = runner.invoke(cli, [*args, "--seeds", "3", "--workers", "0", "--quiet"])
    assert seeded.exit_code == 2 and "--seeds 3 has no effect" in seeded.output and not store.exists()
    done = runner.invoke(cli, [*args, "--workers", "0", "--quiet", "--json"])
    assert done.exit_code == 0, done.output
    assert json.loads(done.stdout)["report"]["computed"] == 2
    view = xr.open_zarr(store).load()
    assert sorted(view["gR"].values) == [1e-4, 2e-4] and list(view["n_seeds"].values) == [1, 1]
    np.testing.assert_array_equal(view["speed_mean"].values, view["speed"].values)
    assert np.isnan(view["speed_sem"].values).all()  # one record: no standard error
    # a record written before seeds existed (no "seed" entry) is read as seed 0
    path = next((store / sw.POINTS).glob("*.json"))
    record = json.loads(path.read_text())
    del record["seed"]
    path.write_text(json.dumps(record))
    assert list(sw.SweepStore.open(store).view()["seed"].values) == [0, 0]


# ----------------------------------------------------------------------------
# A real Dask cluster on 127.0.0.1 (slow)
# ----------------------------------------------------------------------------


@pytest.fixture
def dask_cluster(tmp_path):
    """A scheduler and two single-thread workers (no nanny: killing one kills the worker), all on
    127.0.0.1, as subprocesses; yields (address, {name: process}); everything is killed after."""
    from distributed import Client

    file = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    processes = {
        "scheduler": subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--scheduler-file", str(file), "--idle-timeout", "600", *common],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    }  # fmt: skip
    try:
        _wait_for(lambda: file.exists() and file.stat().st_size > 0, 60, "the scheduler file")
        address = json.loads(file.read_text())["address"]
        for name in ("w1", "w2"):
            processes[name] = subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--name", name, "--nthreads", "1",
                 "--no-nanny", "--host", "127.0.0.1", "--death-timeout", "60", "--local-directory", str(tmp_path),
                 *common],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=90)
        yield address, processes
    finally:
        for process in processes.values():
            _stop(process)


@pytest.mark.slow
def test_dask_sweep_survives_a_killed_worker_and_a_killed_driver(dask_cluster, tmp_path):
    address, processes = dask_cluster
    points = sw.grid_points({"alpha": sw.parse_values("90:120:4"), "beta": sw.parse_values("4:6:3")})
    # 1. a worker dies mid-sweep: every point is still computed and stored
    store = sw.SweepStore(tmp_path / "dask.zarr", SLOW)

    def kill_first_worker(report: sw.SweepReport) -> None:
        if report.computed == 1:
            processes["w1"].send_signal(signal.SIGKILL)

    with sw.DaskExecutor(address) as executor:
        report = sw.run_sweep(store, points, executor, progress=kill_first_worker)
    assert processes["w1"].wait(timeout=10) == -signal.SIGKILL
    assert report.computed == len(points) and report.failed == 0
    assert {r["status"] for r in store.records().values()} == {"ok"} and len(store.records()) == len(points)

    # 2. the driver is killed mid-sweep; the rerun recomputes no stored point
    path = tmp_path / "driver.zarr"
    argv = [
        "sweep",
        "--alpha",
        "90:120:4",
        "--beta",
        "4:6:3",
        *SLOW_ARGS,
        "--store",
        str(path),
        "--scheduler",
        address,
        "--quiet",
    ]
    driver = subprocess.Popen(
        [sys.executable, "-c", DRIVER, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        points_dir = path / sw.POINTS
        _wait_for(lambda: points_dir.is_dir() and len(list(points_dir.glob("*.json"))) >= 2, 120, "two stored points")
        driver.send_signal(signal.SIGKILL)
        assert driver.wait(timeout=10) == -signal.SIGKILL
    finally:
        _stop(driver)
    partial = sw.SweepStore.open(path)
    before = mtimes(partial)
    assert 2 <= len(before) < len(points)
    rerun = CliRunner().invoke(_app(), [*argv, "--json"])
    assert rerun.exit_code == 0, rerun.output
    report = json.loads(rerun.stdout)["report"]
    assert report["skipped"] == len(before) and report["computed"] == len(points) - len(before)
    after = mtimes(partial)
    assert {k: after[k] for k in before} == before and len(after) == len(points)

    # 3. the local pool stores the same results for the same points
    local = sw.SweepStore(tmp_path / "local.zarr", SLOW)
    with sw.LocalExecutor(2) as pool:
        sw.run_sweep(local, points, pool)
    assert stored(local) == stored(store) == stored(partial)


# ----------------------------------------------------------------------------
# Fig. 3g: the classified (alpha, beta) plane against linear stability (slow)
# ----------------------------------------------------------------------------


def linear_class(alpha: float, beta: float) -> str:
    """What the straight rod's spectrum predicts: stable -> straight; a real unstable leading
    eigenvalue -> fixed_point; an unstable complex pair -> hopf."""
    z1, _ = stability.leading_pair(alpha, beta)
    if z1.real < 0:
        return "straight"
    return "hopf" if abs(z1.imag) > 0 else "fixed_point"


@pytest.mark.slow
def test_fig3g_layout_against_linear_stability_at_two_resolutions(tmp_path):
    """Straight below the first boundary, fixed points between it and the collision line, limit
    cycles beyond the Hopf line at beta = 5; the same classes at N = 40 and 60."""
    points = sw.grid_points({"alpha": [30.0, 60.0, 100.0], "beta": [0.0, 2.0, 5.0]})
    classes = {}
    for n in (40, 60):
        store = sw.SweepStore(tmp_path / f"n{n}.zarr", sw.SweepSettings(n=n))
        assert sw.run_sweep(store, points, sw.InlineExecutor()).failed == 0
        classes[n] = {
            (r["params"]["alpha"], r["params"]["beta"]): r["classification"] for r in store.records().values()
        }
    assert classes[40] == classes[60]
    predicted = {(p["alpha"], p["beta"]): linear_class(p["alpha"], p["beta"]) for p in points}
    expected = {"straight": "straight", "fixed_point": "fixed_point"}
    checked = 0
    for point, found in classes[60].items():
        if predicted[point] in expected:
            assert found == expected[predicted[point]], (point, predicted[point], found)
            checked += 1
        elif point[1] == 5.0:
            assert found == "limit_cycle", (point, found)
            checked += 1
    assert checked >= 7 and {"straight", "fixed_point", "limit_cycle"} <= set(classes[60].values())
    view = store.write_view()
    figure = tmp_path / "fig3g.png"
    result = CliRunner().invoke(_app(), ["phase-diagram", str(store.path), "--out", str(figure)])
    assert result.exit_code == 0, result.output
    assert figure.stat().st_size > 0 and "no stability curves" not in result.stdout
    assert view.sizes["point"] == len(points)
