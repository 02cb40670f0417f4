"""The command-line contract: `shapeflow run`, `shapeflow summary --json`, refusals."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

import shapeflow as sf
from shapeflow.cli.main import app

runner = CliRunner()

SUMMARY_KEYS = {
    "t_end", "speed_mean", "speed_spread", "angular_speed_mean", "angular_speed_spread", "kappa_bar",
    "kappa_max", "dkappa_dt_mean", "solver_wall_s", "n_steps", "n_rhs_evals", "n_jac_evals",
}  # fmt: skip


def test_run_then_summary_json(tmp_path):
    out = tmp_path / "run.nc"
    result = runner.invoke(app, ["run", "--preset", "u-shape", "--t-end", "0.5", "--out", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["summary", str(out), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert SUMMARY_KEYS <= data.keys()
    assert data["t_end"] == pytest.approx(0.5)
    assert data["params"]["alpha"] == 50.0
    assert data["speed_mean"] > 40.0 and data["speed_spread"] < 1e-3


def test_flags_override_the_preset(tmp_path):
    out = tmp_path / "run.nc"
    args = ["run", "--preset", "u-shape", "--alpha", "30", "--beta", "1", "--n", "40", "--t-end", "0.05"]
    result = runner.invoke(app, args + ["--out", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    params = sf.io.runfile.params_of(sf.load(out))
    assert (params.alpha, params.beta) == (30.0, 1.0)


@pytest.mark.parametrize(
    "args, name",
    [
        (["--alpha", "nan"], "alpha"),
        (["--delta", "inf"], "delta"),
        (["--n", "3"], "n=3"),
        (["--rtol", "0"], "rtol"),
        (["--atol", "-1"], "atol"),
        (["--t-end", "0"], "t_end"),
        (["--t-end", "-1"], "t_end"),
        (["--preset", "spiral"], "preset"),
        (["--spacing", "random"], "spacing"),
        (["--method", "euler"], "method"),
    ],
)
def test_bad_input_is_refused_before_any_work(tmp_path, args, name):
    out = tmp_path / "run.nc"
    result = runner.invoke(app, ["run", *args, "--out", str(out), "--quiet"])
    assert result.exit_code == 2
    assert name in result.stderr
    assert "Traceback" not in result.output
    assert not out.exists()


def test_solver_failure_exits_nonzero_and_writes_partial_file(tmp_path):
    out = tmp_path / "run.nc"
    result = runner.invoke(app, ["run", "--preset", "limit-cycle", "--max-steps", "100", "--out", str(out), "--quiet"])
    assert result.exit_code == 3
    assert "max_steps" in result.stderr and "t=" in result.stderr
    ds = sf.load(out)
    assert ds.attrs["complete"] == 0 and ds.attrs["status"] == "failed"
    summary = runner.invoke(app, ["summary", str(out), "--json"])
    data = json.loads(summary.stdout)
    assert data["complete"] is False and data["status"] == "failed"


def test_summary_of_a_foreign_file_is_refused(tmp_path):
    bad = tmp_path / "foreign.nc"
    bad.write_bytes(b"this is not netcdf")
    result = runner.invoke(app, ["summary", str(bad), "--json"])
    assert result.exit_code == 2 and "not a readable NetCDF" in result.stderr


def test_module_entry_point_reports_version():
    done = subprocess.run([sys.executable, "-m", "shapeflow", "--version"], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == f"shapeflow {sf.__version__}"
