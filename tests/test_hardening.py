"""Issue 14: attacked inputs and a first use. Every test failed on the main of that day.

CLI behaviour is tested through ``python -m shapeflow`` in a subprocess, as a user runs it.
"""

from __future__ import annotations

import json
import os
import socket
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import shapeflow as sf
from shapeflow.io.runfile import ENGINE, checksum
from shapeflow.model.coefficients import Expression, ExpressionError
from shapeflow.model.params import ParameterError

#: A tiny, fast run (N = 20, a few steps).
TINY = ["--n", "20", "--t-end", "0.002", "--n-out", "4", "--quiet"]


def shapeflow(*args: str, cwd: Path | None = None, timeout: float = 120, **kwargs) -> subprocess.CompletedProcess:
    """``python -m shapeflow ARGS`` in a subprocess (stdout, stderr as text)."""
    command = [sys.executable, "-m", "shapeflow", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, cwd=cwd, timeout=timeout, **kwargs)


def refused(done: subprocess.CompletedProcess, *words: str) -> None:
    """Exit 2, 'error: ...' naming every word, no traceback."""
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    for word in words:
        assert word in done.stderr, (word, done.stderr)


def interrupted_file(path: Path, t_end: float = 0.02, n_out: int = 10) -> Path:
    """An interrupted run file (stopped after its first output), N = 20."""
    with pytest.raises(sf.SolverFailure) as stopped:
        sf.simulate(sf.Params(alpha=50.0), t_end, n_out=n_out, grid=sf.Grid(20), should_stop=lambda: "test")
    sf.save(stopped.value.dataset, path)
    return path


def rewrite(path: Path, attrs: dict, recompute: bool) -> None:
    """Change attributes of a run file behind shapeflow's back (an editor or an attacker);
    with ``recompute`` the checksum is made to match again."""
    with xr.open_dataset(path, engine=ENGINE) as ds:
        ds = ds.load()
    ds.attrs.update(attrs)
    if recompute:
        ds.attrs["sha256"] = checksum(ds)
    path.unlink()
    ds.to_netcdf(path, engine=ENGINE)


# -- expressions --------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["max(u, 1, u)", "sin(u, u)", "min(u)", "step(u, u)", "ramp(t, 0, 1, u)", "exp()"])
def test_expression_functions_take_exactly_their_arity(text):
    with pytest.raises(ExpressionError, match="argument"):
        Expression.parse(text)


def test_an_expression_cannot_write_to_the_grid():
    grid = sf.Grid(20)
    before = grid.u.copy()
    for text in ("50*step(u - 0.5)", "max(u, 1)", "ramp(u, 0.2, 0.8)", "abs(-u)"):
        Expression.parse(text)(grid.u, 0.0)
    np.testing.assert_array_equal(grid.u, before)


def test_cli_refuses_an_extra_argument_that_would_be_an_output_array(tmp_path):
    out = tmp_path / "run.nc"
    done = shapeflow("run", "--alpha", "50*step(u-0.5) + 0*max(u,1,u)", *TINY, "--out", out)
    refused(done, "--alpha", "max")
    assert not out.exists()


# -- the checksum covers the metadata -------------------------------------------------------


def test_edited_metadata_is_refused_on_resume(tmp_path):
    path = interrupted_file(tmp_path / "run.nc")
    config = json.loads(sf.load(path).attrs["config_json"])
    config["params"]["alpha"] = 5.0
    rewrite(path, {"config_json": json.dumps(config)}, recompute=False)
    refused(shapeflow("run", "--resume", path, "--quiet"), "checksum")
    rewrite(path, {"param_alpha": 5.0}, recompute=False)
    refused(shapeflow("summary", path), "checksum")


