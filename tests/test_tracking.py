"""The run's tracker protocol (shapeflow.solve.tracking) and the model interface's checks."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

import shapeflow as sf
from shapeflow.model import interface
from shapeflow.solve.simulate import resume
from shapeflow.solve.tracking import Checkpoints, StopRequests, Tracker, Trackers


class Log(Tracker):
    """Records what it is told and stops the run after output ``stop_at``."""

    def __init__(self, stop_at: int | None = None) -> None:
        self.starts, self.outputs, self.stop_at = [], [], stop_at

    def on_start(self, t: float) -> None:
        self.starts.append(t)

    def on_output(self, t, i_out, n_out, partial) -> None:
        self.outputs.append((t, i_out, n_out))

    def should_stop(self) -> str | None:
        return "enough" if self.outputs and self.outputs[-1][1] == self.stop_at else None


def test_a_tracker_sees_every_output_and_its_stop_request_resumes_exactly():
    params = sf.Params.preset("limit-cycle")
    full = sf.simulate(params, 0.1, n_out=40)
    log = Log(stop_at=12)
    with pytest.raises(sf.SolverFailure, match="enough") as info:
        sf.simulate(params, 0.1, n_out=40, tracker=log)
    partial = info.value.dataset
    assert log.starts == [0.0] and [i for _, i, _ in log.outputs] == list(range(2, 13))
    assert partial.attrs["status"] == "interrupted" and partial.sizes["t"] == 12
    later = Log()
    resumed = resume(partial, tracker=later)
    assert later.starts == [pytest.approx(partial["t"].values[-1])] and later.outputs[-1][1:] == (41, 41)
    np.testing.assert_array_equal(resumed["Pi"].values, full["Pi"].values)


def test_trackers_combine_in_order_and_the_first_reason_wins():
    combined = Trackers([StopRequests(lambda: None), StopRequests(lambda: "first"), StopRequests(lambda: "second")])
    assert combined.should_stop() == "first"
    assert Trackers([Tracker()]).should_stop() is None


def test_checkpoints_fall_at_the_first_output_after_each_multiple_and_never_at_the_end():
    saved = []
    checks = Checkpoints(lambda traj: saved.append(traj), every=0.25)
    checks.on_start(0.0)
    for i, t in enumerate(np.linspace(0.1, 1.0, 10), start=2):
        checks.on_output(float(t), i, 11, lambda status, message: (status, message))
    assert [message for _, message in saved] == [f"checkpoint at t={t:.6g}; resume to continue" for t in (0.3, 0.5, 0.8)]
    with pytest.raises(sf.ParameterError, match="checkpoint_every"):
        Checkpoints(print, every=0.0)


def test_a_model_must_supply_every_function():
    class Incomplete(NamedTuple):
        a: np.ndarray

    with pytest.raises(TypeError, match="missing .*jacobian"):
        interface.implement(Incomplete, rhs=None)
