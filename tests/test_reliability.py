"""Interruptions, resumption, honest failures, damaged files and fuzzed input."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import shapeflow as sf
from shapeflow.cli.main import app
from shapeflow.io.runfile import FileFormatError
from shapeflow.model.params import CHOICES
from shapeflow.solve.simulate import resume

runner = CliRunner()

#: A run long enough to interrupt (limit cycle, ~3 s of integration on one core).
LONG_RUN = ["run", "--preset", "limit-cycle", "--t-end", "1.0", "--n-out", "200", "--quiet"]


def cli(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "shapeflow", *args], stderr=subprocess.PIPE, text=True, **kwargs)


def load_while_running(path, process: subprocess.Popen, until: float) -> int:
    """Open the file repeatedly until ``until`` (monotonic seconds) or the process ends; every
    successful open must be a valid run file. Returns how many opens succeeded."""
    opened = 0
    while time.monotonic() < until and process.poll() is None:
        if path.exists():
            ds = sf.load(path)  # raises if the file were ever half-written
            assert ds.attrs["status"] in ("interrupted", "complete")
            opened += 1
        time.sleep(0.02)
    return opened


def wait_for(path, process: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, process.stderr.read()
        assert time.monotonic() < deadline, "no checkpoint appeared"
        time.sleep(0.02)


@pytest.mark.slow
def test_kill_9_then_resume_matches_an_uninterrupted_run(tmp_path):
    reference = tmp_path / "reference.nc"
    assert subprocess.run([sys.executable, "-m", "shapeflow", *LONG_RUN, "--out", str(reference)]).returncode == 0
    out = tmp_path / "run.nc"
    process = cli(*LONG_RUN, "--checkpoint-every", "0.05", "--out", str(out))
    wait_for(out, process)
    delay = np.random.default_rng(int(time.time())).uniform(0.2, 1.2)
    assert load_while_running(out, process, time.monotonic() + delay) > 0
    assert process.poll() is None, "the run ended before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    partial = sf.load(out)
    assert partial.attrs["status"] == "interrupted" and partial.sizes["t"] < 201
    done = subprocess.run([sys.executable, "-m", "shapeflow", "run", "--resume", str(out), "--quiet"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    resumed, ref = sf.load(out), sf.load(reference)
    assert resumed.attrs["status"] == "complete"
    np.testing.assert_array_equal(resumed["t"], ref["t"])
    scale = np.abs(ref["Pi"].values).max()
    assert np.max(np.abs(resumed["Pi"].values - ref["Pi"].values)) <= 1e-9 * scale  # far inside rtol
    assert resumed.attrs["stat_n_steps"] == ref.attrs["stat_n_steps"]


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_cleanly_keeping_the_frames(tmp_path, sig, code):
    out = tmp_path / "run.nc"
    process = cli(*LONG_RUN, "--checkpoint-every", "0.05", "--out", str(out))
    wait_for(out, process)
    process.send_signal(sig)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == code, stderr
    assert "interrupted" in stderr
    ds = sf.load(out)
    assert ds.attrs["status"] == "interrupted" and ds.attrs["complete"] == 0
    assert 1 < ds.sizes["t"] < 201
    assert np.all(np.isfinite(ds["Pi"].values))
    assert sf.summary(ds)["status"] == "interrupted"


def test_in_process_interruption_and_resume_is_exact():
    params = sf.Params.preset("limit-cycle")
    full = sf.simulate(params, 0.1, n_out=40)
    calls = iter(range(10**6))
    with pytest.raises(sf.SolverFailure) as info:
        sf.simulate(params, 0.1, n_out=40, should_stop=lambda: "test" if next(calls) == 17 else None)
    partial = info.value.dataset
    assert partial.attrs["status"] == "interrupted" and partial.sizes["t"] == 19
    resumed = resume(partial)
    np.testing.assert_array_equal(resumed["Pi"].values, full["Pi"].values)


def test_unstable_setting_fails_with_a_diagnosis_and_a_valid_partial_file(tmp_path):
    """alpha = 1e6 at N = 10 tears the rod apart before the first output (strain 190 at t = 1.5e-5);
    the stepper ground on for 30 s to its step-size floor, the validity being checked at outputs only.
    Now the check at the first pause between outputs stops it, naming max_strain and the node."""
    out = tmp_path / "unstable.nc"
    result = runner.invoke(app, ["run", "--alpha", "1e6", "--n", "10", "--t-end", "0.1", "--out", str(out), "--quiet"])
    assert result.exit_code == 3
    assert "t=" in result.stderr and "h=" in result.stderr and "node" in result.stderr
    assert "between outputs" in result.stderr and "max_strain=0.5" in result.stderr
    ds = sf.load(out)
    assert ds.attrs["status"] == "failed"
    assert np.all(np.isfinite(ds["Pi"].values))


def test_leaving_the_model_validity_stops_the_run():
    with pytest.raises(sf.SolverFailure) as info:
        sf.simulate(sf.Params(alpha=80.0, kT_perp=10.0, kT_par=10.0), 0.5, n_out=50, settings=sf.SolverSettings(max_strain=0.05))
    assert "max_strain" in str(info.value) and "node" in str(info.value)
    assert info.value.dataset.attrs["status"] == "failed"


def test_same_command_gives_identical_numbers(tmp_path):
    paths = [tmp_path / "a.nc", tmp_path / "b.nc"]
    for path in paths:
        assert runner.invoke(app, ["run", "--preset", "hairpin", "--t-end", "0.05", "--out", str(path), "--quiet"]).exit_code == 0
    a, b = (sf.load(p) for p in paths)
    for name in ("h", "Pi", "v", "Omega"):
        np.testing.assert_array_equal(a[name].values, b[name].values)


def test_provenance_is_stored(tmp_path):
    out = tmp_path / "run.nc"
    runner.invoke(app, ["run", "--preset", "u-shape", "--t-end", "0.01", "--out", str(out), "--quiet"])
    attrs = sf.load(out).attrs
    for key in ("shapeflow_version", "git_commit", "host", "command_line", "created_utc", "stat_solver_wall_s", "solver_rtol", "param_alpha"):
        assert key in attrs


@pytest.fixture(scope="module")
def good_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("files") / "good.nc"
    sf.save(sf.simulate(sf.Params.preset("u-shape"), 0.02, n_out=4, grid=sf.Grid(20)), path)
    return path


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # h5netcdf's cleanup of a broken file
def test_truncated_file_is_refused(good_file, tmp_path):
    data = good_file.read_bytes()
    for fraction in (0.1, 0.5, 0.9):
        bad = tmp_path / f"truncated{fraction}.nc"
        bad.write_bytes(data[: int(fraction * len(data))])
        with pytest.raises(FileFormatError):
            sf.load(bad)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_bit_flips_never_give_wrong_numbers(good_file, tmp_path):
    original = sf.load(good_file)
    data = bytearray(good_file.read_bytes())
    rng = np.random.default_rng(0)
    refused = 0
    for k, position in enumerate(rng.integers(0, len(data), 60)):
        flipped = bytearray(data)
        flipped[position] ^= 1 << int(rng.integers(0, 8))
        bad = tmp_path / f"flip{k}.nc"
        bad.write_bytes(bytes(flipped))
        try:
            ds = sf.load(bad)
        except FileFormatError:
            refused += 1
            continue
        for name in original.data_vars:  # a flip in unused bytes is harmless, never silent damage
            np.testing.assert_array_equal(ds[name].values, original[name].values)
    assert refused > 0


def test_a_file_from_another_program_is_refused(tmp_path):
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"temperature": (("x",), np.arange(5.0))}).to_netcdf(foreign, engine="h5netcdf")
    with pytest.raises(FileFormatError, match="not a shapeflow run"):
        sf.load(foreign)


PARAM_FIELDS = [f.name for f in sf.Params.__dataclass_fields__.values()]

weird_floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10), st.text(max_size=3))


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(st.sampled_from(PARAM_FIELDS), weird_floats, max_size=4))
def test_fuzzed_params_are_accepted_or_refused_by_name(values):
    try:
        params = sf.Params(**values)
    except sf.ParameterError as exc:
        assert any(name in str(exc) for name in values)
        return
    assert all(np.all(np.isfinite(getattr(params, name))) for name in PARAM_FIELDS if name not in CHOICES)  # vectors (flow, gravity) element-wise
    assert all(getattr(params, name) in allowed for name, allowed in CHOICES.items())


@settings(max_examples=100, deadline=None)
@given(
    n=st.one_of(st.integers(-5, 200_000), st.floats(allow_nan=True), st.booleans()),
    spacing=st.sampled_from(["uniform", "clustered", "log", ""]),
)
def test_fuzzed_grids_are_accepted_or_refused_by_name(n, spacing):
    try:
        grid = sf.Grid(n=n, spacing=spacing)
    except sf.ParameterError as exc:
        assert "n=" in str(exc) or "spacing" in str(exc)
        return
    assert grid.dm.min() > 0


@settings(max_examples=100, deadline=None)
@given(st.dictionaries(st.sampled_from(["rtol", "atol", "h0", "h_max", "h_min", "max_steps", "max_strain"]), weird_floats, max_size=3))
def test_fuzzed_solver_settings_are_accepted_or_refused_by_name(values):
    try:
        sf.SolverSettings(**values)
    except sf.ParameterError as exc:
        assert any(name in str(exc) for name in values) or "h_min" in str(exc)  # h_min < h0 couples the two


CLI_VALUES = {
    "--alpha": ["50", "nan", "-inf", "abc", "1e400"],
    "--beta": ["0", "nan", "2"],
    "--n": ["12", "3", "-1", "x", "200000"],
    "--rtol": ["1e-6", "0", "2", "nan"],
    "--atol": ["1e-9", "-1", "inf"],
    "--t-end": ["0.002", "0", "-1", "nan", "zz"],
    "--n-out": ["4", "0", "-3", "100000000"],
    "--preset": ["u-shape", "hairpin", "nope"],
    "--spacing": ["uniform", "nope"],
    "--ic": ["paper", "random", "nope"],
    "--method": ["rodas4", "rodas5", "nope"],
}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(sorted(CLI_VALUES)), st.integers(0, 4), min_size=1, max_size=4))
def test_fuzzed_cli_never_crashes_and_writes_nothing_on_refusal(tmp_path, choice):
    out = tmp_path / "fuzz.nc"
    out.unlink(missing_ok=True)
    args = ["run", "--quiet", "--out", str(out), "--t-end", "0.002"]
    for flag, index in choice.items():
        values = CLI_VALUES[flag]
        args += [flag, values[index % len(values)]]
    result = runner.invoke(app, args)
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.exit_code in (0, 2, 3), result.output
    assert "Traceback" not in result.output
    if result.exit_code == 2:
        assert not out.exists()
        assert result.stderr.strip(), "a refusal must say why"
    if result.exit_code == 0:
        assert sf.load(out).attrs["status"] == "complete"


@pytest.mark.slow  # wall-clock bounds: in the serial stage, not beside the parallel workers (1.50 s there once)
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_a_run_between_outputs_within_a_second_with_progress_in_logs(tmp_path, sig, code):
    """--t-end 1e9 with the default 200 outputs: no output is ever reached, yet the run reports
    its simulated time in plain lines (stderr is not a terminal) at least every second and has
    stopped and written a valid, resumable file within a second of the signal."""
    out = tmp_path / "long.nc"
    process = cli("run", "--preset", "limit-cycle", "--t-end", "1e9", "--out", str(out))
    lines, stamps = [], []
    while len(lines) < 3:
        line = process.stderr.readline()
        assert line, "the run ended before it reported progress"
        if line.startswith("t = "):
            lines.append(line)
            stamps.append(time.monotonic())
    assert max(np.diff(stamps)) < 1.5  # at least about every second
    times = [float(line.split()[2]) for line in lines]
    assert 0 < times[0] < times[1] < times[2] < 1e9  # simulated time advances
    assert not out.exists()
    sent = time.monotonic()
    process.send_signal(sig)
    while not out.exists() and time.monotonic() - sent < 60:
        time.sleep(0.01)
    assert time.monotonic() - sent < 1.0  # stopped and written (the interpreter's exit comes after)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == code and "interrupted" in stderr
    ds = sf.load(out)
    assert ds.attrs["status"] == "interrupted" and ds.sizes["t"] == 1


def test_where_a_run_leaves_the_models_validity_does_not_depend_on_the_clock(monkeypatch):
    """The validity check between outputs runs at every return of the compiled stepper, which
    falls on step counts of the problem's (integrate.step_limit), not of the clock's: a run that
    leaves the model's validity stops at the same step with the same diagnosis on a slow machine
    (here a clock advancing 10 s a reading) as on a fast one (it depended on a wall-clock pacing,
    so a failing sweep point's record differed between a loaded process and an idle one)."""
    import itertools

    from shapeflow.numerics.stepping import SolverFailure

    def failure() -> tuple[str, int, int]:
        with pytest.raises(SolverFailure) as stopped:
            sf.simulate(sf.Params(alpha=1e4), 0.05, n_out=100, grid=sf.Grid(16))
        ds = stopped.value.dataset
        return ds.attrs["message"], int(ds.attrs["stat_n_steps"]), ds.sizes["t"]

    fast = failure()
    assert "between outputs" in fast[0] and "max_strain" in fast[0]
    ticks = itertools.count()
    monkeypatch.setattr(time, "perf_counter", lambda: 10.0 * next(ticks))
    assert failure() == fast
