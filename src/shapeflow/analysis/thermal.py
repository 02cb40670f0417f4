"""Observables of thermal runs (docs/theory.md, "Thermal fluctuations"): equipartition per
field, tangent correlation and persistence length from the reconstructed frames, and the
diffusion of the rod's rigid motion from the first cell's stored pose."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from shapeflow.io.runfile import grid_of
from shapeflow.model.grid import Grid
from shapeflow.model.noise import FIELDS, elastic_energies
from shapeflow.model.params import ParameterError
from shapeflow.numerics.se3 import so3_exp

#: Degrees of freedom per interior node of each elastic field.
DOF = {"bending": 2, "twist": 1, "stretch": 1, "shear": 2}


def equipartition(mean_energy: dict[str, tuple[float, float]], grid: Grid, temperature: float) -> dict[str, tuple[float, float]]:
    """Mean energy per field over its equipartition value (dof (N-1) kB T / 2), with the error
    scaled alike: {field: (ratio, error)} from ``BrownianRun.mean_energy()``."""
    out = {}
    for field in FIELDS:
        mean, err = mean_energy[field]
        unit = DOF[field] * grid.n_interior * temperature / 2
        out[field] = (mean / unit, err / unit)
    return out


def field_energy_ratios(states: np.ndarray, coef: np.ndarray, grid: Grid, temperature: float) -> np.ndarray:
    """Elastic energy per field of each state over its equipartition value dof (N-1) kB T / 2,
    (n, 4) in the order of :data:`shapeflow.model.noise.FIELDS`, for states (n, 6 (N-1)) and the
    node coefficients ``coef`` (``Params.coefficients(N + 1)``)."""
    out = np.empty((len(states), 4))
    for i, y in enumerate(states):
        elastic_energies(y, coef, grid.dn, out[i])
    return out / (np.array([DOF[f] for f in FIELDS]) * grid.n_interior * temperature / 2)


def tangent_correlation(states: np.ndarray, grid: Grid, max_lag: int) -> np.ndarray:
    """<e1(u_i) . e1(u_i + lag du)> (max_lag + 1,) over the states (n, 6 (N-1)) and all start
    nodes of a uniform grid, frames by the Lie-Euler product e_(j+1) = e_j exp(hat(Pi_j) du)."""
    n = grid.n
    corr = np.zeros(max_lag + 1)
    for y in states:
        Pi = np.zeros((n + 1, 3))
        Pi[1:-1] = y.reshape(n - 1, 6)[:, 3:]
        R = np.empty((n + 1, 3, 3))
        R[0] = np.eye(3)
        steps = so3_exp(Pi[:-1] * grid.dm[:, None])
        for j in range(n):
            R[j + 1] = R[j] @ steps[j]
        t = R[:, :, 0]  # e1 in the lab
        for lag in range(max_lag + 1):
            corr[lag] += np.mean(np.sum(t[: n + 1 - lag] * t[lag:], axis=1))
    return corr / len(states)


def persistence_length(corr: np.ndarray, du: float) -> float:
    """l_p [L] of the least-squares fit of log corr[lag] = -lag du / l_p (lags >= 1)."""
    s = np.arange(1, corr.size) * du
    return float(-np.sum(s * s) / np.sum(s * np.log(corr[1:])))


def midpoint_chain(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    """Positions r (t, N, 3) [L] and frames Q (t, N, 3, 3) (columns e1, e2, e3, lab components) of
    the N cell midpoints of a thermal run, from the first cell's stored pose (``cell_position``,
    ``cell_frame``) and the node strains between midpoints, as the scheme's kinematics has them:
    Q_{k+1/2} = Q_{k-1/2} exp(hat(Pi_k) dn_k), r_{k+1/2} = r_{k-1/2} + Q_{k-1/2} exp(hat(Pi_k) dn_k / 2) h_k dn_k."""
    grid = grid_of(ds)
    h, Pi = ds["h"].values, ds["Pi"].values
    Q = np.empty((ds.sizes["t"], grid.n, 3, 3))
    r = np.empty((ds.sizes["t"], grid.n, 3))
    Q[:, 0] = np.swapaxes(ds["cell_frame"].values, 1, 2)
    r[:, 0] = ds["cell_position"].values
    for k in range(1, grid.n):
        width = grid.dn[k - 1]
        half = Q[:, k - 1] @ so3_exp(0.5 * width * Pi[:, k])
        r[:, k] = r[:, k - 1] + width * np.einsum("tab,tb->ta", half, h[:, k])
        Q[:, k] = half @ so3_exp(0.5 * width * Pi[:, k])
    return r, Q


def rigid_diffusion(ds: xr.Dataset, lag: float, blocks: int = 10) -> dict[str, tuple[float, float]]:
    """Diffusion of a thermal run's rigid motion over ``lag`` [T] (a multiple of the frame
    spacing), each with the standard error of ``blocks`` block means: ``translation`` D [L^2/T]
    of the centre of mass (midpoints weighted by the cell widths; <|dr|^2> = 6 D lag), split into
    ``translation_parallel`` and ``translation_perpendicular`` along and across the end-to-end
    direction n at the start of each lag (<(dr . n)^2> = 2 D_par lag, the rest 4 D_perp lag; lags
    far below 1 / D_r), and ``rotation`` D_r [1/T] of n (<n(0) . n(lag)> = exp(-2 D_r lag)).
    Expected for a stiff, nearly straight rod: D_par = kB T / (g_par L), D_perp = kB T / (gT L)
    (g_par = drag_ratio gT), D = (D_par + 2 D_perp) / 3, D_r = 12 kB T / (gT L^3) (docs/theory.md,
    "Thermal fluctuations")."""
    t = ds["t"].values
    s = int(round(lag / (t[1] - t[0])))
    if s < 1 or s >= t.size // (2 * blocks):
        raise ParameterError(f"lag={lag} must be between the frame spacing {t[1] - t[0]:g} and 1/{2 * blocks} of the run")
    r, _ = midpoint_chain(ds)
    dm = grid_of(ds).dm
    com = np.einsum("tka,k->ta", r, dm) / dm.sum()
    n = r[:, -1] - r[:, 0]
    n /= np.linalg.norm(n, axis=1)[:, None]
    dr = com[s:] - com[:-s]
    along = np.sum(dr * n[:-s], axis=1) ** 2
    across = np.sum(dr**2, axis=1) - along
    corr = np.sum(n[s:] * n[:-s], axis=1)
    out = {}
    translations = (("translation", (along + across) / (6.0 * lag)), ("translation_parallel", along / (2.0 * lag)),
                    ("translation_perpendicular", across / (4.0 * lag)))  # fmt: skip
    for name, samples, estimate in (*((k, v, np.mean) for k, v in translations), ("rotation", corr, lambda c: -np.log(np.mean(c)) / (2.0 * lag))):
        parts = [estimate(b) for b in np.array_split(samples, blocks)]
        out[name] = (float(estimate(samples)), float(np.std(parts, ddof=1) / np.sqrt(blocks)))
    return out


# ----------------------------------------------------------------------------
# Run-level statistics: equipartition, persistence length, active-rod distributions (issue 17)
# ----------------------------------------------------------------------------

#: Fraction of a thermal run's frames dropped as burn-in by the statistics below.
BURN_IN = 0.2
#: The lag of the speed and rotation-rate samples, in crossover times tau_c = 6 D / v^2 of the
#: centre of mass's displacement fit: below tau_c diffusion dominates the displacement; at
#: 100 tau_c the mean of |dr| / lag exceeds v by only ~ tau_c / (2 lag) = 0.5%.
LAG_CROSSOVERS = 100.0
#: The shortest lag, in crossover times, at which a distribution of |x(t + lag) - x(t)| / lag
#: measures the drift (its mean exceeds it by ~ tau_c / (2 lag) = 5%); below it diffusion
#: dominates the samples, which then say nothing of the speed or rotation rate.
MIN_LAG_CROSSOVERS = 10.0
#: Frame lags of the drift and diffusion fits (and the longest default lag of the samples).
FIT_LAGS = 10
#: Quantiles reported for each distribution.
QUANTILES = (0.05, 0.5, 0.95)
#: Largest rotation of the midpoint chain between saved frames [rad] that is tracked unaliased.
MAX_FRAME_TURN = np.pi / 2


def _frames_after(ds: xr.Dataset, burn_in: float) -> xr.Dataset:
    return ds.isel(t=slice(int(burn_in * ds.sizes["t"]), None))


def run_equipartition(ds: xr.Dataset, burn_in: float = BURN_IN) -> dict[str, tuple[float, float]] | None:
    """:func:`equipartition` of a thermal run file's stored energies (frames after ``burn_in``,
    the first frame being the initial state, with no step), errors from up to 20 block means;
    None below 8 frames."""
    from shapeflow.solve.brownian import mean_energy

    energies = ds["energy"].values[1:]
    blocks = min(20, len(energies) // 4)
    if blocks < 2:
        return None
    temperature = float(ds.attrs["param_temperature"])
    return equipartition(mean_energy(energies, burn_in, blocks), grid_of(ds), temperature)


def run_persistence_length(
    ds: xr.Dataset, burn_in: float = BURN_IN, max_frames: int = 400, blocks: int = 10
) -> tuple[float, float | None]:
    """l_p [L] of a thermal run's frames after ``burn_in`` (at most ``max_frames`` of them, evenly
    picked): :func:`persistence_length` of :func:`tangent_correlation` up to half the rod, and its
    standard error from the l_p of ``blocks`` consecutive blocks of those frames (None below
    4 frames a block). Defined for a passive rod on a uniform grid (exp(-s / l_p) is its
    equilibrium law)."""
    from shapeflow.model.initial import pack

    grid = grid_of(ds)
    if grid.spacing != "uniform":
        raise ParameterError(f"the persistence length needs a uniform grid; this run's is {grid.spacing}")
    sel = _frames_after(ds, burn_in)
    picked = np.unique(np.linspace(0, sel.sizes["t"] - 1, max_frames).round().astype(int))
    h, Pi = sel["h"].values[picked], sel["Pi"].values[picked]
    states = np.array([pack(h[k], Pi[k], grid) for k in range(picked.size)])

    def fit(part: np.ndarray) -> float:
        return persistence_length(tangent_correlation(part, grid, grid.n // 2), float(grid.dm[0]))

    if len(states) < 4 * blocks:
        return fit(states), None
    parts = [fit(part) for part in np.array_split(states, blocks)]
    return fit(states), float(np.std(parts, ddof=1) / np.sqrt(blocks))


def rigid_path(ds: xr.Dataset, burn_in: float = BURN_IN) -> tuple[np.ndarray, np.ndarray, float]:
    """The rigid motion of a thermal run over its frames after ``burn_in``, from the pose the
    stepper carries (:func:`midpoint_chain`): the centre of mass c (m, 3) [L] (midpoints weighted
    by the cell widths), the accumulated rotation theta (m, 3) [rad], theta_0 = 0 and
    theta_(j+1) = theta_j + log Q_j, Q_j the rotation best mapping frame j's centred midpoint chain
    onto frame j+1's (Kabsch; the centreline only: the thermal spin of the frames about the rod,
    of diffusivity kB T / (gR L), would alias between frames), and the largest turn |log Q_j| [rad]
    (theta is unaliased only when it is below :data:`MAX_FRAME_TURN`)."""
    from shapeflow.analysis.reconstruct import _kabsch
    from shapeflow.numerics.se3 import so3_log

    sel = _frames_after(ds, burn_in)
    r, Q = midpoint_chain(sel)
    dm = grid_of(ds).dm
    w = dm / dm.sum()
    e = np.swapaxes(Q, -1, -2)  # (t, cell, director, xyz); weight 0: not used
    turns = np.array([so3_log(_kabsch(w, r[j], e[j], r[j + 1], e[j + 1], 0.0)) for j in range(len(r) - 1)])
    theta = np.vstack([np.zeros((1, 3)), np.cumsum(turns, axis=0)])
    return np.einsum("tka,k->ta", r, w), theta, float(np.max(np.linalg.norm(turns, axis=-1), initial=0.0))


def displacement_fit(x: np.ndarray, dt: float, max_lag: int) -> tuple[float, float]:
    """The fit <|x(t + tau) - x(t)|^2> = a^2 tau^2 + b tau over the lags tau = dt .. max_lag dt of
    the path x (m, d) (each lag's mean square weighted by its inverse: relative residuals):
    (a, b), a = 0 where the fitted a^2 is not positive. For a centre of mass moving at speed v
    with diffusion D: a = v, b = 6 D."""
    lags = np.arange(1, max_lag + 1)
    msd = np.array([np.mean(np.sum((x[k:] - x[:-k]) ** 2, axis=1)) for k in lags])
    tau = lags * dt
    (a2, b), *_ = np.linalg.lstsq(np.column_stack([tau**2, tau]) / msd[:, None], np.ones_like(msd), rcond=None)
    return float(np.sqrt(a2)) if a2 > 0.0 else 0.0, float(b)


def _distribution(name: str, samples: np.ndarray) -> dict[str, object]:
    return {f"{name}_mean": float(np.mean(samples)), f"{name}_std": float(np.std(samples)),
            f"{name}_quantiles": [float(q) for q in np.quantile(samples, QUANTILES)]}  # fmt: skip


def _drift_distribution(name: str, path: np.ndarray, s: int, dt: float, rate: float, b: float, unit: str) -> dict[str, object]:
    """:func:`_distribution` of |path(t + s dt) - path(t)| / (s dt) for a path (m, 3) of fitted drift
    ``rate`` and diffusion <|dx|^2> ~ b tau; its entries None, with ``{name}_note``, where the lag
    is below :data:`MIN_LAG_CROSSOVERS` crossovers b / rate^2 (diffusion dominates the samples)."""
    lag, crossover = s * dt, b / rate**2 if rate > 0.0 else math.inf
    if lag < MIN_LAG_CROSSOVERS * crossover:
        note = (f"diffusion dominates the displacement over the lag {lag:.3g} T (crossover {crossover:.3g} T; "
                f"{MIN_LAG_CROSSOVERS:g} are needed): the {name} distribution is not resolved; the drift fit is "
                f"{rate:.3g} {unit} (save frames further apart with --dt-out, or run longer)")  # fmt: skip
        return dict.fromkeys((f"{name}_mean", f"{name}_std", f"{name}_quantiles")) | {f"{name}_note": note}
    return _distribution(name, np.linalg.norm(path[s:] - path[:-s], axis=1) / lag)


def active_statistics(ds: xr.Dataset, lag: float | None = None, burn_in: float = BURN_IN) -> dict[str, object]:
    """Speed, rotation rate and curvature of a thermal (active) run over its frames after
    ``burn_in`` (its stored v, Omega are the drift at noisy states, not velocities; these come
    from the carried pose, :func:`rigid_path`).

    Fits of the mean squares over the first :data:`FIT_LAGS` frame lags (:func:`displacement_fit`;
    short against the rod's reorientation, which would bend v^2 tau^2 down): ``speed_fit``
    [L/T] and ``translational_diffusion`` D [L^2/T] of the centre of mass (D is resolved only
    where the frame spacing is not far above the crossover), their crossover ``crossover`` =
    6 D / v^2 [T] (inf without drift), ``rotation_rate_fit`` [1/T] and
    ``rotational_diffusion_trace`` (the sum of the three principal rotational diffusivities of
    the centreline [1/T]). Distributions (``*_mean``, ``*_std``, ``*_quantiles`` at
    :data:`QUANTILES`) of the sliding samples over ``lag`` [T] (default: :data:`LAG_CROSSOVERS`
    crossovers, rounded to whole frames, within 1 and :data:`FIT_LAGS` frames): ``speed`` =
    |c(t + lag) - c(t)| / lag [L/T], ``rotation_rate`` = |theta(t + lag) - theta(t)| / lag [1/T],
    and per frame ``kappa_bar`` = int kappa du [1] (the mean curvature times L); the speed and
    rotation entries are None, with ``speed_note`` / ``rotation_rate_note``, where the lag is below
    :data:`MIN_LAG_CROSSOVERS` of their crossovers (a rod that does not swim or turn measurably:
    its samples would be diffusion, |dx| / lag ~ sqrt(b / lag)). Also ``lag`` [T],
    ``frames``; the rotation entries are None, with ``rotation_note``, when the centreline turns
    more than :data:`MAX_FRAME_TURN` between frames (a nearly straight rod, or too few frames)."""
    t = ds["t"].values
    dt = float(t[1] - t[0])
    com, theta, turn = rigid_path(ds, burn_in)
    max_lag = min(FIT_LAGS, len(com) // 10)
    if max_lag < 2:
        raise ParameterError(f"{len(com)} frames after the burn-in are too few for the active-rod statistics (20 at least)")
    v, b = displacement_fit(com, dt, max_lag)
    crossover = b / v**2 if v > 0.0 else math.inf  # 6 D / v^2
    if lag is None:
        s = int(np.clip(round(LAG_CROSSOVERS * crossover / dt) if math.isfinite(crossover) else max_lag, 1, max_lag))
    else:
        s = int(round(lag / dt))
        if not 1 <= s <= len(com) // 10:
            raise ParameterError(f"lag={lag} must be between the frame spacing {dt:g} and {len(com) // 10 * dt:g} (1/10 of the frames) [T]")
    out: dict[str, object] = {"lag": s * dt, "frames": len(com), "speed_fit": v, "translational_diffusion": b / 6.0,
                              "crossover": crossover}  # fmt: skip
    out |= _drift_distribution("speed", com, s, dt, v, b, "L/T")
    if turn <= MAX_FRAME_TURN:
        omega, b_rot = displacement_fit(theta, dt, max_lag)
        out |= {"rotation_rate_fit": omega, "rotational_diffusion_trace": b_rot / 2.0}
        out |= _drift_distribution("rotation_rate", theta, s, dt, omega, b_rot, "1/T")
    else:
        out |= dict.fromkeys(("rotation_rate_fit", "rotational_diffusion_trace", "rotation_rate_mean", "rotation_rate_std", "rotation_rate_quantiles"))
        out["rotation_note"] = f"the centreline turns up to {turn:.3g} rad between frames: save more frames, or the rod is nearly straight"
    return out | kappa_bar_distribution(ds, burn_in)


def kappa_bar_distribution(ds: xr.Dataset, burn_in: float = BURN_IN) -> dict[str, object]:
    """``kappa_bar_mean``, ``kappa_bar_std``, ``kappa_bar_quantiles`` [1] of int kappa du over the
    frames of a thermal run after ``burn_in`` (any rod, passive or active: it needs no pose)."""
    return _distribution("kappa_bar", grid_of(ds).integrate(_frames_after(ds, burn_in)["kappa"].values))


def end_to_end_distance(states: np.ndarray, grid: Grid) -> np.ndarray:
    """|r(L) - r(0)| [L] (n,) of the states (n, 6 (N-1)): the order parameter of the straight rod
    (~ L) against the hairpin (folded back), with the tangent e1 of each node carried over the
    intervals by the Lie-Euler product of :func:`tangent_correlation` (unit strain: the stretch of
    the stiff rod is below 1e-3)."""
    n = grid.n
    Pi = np.zeros((len(states), n + 1, 3))
    Pi[:, 1:-1] = np.asarray(states).reshape(len(states), n - 1, 6)[:, :, 3:]
    R = np.broadcast_to(np.eye(3), (len(states), 3, 3))
    r = np.zeros((len(states), 3))
    for j in range(n):
        r = r + grid.dm[j] * 0.5 * R[:, :, 0]
        R = R @ so3_exp(Pi[:, j] * grid.dm[j])
        r = r + grid.dm[j] * 0.5 * R[:, :, 0]
    return np.linalg.norm(r, axis=1)


def weak_order_fit(dt: np.ndarray, change: np.ndarray, error: np.ndarray) -> tuple[float, float, float]:
    """Weak order from coupled refinement levels: the changes m(dt_j) - m(dt_j / 2) (n,) of a
    stationary moment between levels dt_j (n,) [T], with their standard errors (n,), fitted
    (weighted least squares in the logarithms) as C dt^p (1 - 2^-p), i.e. a bias m(dt) - m(0) = C dt^p.
    Returns (p, its standard error, C). Needs n >= 2 changes of one sign."""
    dt, change, error = (np.asarray(a, dtype=float) for a in (dt, change, error))
    if dt.size < 2 or not (np.all(change > 0) or np.all(change < 0)):
        raise ParameterError(f"change={change.tolist()}: a power law needs >= 2 changes, all of one sign")
    w = (np.abs(change) / error) ** 2  # 1 / var(log |change|)
    x, yl = np.log(dt), np.log(np.abs(change))
    xm, ym = np.sum(w * x) / w.sum(), np.sum(w * yl) / w.sum()
    p = float(np.sum(w * (x - xm) * (yl - ym)) / np.sum(w * (x - xm) ** 2))
    p_err = float(1.0 / np.sqrt(np.sum(w * (x - xm) ** 2)))
    c = float(np.sign(change[0]) * np.exp(ym - p * xm) / (1.0 - 2.0**-p))
    return p, p_err, c
