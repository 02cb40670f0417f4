"""Worked examples: steering the rod by activity that varies in time and along it (issue #9).

Each example is one function returning a small frozen dataclass of measured numbers (units: the
paper's, L = kR_perp = gT = 1, times in T):

- :func:`ramp_tracking`: a slow ramp of alpha(t) down across alpha_c from a swimming U-shape;
  the speed at the instantaneous alpha against the steady U branch (lag ~ 1 / ramp time).
- :func:`pulse_turns`: a transient pulse of beta(t) turns the swimming U-shape; the turn angle
  of its centre-of-mass velocity against the pulse strength.
- :func:`attractor_switching` and :func:`hopf_sweeps`: at beta = 5, alpha(t) switched across the
  Hopf point moves the rod from the straight fixed point to the limit cycle and back; up- and
  down-sweeps in alpha tell whether the Hopf bifurcation is subcritical (hysteresis).
- :func:`half_rod_threshold`: alpha(u) confined to one half of the rod; its threshold A_c from
  :mod:`shapeflow.solve.stability_profiles` against simulated growth and decay rates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy.optimize import brentq

from shapeflow.analysis.reconstruct import centre_of_mass_velocity, reconstruct_dataset
from shapeflow.io.runfile import grid_of
from shapeflow.model import initial
from shapeflow.model.grid import Grid, rod_mean
from shapeflow.model.initial import pack
from shapeflow.model.params import Params
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve import stability
from shapeflow.solve.simulate import simulate
from shapeflow.solve.stability_profiles import (
    profile_modes,
    profile_spectrum,
    profile_threshold,
)

#: A run counts as settled on a steady shape when its speed changes by less than this (relative)
#: over the last tenth of the run.
SETTLE_RTOL = 1e-8
#: Time window [T] at the end of a run or phase over which an oscillation amplitude is taken.
AMPLITUDE_WINDOW = 0.05


# ----------------------------------------------------------------------------
# Observables and fits shared by the examples
# ----------------------------------------------------------------------------


def rod_speed(ds: xr.Dataset) -> np.ndarray:
    """The rod's speed (t,) [L/T] at every saved time (:func:`shapeflow.model.grid.mean_speed`, as
    ``speed_mean`` of the summary and ``speed`` of :mod:`shapeflow.solve.steady`)."""
    return rod_mean(np.linalg.norm(ds["v"].values, axis=-1), grid_of(ds).weights)


def kappa_bar(ds: xr.Dataset) -> np.ndarray:
    """Total curvature int kappa du (t,) [1]."""
    return grid_of(ds).integrate(ds["kappa"].values, axis=1)


def curvature_norm(ds: xr.Dataset) -> np.ndarray:
    """L2 norm of the bending curvature, sqrt(int Pi2^2 + Pi3^2 du) (t,) [1/sqrt(L)]."""
    return np.sqrt(grid_of(ds).integrate(ds["kappa"].values ** 2, axis=1))


def amplitude(ds: xr.Dataset, t_end: float | None = None, window: float = AMPLITUDE_WINDOW) -> float:
    """max kappa_bar over t in (t_end - window, t_end] (default: the run's end): zero on the straight
    rod, the oscillation's peak on a limit cycle. A largest saved value inside the window is refined
    by the parabola through it and its neighbours."""
    t = ds["t"].values
    t_end = t[-1] if t_end is None else t_end
    k = kappa_bar(ds)[(t > t_end - window) & (t <= t_end)]
    i = int(np.argmax(k))
    if i in (0, k.size - 1):
        return float(k[i])
    left, mid, right = k[i - 1 : i + 2]
    curvature = left - 2.0 * mid + right
    return float(mid - (right - left) ** 2 / (8.0 * curvature)) if curvature < 0 else float(mid)


def growth_rate(t: np.ndarray, norm: np.ndarray) -> float:
    """Least-squares slope of log(norm) against t [1/T]: the rate of a pure exponential."""
    return float(np.polyfit(t, np.log(norm), 1)[0])


def damped_oscillation(t: np.ndarray, X: np.ndarray) -> complex:
    """zeta = sigma + i omega [1/T] of X (m, p) ~ Re(c e^{zeta t}), sampled at uniform t (m,):
    second-order linear prediction x_{k+2} = a x_{k+1} + b x_k by least squares over all p
    signals, zeta = log(z) / dt for the root z of z^2 - a z - b with Im z >= 0."""
    dt = t[1] - t[0]
    lhs = np.column_stack([X[1:-1].ravel(), X[:-2].ravel()])
    a, b = np.linalg.lstsq(lhs, X[2:].ravel(), rcond=None)[0]
    z = np.roots([1.0, -a, -b]).astype(complex)
    return complex(np.log(z[np.argmax(z.imag)]) / dt)


def settle(params: Params, grid: Grid, y0: np.ndarray | None = None, t_end: float = 1.0) -> xr.Dataset:
    """A run at fixed ``params`` from y0 (default: the paper's initial condition) that has reached a
    steady shape (speed settled to SETTLE_RTOL over its last tenth); RuntimeError if it has not."""
    ds = simulate(params, t_end, n_out=10, grid=grid, y0=y0)
    speed = rod_speed(ds)
    if abs(speed[-1] - speed[-2]) > SETTLE_RTOL * abs(speed[-1]):
        raise RuntimeError(f"not steady after t = {t_end:g}: speed {speed[-2]:.10g} -> {speed[-1]:.10g}")
    return ds


# ----------------------------------------------------------------------------
# 1. A slow ramp of alpha(t) traces the steady U branch
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class RampTracking:
    """Speed during ramps of alpha(t) against the steady U branch.

    alphas (m,): where they are compared; branch_speed (m,) [L/T]: the steady U-shape's speed
    there (simulated to steady state); ramp_times (r,) [T]; ramp_speed (r, m) [L/T]: speed when
    alpha(t) passes each alpha; error (r,): max over alphas of |ramp_speed / branch_speed - 1|.
    """

    alphas: np.ndarray
    branch_speed: np.ndarray
    ramp_times: np.ndarray
    ramp_speed: np.ndarray
    error: np.ndarray


def ramp_expression(start: float, end: float, duration: float) -> str:
    """alpha(t) going linearly from ``start`` to ``end`` over t in [0, duration] [T]."""
    start, end, duration = float(start), float(end), float(duration)
    return f"{start!r} + {end - start!r}*ramp(t, 0, {duration!r})"


def ramp_tracking(
    ramp_times: tuple[float, ...] = (0.25, 1.0, 4.0),
    alpha_start: float = 70.0,
    alpha_end: float = 30.0,
    alphas: tuple[float, ...] = (45.0, 50.0, 55.0, 60.0, 65.0),
    n: int = 100,
    n_out: int = 400,
) -> RampTracking:
    """From the steady U-shape at alpha_start, alpha(t) ramps linearly to alpha_end (below
    alpha_c = 4 pi^2, where the rod straightens) over each ramp time. The branch is followed
    downwards by relaxing each steady shape from the one above."""
    grid = Grid(n)
    alphas = np.sort(np.asarray(alphas, float))[::-1]
    start = settle(Params(alpha=alpha_start), grid)
    branch, state = [], start["state"].values
    for alpha in alphas:
        ds = settle(Params(alpha=alpha), grid, state, t_end=0.5)
        branch.append(rod_speed(ds)[-1])
        state = ds["state"].values
    speeds = []
    for duration in ramp_times:
        profile = {"alpha": ramp_expression(alpha_start, alpha_end, duration)}
        ds = simulate(
            Params(alpha=alpha_start), duration, n_out=n_out, grid=grid, y0=start["state"].values, profiles=profile
        )
        alpha_t = ds["profile_alpha"].values[:, 0]
        speeds.append(np.interp(alphas, alpha_t[::-1], rod_speed(ds)[::-1]))
    speeds, branch = np.array(speeds), np.array(branch)
    return RampTracking(
        alphas, branch, np.asarray(ramp_times, float), speeds, np.max(np.abs(speeds / branch - 1), axis=1)
    )


# ----------------------------------------------------------------------------
# 2. A pulse of beta(t) turns the swimming U-shape
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PulseTurns:
    """Turns of a swimming U-shape by pulses beta(t) = (2 S / w) sin^2(pi (t - t0) / w) on [t0, t0 + w].

    strengths (m,): S = int beta dt [kR_perp T / L]; angles (m,) [rad]: signed turn of the
    centre-of-mass velocity from before the pulse to the end of the run, about the U's binormal
    (unwrapped through the run); speed_before, speed_after (m,) [L/T]: |centre-of-mass velocity|.
    """

    strengths: np.ndarray
    angles: np.ndarray
    speed_before: np.ndarray
    speed_after: np.ndarray


def pulse_expression(strength: float, start: float, width: float) -> str:
    """beta(t): a sin^2 pulse on [start, start + width] [T] of integral ``strength``."""
    start, width = float(start), float(width)
    peak, end = 2.0 * float(strength) / width, start + width
    return f"{peak!r}*step(t - {start!r})*step({end!r} - t)*sin(pi*(t - {start!r})/{width!r})**2"


def _binormal(ds: xr.Dataset) -> np.ndarray:
    """Unit binormal (3,) (lab) of the planar rod at the first saved time and mid-rod: Pi2 e2 + Pi3 e3."""
    mid = ds.sizes["u"] // 2
    frames = ds["frames"].isel(t=0, u=mid).values  # (director, xyz)
    Pi = ds["Pi"].isel(t=0, u=mid).values
    b = Pi[1] * frames[1] + Pi[2] * frames[2]
    return b / np.linalg.norm(b)


def turn(ds: xr.Dataset, before: float, after: float) -> tuple[float, float, float]:
    """(angle [rad], speed before, speed after [L/T]) of the centre-of-mass velocity of a planar
    swimmer: its mean over the saved times 0 < t < before against its direction through the run
    (signed about the binormal, unwrapped), taken as the mean angle over t > after."""
    ds = ds if "r" in ds else reconstruct_dataset(ds)
    t = ds["t"].values
    V = centre_of_mass_velocity(ds).values
    v0 = V[(t > 0) & (t < before)].mean(axis=0)
    b = _binormal(ds)
    angle = np.unwrap(np.arctan2(np.cross(v0, V) @ b, V @ v0))
    late = t > after
    return float(angle[late].mean()), float(np.linalg.norm(v0)), float(np.linalg.norm(V[late].mean(axis=0)))


def pulse_turns(
    strengths: tuple[float, ...] = (-0.02, -0.01, -0.005, 0.005, 0.01, 0.02),
    alpha: float = 50.0,
    start: float = 0.1,
    width: float = 0.1,
    t_end: float = 0.8,
    n: int = 100,
    n_out: int = 800,
    settings: SolverSettings | None = None,
) -> PulseTurns:
    """The swimming U-shape at ``alpha`` (settled from the paper's initial condition) gets one beta
    pulse per strength; the turn is measured once it swims straight again (last 0.1 T)."""
    grid = Grid(n)
    swimmer = settle(Params(alpha=alpha), grid)["state"].values
    rows = []
    for strength in strengths:
        ds = simulate(
            Params(alpha=alpha), t_end, n_out=n_out, grid=grid, y0=swimmer, settings=settings,
            profiles={"beta": pulse_expression(strength, start, width)},
        )  # fmt: skip
        rows.append(turn(ds, start, t_end - 0.1))
    angle, before, after = np.array(rows).T
    return PulseTurns(np.asarray(strengths, float), angle, before, after)


# ----------------------------------------------------------------------------
# 3. Switching between the straight rod and the limit cycle at beta = 5
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class AttractorSwitching:
    """alpha(t) = alpha_low, then alpha_high, then alpha_low again (phases ending at phase_ends (3,) [T])
    at fixed beta, from the paper's initial condition.

    amplitude (3,): max kappa_bar over the last AMPLITUDE_WINDOW (at most half) of each phase;
    cycle_amplitude: the same at fixed alpha_high after as long a run (the limit cycle);
    zeta_low, zeta_high: the straight rod's leading eigenvalue [1/T] at alpha_low, alpha_high on
    the slow manifold; zeta_low_full, zeta_high_full: the same for the full model on the run's grid;
    growth, decay: sigma + i omega [1/T] of the oscillation in the linear stages of phase 2
    (growing) and phase 3 (dying out), fitted by :func:`damped_oscillation`.
    """

    beta: float
    alpha_low: float
    alpha_high: float
    phase_ends: np.ndarray
    amplitude: np.ndarray
    cycle_amplitude: float
    zeta_low: complex
    zeta_high: complex
    zeta_low_full: complex
    zeta_high_full: complex
    growth: complex
    decay: complex


def switch_expression(low: float, high: float, on: float, off: float, rise: float) -> str:
    """alpha(t): ``low``, ramped to ``high`` over [on, on + rise] and back over [off, off + rise] [T]."""
    low, high, on, off, rise = (float(x) for x in (low, high, on, off, rise))
    return f"{low!r} + {high - low!r}*(ramp(t, {on!r}, {on + rise!r}) - ramp(t, {off!r}, {off + rise!r}))"


#: The linear stage of an exponential: curvature norms between these [1/sqrt(L)].
LINEAR_STAGE = (1e-4, 1e-2)


def attractor_switching(
    beta: float = 5.0,
    alpha_low: float = 80.0,
    alpha_high: float = 100.0,
    phases: tuple[float, float, float] = (0.02, 0.3, 0.15),
    rise: float = 0.002,
    n: int = 100,
    dt_out: float = 2e-4,
) -> AttractorSwitching:
    """Switch alpha(t) below, above and below the Hopf point alpha_H(beta) (each switch a linear
    ramp of duration ``rise``); the tight atol resolves the linear stages."""
    grid = Grid(n)
    settings = SolverSettings(atol=1e-13)
    ends = np.cumsum(phases)
    params = Params(alpha=alpha_low, beta=beta)
    profile = {"alpha": switch_expression(alpha_low, alpha_high, ends[0], ends[1], rise)}
    ds = simulate(params, float(ends[-1]), dt_out=dt_out, grid=grid, settings=settings, profiles=profile)
    cycle = simulate(params.replace(alpha=alpha_high), float(phases[1]), dt_out=dt_out, grid=grid, settings=settings)
    t, norm, Pi2 = ds["t"].values, curvature_norm(ds), ds["Pi"].values[:, :, 1]
    linear = (norm > LINEAR_STAGE[0]) & (norm < LINEAR_STAGE[1])
    rising = linear & (t > ends[0] + rise) & (t < ends[1])
    falling = linear & (t > ends[1] + rise)
    slow = [complex(stability.spectrum(beta, alpha)[0]) for alpha in (alpha_low, alpha_high)]
    full = [
        complex(stability.full_model_slow_eigenvalues(params.replace(alpha=alpha), grid, k=2)[0])
        for alpha in (alpha_low, alpha_high)
    ]
    windows = np.minimum(AMPLITUDE_WINDOW, 0.5 * np.asarray(phases, float))
    return AttractorSwitching(
        beta, alpha_low, alpha_high, ends,
        np.array([amplitude(ds, end, window) for end, window in zip(ends, windows, strict=True)]), amplitude(cycle),
        *slow, *full,
        damped_oscillation(t[rising], Pi2[rising]), damped_oscillation(t[falling], Pi2[falling]),
    )  # fmt: skip


@dataclass(frozen=True)
class HopfSweeps:
    """Quasi-static sweeps of alpha up and down through the Hopf point at fixed beta.

    alphas (m,) ascending; up, down (m,): the amplitude (max kappa_bar over the last
    AMPLITUDE_WINDOW of each step) on the upward and the downward sweep; hopf_alpha: the
    slow-manifold Hopf point; hopf_alpha_full: the full model's on the sweeps' grid; onset: where
    amplitude^2, linear in alpha through the two lowest alphas above hopf_alpha on the down-sweep,
    extrapolates to zero; hysteresis: max |up - down| / max(down), ~0 for a supercritical Hopf
    bifurcation, O(1) on a subcritical one's bistable range.
    """

    beta: float
    alphas: np.ndarray
    up: np.ndarray
    down: np.ndarray
    hopf_alpha: float
    hopf_alpha_full: float
    onset: float
    hysteresis: float


def _sweep(
    params: Params, alphas: np.ndarray, y: np.ndarray, seed: np.ndarray, step_time: float, dt_out: float, grid: Grid
) -> tuple[np.ndarray, np.ndarray]:
    """Amplitudes (m,) along ``alphas``, each step run for step_time from the previous step's end
    plus ``seed`` (a small kick, so that an unstable state is left); and the final state."""
    out = []
    for alpha in alphas:
        ds = simulate(params.replace(alpha=float(alpha)), step_time, dt_out=dt_out, grid=grid, y0=y + seed)
        out.append(amplitude(ds))
        y = ds["state"].values
    return np.array(out), y


def hopf_sweeps(
    beta: float = 5.0,
    alphas: tuple[float, ...] = (86.0, 87.0, 89.0, 90.0, 92.0),
    step_time: float = 0.6,
    kick: float = initial.EPS0,
    n: int = 100,
    dt_out: float = 1e-3,
) -> HopfSweeps:
    """Up from the straight rod, then down from the limit cycle reached at the top: each step held
    for step_time at fixed alpha (long against 1 / |Re zeta| there) and kicked by the paper's
    perturbation of amplitude ``kick`` at its start. The alphas must straddle the Hopf point."""
    grid = Grid(n)
    alphas = np.sort(np.asarray(alphas, float))
    params = Params(beta=beta)
    seed = initial.paper(grid, kick)
    up, top = _sweep(params, alphas, np.zeros(grid.n_unknowns), seed, step_time, dt_out, grid)
    down = _sweep(params, alphas[::-1], top, seed, step_time, dt_out, grid)[0][::-1]
    hopf = stability.hopf_point(beta).alpha
    above = np.flatnonzero(alphas > hopf)
    hopf_full = brentq(
        lambda a: stability.full_model_slow_eigenvalues(params.replace(alpha=a), grid, k=2)[0].real,
        alphas[above[0] - 1], alphas[above[0]], xtol=1e-10,
    )  # fmt: skip
    slope, intercept = np.polyfit(alphas[above[:2]], down[above[:2]] ** 2, 1)
    hysteresis = float(np.max(np.abs(up - down)) / down.max())
    return HopfSweeps(beta, alphas, up, down, hopf, float(hopf_full), float(-intercept / slope), hysteresis)


# ----------------------------------------------------------------------------
# 4. Activity on half of the rod: threshold against simulation
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class HalfRodThreshold:
    """alpha(u) = A (1 + tanh((u - L/2) / (width L))) / 2: active on the half u > L/2.

    threshold: A_c (slow manifold, this profile); step_threshold: A_c for the sharp A step(u - L/2);
    amplitudes (m,): the A simulated; predicted (m,): leading eigenvalue [1/T] there (slow manifold);
    simulated (m,): growth rate [1/T] of the curvature norm in the full model (grid of n intervals),
    started on the predicted mode; relative_error (m,) = |simulated / predicted - 1|.
    """

    width: float
    threshold: float
    step_threshold: float
    amplitudes: np.ndarray
    predicted: np.ndarray
    simulated: np.ndarray
    relative_error: np.ndarray


def half_rod_expression(amplitude: float, width: float) -> str:
    """alpha(u) on the half u > L/2, smoothed over ``width`` L."""
    return f"{float(amplitude)!r}*(1 + tanh((u - L/2)/({float(width)!r}*L)))/2"


def simulated_rate(profiles: dict[str, str], grid: Grid, t_end: float, eps0: float = 1e-4, skip: float = 0.2) -> float:
    """Growth rate [1/T] of the curvature norm, from the straight rod perturbed along the leading
    slow-manifold mode (amplitude eps0 in Pi2), fitted over t > skip t_end (fast modes gone)."""
    mode = profile_modes(profiles, grid.u).Pi[:, 0].real
    Pi = np.zeros((grid.n + 1, 3))
    Pi[:, 1] = eps0 * mode
    h = np.zeros_like(Pi)
    h[:, 0] = 1.0
    ds = simulate(Params(), t_end, n_out=100, grid=grid, y0=pack(h, Pi, grid), profiles=profiles)
    t = ds["t"].values
    return growth_rate(t[t > skip * t_end], curvature_norm(ds)[t > skip * t_end])


def half_rod_threshold(
    width: float = 0.05, factors: tuple[float, ...] = (0.9, 1.1), n: int = 200, e_folds: float = 3.0
) -> HalfRodThreshold:
    """A_c by :func:`shapeflow.solve.stability_profiles.profile_threshold`, then simulations at A = factor A_c,
    each for ``e_folds`` e-foldings of the predicted rate."""
    lo, hi = stability.alpha_threshold(1), 4.0 * stability.alpha_threshold(1)  # half the rod: A_c > alpha_c
    smooth = profile_threshold(lambda A: {"alpha": half_rod_expression(A, width)}, lo, hi)
    step = profile_threshold(lambda A: {"alpha": f"{float(A)!r}*step(u - L/2)"}, lo, hi)
    grid = Grid(n)
    amplitudes = smooth.amplitude * np.asarray(factors, float)
    predicted, simulated = [], []
    for A in amplitudes:
        profiles = {"alpha": half_rod_expression(A, width)}
        zeta = profile_spectrum(profiles, k=1)[0].real
        predicted.append(zeta)
        simulated.append(simulated_rate(profiles, grid, e_folds / abs(zeta)))
    predicted, simulated = np.array(predicted), np.array(simulated)
    return HalfRodThreshold(
        width, smooth.amplitude, step.amplitude, amplitudes, predicted, simulated, np.abs(simulated / predicted - 1)
    )
