"""One protocol for what a run reports to its caller and asks of it: progress, checkpoints and
stop requests (:class:`Tracker`), passed to :func:`shapeflow.solve.integrate.integrate` as one
object; :func:`tracker_of` builds it from the hooks ``progress=``, ``checkpoint=``,
``checkpoint_every=``, ``should_stop=`` of :func:`shapeflow.simulate`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from shapeflow.model.params import ParameterError
from shapeflow.numerics.stepping import INTERRUPTED, Trajectory


class Tracker:
    """Watches a run; every method does nothing unless overridden.

    on_start(t): the run starts (or resumes) at t [T]. on_pause(t): the stepper returned between
    outputs (about every ``integrate.POLL_S`` seconds of wall time), at t. on_output(t, i_out,
    n_out, partial): output frame i_out of n_out is done at t (frames 0 .. i_out - 1 exist);
    partial(status, message) makes the trajectory so far, with that status and message.
    should_stop() -> reason or None: polled after each on_output and each on_pause; a reason
    stops the run at its last output (exactly resumable).
    """

    def on_start(self, t: float) -> None:
        pass

    def on_pause(self, t: float) -> None:
        pass

    def on_output(self, t: float, i_out: int, n_out: int, partial: Callable[[str, str], Trajectory]) -> None:
        pass

    def should_stop(self) -> str | None:
        return None


class Trackers(Tracker):
    """Several trackers as one, called in order; should_stop gives the first reason."""

    def __init__(self, trackers: Sequence[Tracker]) -> None:
        self.trackers = list(trackers)

    def on_start(self, t: float) -> None:
        for tracker in self.trackers:
            tracker.on_start(t)

    def on_pause(self, t: float) -> None:
        for tracker in self.trackers:
            tracker.on_pause(t)

    def on_output(self, t: float, i_out: int, n_out: int, partial: Callable[[str, str], Trajectory]) -> None:
        for tracker in self.trackers:
            tracker.on_output(t, i_out, n_out, partial)

    def should_stop(self) -> str | None:
        reasons = (tracker.should_stop() for tracker in self.trackers)
        return next((reason for reason in reasons if reason is not None), None)


class Progress(Tracker):
    """progress(t) at every pause, every ``chunk`` outputs and at the last one."""

    def __init__(self, progress: Callable[[float], None], chunk: int) -> None:
        self.progress, self.chunk = progress, chunk

    def on_pause(self, t: float) -> None:
        self.progress(t)

    def on_output(self, t: float, i_out: int, n_out: int, partial: Callable[[str, str], Trajectory]) -> None:
        if i_out % self.chunk == 0 or i_out == n_out:
            self.progress(t)


class Checkpoints(Tracker):
    """save(partial trajectory) at the first output at or after every multiple of ``every`` [T]
    (none at the last output: the run is then complete)."""

    def __init__(self, save: Callable[[Trajectory], None], every: float) -> None:
        if not (np.isfinite(every) and every > 0):
            raise ParameterError(f"checkpoint_every={every} must be finite and > 0")
        self.save, self.every, self.next = save, every, np.inf

    def on_start(self, t: float) -> None:
        self.next = (np.floor(t / self.every) + 1) * self.every

    def on_output(self, t: float, i_out: int, n_out: int, partial: Callable[[str, str], Trajectory]) -> None:
        if t >= self.next * (1 - 1e-12) and i_out < n_out:
            self.save(partial(INTERRUPTED, f"checkpoint at t={t:.6g}; resume to continue"))
            self.next = (np.floor(t / self.every * (1 + 1e-12)) + 1) * self.every


class StopRequests(Tracker):
    """Stops the run when should_stop() gives a reason."""

    def __init__(self, should_stop: Callable[[], str | None]) -> None:
        self._should_stop = should_stop

    def should_stop(self) -> str | None:
        return self._should_stop()


def tracker_of(
    progress: Callable[[float], None] | None = None,
    checkpoint: Callable[[Trajectory], None] | None = None,
    checkpoint_every: float | None = None,
    should_stop: Callable[[], str | None] | None = None,
    chunk: int = 20,
    tracker: Tracker | None = None,
) -> Tracker:
    """The hooks (any may be None; a checkpoint is only saved with ``checkpoint_every``) and an
    optional further tracker, as one :class:`Tracker`."""
    trackers = [] if tracker is None else [tracker]
    if progress is not None:
        trackers.append(Progress(progress, chunk))
    if checkpoint_every is not None:
        checks = Checkpoints(checkpoint if checkpoint is not None else lambda partial: None, checkpoint_every)
        trackers.append(checks)
    if should_stop is not None:
        trackers.append(StopRequests(should_stop))
    return Trackers(trackers)
