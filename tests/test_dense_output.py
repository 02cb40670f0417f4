"""Dense output (``SolverSettings(dense_output=True)``, ``run --dense-output``): frames interpolated
within the steps by the Hermite polynomial through the last two steps' ends
(:func:`shapeflow.numerics.rodas.hermite`, :func:`shapeflow.numerics.rodas.dense_frames`)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import shapeflow as sf
from shapeflow.io.runfile import load, save
from shapeflow.model.params import ParameterError
from shapeflow.numerics import rodas
from shapeflow.numerics.stepping import SolverFailure, SolverSettings
from shapeflow.solve.simulate import resume


def _interpolation_error(nodes: int, h: float) -> float:
    """|error| of the Hermite interpolant of sin through ``nodes`` ends spaced h, at the middle of
    the last interval (where dense output evaluates it)."""
    times = np.arange(nodes) * h + 0.3
    Y, F = np.sin(times)[:, None], np.cos(times)[:, None]
    t, out = times[-1] - 0.5 * h, np.empty(1)
    rodas.hermite(times, Y, F, t, out)
    return abs(out[0] - np.sin(t))


@pytest.mark.parametrize(("nodes", "order"), [(2, 4), (3, 6)])
def test_hermite_interpolant_has_its_order(nodes, order):
    """The interpolant of degree 2k - 1 through k ends has a local error O(h^2k): the order measured
    from h = 0.1 to 0.05 (the cubic of the first step: 4.1; through three ends: 6.2, approaching 6
    from above; below h = 0.05 the sixth-order error meets round-off)."""
    errors = [_interpolation_error(nodes, h) for h in (0.1, 0.05)]
    measured = np.log2(errors[0] / errors[1])
    assert abs(measured - order) < 0.25, (measured, errors)


def test_dense_frames_converge_with_the_tolerance_in_fewer_steps():
    """The limit cycle with frames denser than the steps (400 frames in 0.05 T, N = 40): against a
    tight run the interpolated frames' largest curvature error is below 5 rtol max|Pi| and falls by
    more than 5x per decade of rtol (measured 1.5e-5, 1.1e-6 of max|Pi| at rtol 1e-5, 1e-6), in
    fewer steps than stepping to every frame (measured 247, 461 against 459, 630); the last frame is
    a step end."""
    params, grid = sf.Params.preset("limit-cycle"), sf.Grid(40)

    def run(rtol: float, dense: bool):
        return sf.simulate(params, 0.05, n_out=400, grid=grid, settings=SolverSettings(rtol=rtol, atol=1e-3 * rtol, dense_output=dense))

    Pi = run(1e-10, False)["Pi"].values
    errors = []
    for rtol in (1e-5, 1e-6):
        dense = run(rtol, True)
        errors.append(np.abs(dense["Pi"].values - Pi).max() / np.abs(Pi).max())
        assert errors[-1] < 5.0 * rtol, (rtol, errors)
        assert dense.attrs["stat_n_steps"] < 0.8 * run(rtol, False).attrs["stat_n_steps"]
        assert dense["t_step"].values[-1] == dense["t"].values[-1] == 0.05
    assert errors[1] < errors[0] / 5.0, errors


def test_a_dense_run_stopped_ahead_of_its_frames_resumes_to_the_bit(tmp_path):
    """Stopped at an output while the stepper is ahead of it (in the step that holds the next
    frames), the file keeps the stepper's last steps (``stepper_step``); the resume from that file
    continues them: its new frames, its last state and its step times equal the uninterrupted run's."""
    params, grid = sf.Params.preset("limit-cycle"), sf.Grid(40)
    settings = SolverSettings(rtol=1e-4, atol=1e-7, dense_output=True)
    full = sf.simulate(params, 0.05, n_out=400, grid=grid, settings=settings)
    polls = iter(range(1000))  # polled after each batch of settings.chunk (20) frames
    with pytest.raises(SolverFailure) as stopped:
        sf.simulate(params, 0.05, n_out=400, grid=grid, settings=settings, should_stop=lambda: "test" if next(polls) == 7 else None)
    part = stopped.value.dataset
    assert "stepper_step" in part and part.sizes["t"] < 400
    save(part, tmp_path / "part.nc")
    rest = resume(load(tmp_path / "part.nc"))
    new = slice(part.sizes["t"], None)
    assert np.array_equal(rest["Pi"].values[new], full["Pi"].values[new])
    assert np.array_equal(rest["state"].values, full["state"].values)
    assert np.array_equal(rest["t_step"].values, full["t_step"].values)


def test_dense_output_setting_is_checked_and_leaves_old_keys_alone():
    """dense_output must be a bool (named in the error); left False it is not in ``as_dict`` (the
    sweep stores' settings keys made before it existed stay valid)."""
    with pytest.raises(ParameterError, match="dense_output"):
        SolverSettings(dense_output="yes")
    assert "dense_output" not in SolverSettings().as_dict()
    assert SolverSettings(dense_output=True).as_dict()["dense_output"] is True


def shapeflow(*args: object) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shapeflow", *map(str, args)], capture_output=True, text=True, timeout=600)


def test_run_with_dense_output_through_the_command_line(tmp_path):
    """``run --dense-output`` writes a run that ``summary`` reads, with fewer steps than the frames
    (the limit cycle, 200 frames in 0.05 T at rtol 1e-3); with --temperature it is refused by name."""
    out = tmp_path / "dense.nc"
    done = shapeflow("run", "--preset", "limit-cycle", "--dense-output", "--rtol", 1e-3, "--n", 40, "--t-end", 0.05,
                     "--out", out, "--quiet")  # fmt: skip
    assert done.returncode == 0, done.stderr
    ds = load(out)
    assert ds.attrs["solver_dense_output"] == 1 and ds.attrs["stat_n_steps"] < ds.sizes["t"] - 1
    summary = shapeflow("summary", out, "--json")
    assert summary.returncode == 0, summary.stderr
    thermal = shapeflow("run", "--temperature", 0.01, "--dense-output", "--n", 10, "--t-end", 0.001, "--out", tmp_path / "x.nc")
    assert thermal.returncode == 2 and "--dense-output" in thermal.stderr and "Traceback" not in thermal.stderr
