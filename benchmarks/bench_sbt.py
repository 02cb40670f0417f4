"""Benchmark of slender-body drag in the integrator (issue 18; docs/theory.md, "Slender-body theory
in the integrator"): the Jacobian strategy, the U-shape against the local drag, the cost per step.

1. Strategies on the U-shape (alpha = 50, paper's initial condition, aspect 0.01) from t = 0 to
   T_STRATEGY, N = 50, 100, 200, each against a tight reference (BDF, rtol 1e-10, atol 1e-13):
   (a) RODAS5 with the rod's block-tridiagonal Jacobian of the local drag with SBT's ln
   coefficients (the model's own ``jacobian``), stopped after WALL_LIMIT s; (b) BDF (scipy) with
   the dense Jacobian (forward differences, the package's path for hydro='sbt') and a dense LU;
   (b') the same with the exact dense Jacobian by complex steps.
   Strategy (c), GMRES on J v preconditioned by the local block solve, is not measured: each
   iteration costs one complex-step J v, about two SBT right-hand sides (its O(N^2) mobility sum),
   and (a) shows that the local solve is a poor approximation of the SBT stiffness.
2. The U-shape with SBT at N = 100 to t = 0.5 against the local-drag run (RODAS5), medians of
   interleaved repeats of the solver's wall time (``solver_wall_s``, compilation excluded).
3. Cost per step of the SBT path and of its parts (one right-hand side, one difference Jacobian,
   one exact complex-step Jacobian, one dense LU) for N = 50 to 400 (U-shape to T_COST), with the
   growth exponents.

BLAS runs on one thread (the package's SBT path sets it; here too, for the parts). The machine is
shared by several sessions (2 cores): ratios in one run are meaningful, absolute times less so.

Run: PYTHONPATH=src python benchmarks/bench_sbt.py [--repeats 3]; prints tables and writes
benchmarks/results/sbt.json.
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # before numpy loads BLAS

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np
import scipy.linalg

import shapeflow as sf
from shapeflow.model import sbt
from shapeflow.model.initial import paper
from shapeflow.model.rod import StepRecord
from shapeflow.numerics import rodas
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve.integrate import _method, _workspace

ASPECT = 0.01
T_STRATEGY = 1e-3
WALL_LIMIT = 20.0
STRATEGY_SIZES = (50, 100, 200)
COST_SIZES = (50, 100, 200, 400)
T_COST = 0.05


def _params() -> sf.Params:
    return sf.Params.preset("u-shape", hydro="sbt", aspect=ASPECT)


def _final(n: int, t_end: float, rtol: float, atol: float) -> tuple[np.ndarray, dict]:
    """The SBT path (BDF, dense difference Jacobian) from the paper's initial condition: final state and stats."""
    ds = sf.simulate(_params(), t_end, n_out=1, grid=sf.Grid(n), settings=SolverSettings(rtol=rtol, atol=atol))
    return ds["state"].values.copy(), {k[5:]: ds.attrs[k] for k in ds.attrs if k.startswith("stat_")}


def _error(y: np.ndarray, ref: np.ndarray) -> float:
    """Largest error in the curvature fields Pi2, Pi3, relative to their largest value."""
    a, b = y.reshape(-1, 6)[:, 4:], ref.reshape(-1, 6)[:, 4:]
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def rosenbrock_approximate(n: int, ref: np.ndarray | None, t_end: float = T_STRATEGY) -> dict[str, object]:
    """Strategy (a): RODAS5 on the SBT model with its approximate block-tridiagonal Jacobian."""
    grid = sf.Grid(n)
    m = sbt.model_of(_params(), grid)
    y = paper(grid, 1e-3, None)
    f = sbt.rate(m, y)
    stats, ctrl, t, h = np.zeros(rodas.N_STATS, dtype=np.int64), np.zeros(2), 0.0, 1e-6
    lin = _workspace(y, grid)
    start = time.perf_counter()
    status = rodas.PAUSED
    while status == rodas.PAUSED and time.perf_counter() - start < WALL_LIMIT:
        status, t, h = rodas.advance(
            m, y, f, t, h, t_end, t_end, 1e-6, 1e-9, math.inf, 1e-14, 10**9, stats, ctrl, *StepRecord(0).buffers(),
            np.empty((0, y.size)), False, 200, *_method(rodas.RODAS5, rodas.EVERY_STEP), *lin,
        )  # fmt: skip
    wall = time.perf_counter() - start
    return {
        "strategy": "(a) RODAS5, local block-tridiagonal Jacobian", "n": n, "t_reached": t, "wall_s": wall,
        "steps": int(stats[rodas.S_STEPS]), "rejected": int(stats[rodas.S_REJECT]), "mean_step": t / max(1, int(stats[rodas.S_STEPS])),
        "error": _error(y, ref) if status == rodas.OK and ref is not None else None,
    }  # fmt: skip


