"""Work-precision benchmark: error reached against wall time, shapeflow against scipy and SUNDIALS CVODE.

Cases and observables (relative errors): the U-shape (``speed``: the mean of |v| over the rod at
t_end, ``model.grid.mean_speed``), the rotating hairpin (``rotation_rate``: the same mean of
|Omega|, the lab rotation rate of the rigidly rotating shape), the limit cycle (``period`` and
``amplitude`` of the midpoint Pi3 over the second half of the run, from a cubic spline through
the saved frames).
Solvers, all with the exact analytic block-tridiagonal Jacobian (``dynamics.jacobian_blocks``) and
the compiled right-hand side (``dynamics.rhs_into``): shapeflow's Rosenbrock methods
(``rodas5``, ``rodas4``, and the Rosenbrock-W methods ``ros34pw2``, ``ros34pw3`` with their
Jacobian reuse, ``rodas.W_REUSE``); scipy's ``BDF`` and ``Radau`` (Jacobian as a sparse CSC matrix); CVODE
(scikit-sundae, BDF with the banded direct solver, lband = uband = 11; the right-hand side is a
Python callable that calls the numba kernel on CVODE's arrays). Every run uses atol = 1e-3 rtol
and the same output frames; each point is the median wall time of ``--repeats`` runs, the solvers
interleaved.

Two errors are kept apart. ``time_error``: against the same N = 100 integrated at rtol = 1e-11
(--quick: 1e-10) by rodas5, cross-checked against rodas4 and CVODE at the same tolerance
(``references["<case> <observable>"].agreement``: their largest relative difference).
``total_error``: against the continuum answer, Richardson-extrapolated in N (100, 200, 400;
--quick: 50, 100, 200) with the order 2 (the measured order is reported), so that
``spatial_floor_N100`` is the error no tolerance can remove at N = 100 and ``N_needed.*`` the N
that order 2 needs for each level; the full run also sweeps N = 200 for it. ``ratios`` gives, per
observable, error and accuracy level, each solver's time to reach it (lower envelope of its
points, log-log interpolation) and shapeflow's best method against the best of CVODE and scipy
and against scipy BDF. ``cost`` splits shapeflow's steps into Jacobians, factorisations, solves
and right-hand sides (counters times the kernel costs of ``kernels``), against one banded LAPACK
factorisation (dgbtrf) plus one rhs.

The spectral discretisation in u (``Grid(N, discretisation="spectral")``, Chebyshev collocation,
:mod:`shapeflow.model.spectral`; rodas5 with its dense exact Jacobian) joins the continuum-error part
as one of shapeflow's methods, ``rodas5-spectral``, and with dense output (frames interpolated within
the steps, ``SolverSettings(dense_output=True)``) as ``rodas5-spectral-dense``: N = 8 .. 28, each at the tolerances of
:data:`SPECTRAL_LADDER` (--quick: :data:`SPECTRAL_LADDER_QUICK`), its error against the same
continuum reference (its time error is not measured: no N = 100). Below ~3e-7 (--quick) or ~2e-8
(full run) that reference's own error, not the scheme's, is measured.

Where a solver of the second-order grid reaches no level of the continuum error within the
benchmark's N, ``ratios`` also gives a lower bound of its time (``t_bound_<solver>``): its cheapest
run at some N, times N_needed / N (the N that order 2 needs for the level, over that N; the cost
of a step grows at least linearly with N and the steps that a tolerance needs do not fall with N),
and the ratios against those bounds (``vs_best_other_bound``, ``vs_scipy_bdf_bound``: at least).

Writes ``benchmarks/results/work_precision.json`` and ``work_precision.png``. Usage::

    python benchmarks/bench_work_precision.py            # full: ~12 min on 2 shared cores, and ~8 more (estimated) for the spectral points
    python benchmarks/bench_work_precision.py --quick    # ~3 min: rtol 1e-4, 1e-6; one repeat; no scipy Radau
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit
from scipy.integrate import BDF, Radau, solve_ivp
from scipy.interpolate import CubicSpline, PPoly

import shapeflow as sf
from shapeflow.model import dynamics, initial, spectral
from shapeflow.model.ends import PAPER_ENDS
from shapeflow.model.grid import mean_speed
from shapeflow.numerics import linalg
from shapeflow.numerics.stepping import output_times
from shapeflow.solve.integrate import integrate

sys.path.insert(0, str(Path(__file__).parent))
from bench_solver import reference_step_cost  # noqa: E402  (the same reference cost as bench_solver)

N = 100
BAND = 11  # lower and upper bandwidth of the block-tridiagonal Jacobian (6x6 blocks, node order)
ATOL_PER_RTOL = 1e-3
LEVELS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
#: The spectral discretisation (rodas5 on Chebyshev nodes), a shapeflow method of the continuum-error part.
SPECTRAL = "rodas5-spectral"
#: The same with dense output (``SolverSettings(dense_output=True)``): frames interpolated within the steps.
SPECTRAL_DENSE = "rodas5-spectral-dense"
SPECTRALS = (SPECTRAL, SPECTRAL_DENSE)
SHAPEFLOW = ("rodas5", "rodas4", "ros34pw2", "ros34pw3", *SPECTRALS)
#: The spectral scheme's N, each with the tolerances that matter there (full run): its time error
#: at rtol 1e-6 is already below its spatial error from N = 12 (measured: the errors against the
#: continuum did not change from rtol 1e-6 to 1e-10; the limit cycle takes 70 000 steps at rtol
#: 1e-10), and at N = 8, 10 (spatial errors ~1e-5 to 6e-3) the loose tolerances are the cheap way
#: to 1e-3 and 1e-4.
SPECTRAL_LADDER = (
    (8, (1e-3, 1e-4)), (10, (1e-3, 1e-4, 1e-5)), (12, (1e-4, 1e-5, 1e-6)), (16, (1e-5, 1e-6, 1e-7)),
    (20, (1e-5, 1e-6, 1e-7)), (24, (1e-6, 1e-7)), (28, (1e-6, 1e-7)),
)  # fmt: skip
#: --quick: a few of them.
SPECTRAL_LADDER_QUICK = ((8, (1e-3,)), (12, (1e-6,)), (16, (1e-6,)), (20, (1e-6,)))


@dataclass(frozen=True)
class Case:
    preset: str
    t_end: float
    n_out: int
    observables: tuple[str, ...]


CASES = {
    "u-shape": Case("u-shape", 0.3, 60, ("speed",)),
    "hairpin": Case("hairpin", 0.3, 60, ("rotation_rate",)),
    "limit-cycle": Case("limit-cycle", 0.3, 1200, ("period", "amplitude")),  # 52 frames a period
}


# ----------------------------------------------------------------------------
# Observables
# ----------------------------------------------------------------------------


def _spline_window(t: np.ndarray, x: np.ndarray) -> tuple[CubicSpline, float, float]:
    keep = t >= t[0] + 0.5 * (t[-1] - t[0])
    return CubicSpline(t[keep], x[keep]), float(t[keep][0]), float(t[-1])


def _extrema(s: CubicSpline) -> tuple[np.ndarray, np.ndarray]:
    """Values of the interior local maxima and minima of a spline."""
    d = s.derivative()
    r = d.roots(extrapolate=False)
    curv = s(r, 2)
    return s(r[curv < 0]), s(r[curv > 0])


def oscillation(t: np.ndarray, x: np.ndarray) -> dict[str, float | None]:
    """Period (first to last upward crossing of the window mean over their count) and amplitude
    (half the mean peak-to-trough) of x over the second half of the run; None when flat."""
    s, a, b = _spline_window(t, x)
    c = s.c.copy()
    c[-1] -= s.integrate(a, b) / (b - a)  # the spline of x minus its window mean
    shifted = PPoly(c, s.x)
    up = np.array([r for r in shifted.roots(extrapolate=False) if shifted(r, 1) > 0])
    maxima, minima = _extrema(s)
    if up.size < 3 or maxima.size < 2 or minima.size < 2:
        return {"period": None, "amplitude": None}
    return {"period": float((up[-1] - up[0]) / (up.size - 1)), "amplitude": float(0.5 * (maxima.mean() - minima.mean()))}


def observables(case: Case, params: sf.Params, grid: sf.Grid, t: np.ndarray, Y: np.ndarray) -> dict[str, float | None]:
    coef = params.coefficients(grid.n + 1)
    v, Omega = spectral.node_velocities(Y[-1], coef, grid) if grid.spectral else dynamics.node_velocities(Y[-1], coef, grid)
    out = {"speed": mean_speed(v, grid.weights), "rotation_rate": mean_speed(Omega, grid.weights)}
    if "period" in case.observables:
        out |= oscillation(t, Y[:, 6 * (grid.n // 2 - 1) + 5])
    return {k: out[k] for k in case.observables}


# ----------------------------------------------------------------------------
# Solvers: each returns (Y at t_out, counters); the caller times the call
# ----------------------------------------------------------------------------


@njit(cache=True)
def _blocks_into(lower, diag, upper, JJ):
    """Write block diagonals (n, 6, 6) into the dense (6n, 6n) array JJ (only the band is read)."""
    n = diag.shape[0]
    for i in range(n):
        for r in range(6):
            for c in range(6):
                JJ[6 * i + r, 6 * i + c] = diag[i, r, c]
                if i > 0:
                    JJ[6 * i + r, 6 * i - 6 + c] = lower[i, r, c]
                if i < n - 1:
                    JJ[6 * i + r, 6 * i + 6 + c] = upper[i, r, c]


def run_shapeflow(method: str, dense_output: bool = False) -> Callable:
    def run(params: sf.Params, grid: sf.Grid, t_out: np.ndarray, rtol: float) -> tuple[np.ndarray, dict]:
        settings = sf.SolverSettings(rtol=rtol, atol=ATOL_PER_RTOL * rtol, method=method, dense_output=dense_output)
        traj = integrate(params, grid, initial.paper(grid), t_out, settings)
        s = traj.stats
        keys = ("n_steps", "n_rejected", "n_rhs_evals", "n_jac_evals", "n_lu", "n_solves", "n_factor_reused")
        return traj.Y, dict(zip(("steps", "rejected", "rhs", "jac", "lu", "solves", "lu_reused"), (s[k] for k in keys)))

    return run


def _counting(cls: type) -> type:
    """A subclass of a scipy OdeSolver that counts its (accepted) steps in ``.steps``."""

    class Counting(cls):
        steps = 0

        def _step_impl(self):
            type(self).steps += 1
            return super()._step_impl()

    return Counting


def run_scipy(cls: type) -> Callable:
    """scipy's BDF or Radau through solve_ivp, outputs from its dense output at t_out."""

    def run(params: sf.Params, grid: sf.Grid, t_out: np.ndarray, rtol: float) -> tuple[np.ndarray, dict]:
        coef = params.coefficients(grid.n + 1)
        V, dm, dn = np.empty((grid.n, 6)), grid.dm, grid.dn

        def fun(t, y):
            out = np.empty_like(y)
            dynamics.rhs_into(y, coef, dm, dn, PAPER_ENDS, V, out)
            return out

        def jac(t, y):
            return dynamics.blocks_to_sparse(*dynamics.jacobian_blocks(y, coef, dm, dn, PAPER_ENDS))

        method = _counting(cls)
        sol = solve_ivp(fun, (t_out[0], t_out[-1]), initial.paper(grid), method=method, t_eval=t_out, rtol=rtol, atol=ATOL_PER_RTOL * rtol, jac=jac)
        if not sol.success:
            raise RuntimeError(f"{cls.__name__} failed: {sol.message}")
        return sol.y.T, {"steps": method.steps, "rhs": int(sol.nfev), "jac": int(sol.njev), "lu": int(sol.nlu)}

    return run