def test_a_run_file_of_0_1_0_is_read_and_resumed_with_its_stepper(tmp_path):
    """Compatibility: a run file of 0.1.0 (schema 1, its checksum over the numbers only; tests/data,
    ``run --preset u-shape --n 10 --t-end 0.05 --n-out 10`` by commit 4638f54) is read, its
    solver settings without a method are RODAS4's (0.1.0's one stepper), and it goes on to a later
    t_end as a run of this version with that stepper does, to round-off."""
    from shapeflow.io.runfile import extend_schedule, settings_of
    from shapeflow.solve.simulate import resume

    path = tmp_path / "old.nc"
    path.write_bytes((Path(__file__).parent / "data" / "run_0.1.0_4638f54.nc").read_bytes())
    ds = sf.load(path)
    assert int(ds.attrs["schema_version"]) == 1 and settings_of(ds).method == "rodas4"
    assert sf.summary(ds)["complete"]
    longer = resume(extend_schedule(ds, 0.1))
    again = sf.simulate(sf.Params(alpha=50.0), 0.1, n_out=20, grid=sf.Grid(10), settings=sf.SolverSettings(method="rodas4"))
    assert longer.sizes["t"] == 21 and int(longer.attrs["stat_n_steps"]) == int(again.attrs["stat_n_steps"])
    np.testing.assert_allclose(longer["state"].values, again["state"].values, rtol=0, atol=1e-10)  # 0.1.0 rounded otherwise
    damaged = xr.load_dataset(path, engine=ENGINE)
    damaged["h"].values[1, 1, 0] += 1e-9
    damaged.to_netcdf(tmp_path / "damaged.nc", engine=ENGINE)
    with pytest.raises(sf.io.runfile.FileFormatError, match="checksum"):
        sf.load(tmp_path / "damaged.nc")


@pytest.mark.parametrize(
    "attrs, word",
    [
        ({"config_json": "[]"}, "config_json"),
        ({"config_json": "{}"}, "config_json"),
        ({"config_json": "not json"}, "config_json"),
        ({"schema_version": 99}, "schema version"),
        ({"schema_version": "x"}, "schema"),
        ({"grid_n": 40}, "grid"),
    ],
)
def test_crafted_metadata_is_refused_cleanly(tmp_path, attrs, word):
    path = interrupted_file(tmp_path / "run.nc")
    if "grid_n" in attrs:  # a changed grid, consistently in config_json too
        config = json.loads(sf.load(path).attrs["config_json"])
        config["grid"]["n"] = 40
        attrs = {**attrs, "config_json": json.dumps(config)}
    rewrite(path, attrs, recompute=True)
    refused(shapeflow("run", "--resume", path, "--quiet"), word)
    refused(shapeflow("summary", path, "--json"), word)


# -- the destination --------------------------------------------------------------------------

LONG = ["--preset", "chaos", "--t-end", "100", "--quiet"]  # hours of work if the check came late


