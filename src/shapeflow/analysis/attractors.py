"""Attractors of a shape-space trajectory: classification, period, PCA modes, Lyapunov exponent.

Rigid motion never counts as change. The model is invariant under rotating the material frame
about e1 (transversely isotropic stiffness and drag; the activities are covariant; :mod:`shapeflow.model.symmetry`),
so every observable here is a *shape invariant*: with z = Pi2 + i Pi3 the complex curvature,
the curvature kappa = |z|, the twist Pi1 and the relative orientation conj(z_j) z_{j+1} of the
curvature at neighbouring nodes (:func:`shape_invariants`). Together they fix the shape up to a
rotation about e1, hence up to a rigid motion in space.

Classes (:data:`CLASSES`), rule ``"invariant"`` (:func:`classify`), on the last ``window``
fraction of the run:

- ``straight``: the curvature has decayed below ``kappa_straight``, or is shrinking (exact
  growth rate < 0) below its initial size;
- ``fixed_point``: the invariants change by less than ``steady_tol`` (relative) over the window
  (a steady shape, whatever its rigid translation or rotation in space);
- ``limit_cycle``: the Poincaré section of the invariants recurs (:func:`detect_period`): the
  shape period, the rotation of the frame about e1 per period, the amplitude;
- ``chaos``: aperiodic with a largest Lyapunov exponent whose 95% interval is above zero;
- ``quasi_periodic``: aperiodic with a Lyapunov exponent whose interval contains zero;
- ``undetermined``: the data cannot decide (still growing from the straight rod, a slow
  transient that neither settles nor oscillates in the window, output too sparse for the
  dynamics, or aperiodic with no resolved Lyapunov exponent); ``reason`` says which.

Rule ``"paper"`` (SM "Computation of the phase diagram"), for comparison: limit cycle if the
mean |d kappa/dt| over the rod at the last frame is >= 1, else straight if the mean curvature is
< 1e-4, else fixed point.

The largest Lyapunov exponent (:func:`largest_lyapunov`) is Benettin's: the run's own solver
integrates the trajectory and a neighbour at distance d0, renormalised every ``tau``; offsets
are measured modulo the symmetry direction (rotation about e1), an exact neutral solution of the
variational equation, so that a steady shape has a negative exponent and a periodic one ~0.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field, replace
from multiprocessing.connection import Connection

import numpy as np
import xarray as xr
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from shapeflow.analysis.observables import kappa_rate, window
from shapeflow.io.runfile import grid_of, params_of, profiles_of, settings_of
from shapeflow.model import initial
from shapeflow.model.dynamics import N_INVARIANT_CHANNELS
from shapeflow.model.ends import Layout
from shapeflow.model.grid import Grid, rod_mean
from shapeflow.model.params import ParameterError, Params
from shapeflow.model.symmetry import symmetry_generator
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve.integrate import integrate, tangent_flow

#: Progress of long computations (the Lyapunov run): INFO lines, shown by the CLI on stderr.
LOG = logging.getLogger(__name__)

CLASSES = ("straight", "fixed_point", "limit_cycle", "quasi_periodic", "chaos", "undetermined")
RULES = ("invariant", "paper")


@dataclass(frozen=True)
class ClassifierSettings:
    """Thresholds of :func:`classify` (curvatures in 1/L, rates in 1/(L T)).

    window: fraction of the run (at its end) analysed; kappa_straight: mean curvature below which
    the rod is straight (the paper's 1e-4); steady_tol: largest relative change of the invariants
    over the window of a steady shape; recurrence_tol: largest distance, relative to the size of
    the oscillation, between Poincaré section points one period apart; max_multiplicity: most
    section crossings per period searched; min_periods: fewest periods in the window for a period;
    min_samples: fewest saved frames per oscillation (2 pi / omega, omega the rate of the curvature
    changes from the exact d kappa/dt) for time-dependent dynamics to be classified at all;
    angle_tol [rad]: tolerance on the frame rotation per period for a frame period;
    lyapunov_tol: an exponent counts as zero (quasi-periodic) if its 95% interval lies within
    +- lyapunov_tol omega;
    paper_rate: the paper's limit-cycle threshold on mean |d kappa/dt| [1/(L T)].
    """

    window: float = 0.2
    kappa_straight: float = 1e-4
    steady_tol: float = 1e-3
    recurrence_tol: float = 2e-2
    max_multiplicity: int = 4
    min_periods: int = 4
    min_samples: int = 8
    angle_tol: float = 2e-2
    lyapunov_tol: float = 1e-2
    paper_rate: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.window <= 1.0:
            raise ParameterError(f"window={self.window} must be in (0, 1]")
        for name in ("kappa_straight", "steady_tol", "recurrence_tol", "angle_tol", "lyapunov_tol", "paper_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"{name}={value} must be finite and > 0")
        for name in ("max_multiplicity", "min_periods", "min_samples"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ParameterError(f"{name}={getattr(self, name)} must be an integer >= 1")


# ----------------------------------------------------------------------------
# Shape invariants
# ----------------------------------------------------------------------------


def shape_invariants(Pi: np.ndarray, grid: Grid) -> np.ndarray:
    """Shape invariants (t, 4N + 2) [1/L] of the curvature-twist Pi (t, N+1, 3): kappa and Pi1 on
    the nodes and conj(z_j) z_{j+1} / kappa_rms (real and imaginary parts) on the cells, weighted by
    the square roots of the quadrature weights so that Euclidean norms are L2 norms over u."""
    z = Pi[..., 1] + 1j * Pi[..., 2]
    kappa = np.abs(z)
    w = grid.weights
    rms = np.sqrt(kappa**2 @ w)
    pair = np.conj(z[:, :-1]) * z[:, 1:] / np.where(rms > 0, rms, 1.0)[:, None]
    sw, sm = np.sqrt(w), np.sqrt(grid.dm)
    return np.concatenate([kappa * sw, Pi[..., 0] * sw, pair.real * sm, pair.imag * sm], axis=-1)


# ----------------------------------------------------------------------------
# Period: Poincaré section of the invariants
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Period:
    """A periodic shape (limit cycle in shape space modulo rotations about e1).

    period [T]: of the shape (of every invariant); error [T]: standard error of the mean;
    multiplicity: section crossings per period; n_periods: periods measured; recurrence: largest
    relative distance of section points one period apart; phase_shift [rad]: rotation of the frame
    about e1 over one period; frame_period [T]: period of the frame components Pi2, Pi3 (the
    smallest multiple q period, q <= max_multiplicity, with q phase_shift = 0 mod 2 pi; None if
    there is none: a relative periodic orbit with a quasi-periodic frame).
    """

    period: float
    error: float
    multiplicity: int
    n_periods: int
    recurrence: float
    phase_shift: float
    frame_period: float | None


def _interpolant(t: np.ndarray, x: np.ndarray, rates: np.ndarray | None) -> CubicSpline | CubicHermiteSpline:
    """Cubic Hermite interpolant of x (t, ...) with its exact rates, or a cubic spline without."""
    return CubicSpline(t, x, axis=0) if rates is None else CubicHermiteSpline(t, x, rates, axis=0)


def poincare_section(t: np.ndarray, F: np.ndarray, rates: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Upward crossings of the leading principal component of F (t, n) through its mean: crossing
    times (m,) [T] and section points (m, n), by cubic-spline interpolation, or cubic Hermite
    interpolation with the exact ``rates`` dF/dt (t, n) (the stepper's record)."""
    X = F - F.mean(axis=0)
    v = np.linalg.svd(X, full_matrices=False)[2][0]
    spline = _interpolant(t, X @ v, None if rates is None else rates @ v)
    roots = spline.roots(extrapolate=False)
    up = roots[spline(roots, 1) > 0]
    return up, _interpolant(t, F, rates)(up)


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def detect_period(
    t: np.ndarray, F: np.ndarray, z: np.ndarray, settings: ClassifierSettings = ClassifierSettings()
) -> Period | None:
    """The period of the invariants F (t, n) from their Poincaré section (:func:`section_period`)."""
    return section_period(t, F, z, *poincare_section(t, F), settings)


def section_period(
    t: np.ndarray,
    F: np.ndarray,
    z: np.ndarray,
    times: np.ndarray,
    points: np.ndarray,
    settings: ClassifierSettings = ClassifierSettings(),
    z_rates: np.ndarray | None = None,
) -> Period | None:
    """The period of F (t, n) from its section crossings ``times`` (m,) and ``points`` (m, n), or
    None if the points do not recur within ``recurrence_tol`` for any multiplicity <=
    ``max_multiplicity`` (or fewer than ``min_periods`` periods are in the data). z (t, q):
    complex curvature Pi2 + i Pi3 on the nodes, or moments of it (anything that turns with the
    frame), for the frame rotation per period; z_rates: its exact time derivative, if known."""
    size = np.sqrt(np.mean(np.sum((F - F.mean(axis=0)) ** 2, axis=1)))
    if size == 0:
        return None
    for k in range(1, settings.max_multiplicity + 1):
        m = (times.size - 1) // k
        if m < settings.min_periods:
            return None
        recurrence = float(np.max(np.linalg.norm(points[k:] - points[:-k], axis=1)) / size)
        if recurrence < settings.recurrence_tol:
            spans = times[k : k * m + 1 : k] - times[0 : k * (m - 1) + 1 : k]
            period = float((times[k * m] - times[0]) / m)
            error = float(np.std(spans, ddof=1) / np.sqrt(m)) if m > 1 else math.inf
            zs = _interpolant(t, z, z_rates)(times[: k * m + 1 : k])
            shift = _wrap(float(np.angle(np.sum(np.conj(zs[:-1]) * zs[1:]))))
            q = next(
                (q for q in range(1, settings.max_multiplicity + 1) if abs(_wrap(q * shift)) < q * settings.angle_tol),
                None,
            )
            return Period(period, error, k, m, recurrence, shift, None if q is None else q * period)
    return None


# ----------------------------------------------------------------------------
# Principal components of Pi2, Pi3 over (t, u) (Figs. 3c, 3f, 4d)
# ----------------------------------------------------------------------------


def pca(
    ds: xr.Dataset, components: tuple[int, ...] = (2, 3), n_modes: int = 3, t_index: slice = slice(None)
) -> xr.Dataset:
    """Principal components (proper orthogonal decomposition) of the frame components Pi_c,
    c in ``components``, over the saved times ``t_index`` and the rod.

    Modes are orthonormal in L2 over u (summed over the components). Returns a Dataset with
    ``mode_shape`` (mode, u, component) [L^-1/2], ``amplitude`` (t, mode) [L^-1/2], the projection
    of Pi - mean on each mode, ``variance_fraction`` (mode), and ``mean`` (u, component) [1/L].
    """
    grid = grid_of(ds)
    sel = ds["Pi"].isel(t=t_index).sel(component=list(components))
    Pi = sel.values  # (t, u, c)
    if not 1 <= n_modes <= min(Pi.shape[0], Pi.shape[1] * Pi.shape[2]):
        raise ParameterError(f"n_modes={n_modes} must be in [1, min(frames, values per frame)]")
    mean = Pi.mean(axis=0)
    sw = np.sqrt(grid.weights)[None, :, None]
    X = ((Pi - mean) * sw).reshape(Pi.shape[0], -1)
    U, S, Vt = np.linalg.svd(X, full_matrices=False)
    signs = np.sign(Vt[np.arange(Vt.shape[0]), np.argmax(np.abs(Vt), axis=1)])
    U, Vt = U * signs, Vt * signs[:, None]
    shape = (Vt[:n_modes].reshape(n_modes, *Pi.shape[1:]) / sw).astype(float)
    variance = S**2 / max(np.sum(S**2), np.finfo(float).tiny)
    return xr.Dataset(
        {
            "mode_shape": (("mode", "u", "component"), shape),
            "amplitude": (("t", "mode"), U[:, :n_modes] * S[:n_modes]),
            "variance_fraction": (("mode",), variance[:n_modes]),
            "mean": (("u", "component"), mean),
        },
        coords={
            "t": sel["t"].values,
            "u": sel["u"].values,
            "component": list(components),
            "mode": np.arange(1, n_modes + 1),
        },
    )


# ----------------------------------------------------------------------------
# Largest Lyapunov exponent (Benettin)
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Lyapunov:
    """Largest Lyapunov exponent [1/T] with a 95% confidence interval from block means.

    rates (M,): ln(|offset| / d0) / tau of every renormalisation interval [1/T]; the first
    ``discard`` are the alignment transient and left out; the rest split into ``n_blocks``
    contiguous blocks, whose means give the standard error (Student t interval). With
    ``segments`` S > 1, rates are S independent runs of equal length one after the other: each
    drops its own ``discard`` and gives n_blocks / S of the blocks.
    """

    exponent: float
    ci: tuple[float, float]
    stderr: float
    rates: np.ndarray = field(repr=False)
    tau: float
    d0: float
    discard: int
    n_blocks: int
    method: str = "benettin"
    segments: int = 1

    @property
    def relative_halfwidth(self) -> float | None:
        """Half the 95% interval over |exponent| (None for a zero exponent)."""
        return 0.5 * (self.ci[1] - self.ci[0]) / abs(self.exponent) if self.exponent != 0 else None

    @property
    def t_run(self) -> float:
        return self.tau * self.rates.size

    def running(self, fraction: float) -> Lyapunov:
        """The estimate from the first ``fraction`` of the kept intervals (convergence in run length)."""
        runs = self.rates.reshape(self.segments, -1)
        per_run = self.n_blocks // self.segments
        n = self.discard + max(per_run, round(fraction * (runs.shape[1] - self.discard)))
        return block_estimate(runs[:, :n].reshape(-1), self.tau, self.d0, self.discard, self.n_blocks, self.method,
                              self.segments)  # fmt: skip

    def as_dict(self) -> dict[str, object]:
        return {
            "exponent": self.exponent,
            "ci": list(self.ci),
            "stderr": self.stderr,
            "tau": self.tau,
            "t_run": self.t_run,
            "d0": self.d0 if self.method == "benettin" else None,
            "method": self.method,
            "relative_halfwidth": self.relative_halfwidth,
            "n_intervals": int(self.rates.size - self.segments * self.discard),
            "n_blocks": self.n_blocks,
            "segments": self.segments,
        }


def block_estimate(
    rates: np.ndarray, tau: float, d0: float, discard: int, n_blocks: int, method: str = "benettin", segments: int = 1
) -> Lyapunov:
    """Mean of ``rates[discard:]`` with the Student-t 95% interval of its ``n_blocks`` block means;
    with ``segments`` S, rates (S M,) are S independent runs of M intervals, each without its
    first ``discard`` and cut into n_blocks / S blocks (n_blocks a multiple of S)."""
    import scipy.stats  # ~0.5 s to import: only where an interval is made

    if segments < 1 or n_blocks % segments or rates.size % segments:
        raise ParameterError(f"segments={segments} must divide n_blocks={n_blocks} and the {rates.size} intervals")
    runs = rates.reshape(segments, -1)[:, discard:]
    kept = runs.reshape(-1)
    if runs.shape[1] < 2 * (n_blocks // segments) or n_blocks < 2:
        raise ParameterError(f"{kept.size} intervals cannot make {n_blocks} blocks (>= 2 each, >= 2 blocks)")
    blocks = np.array([b.mean() for run in runs for b in np.array_split(run, n_blocks // segments)])
    mean = float(kept.mean())
    stderr = float(blocks.std(ddof=1) / np.sqrt(n_blocks))
    half = float(scipy.stats.t.ppf(0.975, n_blocks - 1)) * stderr
    return Lyapunov(mean, (mean - half, mean + half), stderr, rates, tau, d0, discard, n_blocks, method, segments)


def _l2(x: np.ndarray, dn: np.ndarray) -> float:
    """L2 norm over the rod of a state-like vector (6 (N-1),)."""
    return float(np.sqrt(np.sum(dn[:, None] * x.reshape(-1, 6) ** 2)))


def _without_symmetry(d: np.ndarray, y: np.ndarray, dn: np.ndarray) -> np.ndarray:
    """d minus its L2 projection on the symmetry direction at y (unchanged where that vanishes)."""
    g = symmetry_generator(y)
    gg = _l2(g, dn) ** 2
    if gg <= 1e-24 * max(_l2(y, dn) ** 2, np.finfo(float).tiny):
        return d
    wd = (dn[:, None] * d.reshape(-1, 6)).reshape(-1)
    return d - (wd @ g / gg) * g


def _check_lengths(**values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(f"{name}={value} must be finite and > 0")


def largest_lyapunov(
    ds: xr.Dataset,
    t_run: float,
    tau: float = 2e-3,
    d0: float = 1e-6,
    settings: SolverSettings | None = None,
    seed: int = 0,
    discard: float = 0.1,
    n_blocks: int = 10,
    quotient_symmetry: bool = True,
) -> Lyapunov:
    """Largest Lyapunov exponent [1/T] of the trajectory continued from the last state of ``ds``
    for ``t_run`` [T], by Benettin renormalisation every ``tau`` [T] of a neighbour at L2 distance
    ``d0`` (state units, over the rod), both integrated by the run's solver (its settings unless
    ``settings``). The first offset is a smooth seeded random field. With ``quotient_symmetry``
    offsets are measured modulo the rotation about e1 (their component along it, an exact neutral
    solution of the variational equation, is removed before measuring and renormalising), so the
    exponent is that of the shape dynamics: negative for a steady shape, ~0 for a periodic one.
    ``discard`` (fraction) of the intervals is dropped as transient; ``n_blocks`` block means
    give the confidence interval (:func:`block_estimate`)."""
    _check_lengths(t_run=t_run, tau=tau, d0=d0)
    if not 0.0 <= discard < 1.0:
        raise ParameterError(f"discard={discard} must be in [0, 1)")
    params, grid = params_of(ds), grid_of(ds)
    weights = Layout.of(grid, params).weights  # of the state's blocks
    settings = settings_of(ds) if settings is None else settings
    m = round(t_run / tau)
    times = float(ds["t"].values[-1]) + tau * np.arange(m + 1)
    table = profiles_of(ds).table(params, grid, float(times[-1]))
    base = integrate(params, grid, ds["state"].values, times, settings, table=table).Y

    def reduced(d: np.ndarray, y: np.ndarray) -> np.ndarray:
        return _without_symmetry(d, y, weights) if quotient_symmetry else d

    offset = reduced(initial.random(grid, seed=seed, params=params), base[0])
    rates = np.empty(m)
    for k in range(m):
        offset *= d0 / _l2(offset, weights)
        moved = integrate(params, grid, base[k] + offset, times[k : k + 2], settings, table=table).Y[-1]
        offset = reduced(moved - base[k + 1], base[k + 1])
        rates[k] = math.log(_l2(offset, weights) / d0) / tau
    return block_estimate(rates, tau, d0, round(discard * m), n_blocks)


# ----------------------------------------------------------------------------
# Lyapunov exponents by the variational equation (tangent-linear)
# ----------------------------------------------------------------------------


def _weighted_qr(W: np.ndarray, dn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gram-Schmidt (QR) of the rows of W (p, 6 (N-1)) in the L2 inner product over the rod:
    returns Q (p, 6 (N-1)), orthonormal rows, and the diagonal of R (p,) (positive)."""
    scale = np.repeat(np.sqrt(dn), 6)
    q, r = np.linalg.qr((W * scale).T)
    signs = np.sign(np.diag(r))
    signs[signs == 0] = 1.0
    return np.ascontiguousarray((q * signs).T / scale), np.abs(np.diag(r))


def _start_vectors(grid: Grid, y: np.ndarray, p: int, seed: int, quotient: bool, params: Params | None = None) -> np.ndarray:
    """p smooth seeded random tangent vectors at y (for the ends of ``params``), orthonormal (and
    orthogonal to the symmetry direction if ``quotient``)."""
    weights = Layout.of(grid, params).weights
    W = np.array([initial.random(grid, seed=seed + q, params=params) for q in range(p)])
    if quotient:
        W = np.array([_without_symmetry(w, y, weights) for w in W])
    return _weighted_qr(W, weights)[0]


def growth_rates(
    ds: xr.Dataset,
    start: tuple[float, np.ndarray],
    n_intervals: int,
    tau: float = 2e-3,
    n_vectors: int = 1,
    settings: SolverSettings | None = None,
    seed: int = 0,
    quotient_symmetry: bool = True,
    tangent_error: bool = False,
) -> Iterator[np.ndarray]:
    """The finite-time growth rates (p,) [1/T] of p tangent vectors over each of ``n_intervals``
    intervals of length ``tau`` [T], one interval per item, along the trajectory of the run ``ds``
    (its parameters, profiles, and solver settings unless ``settings``) from ``start`` = (t0 [T],
    y0 (6 n_blocks,)): the variational equation is integrated with the trajectory by the run's
    Rosenbrock method (:func:`shapeflow.solve.integrate.tangent_flow`), the vectors
    re-orthonormalised (QR, L2 over the rod) every tau; item q is ln R_qq / tau. The vectors start
    smooth, seeded by ``seed``. ``quotient_symmetry``: remove the component along the rotation
    about e1 (an exact neutral solution) before each QR."""
    _check_lengths(tau=tau)
    params, grid = params_of(ds), grid_of(ds)
    weights = Layout.of(grid, params).weights  # of the state's blocks
    if not (isinstance(n_vectors, (int, np.integer)) and 1 <= n_vectors <= weights.size * 6):
        raise ParameterError(f"n_vectors={n_vectors} must be an integer in [1, {weights.size * 6}]")
    settings = settings_of(ds) if settings is None else settings
    t0, y0 = start
    times = t0 + tau * np.arange(n_intervals + 1)
    table = profiles_of(ds).table(params, grid, float(times[-1]))
    W = _start_vectors(grid, y0, n_vectors, seed, quotient_symmetry, params)
    for _, y, W in tangent_flow(params, grid, y0, times, W, settings, table, tangent_error):
        if quotient_symmetry:
            W[:] = [_without_symmetry(w, y, weights) for w in W]
        Q, r = _weighted_qr(W, weights)
        W[:] = Q
        yield np.log(r) / tau


def _last_state(ds: xr.Dataset) -> tuple[float, np.ndarray]:
    return float(ds["t"].values[-1]), ds["state"].values


def tangent_rates(
    ds: xr.Dataset,
    t_run: float,
    tau: float = 2e-3,
    n_vectors: int = 1,
    settings: SolverSettings | None = None,
    seed: int = 0,
    quotient_symmetry: bool = True,
    tangent_error: bool = False,
    stop: Callable[[np.ndarray], bool] | None = None,
    check_every: float = 0.1,
) -> np.ndarray:
    """Finite-time growth rates (M, p) [1/T] of p tangent vectors over M = t_run / tau intervals
    of length ``tau`` [T], continuing the trajectory from the last state of ``ds``
    (:func:`growth_rates`); the mean of column q is the (q+1)-th Lyapunov exponent.
    ``stop(rates so far)``, called every ``check_every`` [T], ends the run early (``t_run`` is
    then the longest)."""
    _check_lengths(t_run=t_run, tau=tau)
    m = max(1, round(t_run / tau))
    rates = np.empty((m, n_vectors))
    flow = growth_rates(ds, _last_state(ds), m, tau, n_vectors, settings, seed, quotient_symmetry, tangent_error)
    for k, rate in enumerate(flow):
        rates[k] = rate
        if stop is not None and (k + 1) % max(1, round(check_every / tau)) == 0 and stop(rates[: k + 1]):
            return rates[: k + 1]
    return rates


def lyapunov_spectrum(
    ds: xr.Dataset, k: int, t_run: float = 0.5, tau: float = 2e-3, n_blocks: int = 10, discard: float = 0.1
) -> dict[str, object]:
    """The leading k Lyapunov exponents [1/T] (QR of k tangent vectors, :func:`tangent_rates`,
    without the symmetry quotient, so the neutral rotation about e1 is among them), each with
    its block-means 95% interval, from a run of ``t_run`` [T] continuing ``ds``."""
    rates = tangent_rates(ds, t_run, tau, k, quotient_symmetry=False)
    found = [block_estimate(rates[:, q], tau, 0.0, round(discard * rates.shape[0]), n_blocks, "tangent-linear QR") for q in range(k)]
    return {
        "exponents": [ly.exponent for ly in found],
        "ci": [list(ly.ci) for ly in found],
        "t_run": float(rates.shape[0] * tau),
        "tau": tau,
        "method": "tangent-linear, QR of k vectors, no symmetry quotient",
    }


def floquet_multipliers(
    ds: xr.Dataset, k: int, period: float, n_periods: int = 10, seed: int = 0
) -> dict[str, object]:
    """The leading k Floquet multipliers of the periodic orbit through the last state of ``ds``
    with (state) period ``period`` [T]: subspace iteration of the monodromy matrix on k tangent
    vectors, each period integrated with the trajectory by the variational equation
    (:func:`shapeflow.solve.integrate.tangent_flow`), then the Ritz values of the last period
    (L2 inner product over the rod). Returns ``multipliers`` as (re, im) pairs, largest modulus
    first, and ``ritz_change``: their largest change over the last period (convergence)."""
    if not (math.isfinite(period) and period > 0):
        raise ParameterError(f"period={period} must be finite and > 0")
    params, grid = params_of(ds), grid_of(ds)
    weights = Layout.of(grid, params).weights  # of the state's blocks
    y0 = ds["state"].values
    times = float(ds["t"].values[-1]) + period * np.arange(n_periods + 1)
    table = profiles_of(ds).table(params, grid, float(times[-1]))
    W = _start_vectors(grid, y0, k, seed, False, params)
    weight = np.repeat(weights, 6)
    Q, ritz, change = W.copy(), np.zeros(k, complex), math.inf
    for _, _, W in tangent_flow(params, grid, y0, times, W, settings_of(ds), table):
        mu = np.linalg.eigvals((Q * weight) @ W.T)
        mu = mu[np.argsort(-np.abs(mu))]
        change, ritz = float(np.max(np.abs(mu - ritz))), mu
        Q = _weighted_qr(W, weights)[0]
        W[:] = Q
    return {"multipliers": [[float(m.real), float(m.imag)] for m in ritz], "period": period, "n_periods": n_periods, "ritz_change": change}


#: Default target of :func:`tangent_lyapunov`: half the 95% interval over |exponent|.
LYAPUNOV_TARGET = 0.15
#: Longest and shortest default run of :func:`tangent_lyapunov` [T].
LYAPUNOV_T_MAX, LYAPUNOV_T_MIN = 8.0, 0.5
#: Progress lines and adaptive checks of :func:`tangent_lyapunov`: every this much run [T].
LYAPUNOV_CHECK = 0.25
#: The summary's Lyapunov run: independent segments (processes), and the loosest tolerance.
LYAPUNOV_SEGMENTS, LYAPUNOV_RTOL = 2, 1e-4


def lyapunov_settings(settings: SolverSettings) -> SolverSettings:
    """The run's solver settings with rtol and atol scaled up together to rtol ``LYAPUNOV_RTOL``
    (unchanged if already as loose). The exponent's integration error at rtol 1e-4 is ~0.1 /T
    against a statistical +-15 /T of the chaos preset (docs/performance.md)."""
    factor = max(1.0, LYAPUNOV_RTOL / settings.rtol)
    return replace(settings, rtol=settings.rtol * factor, atol=min(1.0, settings.atol * factor))


def segment_starts(ds: xr.Dataset, segments: int) -> list[tuple[float, np.ndarray]]:
    """Starting points (t [T], y (6 n_blocks,)) of ``segments`` independent Lyapunov runs on the
    run ``ds``: its last state, then saved frames spread evenly back over its second half (the
    middle frame for two). A frame from before the curvature first reached its smallest value
    over the classifier's window (the growth from the straight rod, off the attractor) is not
    used: fewer starts are returned then."""
    t = ds["t"].values
    grid = grid_of(ds)
    starts = [_last_state(ds)]
    kappa_bar = ds["kappa"].values @ grid.weights
    settled = t[np.argmax(kappa_bar >= kappa_bar[window(ds, ClassifierSettings().window)].min())]
    for k in range(1, segments):
        j = int(np.argmin(np.abs(t - (t[-1] - 0.5 * k * (t[-1] - t[0]) / max(1, segments - 1)))))
        if t[j] >= settled and j < t.size - 1:
            starts.append((float(t[j]), initial.from_fields(ds["h"].values[j], ds["Pi"].values[j], grid, params_of(ds))))
    return starts


def _serve(conn: Connection, stream: Iterator[np.ndarray]) -> None:
    """A segment's process: on each count n > 0 received, send the next n items of ``stream``
    (or the exception that stopped it); a count of 0 ends it. Ctrl-C is the parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        while (n := conn.recv()) > 0:
            conn.send(np.array([next(stream) for _ in range(n)]))
    except Exception as exc:  # handed to the parent, which raises it
        conn.send(exc)
    finally:
        conn.close()


class _Segments:
    """Streams of growth rates advanced in step, the first in this process and each other in a
    forked process of its own (the numba kernels and the run are inherited, nothing is pickled
    on the way in), or all here where processes cannot be forked (no fork, or a daemon process);
    a context manager that ends the processes."""

    def __init__(self, streams: list[Iterator[np.ndarray]]):
        forking = "fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon
        self.own = streams[:1] if forking else streams
        self.pipes, self.workers = [], []
        if not forking:
            return
        context = multiprocessing.get_context("fork")
        for stream in streams[1:]:
            parent, child = context.Pipe()
            worker = context.Process(target=_serve, args=(child, stream), daemon=True)
            worker.start()
            child.close()
            self.pipes.append(parent)
            self.workers.append(worker)

    def advance(self, n: int) -> list[np.ndarray]:
        """The next n items of every stream: (n, p) each."""
        for pipe in self.pipes:
            pipe.send(n)
        found = [np.array([next(stream) for _ in range(n)]) for stream in self.own]
        for pipe in self.pipes:
            got = pipe.recv()
            if isinstance(got, Exception):
                raise got
            found.append(got)
        return found

    def __enter__(self) -> _Segments:
        return self

    def __exit__(self, *exc: object) -> None:
        for pipe, worker in zip(self.pipes, self.workers):
            try:
                pipe.send(0)
            except OSError:  # the worker has already ended
                pass
            worker.join(timeout=10)
            if worker.is_alive():
                worker.terminate()


def tangent_lyapunov(
    ds: xr.Dataset,
    t_run: float | None = None,
    tau: float = 2e-3,
    settings: SolverSettings | None = None,
    seed: int = 0,
    discard: float = 0.1,
    n_blocks: int = 10,
    quotient_symmetry: bool = True,
    tangent_error: bool = False,
    target: float = LYAPUNOV_TARGET,
    segments: int = 1,
) -> Lyapunov:
    """Largest Lyapunov exponent [1/T] by the variational equation (:func:`growth_rates` with one
    vector), with the block-means 95% interval of :func:`block_estimate` (``discard`` fraction
    of the intervals dropped as the alignment transient). ``t_run`` [T]: the length of the run;
    default: until the interval's half-width is within ``target`` of the exponent (checked
    every ``LYAPUNOV_CHECK`` from ``LYAPUNOV_T_MIN``, at most ``LYAPUNOV_T_MAX``).
    ``segments``: split the run into that many independent runs of equal length, from the
    starts of :func:`segment_starts`, each in a process of its own (n_blocks / segments blocks
    each); ``t_run`` and the checks count all of them together."""
    if not 0.0 <= discard < 1.0:
        raise ParameterError(f"discard={discard} must be in [0, 1)")
    if not (isinstance(segments, (int, np.integer)) and 1 <= segments and n_blocks % segments == 0):
        raise ParameterError(f"segments={segments} must be an integer >= 1 dividing n_blocks={n_blocks}")
    adaptive = t_run is None
    t_end = LYAPUNOV_T_MAX if adaptive else t_run
    _check_lengths(t_run=t_end, tau=tau)
    starts = segment_starts(ds, segments)
    if len(starts) < segments:
        LOG.info("Lyapunov exponent: %d of %d segments (no settled frame to start the others)", len(starts), segments)
        segments = len(starts)
    n_blocks -= n_blocks % segments
    m = max(1, round(t_end / (segments * tau)))  # intervals per segment
    of = f"of at most {t_end:.2f} T" if adaptive else f"of {t_end:.2f} T"

    def estimate(runs: list[np.ndarray]) -> Lyapunov:
        rates = np.concatenate(runs)
        return block_estimate(rates, tau, 0.0, round(discard * runs[0].size), n_blocks, "tangent-linear", segments)

    def check(runs: list[np.ndarray]) -> bool:
        """Log the progress; in the adaptive run, stop once the interval is within ``target``."""
        t = segments * runs[0].size * tau
        if t < LYAPUNOV_T_MIN * (1 - 1e-9):
            LOG.info("Lyapunov exponent: %.2f T %s", t, of)
            return False
        now = estimate(runs)
        half = now.relative_halfwidth
        spread = "undetermined" if half is None else f"+-{100 * half:.0f}%"
        LOG.info("Lyapunov exponent: %.2f T %s: %.4g /T, 95%% interval %s (target +-%.0f%%)", t, of, now.exponent,
                 spread, 100 * target)  # fmt: skip
        return adaptive and half is not None and half <= target

    streams = [
        growth_rates(ds, start, m, tau, 1, settings, seed + k, quotient_symmetry, tangent_error)
        for k, start in enumerate(starts)
    ]
    runs = [np.empty(0) for _ in streams]
    every = max(1, round(LYAPUNOV_CHECK / tau))  # intervals of all segments together between checks
    with _Segments(streams) as group:
        done, j = 0, 1
        while done < m:
            upto = min(m, -(-j * every // segments))  # ceil: the j-th check, or the end
            runs = [np.concatenate([r, new[:, 0]]) for r, new in zip(runs, group.advance(upto - done))]
            done = upto
            if upto == -(-j * every // segments) and check(runs):
                break
            j += 1
    return estimate(runs)


# ----------------------------------------------------------------------------
# Classification
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Attractor:
    """What a trajectory settles on (see the module docstring for the classes).

    kappa_bar [1/L]: integral of kappa over the rod, mean over the window; growth_rate [1/T]:
    (integral of d kappa/dt) / (integral of kappa) at the last frame; drift: largest relative change
    of the invariants over the window; amplitude [1/L]: largest L2 distance over the rod of kappa
    from its time mean in the window; period: see :class:`Period`; lyapunov: if computed.
    """

    classification: str
    reason: str
    rule: str
    kappa_bar: float
    growth_rate: float
    drift: float
    amplitude: float
    period: Period | None = None
    lyapunov: Lyapunov | None = None
    aperiodic: bool = False

    def as_dict(self) -> dict[str, object]:
        return {
            "classification": self.classification,
            "reason": self.reason,
            "rule": self.rule,
            "kappa_bar": self.kappa_bar,
            "growth_rate": self.growth_rate,
            "drift": self.drift,
            "amplitude": self.amplitude,
            "period": None if self.period is None else asdict(self.period),
            "lyapunov": None if self.lyapunov is None else self.lyapunov.as_dict(),
        }


def paper_classification(ds: xr.Dataset, settings: ClassifierSettings = ClassifierSettings()) -> str:
    """The SM's rule at the last frame: limit_cycle if mean |d kappa/dt| over the rod >= paper_rate,
    else straight if the mean curvature < kappa_straight, else fixed_point. The means are over the
    rod (the grid's quadrature weights, :func:`shapeflow.model.grid.rod_mean`), not over the nodes,
    which clustered and Chebyshev nodes would weight towards the ends."""
    w = grid_of(ds).weights
    if float(rod_mean(np.abs(kappa_rate(ds, -1)[0]), w)) >= settings.paper_rate:
        return "limit_cycle"
    return "straight" if float(rod_mean(ds["kappa"].values[-1], w)) < settings.kappa_straight else "fixed_point"


def oscillation_rate(ds: xr.Dataset, fraction: float) -> float:
    """omega [1/T] = RMS of the exact d kappa/dt over RMS of kappa - its time mean, over the last
    ``fraction`` of the run (the angular frequency, for a sinusoidal oscillation)."""
    frames = window(ds, fraction)
    w = grid_of(ds).weights
    kappa = ds["kappa"].values[frames]
    change = np.mean(((kappa - kappa.mean(axis=0)) ** 2) @ w)
    return float(np.sqrt(np.mean(kappa_rate(ds, frames) ** 2 @ w) / max(change, np.finfo(float).tiny)))


def _growth_rate(ds: xr.Dataset, grid: Grid) -> float:
    kappa = ds["kappa"].values[-1]
    total = float(grid.integrate(kappa))
    return float(grid.integrate(kappa_rate(ds, -1)[0])) / total if total > 0 else 0.0


def _aperiodic(lyapunov: Lyapunov | None, omega: float, settings: ClassifierSettings) -> tuple[str, str]:
    """Class of aperiodic dynamics of oscillation rate omega [1/T] from the largest exponent."""
    if lyapunov is None:
        return "undetermined", (
            "time-dependent and aperiodic in the window; no Lyapunov exponent computed "
            "(shapeflow summary computes one unless --no-lyapunov; in Python summary(ds, lyapunov=True))"
        )
    lo, hi = lyapunov.ci
    found = f"largest Lyapunov exponent {lyapunov.exponent:.4g} in [{lo:.4g}, {hi:.4g}]"
    zero = settings.lyapunov_tol * omega
    if lo > 0:
        return "chaos", f"aperiodic, {found} > 0"
    if -zero < lo and hi < zero:
        return "quasi_periodic", f"aperiodic, {found} within +-{zero:.3g} (zero)"
    if hi < 0:
        return "undetermined", f"aperiodic in the window, yet {found} < 0: still converging"
    return "undetermined", f"aperiodic, {found} not resolved to +-{zero:.3g}: run the exponent longer (--lyapunov-t)"


@dataclass(frozen=True)
class Signals:
    """Time series of a window of the run for the classifier: t (k,) [T]; F (k, m) shape
    invariants; z (k, q) complex quantities turning with the frame about e1; their exact rates
    dF, dz (None when only saved frames are available); source: "steps" or "frames"."""

    t: np.ndarray
    F: np.ndarray
    z: np.ndarray
    dF: np.ndarray | None
    dz: np.ndarray | None
    source: str


def _complex_moments(x: np.ndarray) -> np.ndarray:
    """The frame channels (k, 4) as complex moments (k, 2)."""
    return x[:, 0::2] + 1j * x[:, 1::2]


def signals(ds: xr.Dataset, fraction: float) -> Signals:
    """The last ``fraction`` of the run as seen by the classifier: the stepper's record of the shape
    channels after every step (:data:`shapeflow.model.dynamics.SHAPE_CHANNELS`, with their exact rates),
    independent of the output schedule; for files without it, the invariants of the saved frames."""
    if "shape_channels" in ds and np.all(np.isfinite(ds["shape_channels"].values)):
        t_all = ds["t_step"].values
        keep = t_all >= t_all[-1] - fraction * (t_all[-1] - t_all[0])
        G, dG = ds["shape_channels"].values[keep], ds["shape_rates"].values[keep]
        m = N_INVARIANT_CHANNELS
        return Signals(t_all[keep], G[:, :m], _complex_moments(G[:, m:]), dG[:, :m], _complex_moments(dG[:, m:]), "steps")
    sel = ds.isel(t=window(ds, fraction))
    Pi = sel["Pi"].values
    return Signals(sel["t"].values, shape_invariants(Pi, grid_of(ds)), Pi[..., 1] + 1j * Pi[..., 2], None, None, "frames")


def _rate_of_change(sig: Signals) -> float:
    """omega [1/T]: RMS rate of the invariants over their RMS change about the time mean (the
    angular frequency of a sinusoidal oscillation)."""
    change = np.mean(np.sum((sig.F - sig.F.mean(axis=0)) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.sum(sig.dF**2, axis=1)) / max(change, np.finfo(float).tiny)))


def classify(
    ds: xr.Dataset,
    rule: str = "invariant",
    settings: ClassifierSettings = ClassifierSettings(),
    lyapunov: Lyapunov | None = None,
) -> Attractor:
    """Classify the attractor the run ``ds`` settles on (module docstring), by shape invariants
    (``rule="invariant"``) or the paper's rule (``rule="paper"``). ``lyapunov``: the largest
    exponent continued from the run (:func:`largest_lyapunov`), used for aperiodic dynamics.
    The invariants come from the stepper's record after every step where the file has it
    (:func:`signals`), so that the result does not depend on the output schedule."""
    if rule not in RULES:
        raise ParameterError(f"rule={rule!r}; allowed: {', '.join(RULES)}")
    grid = grid_of(ds)
    sel = ds.isel(t=window(ds, settings.window))
    kappa = sel["kappa"].values
    sig = signals(ds, settings.window)
    t, F = sig.t, sig.F
    scale = max(float(np.linalg.norm(F[-1])), np.finfo(float).tiny)
    kappa_bar = float(np.mean(kappa @ grid.weights))
    common = {
        "rule": rule,
        "kappa_bar": kappa_bar,
        "growth_rate": _growth_rate(ds, grid),
        "drift": float(np.max(np.linalg.norm(F - F[-1], axis=1)) / scale),
        "amplitude": float(np.max(np.sqrt(((kappa - kappa.mean(axis=0)) ** 2) @ grid.weights))),
        "lyapunov": lyapunov,
    }
    if rule == "paper":
        return Attractor(paper_classification(ds, settings), "SM rule at the last frame", **common)
    kappa_end = float(grid.integrate(kappa[-1]))
    kappa_start = float(grid.integrate(ds["kappa"].values[0]))
    if kappa_end < settings.kappa_straight:
        return Attractor("straight", f"mean curvature {kappa_end:.3g} < {settings.kappa_straight:g}", **common)
    if common["growth_rate"] < 0 and kappa_end <= kappa_start:
        return Attractor(
            "straight", f"curvature decaying (rate {common['growth_rate']:.4g}) below its initial size", **common
        )
    if kappa_end <= kappa_start:
        return Attractor("undetermined", "still growing from the straight rod at the end of the run", **common)
    if common["drift"] < settings.steady_tol:
        return Attractor(
            "fixed_point",
            f"invariants change by {common['drift']:.2g} < {settings.steady_tol:g} over the window",
            **common,
        )
    if sig.dF is None:
        omega = oscillation_rate(ds, settings.window)
        needed = 2 * np.pi / (settings.min_samples * omega)
        if np.max(np.diff(t)) > needed:
            return Attractor(
                "undetermined",
                f"output too sparse for the dynamics: saved every {np.max(np.diff(t)):.3g} T, needs <= {needed:.3g} T "
                "(a file without the step record: rerun it with this version, or with more outputs, --n-out)",
                **common,
            )
    else:
        omega = _rate_of_change(sig)
    times, points = poincare_section(t, F, sig.dF)
    if times.size <= settings.min_periods:
        return Attractor(
            "undetermined",
            f"still changing without oscillating ({times.size} section crossings in the window): "
            "a slow transient; run longer (--t-end)",
            **common,
        )
    period = section_period(t, F, sig.z, times, points, settings, sig.dz)
    if period is not None:
        reason = f"Poincaré section recurs to {period.recurrence:.2g} over {period.n_periods} periods"
        return Attractor("limit_cycle", reason, period=period, **common)
    return Attractor(*_aperiodic(lyapunov, omega, settings), aperiodic=True, **common)


def attractor_summary(
    ds: xr.Dataset, lyapunov: Lyapunov | None = None, compute_lyapunov: bool = False, lyapunov_t: float | None = None
) -> dict[str, object]:
    """The keys ``shapeflow summary --json`` adds: ``classification`` (invariant rule),
    ``classification_paper``, ``period`` [T] of the shape and ``period_error`` (standard error)
    (None if none), ``frame_period`` [T] and ``frame_period_error``, ``amplitude`` [1/L],
    ``classification_reason``, and ``lyapunov`` (None if not computed). With
    ``compute_lyapunov``, aperiodic dynamics get the largest exponent by the variational
    equation (:func:`tangent_lyapunov`, ``lyapunov_t`` [T] long, default: to +-15%), in
    ``LYAPUNOV_SEGMENTS`` independent segments on as many cores, at the tolerances of
    :func:`lyapunov_settings` (``lyapunov`` gains ``wall_s``, ``rtol`` and ``atol``)."""
    attractor = classify(ds, lyapunov=lyapunov)
    run = None
    exact_jacobian = not params_of(ds).has_fields  # flows, gravity: the stepper's Jacobian is banded, not exact
    if lyapunov is None and compute_lyapunov and attractor.aperiodic and exact_jacobian:
        start = time.perf_counter()
        settings = lyapunov_settings(settings_of(ds))
        lyapunov = tangent_lyapunov(ds, lyapunov_t, settings=settings, segments=LYAPUNOV_SEGMENTS)
        run = {"wall_s": time.perf_counter() - start, "rtol": settings.rtol, "atol": settings.atol}
        attractor = classify(ds, lyapunov=lyapunov)
    p = attractor.period
    q = None if p is None or p.frame_period is None else round(p.frame_period / p.period)
    out = {
        "classification": attractor.classification,
        "classification_reason": attractor.reason,
        "classification_paper": paper_classification(ds),
        "period": None if p is None else p.period,
        "period_error": None if p is None else p.error,
        "frame_period": None if p is None else p.frame_period,
        "frame_period_error": None if q is None else q * p.error,
        "amplitude": attractor.amplitude,
        "lyapunov": None if lyapunov is None else lyapunov.as_dict(),
    }
    if run is not None:
        out["lyapunov"].update(run)
    return out