def _cvode(params: sf.Params, grid: sf.Grid, rtol: float):
    from sksundae.cvode import CVODE

    coef = params.coefficients(grid.n + 1)
    V, dm, dn = np.empty((grid.n, 6)), grid.dm, grid.dn

    def rhsfn(t, y, yp):  # y is CVODE's read-only view, yp its output array: no copies
        dynamics.rhs_into(y, coef, dm, dn, PAPER_ENDS, V, yp)

    def jacfn(t, y, yp, JJ):
        _blocks_into(*dynamics.jacobian_blocks(y, coef, dm, dn, PAPER_ENDS), JJ)

    options = dict(rtol=rtol, atol=ATOL_PER_RTOL * rtol, linsolver="band", lband=BAND, uband=BAND, jacfn=jacfn, max_num_steps=10**8)
    return CVODE(rhsfn, **options), rhsfn


def run_cvode(params: sf.Params, grid: sf.Grid, t_out: np.ndarray, rtol: float) -> tuple[np.ndarray, dict]:
    solver, _ = _cvode(params, grid, rtol)
    result = solver.solve(t_out, initial.paper(grid))
    if not result.success:
        raise RuntimeError(f"CVODE failed: {result.message}")
    return result.y, {"rhs": int(result.nfev), "jac": int(result.njev)}