def test_out_is_checked_before_any_work(tmp_path):
    refused(shapeflow("run", *LONG, "--out", tmp_path, timeout=60), str(tmp_path), "directory")
    missing = tmp_path / "no" / "such" / "folder"
    refused(shapeflow("run", *LONG, "--out", missing / "run.nc", timeout=60), "folder", "does not exist")
    assert not (tmp_path / "no").exists()
    refused(shapeflow("run", *LONG, "--out", "/proc/run.nc", timeout=60), "/proc")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_out_in_a_read_only_folder_is_refused_before_any_work(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    refused(shapeflow("run", *LONG, "--out", folder / "run.nc", timeout=60), "not writable")


def test_existing_files_are_not_replaced_without_overwrite(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes")
    refused(shapeflow("run", *TINY, "--out", notes), "notes.txt", "--overwrite")
    assert notes.read_text() == "my notes"
    target = tmp_path / "target.nc"
    target.write_text("keep")
    link = tmp_path / "link.nc"
    link.symlink_to(target)
    refused(shapeflow("run", *TINY, "--out", link), "link.nc", "--overwrite")
    assert link.is_symlink() and target.read_text() == "keep"
    done = shapeflow("run", *TINY, "--out", link, "--overwrite")
    assert done.returncode == 0, done.stderr
    assert link.is_symlink() and sf.load(target).attrs["status"] == "complete"
    assert shapeflow("run", *TINY, "--out", notes, "--overwrite").returncode == 0


def test_resume_writes_its_own_file_and_refuses_another_existing_one(tmp_path):
    path = interrupted_file(tmp_path / "run.nc")
    other = tmp_path / "other.nc"
    other.write_text("keep")
    refused(shapeflow("run", "--resume", path, "--out", other, "--quiet"), "other.nc", "--overwrite")
    done = shapeflow("run", "--resume", path, "--quiet")
    assert done.returncode == 0, done.stderr
    assert sf.load(path).attrs["status"] == "complete"


def test_other_outputs_are_checked_and_not_replaced(tmp_path):
    run = tmp_path / "run.nc"
    assert shapeflow("run", *TINY, "--out", run).returncode == 0
    figure = tmp_path / "k.png"
    figure.write_text("old")
    refused(shapeflow("plot", run, "--kind", "kymograph", "--out", figure), "k.png", "--overwrite")
    refused(shapeflow("reconstruct", run, "--out", figure), "k.png", "--overwrite")
    refused(shapeflow("view", run, "--out", tmp_path / "none" / "v.html"), "does not exist")
    refused(shapeflow("continue", "--alpha", "50:60", "--out", tmp_path), "directory")
    assert figure.read_text() == "old"


def test_files_respect_the_umask_and_stale_temporary_files_go(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = socket.gethostname().replace(".", "_")
    stale = tmp_path / f".run.nc.{host}-{dead.pid}.stale.tmp"
    elsewhere = tmp_path / f".run.nc.{host}x-{dead.pid}.other.tmp"  # another host's: left alone
    elsewhere.write_text("another host is writing")
    stale.write_text("left by a kill -9")
    out = tmp_path / "run.nc"
    done = shapeflow("run", *TINY, "--out", out, preexec_fn=lambda: os.umask(0o022))
    assert done.returncode == 0, done.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert not stale.exists() and elsewhere.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["run.nc", elsewhere.name])


# -- resume with other flags ---------------------------------------------------------------


@pytest.mark.parametrize("flag", [["--n", "50"], ["--method", "rodas4"], ["--rtol", "1e-8"], ["--n-out", "7"], ["--seed", "3"]])
def test_resume_refuses_flags_it_cannot_honour_by_name(tmp_path, flag):
    path = interrupted_file(tmp_path / "run.nc")
    refused(shapeflow("run", "--resume", path, *flag, "--quiet"), flag[0])


def test_resume_with_a_later_t_end_extends_the_run(tmp_path):
    path = interrupted_file(tmp_path / "run.nc", t_end=0.02, n_out=10)
    done = shapeflow("run", "--resume", path, "--t-end", "0.04", "--quiet")
    assert done.returncode == 0, done.stderr
    extended = sf.load(path)
    reference = sf.simulate(sf.Params(alpha=50.0), 0.04, n_out=20, grid=sf.Grid(20))
    assert extended.attrs["status"] == "complete"
    np.testing.assert_array_equal(extended["t"].values, reference["t"].values)
    np.testing.assert_allclose(extended["Pi"].values, reference["Pi"].values, rtol=0, atol=1e-12)
    # a complete run is extended too, and an earlier t_end is refused by name
    assert shapeflow("run", "--resume", path, "--t-end", "0.06", "--quiet").returncode == 0
    assert sf.load(path).sizes["t"] == 31
    refused(shapeflow("run", "--resume", path, "--t-end", "0.01", "--quiet"), "--t-end")


# -- time-dependent expressions are evaluated once --------------------------------------------


def test_time_dependent_profiles_are_sampled_once_per_run():
    calls = []

    def alpha(u, t):
        calls.append(t)
        return 50.0 + 0 * u + t

    sf.simulate(
        sf.Params(), 0.02, n_out=20, grid=sf.Grid(20), profiles={"alpha": alpha},
        checkpoint=lambda ds: None, checkpoint_every=0.002,
    )  # fmt: skip
    assert len(calls) < 2 * 2001  # one table of 2001 knots (plus its time-dependence probe), not one per checkpoint


def test_expression_size_is_bounded():
    with pytest.raises(ExpressionError, match="characters"):
        Expression.parse("+".join(["sin(t)"] * 5000))


# -- parser limits: clear errors naming the option, before the progress bar -------------------

HUGE = {
    "long integer": "1" * 500,
    "long hex": "0x" + "f" * 400,
    "deep nesting": "sin(" * 300 + "u" + ")" * 300,
    "1000-term sum": "+".join(["u"] * 1000),
    "deep unary chain": "-" * 1000 + "u",
    "1e5 unary minus": "-" * 100_000 + "u",
    "unknown name": "abc",
}


@pytest.mark.parametrize("text", HUGE.values(), ids=HUGE.keys())
def test_parser_limits_give_clear_errors_naming_the_option(tmp_path, text):
    out = tmp_path / "run.nc"
    done = shapeflow("run", "--alpha", text, *TINY[:-1], "--out", out)
    refused(done, "--alpha:")
    assert "integrating" not in done.stderr and len(done.stderr) < 600
    assert not out.exists()


def test_profile_option_errors_name_the_profile(tmp_path):
    refused(shapeflow("run", "--profile", "gR=abc", *TINY, "--out", tmp_path / "r.nc"), "--profile gR:", "'abc'")


def test_stability_profile_errors_name_the_option():
    refused(shapeflow("stability", "profile", "--alpha", "60*stp(u)"), "--alpha:", "'stp'")
    refused(shapeflow("stability", "profile", "--kR-perp", "1 + max(u, 1, u)"), "--kR-perp:", "max takes 2")


def test_both_an_activity_expression_and_its_profile_are_refused(tmp_path):
    for value in ("50 + u", "50"):
        done = shapeflow("run", "--alpha", value, "--profile", "alpha=60*u", *TINY, "--out", tmp_path / "r.nc")
        refused(done, "--alpha", "--profile alpha")


# -- sweeps --------------------------------------------------------------------------------


def test_a_huge_sweep_is_refused_at_once_writing_nothing(tmp_path):
    store = tmp_path / "s.zarr"
    done = shapeflow("sweep", "--alpha", "0:100:1000000", "--beta", "0:1:1000", "--store", store, timeout=30)
    refused(done, "1000000000", "at most")
    assert not store.exists()


def test_a_refused_sweep_writes_nothing(tmp_path):
    store = tmp_path / "s.zarr"
    refused(shapeflow("sweep", "--alpha", "40", "--scheduler", "nonsense://x", "--store", store, "--quiet"), "--scheduler")
    assert not store.exists()


def test_a_store_path_that_is_a_file_is_refused(tmp_path):
    store = tmp_path / "s.zarr"
    store.write_text("a file")
    refused(shapeflow("sweep", "--alpha", "40", "--store", store, "--quiet"), "s.zarr", "not a directory")
    refused(shapeflow("phase-diagram", store), "s.zarr")
    refused(shapeflow("phase-diagram", tmp_path / "missing.zarr"), "missing.zarr: no such file")


@pytest.mark.parametrize("body", ["[]", "{}", '{"key": "x"}', '{"key": "KEY", "settings_key": "SKEY"}'])
def test_damaged_point_files_are_reported_and_recomputed(tmp_path, body):
    from shapeflow.sweep.driver import SweepSettings, SweepStore

    settings = SweepSettings(t_end=0.05, n=20, n_out=50)
    store = SweepStore(tmp_path / "s.zarr", settings)
    key = "0" * 24
    store.point_path(key).write_text(body.replace("SKEY", settings.key()).replace("KEY", key))
    with pytest.warns(UserWarning, match=key):
        assert store.records() == {}
    with pytest.warns(UserWarning, match="damaged point file"):
        assert store.write_view().sizes["point"] == 0


def test_the_zarr_view_is_rebuilt_atomically(tmp_path, monkeypatch):
    from shapeflow.sweep.driver import InlineExecutor, SweepSettings, SweepStore, grid_points, run_sweep

    settings = SweepSettings(t_end=0.05, n=20, n_out=50)
    store = SweepStore(tmp_path / "s.zarr", settings)
    run_sweep(store, grid_points({"alpha": [10.0]}), InlineExecutor())
    before = store.write_view()
    run_sweep(store, grid_points({"alpha": [10.0, 20.0]}), InlineExecutor())

    def broken(self, *args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_zarr", broken)
    with pytest.raises(OSError, match="disk full"):
        store.write_view()
    monkeypatch.undo()
    kept = xr.open_zarr(store.path).load()
    assert kept.sizes["point"] == 1
    np.testing.assert_array_equal(kept["alpha"].values, before["alpha"].values)
    assert not [p for p in store.path.iterdir() if p.name.startswith(".view")]
    assert xr.open_zarr(store.path).sizes["point"] == 1
    assert store.write_view().sizes["point"] == 2 and xr.open_zarr(store.path).sizes["point"] == 2


# -- small refusals -----------------------------------------------------------------------------


def test_bad_seed_and_output_interval_are_refused_shortly(tmp_path):
    refused(shapeflow("run", "--ic", "random", "--seed", "-1", *TINY[:2], "--out", tmp_path / "r.nc"), "--seed")
    done = shapeflow("run", "--dt-out", "1e-300", "--out", tmp_path / "r.nc", "--quiet")
    refused(done, "--dt-out")
    assert len(done.stderr) < 300, done.stderr


def test_an_output_interval_that_does_not_divide_the_run_is_refused(tmp_path):
    """``--dt-out 0.003 --t-end 0.01`` was rounded to 3 intervals of 0.00333 without a word; now exit 2
    naming both options, the nearest divisor and --n-out; in Python ``output_times`` refuses it alike."""
    from shapeflow.numerics.stepping import output_times

    done = shapeflow("run", "--dt-out", "0.003", "--t-end", "0.01", "--out", tmp_path / "r.nc", "--quiet")
    refused(done, "--dt-out 0.003 does not divide --t-end 0.01")
    assert "0.00333333 (3 intervals)" in done.stderr and "--n-out" in done.stderr
    with pytest.raises(ParameterError, match="dt_out=0.003 does not divide t_end=0.01"):
        output_times(0.01, dt_out=0.003)
    assert output_times(1.0, dt_out=0.1).size == 11  # 1 / 0.1 = 10.000000000000002: divides


def test_slender_body_drag_refuses_a_grid_beyond_its_dense_bound(tmp_path):
    """``--hydro sbt --n 2000`` would build a dense 12 000 x 12 000 Jacobian and factor it every few
    steps (hours); it is refused at once, naming --n and the bound, and writes nothing."""
    from shapeflow.model import sbt

    done = shapeflow("run", "--hydro", "sbt", "--n", str(2 * sbt.MAX_N), "--t-end", "0.001", "--out", tmp_path / "r.nc")
    refused(done, f"N={2 * sbt.MAX_N} (--n): hydro='sbt' allows N <= {sbt.MAX_N}")
    assert not (tmp_path / "r.nc").exists()


def test_spectrum_refuses_non_finite_eigenvalues():
    refused(shapeflow("stability", "spectrum", "--alpha", "1e308"), "not finite")


def test_an_expression_not_finite_on_the_grid_is_refused_naming_its_parameter(tmp_path):
    """``run --alpha "50*u**-1"`` parses, but is infinite at u = 0: refused naming alpha, the
    point and the operation, before anything is written."""
    done = shapeflow("run", "--alpha", "50*u**-1", "--n", "12", "--t-end", "0.01", "--out", tmp_path / "r.nc")
    refused(done, "profile for alpha: expression is not finite at u=0", "50*u**-1")
    assert not (tmp_path / "r.nc").exists()


@pytest.mark.parametrize("flag", [["--ds", "0"], ["--ds-max", "-1"], ["--max-points", "0"], ["--ds", "nan"]])
def test_continue_refuses_bad_steps(tmp_path, flag):
    done = shapeflow("continue", "--alpha", "50:60", *flag, "--out", tmp_path / "b.nc")
    refused(done, flag[0])
    assert not (tmp_path / "b.nc").exists()


def test_directories_and_fifos_are_reported_as_what_they_are(tmp_path):
    fifo = tmp_path / "pipe.nc"
    os.mkfifo(fifo)
    refused(shapeflow("summary", tmp_path, timeout=30), "is a directory")
    refused(shapeflow("summary", fifo, timeout=30), "is a FIFO")
    refused(shapeflow("run", "--resume", fifo, timeout=30), "is a FIFO")


def test_missing_files_have_one_form(tmp_path):
    missing = tmp_path / "missing.nc"
    expected = f"error: {missing}: no such file"
    for args in (["summary", missing], ["plot", missing, "--kind", "kymograph", "--out", tmp_path / "k.png"],
                 ["reconstruct", missing], ["view", missing, "--out", tmp_path / "v.html"],
                 ["run", "--resume", missing], ["steady", "--start", missing]):  # fmt: skip
        done = shapeflow(*args)
        refused(done, expected)


# -- the memory guard ---------------------------------------------------------------------------

PEAK_SCRIPT = """
import sys, tracemalloc
import shapeflow as sf
from shapeflow.cli.main import main
from shapeflow.io.runfile import trajectory_bytes
sf.simulate(sf.Params(alpha=50.0), 1e-6, n_out=2, grid=sf.Grid(20))  # compile and warm up
n, n_out, out = sys.argv[1:]
sys.argv = ["shapeflow", "run", "--alpha", "50", "--n", n, "--n-out", n_out, "--t-end", "1e-5", "--quiet", "--out", out]
tracemalloc.start()  # numpy's arrays are traced; the compiler's transient memory (a cold numba cache) is not
try:
    main()
except SystemExit as exit:
    assert not exit.code, exit.code
peak = tracemalloc.get_traced_memory()[1]
print(peak, trajectory_bytes(int(n_out) + 1, sf.Grid(int(n))))
"""


@pytest.mark.slow
def test_memory_estimate_matches_the_measured_peak(tmp_path):
    """The guard's estimate against the peak memory of ``shapeflow run`` (~400 MB, 20 s), traced from the start of
    the command (not ru_maxrss: its high-water mark may be the compiler's, when numba's cache is cold)."""
    done = subprocess.run(
        [sys.executable, "-c", PEAK_SCRIPT, "2000", "1000", str(tmp_path / "r.nc")], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    peak, estimate = map(float, done.stdout.split())
    assert 0.8 <= peak / estimate <= 1.2, (peak, estimate)


# -- first-hour polish ------------------------------------------------------------------------

HEAVY = ("scipy", "xarray", "numba", "matplotlib", "h5netcdf", "pandas")  # numpy (~0.08 s) is allowed
IMPORTS = """
import sys
from shapeflow.cli.main import main
sys.argv = ["shapeflow", *sys.argv[1:]]
try:
    main()
except SystemExit:
    pass
print("heavy:", *(m for m in {heavy} if m in sys.modules))
""".format(heavy=HEAVY)


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["run", "--help"], ["run", "--n", "abc"], ["sweep", "--help"]])
def test_help_version_and_usage_errors_do_not_import_the_numerical_stack(args):
    done = subprocess.run([sys.executable, "-c", IMPORTS, *args], capture_output=True, text=True)
    assert done.stdout.splitlines()[-1] == "heavy:", done.stdout


def test_help_defaults_mirror_the_numerical_modules():
    from shapeflow.cli import defaults
    from shapeflow.numerics import stepping
    from shapeflow.solve import stability, stability_profiles, steady

    assert (defaults.MIN_SIZE, defaults.MAX_SIZE, defaults.STABILITY_SIZE) == (
        stability.MIN_SIZE, stability.MAX_SIZE, stability.DEFAULT_SIZE,
    )  # fmt: skip
    assert defaults.PROFILE_SIZE == stability_profiles.DEFAULT_SIZE
    assert (defaults.STEADY_SIZE, defaults.SHAPES) == (steady.DEFAULT_SIZE, tuple(steady.SHAPES))
    assert defaults.METHOD == sf.SolverSettings().method
    assert defaults.FIELDS_METHOD == stepping.FIELDS_METHOD


def test_python_m_shapeflow_and_the_public_api_still_work():
    assert shapeflow("--version").stdout.strip() == f"shapeflow {sf.__version__}"
    assert sf.Params is not None and sf.simulate is not None and sf.io.runfile.params_of is not None


def test_reproduce_prints_the_numbers_table(monkeypatch, tmp_path):
    from typer.testing import CliRunner

    from shapeflow.cli.main import app
    from shapeflow.paper import reproduce

    rows = [
        reproduce.Row("alpha_c", "SM", "4 pi^2", 39.478, 39.4784176, 1.06e-5, "1e-4", "ok"),
        reproduce.Row("class at x", "Fig. 3", "chaos", "chaos", "chaos", None, "same class", "ok"),
    ]

    def fake(out, profile, only, numbers, progress):
        return reproduce.Report([], rows, profile, 1.0, out)

    monkeypatch.setattr(reproduce, "reproduce", fake)
    result = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path / "r"), "--quiet"])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    header = next(line for line in lines if "quantity" in line)
    for column in ("paper", "computed", "difference", "tolerance", "status"):
        assert column in header
    alpha_c = next(line for line in lines if line.startswith("alpha_c"))
    assert "39.478" in alpha_c and "39.4784" in alpha_c and "1.1e-05" in alpha_c and "ok" in alpha_c


def test_help_texts_are_clean_and_show_defaults():
    text = shapeflow("run", "--help", env={**os.environ, "COLUMNS": "250"}).stdout
    for stray in ("alpha :", "beta :", "rodas4 .", "file ."):
        assert stray not in text
    assert "[kR_perp/L^2]" in text and "default: run.nc" in text
    assert "negative" in text  # the sign conventions of the activities


def test_negative_activities_are_accepted(tmp_path):
    done = shapeflow("run", "--alpha", "-30", "--beta", "-2", *TINY, "--out", tmp_path / "r.nc")
    assert done.returncode == 0, done.stderr
    assert sf.io.runfile.params_of(sf.load(tmp_path / "r.nc")).alpha == -30.0


def test_docstrings_explain_units_defaults_and_dims():
    doc = sf.simulate.__doc__
    for word in ("[T]", "Grid(100)", "200", "dims", "(t, u, component)"):
        assert word in doc, word
    from shapeflow.io import runfile as io

    assert "``unknown``" in io.__doc__ and "``step``" in io.__doc__


def test_readme_says_how_to_build_the_docs_and_what_demo_does():
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    assert 'pip install -e ".[docs]"' in readme and "make docs" in readme
    assert "shapeflow demo" in readme