def bdf_dense(n: int, ref: np.ndarray, exact: bool = False) -> dict[str, object]:
    """Strategy (b): the package's SBT path at rtol 1e-6, atol 1e-9; (b') with the exact Jacobian."""
    if exact:
        difference, sbt.timed_jacobian = sbt.timed_jacobian, _exact_jacobian
    try:
        y, st = _final(n, T_STRATEGY, 1e-6, 1e-9)
    finally:
        if exact:
            sbt.timed_jacobian = difference
    return {
        "strategy": "(b') BDF, exact dense Jacobian (complex steps)" if exact else "(b) BDF, dense Jacobian (differences)", "n": n, "t_reached": T_STRATEGY, "wall_s": st["solver_wall_s"],
        "steps": st["n_steps"], "jacobians": st["n_jac_evals"], "lu": st["n_lu"], "mean_step": T_STRATEGY / st["n_steps"],
        "error": _error(y, ref),
    }  # fmt: skip


def _exact_jacobian(m: sbt.Slender):
    """The exact complex-step Jacobian J(t, y) of the model m (autonomous runs)."""
    return lambda t, y: sbt._dense_jacobian(m, y)


def u_shape(repeats: int) -> dict[str, object]:
    """SBT (BDF) against local drag (RODAS5), U-shape at N = 100 to t = 0.5: medians of interleaved repeats."""
    walls: dict[str, list[float]] = {"local": [], "sbt": []}
    steps: dict[str, int] = {}
    for _ in range(repeats):
        for name, params in (("local", sf.Params.preset("u-shape")), ("sbt", _params())):
            ds = sf.simulate(params, 0.5, n_out=50, grid=sf.Grid(100))
            walls[name].append(float(ds.attrs["stat_solver_wall_s"]))
            steps[name] = int(ds.attrs["stat_n_steps"])
    med = {k: float(np.median(v)) for k, v in walls.items()}
    return {"wall_s": walls, "median_s": med, "steps": steps, "ratio": med["sbt"] / med["local"],
            "per_step_ms": {k: 1e3 * med[k] / steps[k] for k in med}}  # fmt: skip