def cvode_steps(params: sf.Params, grid: sf.Grid, t_end: float, rtol: float) -> int:
    """CVODE's internal step count (untimed run in one-step mode: the solver result does not report it)."""
    solver, _ = _cvode(params, grid, rtol)
    solver.init_step(0.0, initial.paper(grid))
    t, steps = 0.0, 0
    while t < t_end:
        t = float(solver.step(t_end, method="onestep", tstop=t_end).t)
        steps += 1
    return steps


SOLVERS: dict[str, Callable] = {
    **{name: run_shapeflow(name) for name in SHAPEFLOW if name not in SPECTRALS},
    SPECTRAL: run_shapeflow("rodas5"),  # swept on the spectral grids only (sweep's discretisation)
    SPECTRAL_DENSE: run_shapeflow("rodas5", dense_output=True),
    "cvode-bdf-band": run_cvode,
    "scipy-bdf": run_scipy(BDF),
    "scipy-radau": run_scipy(Radau),
}


# ----------------------------------------------------------------------------
# References: tight tolerance at N = 100, Richardson in N
# ----------------------------------------------------------------------------


def rel(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else abs(a / b - 1.0)


def tight(case: Case, solver: str, n: int, rtol: float) -> dict[str, float | None]:
    params, grid = sf.Params.preset(case.preset), sf.Grid(n)
    t_out = output_times(case.t_end, case.n_out)
    Y, _ = SOLVERS[solver](params, grid, t_out, rtol)
    return observables(case, params, grid, t_out, Y)


def references(case: Case, ns: tuple[int, ...], cross: tuple[str, ...], rtol_ref: float, rtol_n: float) -> dict[str, dict]:
    """Per observable: the time reference at N (rodas5 at rtol_ref) and its cross-checks (the other
    solvers at rtol_ref, ``agreement``: their largest relative difference); the values at each N
    (rodas5 at rtol_n, far below the differences between the N), the continuum answer (Richardson
    with order 2 from the two finest), the measured order from three N, the spatial error at
    N = 100 and the N that order 2 needs for each accuracy level."""
    ref = tight(case, "rodas5", N, rtol_ref)
    checks = {s: tight(case, s, N, rtol_ref) for s in cross}
    by_n = {n: (ref if n == N else tight(case, "rodas5", n, rtol_n)) for n in ns}
    out = {}
    for k in case.observables:
        fine, coarse = by_n[ns[-1]][k], by_n[ns[-2]][k]
        continuum = fine + (fine - coarse) / ((ns[-1] / ns[-2]) ** 2 - 1)
        d1, d2 = coarse - by_n[ns[-3]][k], fine - coarse
        floor = rel(ref[k], continuum)
        out[k] = {
            "time_reference": ref[k],
            **{f"cross_check.{s}": c[k] for s, c in checks.items()},
            "agreement": max(rel(c[k], ref[k]) for c in checks.values()),
            **{f"N={n}": v[k] for n, v in by_n.items()},
            "continuum": continuum,
            "measured_order": math.log(abs(d1 / d2)) / math.log(ns[-1] / ns[-2]),
            "spatial_floor_N100": floor,
            **{f"N_needed.{level:.0e}": math.ceil(N * math.sqrt(floor / level)) for level in LEVELS},
        }
    return out


# ----------------------------------------------------------------------------
# Work-precision sweep, envelope and ratios
# ----------------------------------------------------------------------------


def sweep(
    case: Case, n: int, solvers: tuple[str, ...], rtols: tuple[float, ...], repeats: int, discretisation: str = "finite-volume"
) -> list[dict]:
    """Per solver and rtol at N = n: median wall time, counters and observables; solvers interleaved."""
    params, grid = sf.Params.preset(case.preset), sf.Grid(n, discretisation=discretisation)
    t_out = output_times(case.t_end, case.n_out)
    points = {
        (s, rtol): {"case": case.preset, "solver": s, "N": n, "discretisation": discretisation, "rtol": rtol, "n_out": case.n_out, "wall_s_all": []}
        for rtol in rtols for s in solvers
    }  # fmt: skip
    for _ in range(repeats):
        for rtol in rtols:
            for s in solvers:
                p = points[s, rtol]
                if "failed" in p:
                    continue
                start = time.perf_counter()
                try:
                    Y, counts = SOLVERS[s](params, grid, t_out, rtol)
                except Exception as exc:  # noqa: BLE001 - a failed point is a result, recorded as such
                    p["failed"] = str(exc)[:200].replace("`", "'").replace("*", "x").replace("|", "/")
                    continue
                p["wall_s_all"].append(time.perf_counter() - start)
                p |= counts | observables(case, params, grid, t_out, Y)
    for (s, rtol), p in points.items():
        if "failed" not in p:
            p["wall_s"] = statistics.median(p["wall_s_all"])
            if s == "cvode-bdf-band":
                p["steps"] = cvode_steps(params, grid, case.t_end, rtol)
            p["us_per_step"] = 1e6 * p["wall_s"] / p["steps"]
    return list(points.values())


def add_errors(points: list[dict], refs: dict[str, dict]) -> None:
    """time_error (N = 100 only, against the same N at tight tolerance) and total_error (against the
    continuum) of each observable; the cost per step of every solver against dgbtrf + one rhs."""
    for p in points:
        if "failed" in p:
            continue
        for k, r in refs.items():
            if p["N"] == N and p["discretisation"] == "finite-volume":
                p[f"time_error.{k}"] = rel(p[k], r["time_reference"])
            p[f"total_error.{k}"] = rel(p[k], r["continuum"])


def envelope_time(errors: list[float], times: list[float], level: float) -> float | None:
    """Least time to reach error <= level on the lower envelope of (error, time) points, interpolated
    linearly in log-log between the envelope points that bracket the level; None when not reached
    (when even the cheapest point is below the level, its time: an upper bound)."""
    front, best = [], math.inf
    for e, t in sorted(zip(errors, times), key=lambda p: p[1]):  # by time: keep a point more accurate than all cheaper ones
        if e < best:
            front.append((e, t))
            best = e
    reached = [(e, t) for e, t in front if e <= level]
    if not reached:
        return None
    e1, t1 = min(reached, key=lambda p: p[1])
    cheaper = [(e, t) for e, t in front if t < t1]
    if not cheaper:
        return t1
    e0, t0 = max(cheaper, key=lambda p: p[1])
    w = (math.log(level) - math.log(e0)) / (math.log(e1) - math.log(e0))
    return math.exp(math.log(t0) + w * (math.log(t1) - math.log(t0)))


def time_bound(points: list[dict], n_needed: int) -> float | None:
    """A lower bound of a second-order solver's time to a level that needs N = n_needed: the least
    wall time of its points (any N, any tolerance) times n_needed / N (None without points)."""
    bounds = [p["wall_s"] * n_needed / p["N"] for p in points if "wall_s" in p]
    return min(bounds) if bounds else None


def ratios(points: list[dict], observable: str, kind: str, n_needed: dict[str, int] | None = None) -> dict[str, dict]:
    """Per accuracy level: each solver's time to reach it (all its points, any N), shapeflow's best
    method against the best of the others and against scipy BDF (None: a side never reached it).
    With ``n_needed`` (level -> N that order 2 needs, for the continuum error), the others that did
    not reach a level get :func:`time_bound` (``t_bound_<solver>``), and the ratios against the
    reached times or those bounds, ``vs_best_other_bound`` and ``vs_scipy_bdf_bound`` (at least)."""
    key = f"{kind}.{observable}"
    out = {}
    for level in LEVELS:
        t, bound = {}, {}
        for s in dict.fromkeys(p["solver"] for p in points):
            ok = [p for p in points if p["solver"] == s and p.get(key) is not None]
            t[s] = envelope_time([max(p[key], 1e-16) for p in ok], [p["wall_s"] for p in ok], level)
            if s not in SHAPEFLOW:
                bound[s] = t[s] if t[s] is not None or n_needed is None else time_bound(ok, n_needed[f"{level:.0e}"])
        ours = [t[s] for s in SHAPEFLOW if t.get(s) is not None]
        others = [v for s, v in t.items() if s not in SHAPEFLOW and v is not None]
        best = min(ours) if ours else None
        row = {f"t_{s}": v for s, v in t.items()}
        row["vs_best_other"] = min(others) / best if best and others else None
        row["vs_scipy_bdf"] = t["scipy-bdf"] / best if best and t.get("scipy-bdf") else None
        if n_needed is not None:
            reached_or_bound = [v for v in bound.values() if v is not None]
            row |= {f"t_bound_{s}": v for s, v in bound.items() if t[s] is None}
            row["vs_best_other_bound"] = min(reached_or_bound) / best if best and reached_or_bound else None
            row["vs_scipy_bdf_bound"] = bound["scipy-bdf"] / best if best and bound.get("scipy-bdf") else None
        out[f"{level:.0e}"] = row
    return out


# ----------------------------------------------------------------------------
# Where shapeflow's time goes
# ----------------------------------------------------------------------------


def _per_call(fn: Callable[[int], object], repeats: int = 400) -> float:
    samples = []
    for _ in range(5):
        start = time.perf_counter()
        fn(repeats)
        samples.append((time.perf_counter() - start) / repeats)
    return min(samples)  # the least disturbed sample on a shared machine


@njit(cache=True)
def _rhs_loop(reps, y, coef, dm, dn, PAPER_ENDS, V, out):
    for _ in range(reps):
        dynamics.rhs_into(y, coef, dm, dn, PAPER_ENDS, V, out)


@njit(cache=True)
def _jacobian_loop(reps, y, coef, dm, dn, PAPER_ENDS, V, B, Jl, Jd, Ju):
    for _ in range(reps):
        dynamics.jacobian_into(y, coef, dm, dn, PAPER_ENDS, V, B, Jl, Jd, Ju)


@njit(cache=True)
def _factor_loop(reps, Jl, Ad, Ju, Dinv, Lc, Uc, work, piv):
    for _ in range(reps):
        linalg.bt_factor(Jl, Ad, Ju, Dinv, Lc, Uc, work, piv)


@njit(cache=True)
def _solve_loop(reps, Dinv, Lc, Uc, x):
    for _ in range(reps):
        linalg.bt_solve(Dinv, Lc, Uc, x)


def kernel_costs(params: sf.Params, grid: sf.Grid) -> dict[str, float]:
    """Seconds per call of the kernels a Rosenbrock step is made of (timed in compiled loops, as
    the stepper calls them), of CVODE's right-hand-side callback (a Python call per evaluation),
    and of one banded LAPACK LU (dgbtrf) plus one rhs (bench_solver's median), at a generic state;
    the least of 5 samples each."""
    coef = params.coefficients(grid.n + 1)
    dm, dn, nb = grid.dm, grid.dn, grid.n_interior
    y = initial.random(grid, amplitude=1.0)
    V, B, out = np.empty((grid.n, 6)), np.zeros((grid.n, 2, 6, 6)), np.empty_like(y)
    Jl, Jd, Ju = (np.empty((nb, 6, 6)) for _ in range(3))
    dynamics.jacobian_into(y, coef, dm, dn, PAPER_ENDS, V, B, Jl, Jd, Ju)
    Ad = np.eye(6)[None] * 1e5 - Jd
    Dinv, Lc, Uc, work, piv = np.empty((nb, 6, 6)), np.empty((nb, 6, 6)), np.empty((nb, 6, 6)), np.empty((6, 6)), np.empty(6, np.int64)
    linalg.bt_factor(-Jl, Ad, -Ju, Dinv, Lc, Uc, work, piv)
    _, rhsfn = _cvode(params, grid, 1e-6)
    y_ro = y.copy()
    y_ro.flags.writeable = False  # CVODE hands its state over as a read-only array

    def callback(reps: int) -> None:
        for _ in range(reps):
            rhsfn(0.0, y_ro, out)

    return {
        "rhs_s": _per_call(lambda r: _rhs_loop(r, y, coef, dm, dn, PAPER_ENDS, V, out)),
        "cvode_rhs_callback_s": _per_call(callback),
        "jacobian_s": _per_call(lambda r: _jacobian_loop(r, y, coef, dm, dn, PAPER_ENDS, V, B, Jl, Jd, Ju)),
        "block_lu_s": _per_call(lambda r: _factor_loop(r, -Jl, Ad, -Ju, Dinv, Lc, Uc, work, piv)),
        "block_solve_s": _per_call(lambda r: _solve_loop(r, Dinv, Lc, Uc, out)),
        "dgbtrf_plus_rhs_s": reference_step_cost(params, grid),
    }


def cost_split(point: dict, k: dict[str, float]) -> dict[str, float]:
    """shapeflow's cost per step: measured, and modelled from its counters times the kernel costs;
    the shares of the modelled time (robust to the machine's load, unlike the measured remainder)."""
    parts = {
        "jacobians": point["jac"] * k["jacobian_s"],
        "factorisations": point["lu"] * k["block_lu_s"],
        "solves": point["solves"] * k["block_solve_s"],
        "rhs": point["rhs"] * k["rhs_s"],
    }
    kernels = sum(parts.values())
    return {
        "steps": point["steps"],
        "rejected": point["rejected"],
        "output_frames_per_step": point["n_out"] / point["steps"],  # near 1: the output schedule sets the steps
        "jacobians_per_step": point["jac"] / point["steps"],  # below 1: a W-method keeping its Jacobian
        "factorisations_per_step": point["lu"] / point["steps"],
        "us_per_step": point["us_per_step"],
        "kernel_us_per_step": 1e6 * kernels / point["steps"],
        "per_step_vs_dgbtrf_plus_rhs": 1e-6 * point["us_per_step"] / k["dgbtrf_plus_rhs_s"],
        **{f"share_{name}": v / kernels for name, v in parts.items()},
        "measured_beyond_kernels": 1.0 - kernels / point["wall_s"],  # loop, outputs, and the machine's load
    }


# ----------------------------------------------------------------------------
# Plot, table, main
# ----------------------------------------------------------------------------


STYLE = {"rodas5": ("C0", "o"), "rodas4": ("C1", "s"), "ros34pw2": ("C5", "P"), "ros34pw3": ("C6", "X"), "cvode-bdf-band": ("C2", "^"), "scipy-bdf": ("C3", "v"), "scipy-radau": ("C4", "D"), SPECTRAL: ("C7", "*"), SPECTRAL_DENSE: ("C8", "p")}


def plot(results: dict, path: Path) -> None:
    """Log error against log wall time: time-integration error at N = 100 (top), error against the
    continuum at every N swept (bottom; dotted: the spatial floor at N = 100)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    panels = [key.split(" ") for key in results["references"]]
    fig, axes = plt.subplots(2, len(panels), figsize=(3.4 * len(panels), 7.4), squeeze=False)
    sizes = sorted({p["N"] for p in results["points"].values() if p.get("discretisation", "finite-volume") == "finite-volume"})
    for j, (case, k) in enumerate(panels):
        ref = results["references"][f"{case} {k}"]
        for i, kind in enumerate(("time_error", "total_error")):
            ax = axes[i, j]
            for s, (color, marker) in STYLE.items():
                if s in SPECTRALS:  # its lower envelope over N and rtol, one line
                    ok = sorted((p for p in results["points"].values() if p["case"] == case and p["solver"] == s
                                 and p.get(f"{kind}.{k}") is not None), key=lambda p: p["wall_s"])
                    front = [p for q, p in enumerate(ok) if all(p[f"{kind}.{k}"] < o[f"{kind}.{k}"] for o in ok[:q])]
                    if front:
                        ax.loglog([p["wall_s"] for p in front], [max(p[f"{kind}.{k}"], 1e-15) for p in front], ls="-", marker=marker,
                                  ms=6, color=color, label=f"rodas5, spectral{', dense output' if s == SPECTRAL_DENSE else ''} (envelope over N, rtol)")
                    continue
                for n, ls in zip(sizes, ("-", "--", ":")):
                    ok = sorted((p for p in results["points"].values() if p["case"] == case and p["solver"] == s and p["N"] == n
                                 and p.get(f"{kind}.{k}") is not None), key=lambda p: p["rtol"])
                    if ok:
                        label = s if n == N else f"{s}, N={n}"
                        ax.loglog([p["wall_s"] for p in ok], [max(p[f"{kind}.{k}"], 1e-15) for p in ok], ls=ls, marker=marker, ms=4, color=color, label=label)
            if kind == "total_error":
                ax.axhline(ref["spatial_floor_N100"], color="k", ls=":", lw=1, label="spatial error at N=100")
            else:
                ax.axhline(max(ref["agreement"], 1e-15), color="0.5", ls="--", lw=1, label="agreement of the references")
            ax.set_title(f"{case}: {k}\n" + ("time-integration error, N=100" if i == 0 else "error against the continuum"), fontsize=9)
            ax.set_xlabel("wall time [s]", fontsize=8)
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.yaxis.set_minor_formatter(NullFormatter())
            ax.tick_params(labelsize=7)
            ax.grid(True, which="major", alpha=0.3)
    axes[0, 0].set_ylabel("relative error (0 drawn at 1e-15)")
    axes[1, 0].set_ylabel("relative error")
    handles = {}
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.suptitle(f"Work-precision, {results['command']} (medians of interleaved repeats; shared 2-core machine: timings indicative)", fontsize=9)
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    fig.savefig(path, dpi=100)


def _s(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def print_tables(results: dict) -> None:
    print("kernels [us]: " + ", ".join(f"{k} {1e6 * v:.1f}" for k, v in results["kernels"].items()))
    for key, r in results["references"].items():
        print(f"{key}: references agree to {r['agreement']:.1e}; measured order {r['measured_order']:.3f}; "
              f"spatial error at N=100 {r['spatial_floor_N100']:.2e}; N for 1e-7 at order 2: {r['N_needed.1e-07']}")
    print("\ntime to reach each accuracy [s] (envelope), shapeflow's best against the best other and scipy BDF")
    for key, row in results["ratios"].items():
        print(f"  {key}: " + " ".join(f"{s}={_s(v)}" for s, v in row.items()))
    print("\nshapeflow's cost per step")
    for key, row in results["cost"].items():
        print(f"  {key}: " + " ".join(f"{s}={_s(v)}" for s, v in row.items()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="rtol 1e-4 and 1e-6, one repeat, no scipy Radau, N = 100 only (~1 min)")
    parser.add_argument("--repeats", type=int, default=None, help="runs per point (default 3; --quick: 1)")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "work_precision.json")
    parser.add_argument("--plot-only", action="store_true", help="redraw the PNG from the JSON at --out, run nothing")
    args = parser.parse_args()
    if args.plot_only:
        plot(json.loads(args.out.read_text()), args.out.with_suffix(".png"))
        return
    quick = args.quick
    rtols = (1e-4, 1e-6) if quick else (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
    repeats = args.repeats or (1 if quick else 3)
    solvers = tuple(s for s in SOLVERS if s not in SPECTRALS and not (quick and s == "scipy-radau"))
    ladder = SPECTRAL_LADDER_QUICK if quick else SPECTRAL_LADDER
    ns = (50, 100, 200) if quick else (100, 200, 400)
    cross = ("cvode-bdf-band",) if quick else ("rodas4", "cvode-bdf-band")
    rtol_ref, rtol_n = (1e-10, 1e-8) if quick else (1e-11, 1e-10)
    total_sweeps = () if quick else ((200, (1e-3, 1e-4, 1e-5)),)  # extra N for the continuum error (its floor is 4x lower)

    start_all = time.perf_counter()
    for s in SOLVERS:  # compile or load every kernel and callback before timing
        SOLVERS[s](sf.Params(alpha=50), sf.Grid(8, discretisation="spectral" if s in SPECTRALS else "finite-volume"), output_times(1e-3, 2), 1e-4)
    results: dict[str, object] = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
                    "load": "shared with other busy sessions (timings indicative; ratios from interleaved runs)"},
        "settings": {"N": N, "rtols": list(rtols), "atol_per_rtol": ATOL_PER_RTOL, "rtol_reference": rtol_ref, "rtol_richardson": rtol_n,
                     "cross_checks": list(cross), "N_richardson": list(ns), "extra_N_total_error": [n for n, _ in total_sweeps],
                     "spectral_ladder": [[n, list(r)] for n, r in ladder],
                     "repeats": repeats, "solvers": list(solvers), "quick": quick},
        "command": "python benchmarks/bench_work_precision.py" + (" --quick" if quick else ""),
        "kernels": kernel_costs(sf.Params.preset("limit-cycle"), sf.Grid(N)),
        "references": {},
        "ratios": {},
        "cost": {},
        "points": {},
    }
    for name in args.cases:
        case = CASES[name]
        print(f"{name}: references ...", file=sys.stderr)
        refs = references(case, ns, cross, rtol_ref, rtol_n)
        print(f"{name}: sweep ...", file=sys.stderr)
        points = sweep(case, N, solvers, rtols, repeats)
        for n, extra in total_sweeps:
            points += sweep(case, n, solvers, extra, repeats)
        for n, spectral_rtols in ladder:
            points += sweep(case, n, SPECTRALS, spectral_rtols, repeats, "spectral")
        add_errors(points, refs)
        results["references"] |= {f"{name} {k}": r for k, r in refs.items()}
        for k in case.observables:
            for kind in ("time_error", "total_error"):
                n_needed = {f"{lv:.0e}": refs[k][f"N_needed.{lv:.0e}"] for lv in LEVELS} if kind == "total_error" else None
                for level, row in ratios(points, k, kind, n_needed).items():
                    results["ratios"][f"{name} {k} {kind} {level}"] = row
        for p in points:
            key = f"{name} {p['solver']} N={p['N']} rtol={p['rtol']:.0e}"
            results["points"][key] = p
            if p["solver"] in SHAPEFLOW and p["N"] == N and p["discretisation"] == "finite-volume" and "failed" not in p:
                results["cost"][key] = cost_split(p, results["kernels"])
    results["total_runtime_s"] = time.perf_counter() - start_all
    print_tables(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1))
    plot(results, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')} in {results['total_runtime_s']:.0f} s")


if __name__ == "__main__":
    main()
