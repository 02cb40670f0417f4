"""Observables of a run and the one-object summary behind ``shapeflow summary``."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from shapeflow.analysis.observables import kappa_rate, window
from shapeflow.io.runfile import grid_of
from shapeflow.model.grid import mean_speed, rod_mean
from shapeflow.model.params import ACTIVITIES, ParameterError

#: Units of the summary's keys (lengths in L, times in T = gT L^4 / kR_perp); absent: dimensionless.
UNITS = {
    "t_end": "T", "speed_mean": "L/T", "angular_speed_mean": "1/T", "kappa_bar": "1", "kappa_max": "1/L",
    "dkappa_dt_mean": "1/(L T)", "solver_wall_s": "s", "com_speed": "L/T", "rotation_rate": "1/T",
    "end_to_end_distance": "L", "period": "T", "period_error": "T", "frame_period": "T",
    "frame_period_error": "T", "amplitude": "1/L^(1/2)", "com_velocity": "L/T", "angular_velocity": "1/T",
    "persistence_length": "L", "persistence_length_error": "L", "persistence_length_expected": "L",
    "temperature": "kR_perp/L",
}  # fmt: skip
#: Units of the active thermal run's statistics (the ``thermal`` entry; :func:`shapeflow.analysis.thermal.active_statistics`).
THERMAL_UNITS = {
    "lag": "T", "speed_fit": "L/T", "translational_diffusion": "L^2/T", "crossover": "T", "speed_mean": "L/T",
    "speed_std": "L/T", "speed_quantiles": "L/T", "rotation_rate_fit": "1/T", "rotational_diffusion_trace": "1/T",
    "rotation_rate_mean": "1/T", "rotation_rate_std": "1/T", "rotation_rate_quantiles": "1/T", "kappa_bar_mean": "1",
    "kappa_bar_std": "1", "kappa_bar_quantiles": "1",
}  # fmt: skip

#: Persistence length [L] below which the default thermal stepper's tangent correlation is biased.
STRONG_NOISE_LP = 5.0

#: Relative size below which a mean rate is round-off: |Omega| < ROUND_OFF (|v| / L + 1 / T).
ROUND_OFF = 1e-9


def _mean_and_spread(a: np.ndarray, weights: np.ndarray, scale: float) -> tuple[float, float | None]:
    """The rod's mean of |a| (:func:`shapeflow.model.grid.mean_speed`) and the relative spread of
    |a|, a (N+1, 3); the spread is None where the mean is below ROUND_OFF * scale (a spread of
    round-off means nothing)."""
    x = np.linalg.norm(a, axis=-1)
    mean = mean_speed(a, weights)
    return mean, float((x.max() - x.min()) / mean) if mean > ROUND_OFF * scale else None


def summary(
    ds: xr.Dataset, lyapunov: bool = False, lyapunov_t: float | None = None
) -> dict[str, object]:
    """Scalar observables at the final time (``speed_*`` = |v| over the rod, its mean with the
    quadrature weights, ``angular_speed_*`` = |Omega|, ``kappa_bar`` = integral of kappa du, ``kappa_max``), ``dkappa_dt_mean`` over the
    rod and the last 10% of the run, the solver's cost and status, the rigid motion in the
    lab from the reconstruction (``com_speed``, ``rotation_rate``, over the last 10%), and the
    attractor (``classification``, ``period``, ``lyapunov``: see :mod:`shapeflow.analysis.attractors`).
    Spreads of speeds that are round-off are None, with a ``*_note``. ``lyapunov``: compute the
    largest Lyapunov exponent of aperiodic dynamics (by the variational equation, ``lyapunov_t``
    [T] long, default: until its 95% interval is within +-15%). Units: :data:`UNITS`."""
    grid = grid_of(ds)
    if "energy" in ds:
        return thermal_summary(ds)
    last = ds.isel(t=-1)
    kappa = last["kappa"].values
    speed_mean, speed_spread = _mean_and_spread(last["v"].values, grid.weights, 1.0)
    ang_mean, ang_spread = _mean_and_spread(last["Omega"].values, grid.weights, speed_mean / grid.L + 1.0)
    config = json.loads(ds.attrs["config_json"])
    stats = config["stats"]
    out: dict[str, object] = {
        "t_end": float(ds["t"].values[-1]),
        "complete": bool(config["complete"]),
        "status": config["status"],
        "message": config["message"],
        "speed_mean": speed_mean,
        "speed_spread": speed_spread,
        "angular_speed_mean": ang_mean,
        "angular_speed_spread": ang_spread,
        **({} if ang_spread is not None else {"angular_speed_spread_note": "not meaningful: the rod does not rotate (|Omega| is round-off)"}),
        **({} if speed_spread is not None else {"speed_spread_note": "not meaningful: the rod does not move (|v| is round-off)"}),
        "kappa_bar": float(grid.integrate(kappa)),
        "kappa_max": float(kappa.max()),
        "dkappa_dt_mean": float(np.mean(rod_mean(np.abs(kappa_rate(ds, window(ds))), grid.weights))),  # over the rod, not the nodes
        "solver_wall_s": float(stats["solver_wall_s"]),
        "n_steps": int(stats["n_steps"]),
        "n_rhs_evals": int(stats["n_rhs_evals"]),
        "n_jac_evals": int(stats["n_jac_evals"]),
        "method": stats.get("method"),
        "params": config["params"],
        "grid": config["grid"],
    }
    out.update(_rigid_motion(ds))
    from shapeflow.analysis.attractors import (
        attractor_summary,  # attractors builds on this module
    )

    out.update(attractor_summary(ds, compute_lyapunov=lyapunov, lyapunov_t=lyapunov_t))
    return out


#: The keys of :func:`summary` that a thermal run leaves None: its stored v, Omega and d kappa/dt
#: are the deterministic drift at noisy states (white noise has no instantaneous velocity).
DRIFT_KEYS = (
    "speed_mean", "speed_spread", "angular_speed_mean", "angular_speed_spread", "dkappa_dt_mean", "com_speed",
    "rotation_rate", "period", "period_error", "frame_period", "frame_period_error", "lyapunov",
)  # fmt: skip


def thermal_summary(ds: xr.Dataset) -> dict[str, object]:
    """:func:`summary` of a thermal run (``Params.temperature`` > 0): the keys of a deterministic
    run, those of :data:`DRIFT_KEYS` None with a ``thermal_note``, the classification
    ``undetermined``, and ``equipartition``: per field, the mean elastic energy over its
    equipartition value with its standard error, {field: [ratio, error]}, over the saved frames
    after the first 20% (see :func:`shapeflow.analysis.thermal.equipartition`; None below 10 frames).

    ``persistence_length`` [L] and ``persistence_length_error``: for a passive rod (all
    activities 0, uniform grid), the fit of the tangent correlation and its block standard error
    (:func:`shapeflow.analysis.thermal.run_persistence_length`), else None; with them
    ``persistence_length_expected`` (kR_perp / kB T) and, where the stepper is biased there,
    ``persistence_length_note``.
    ``thermal``: for an active rod, the distributions of speed, rotation rate and kappa_bar
    from the carried pose, over a lag of 100 diffusive crossover times, with the drift and
    diffusion fits (:func:`shapeflow.analysis.thermal.active_statistics`: ``lag``, ``speed_mean``,
    ``speed_std``, ``speed_quantiles``, ``speed_fit``, ``translational_diffusion``, ``crossover``,
    ``rotation_rate_*``, ``rotational_diffusion_trace``, ``kappa_bar_*``, ``frames``); None for a
    passive rod, or with ``thermal_stats_note`` when the run cannot give them."""
    from shapeflow.analysis import thermal

    grid = grid_of(ds)
    config = json.loads(ds.attrs["config_json"])
    temperature = float(config["params"]["temperature"])
    kappa = ds["kappa"].values[-1]
    ratios = thermal.run_equipartition(ds)
    stats = config["stats"]
    return {
        "t_end": float(ds["t"].values[-1]),
        "complete": bool(config["complete"]),
        "status": config["status"],
        "message": config["message"],
        "temperature": temperature,
        **dict.fromkeys(DRIFT_KEYS),
        "thermal_note": "a thermal run: its stored v, Omega and d kappa/dt are the deterministic drift at noisy "
        "states, so speeds, rates, periods and exponents are not measured; see equipartition and docs/theory.md",
        "equipartition": None if ratios is None else {field: list(value) for field, value in ratios.items()},
        **_thermal_statistics(ds),
        "kappa_bar": float(grid.integrate(kappa)),
        "kappa_max": float(kappa.max()),
        "classification": "undetermined",
        "classification_reason": "a thermal run: the attractor classes are those of the deterministic dynamics",
        "solver_wall_s": float(stats["solver_wall_s"]),
        "n_steps": int(stats["n_steps"]),
        "params": config["params"],
        "grid": config["grid"],
    }


def _thermal_statistics(ds: xr.Dataset) -> dict[str, object]:
    """``persistence_length`` of a passive thermal run, ``thermal`` (active-rod statistics) of an
    active one; what a run cannot give is None with ``thermal_stats_note``."""
    from shapeflow.analysis import thermal

    active = any(float(ds.attrs.get(f"param_{name}", 0.0)) != 0.0 for name in ACTIVITIES)
    out: dict[str, object] = {"persistence_length": None, "persistence_length_error": None, "thermal": None}
    if active and "cell_position" not in ds:
        return out | {"thermal_stats_note": "this run file has no carried pose (written before it existed): no speed or rotation"}
    try:
        if active:
            out["thermal"] = thermal.active_statistics(ds)
        else:
            out["persistence_length"], out["persistence_length_error"] = thermal.run_persistence_length(ds)
            out |= _persistence_expectation(ds)
    except ParameterError as error:
        out["thermal_stats_note"] = str(error)
    return out


#: What is known of each thermal stepper's persistence length below :data:`STRONG_NOISE_LP` (measured
#: with the CLI's defaults at l_p = L: 2 T, dt = 1e-4; docs/theory.md, "Thermal fluctuations").
STRONG_NOISE_NOTES = {
    "shifted-euler": "the shifted-euler stepper's tangent correlation decays too fast at persistence lengths below "
    "{lp:g} L (measured: l_p = 0.65 +- 0.02 L for L at N = 100): this l_p is biased low; rerun with "
    "--thermal-scheme midpoint-redraw (1.05 +- 0.03 L there)",
    "midpoint-redraw": "at persistence lengths below {lp:g} L the midpoint-redraw stepper's l_p is measured "
    "high by a few standard errors at small N (1.10 +- 0.05 L for L at N = 20; 1.05 +- 0.03 L at N = 100), "
    "more so at smaller steps: prefer N >= 50",
}


def _persistence_expectation(ds: xr.Dataset) -> dict[str, object]:
    """``persistence_length_expected`` [L], the equilibrium kR_perp / kB T of a passive rod, and a
    ``persistence_length_note`` below :data:`STRONG_NOISE_LP` where the run's stepper is known to
    be biased there (:data:`STRONG_NOISE_NOTES`)."""
    expected = float(ds.attrs["param_kR_perp"]) / float(ds.attrs["param_temperature"])
    out: dict[str, object] = {"persistence_length_expected": expected}
    note = STRONG_NOISE_NOTES.get(str(ds.attrs.get("thermal_scheme")))
    if note and expected < STRONG_NOISE_LP * grid_of(ds).L:
        out["persistence_length_note"] = note.format(lp=STRONG_NOISE_LP)
    return out


def _rigid_motion(ds: xr.Dataset) -> dict[str, object]:
    """Lab-frame observables from a reconstruction of the last 10% of the run (started there,
    so that the initial fast transient never enters), from the solver's step record (whatever
    the output schedule); None (with a note) when the window has fewer than 2 frames, or, for
    files without the record, when the rod turns more than MAX_TURN_PER_FRAME between frames."""
    from shapeflow.analysis.reconstruct import (
        reconstruction_summary,  # reconstruct builds on this module
    )

    none = {"com_speed": None, "rotation_rate": None}
    last = ds.isel(t=window(ds))
    if last.sizes["t"] < 2:
        return none | {"rigid_motion_note": "fewer than 2 frames in the last 10% of the run; save more outputs (--n-out)"}
    if "t_step" not in ds.coords:
        turn = float(np.max(np.linalg.norm(last["Omega"].values[:, 0], axis=-1)) * np.max(np.diff(last["t"].values)))
        if turn > MAX_TURN_PER_FRAME:
            return none | {"rigid_motion_note": f"frames too far apart: the rod turns up to {turn:.3g} rad between them; save more outputs (--n-out)"}
    return reconstruction_summary(last.drop_vars(["r", "frames"], errors="ignore"), window=slice(None))


def extended_summary(
    ds: xr.Dataset, lyapunov: bool = True, lyapunov_t: float | None = None, spectrum: int = 0, floquet: int = 0
) -> dict[str, object]:
    """:func:`summary` (with the Lyapunov exponent of aperiodic runs unless ``lyapunov`` is
    False), plus the leading ``spectrum`` Lyapunov exponents (``lyapunov_spectrum``, over
    ``lyapunov_t`` or 0.5 T; None with ``lyapunov_spectrum_note`` for a thermal run) and, for a limit cycle, the leading ``floquet`` Floquet multipliers
    over its frame period (``floquet``; None with ``floquet_note`` otherwise)."""
    from shapeflow.analysis import attractors

    out = summary(ds, lyapunov, lyapunov_t)
    if spectrum and "energy" in ds:  # a thermal run: as its lyapunov (the tangent run would be the deterministic model's)
        out["lyapunov_spectrum"] = None
        out["lyapunov_spectrum_note"] = "a thermal run has no Lyapunov exponents here (the tangent flow is the deterministic model's)"
    elif spectrum:
        out["lyapunov_spectrum"] = attractors.lyapunov_spectrum(ds, spectrum, 0.5 if lyapunov_t is None else lyapunov_t)
    if floquet:
        period = out["frame_period"] or out["period"]
        if out["classification"] != "limit_cycle" or period is None:
            out["floquet"] = None
            out["floquet_note"] = f"Floquet multipliers need a limit cycle; the run is {out['classification']}"
        else:
            out["floquet"] = attractors.floquet_multipliers(ds, floquet, period)
    return out


#: Largest body rotation between saved frames [rad] for which the reconstruction is trusted
#: (files without the solver's step record only).
MAX_TURN_PER_FRAME = np.pi / 4