def _timed(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def cost(n: int) -> dict[str, float]:
    """Cost per step of the SBT path (U-shape to T_COST) and of its parts [ms] at N = n."""
    grid = sf.Grid(n)
    m = sbt.model_of(_params(), grid)
    y = paper(grid, 0.1, None)
    J = sbt.timed_jacobian(m)
    rhs_ms = 1e3 * _timed(lambda: [sbt.rate(m, y) for _ in range(10)]) / 10
    jac_ms = 1e3 * _timed(lambda: J(0.0, y), 1 if n >= 400 else 3)
    exact_ms = 1e3 * _timed(lambda: sbt._dense_jacobian(m, y), 1)
    A = np.eye(y.size) - 1e-4 * J(0.0, y)
    lu_ms = 1e3 * _timed(lambda: scipy.linalg.lu_factor(A), 1 if n >= 400 else 3)
    _, st = _final(n, T_COST, 1e-6, 1e-9)
    return {"n": n, "unknowns": y.size, "rhs_ms": rhs_ms, "jacobian_ms": jac_ms, "exact_jacobian_ms": exact_ms, "lu_ms": lu_ms, "steps": st["n_steps"],
            "jacobians": st["n_jac_evals"], "lu": st["n_lu"], "wall_s": st["solver_wall_s"],
            "per_step_ms": 1e3 * st["solver_wall_s"] / st["n_steps"]}  # fmt: skip


def _exponents(rows: list[dict[str, float]], key: str) -> list[float | None]:
    base = rows[0]
    return [None if r is base else math.log(r[key] / base[key]) / math.log(r["n"] / base["n"]) for r in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    sbt.warm_up()
    rosenbrock_approximate(8, None, 1e-6)  # compiles (or loads) RODAS5 for the SBT model
    strategies = []
    print(f"1. Jacobian strategies, U-shape from t = 0 to {T_STRATEGY:g}, aspect {ASPECT:g} (error: max |Pi - Pi_ref| / max |Pi_ref|)")
    print(f"{'strategy':>48s} {'N':>4s} {'t reached':>10s} {'steps':>8s} {'mean step':>10s} {'wall s':>8s} {'error':>9s}")
    for n in STRATEGY_SIZES:
        ref, _ = _final(n, T_STRATEGY, 1e-10, 1e-13)
        for row in (rosenbrock_approximate(n, ref), bdf_dense(n, ref), bdf_dense(n, ref, exact=True)):
            strategies.append(row)
            err = "-" if row["error"] is None else f"{row['error']:.2e}"
            print(f"{row['strategy']:>48s} {n:4d} {row['t_reached']:10.3g} {row['steps']:8d} {row['mean_step']:10.2e} {row['wall_s']:8.2f} {err:>9s}", flush=True)
    print(f"\n2. U-shape N = 100 to t = 0.5, {args.repeats} interleaved repeats")
    race = u_shape(args.repeats)
    print(f"   local (RODAS5): {race['median_s']['local']:.3f} s, {race['steps']['local']} steps; "
          f"SBT (BDF): {race['median_s']['sbt']:.3f} s, {race['steps']['sbt']} steps; ratio {race['ratio']:.1f} (goal: < 10)")  # fmt: skip
    print(f"\n3. Cost of the SBT path, U-shape to t = {T_COST:g}")
    rows = [cost(n) for n in COST_SIZES]
    for key in ("rhs_ms", "jacobian_ms", "exact_jacobian_ms", "lu_ms", "per_step_ms"):
        for r, e in zip(rows, _exponents(rows, key)):
            r[f"{key}_exponent"] = e
    print(f"{'N':>4s} {'unknowns':>8s} {'rhs ms':>8s} {'jac ms':>9s} {'exact ms':>9s} {'LU ms':>8s} {'steps':>6s} {'jacs':>5s} {'LUs':>5s} {'ms/step':>8s} {'exp':>5s}")
    for r in rows:
        e = r["per_step_ms_exponent"]
        print(f"{r['n']:4d} {r['unknowns']:8d} {r['rhs_ms']:8.3f} {r['jacobian_ms']:9.1f} {r['exact_jacobian_ms']:9.1f} {r['lu_ms']:8.2f} {r['steps']:6d} "
              f"{r['jacobians']:5d} {r['lu']:5d} {r['per_step_ms']:8.2f} {'-' if e is None else f'{e:5.2f}'}")  # fmt: skip
    out = Path(__file__).parent / "results" / "sbt.json"
    out.write_text(json.dumps({
        "machine": {"host": platform.node(), "cpu": platform.machine(), "cores": os.cpu_count(), "blas_threads": 1,
                    "note": "shared by several sessions"},
        "aspect": ASPECT, "t_strategy": T_STRATEGY, "t_cost": T_COST,
        "strategies": {f"{r['strategy'].split()[0]} N = {r['n']}": r for r in strategies}, "u_shape": race,
        "cost": {f"N = {r['n']}": r for r in rows},
    }, indent=1))  # fmt: skip
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
