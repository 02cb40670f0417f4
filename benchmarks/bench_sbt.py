"""Benchmark of slender-body drag in the integrator (issue 18; docs/theory.md, "Slender-body theory
in the integrator"): the Jacobian strategy, the U-shape against the local drag, the cost per step.

1. Strategies on the U-shape (alpha = 50, paper's initial condition, aspect 0.01) from t = 0 to
   T_STRATEGY, N = 50, 100, 200, each against a tight reference (the package's path at rtol 1e-10,
   atol 1e-13): (a) RODAS5 with the rod's block-tridiagonal Jacobian of the local drag with SBT's ln
   coefficients (the model's own ``jacobian`` in 6 x 6 blocks), stopped after WALL_LIMIT s; (b) BDF
   (scipy) with the dense Jacobian by forward differences (n + 1 right-hand sides, the package's path
   until this benchmark's revision) and a dense LU; (b') the same with the exact dense Jacobian by
   complex steps; (c) BDF with the analytic O(N^2) dense Jacobian (``sbt.dense_jacobian_into``; the
   package's path for hydro='sbt'); (d) RODAS5 and (e) the Rosenbrock-W method ROS34PW2 (its W_REUSE
   policy) in the compiled stepper with the analytic Jacobian in one dense block (LAPACK inverse, BLAS
   solves). GMRES on J v is not measured: the analytic Jacobian costs a few right-hand sides' worth of
   O(N^2) work, and the LUs, not the Jacobians, are what (c) to (e) spend their time on.
2. The U-shape with SBT at N = 100 to t = 0.5 against the local-drag run (RODAS5): medians of
   interleaved repeats of the solver's wall time (``solver_wall_s``, compilation excluded) of the local
   drag, the package's SBT path (c) and the former one (b); (d) and (e) once. Each SBT run's final
   state and mean speed against the tight reference (c at rtol 1e-10).
3. Cost per step of the package's SBT path and of its parts (one right-hand side, one analytic, one
   difference and one exact complex-step Jacobian, one dense LU) for N = 50 to 400 (U-shape to T_COST),
   with the growth exponents; the former path's (b) cost per step alongside.

BLAS runs on one thread (the package's SBT path sets it; here too, for the parts). The machine is
shared by several sessions (2 cores): ratios in one run are meaningful, absolute times less so.

Run: PYTHONPATH=src python benchmarks/bench_sbt.py [--repeats 3]; prints tables and writes
benchmarks/results/sbt.json (about 10 minutes, half of it N = 400).
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # before numpy loads BLAS

import argparse
import contextlib
import json
import math
import platform
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import scipy.linalg

import shapeflow as sf
from shapeflow.analysis.summary import summary
from shapeflow.model import sbt
from shapeflow.model.initial import paper
from shapeflow.model.rod import StepRecord
from shapeflow.numerics import rodas
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve.integrate import _method, _one_blas_thread, _workspace

ASPECT = 0.01
T_STRATEGY = 1e-3
WALL_LIMIT = 20.0
STRATEGY_SIZES = (50, 100, 200)
COST_SIZES = (50, 100, 200, 400)
T_COST = 0.05
#: The former path's difference Jacobian: relative step, and the floor of |y_j| it scales with.
DIFFERENCE_STEP, DIFFERENCE_FLOOR = 1e-7, 1e-3


def _params() -> sf.Params:
    return sf.Params.preset("u-shape", hydro="sbt", aspect=ASPECT)


def _difference_jacobian(m: sbt.Slender) -> Callable[[float, np.ndarray], np.ndarray]:
    """J(t, y) by forward differences of the real right-hand side (n + 1 of them): strategy (b)."""

    def J(t: float, y: np.ndarray) -> np.ndarray:
        f = sbt.timed_rate(m)
        y = np.ascontiguousarray(y, dtype=float)
        f0 = f(t, y)
        out, yp = np.empty((y.size, y.size)), y.copy()
        for j in range(y.size):
            step = DIFFERENCE_STEP * max(abs(y[j]), DIFFERENCE_FLOOR)
            yp[j] = y[j] + step
            out[:, j] = (f(t, yp) - f0) / (yp[j] - y[j])
            yp[j] = y[j]
        return out

    return J


def _exact_jacobian(m: sbt.Slender) -> Callable[[float, np.ndarray], np.ndarray]:
    """The exact complex-step Jacobian J(t, y) of the model m (autonomous runs): strategy (b')."""
    return lambda t, y: sbt._complex_step_jacobian(m, y)


#: BDF's Jacobian by strategy (the package's own for (c)).
BDF_JACOBIANS = {"(b)": _difference_jacobian, "(b')": _exact_jacobian, "(c)": sbt.timed_jacobian}
NAMES = {
    "(a)": "(a) RODAS5, local block-tridiagonal Jacobian",
    "(b)": "(b) BDF, dense Jacobian (differences)",
    "(b')": "(b') BDF, exact dense Jacobian (complex steps)",
    "(c)": "(c) BDF, analytic dense Jacobian (the package's)",
    "(d)": "(d) RODAS5, analytic dense Jacobian",
    "(e)": "(e) ROS34PW2, analytic dense Jacobian, W_REUSE",
}


@contextlib.contextmanager
def _bdf_jacobian(key: str) -> Iterator[None]:
    """The package's BDF path with the Jacobian of strategy ``key``."""
    analytic, sbt.timed_jacobian = sbt.timed_jacobian, BDF_JACOBIANS[key]
    try:
        yield
    finally:
        sbt.timed_jacobian = analytic


def _run(n: int, t_end: float, rtol: float = 1e-6, atol: float = 1e-9, key: str = "(c)", n_out: int = 1):
    """The package's SBT path (BDF) from the paper's initial condition with the Jacobian of ``key``: the Dataset."""
    with _bdf_jacobian(key):
        return sf.simulate(_params(), t_end, n_out=n_out, grid=sf.Grid(n), settings=SolverSettings(rtol=rtol, atol=atol))


def _stats(ds) -> dict:
    return {k[5:]: ds.attrs[k] for k in ds.attrs if k.startswith("stat_")}


def _error(y: np.ndarray, ref: np.ndarray) -> float:
    """Largest error in the curvature fields Pi2, Pi3, relative to their largest value."""
    a, b = y.reshape(-1, 6)[:, 4:], ref.reshape(-1, 6)[:, 4:]
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def rosenbrock(n: int, ref: np.ndarray | None, t_end: float, key: str, n_out: int = 1) -> tuple[dict[str, object], np.ndarray]:
    """Strategies (a), (d), (e): the compiled stepper on the SBT model to t_end with n_out outputs
    (each a step end, as a run's), the Jacobian by the workspace ((a): 6 x 6 blocks, the local
    approximation; (d), (e): one dense block, the analytic one), stopped after WALL_LIMIT s; the row
    and the final state."""
    grid = sf.Grid(n)
    m = sbt.model_of(_params(), grid)
    y = paper(grid, 1e-3, None)
    f = sbt.rate(m, y)
    stats, ctrl, t, h = np.zeros(rodas.N_STATS, dtype=np.int64), np.zeros(2), 0.0, 1e-7
    tableau = rodas.ROS34PW2 if key == "(e)" else rodas.RODAS5
    lin = _workspace(y, grid) if key == "(a)" else rodas.workspace(y.size, y.size)
    t_out = np.linspace(0.0, t_end, n_out + 1)[1:]
    start = time.perf_counter()
    status, i = rodas.PAUSED, 0
    with _one_blas_thread():
        while status in (rodas.PAUSED, rodas.OK) and i < t_out.size and time.perf_counter() - start < WALL_LIMIT:
            status, t, h = rodas.advance(
                m, y, f, t, h, float(t_out[i]), float(t_out[i]), 1e-6, 1e-9, math.inf, 1e-14, 10**9, stats, ctrl, *StepRecord(0).buffers(),
                np.empty((0, y.size)), False, 200, *_method(tableau, rodas.default_reuse(tableau)), *lin,
            )  # fmt: skip
            i += status == rodas.OK
    wall = time.perf_counter() - start
    done = status == rodas.OK and i == t_out.size
    row = {
        "strategy": NAMES[key], "n": n, "t_reached": t, "wall_s": wall, "steps": int(stats[rodas.S_STEPS]),
        "rejected": int(stats[rodas.S_REJECT]), "jacobians": int(stats[rodas.S_JAC]), "lu": int(stats[rodas.S_LU]),
        "mean_step": t / max(1, int(stats[rodas.S_STEPS])), "error": _error(y, ref) if done and ref is not None else None,
    }  # fmt: skip
    return row, y


def bdf(n: int, ref: np.ndarray, key: str) -> dict[str, object]:
    """Strategies (b), (b'), (c): the package's BDF path at rtol 1e-6, atol 1e-9 with their Jacobians."""
    ds = _run(n, T_STRATEGY, key=key)
    st = _stats(ds)
    return {
        "strategy": NAMES[key], "n": n, "t_reached": T_STRATEGY, "wall_s": st["solver_wall_s"], "steps": st["n_steps"],
        "rejected": None, "jacobians": st["n_jac_evals"], "lu": st["n_lu"], "mean_step": T_STRATEGY / st["n_steps"],
        "error": _error(ds["state"].values, ref),
    }  # fmt: skip


def u_shape(repeats: int) -> dict[str, object]:
    """SBT against local drag (RODAS5), U-shape at N = 100 to t = 0.5: medians of interleaved repeats
    of the local drag, (c) and (b); (d), (e) once; errors of the final state and mean speed against (c)
    at rtol 1e-10."""
    grid, t_end = sf.Grid(100), 0.5
    ref = _run(100, t_end, 1e-10, 1e-13, n_out=50)
    ref_y, ref_speed = ref["state"].values, summary(ref)["speed_mean"]
    walls: dict[str, list[float]] = {"local": [], "(c)": [], "(b)": []}
    steps: dict[str, int] = {}
    lu: dict[str, int] = {}
    jacobians: dict[str, int] = {}
    errors: dict[str, dict[str, float]] = {}
    for _ in range(repeats):
        for name in walls:
            ds = sf.simulate(sf.Params.preset("u-shape"), t_end, n_out=50, grid=grid) if name == "local" else _run(100, t_end, key=name, n_out=50)
            st = _stats(ds)
            walls[name].append(float(st["solver_wall_s"]))
            steps[name], lu[name], jacobians[name] = int(st["n_steps"]), int(st["n_lu"]), int(st["n_jac_evals"])
            if name != "local":
                errors[name] = {"state": _error(ds["state"].values, ref_y), "speed_mean": abs(summary(ds)["speed_mean"] / ref_speed - 1.0)}
    med = {k: float(np.median(v)) for k, v in walls.items()}
    for key in ("(d)", "(e)"):
        row, y = rosenbrock(100, ref_y, t_end, key, n_out=50)
        walls[key], med[key], steps[key], lu[key], jacobians[key] = [row["wall_s"]], row["wall_s"], row["steps"], row["lu"], row["jacobians"]
        errors[key] = {"state": _error(y, ref_y)}
    return {"wall_s": walls, "median_s": med, "steps": steps, "lu": lu, "jacobians": jacobians, "errors": errors,
            "reference_speed_mean": ref_speed, "ratio": {k: med[k] / med["local"] for k in med if k != "local"},
            "per_step_ms": {k: 1e3 * med[k] / steps[k] for k in med}}  # fmt: skip


def _timed(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def cost(n: int) -> dict[str, float]:
    """Cost per step of the package's SBT path (U-shape to T_COST) and of its parts [ms] at N = n, and
    the former path's (b) cost per step."""
    grid = sf.Grid(n)
    m = sbt.model_of(_params(), grid)
    y = paper(grid, 0.1, None)
    few = 1 if n >= 400 else 3
    rhs_ms = 1e3 * _timed(lambda: [sbt.rate(m, y) for _ in range(10)]) / 10
    with _one_blas_thread():
        jac_ms = 1e3 * _timed(lambda: sbt.analytic_jacobian(m, y))
        difference_ms = 1e3 * _timed(lambda: _difference_jacobian(m)(0.0, y), few)
        exact_ms = 1e3 * _timed(lambda: sbt._complex_step_jacobian(m, y), 1)
        A = np.eye(y.size) - 1e-4 * sbt.analytic_jacobian(m, y)
        lu_ms = 1e3 * _timed(lambda: scipy.linalg.lu_factor(A), few)
    st, former = _stats(_run(n, T_COST)), _stats(_run(n, T_COST, key="(b)"))
    return {"n": n, "unknowns": y.size, "rhs_ms": rhs_ms, "jacobian_ms": jac_ms, "difference_jacobian_ms": difference_ms,
            "exact_jacobian_ms": exact_ms, "lu_ms": lu_ms, "steps": st["n_steps"], "jacobians": st["n_jac_evals"], "lu": st["n_lu"],
            "wall_s": st["solver_wall_s"], "per_step_ms": 1e3 * st["solver_wall_s"] / st["n_steps"],
            "former_wall_s": former["solver_wall_s"], "former_per_step_ms": 1e3 * former["solver_wall_s"] / former["n_steps"]}  # fmt: skip


def _exponents(rows: list[dict[str, float]], key: str) -> list[float | None]:
    base = rows[0]
    return [None if r is base else math.log(r[key] / base[key]) / math.log(r["n"] / base["n"]) for r in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    sbt.warm_up()
    for key in ("(a)", "(d)"):
        rosenbrock(8, None, 1e-6, key)  # compiles (or loads) the stepper for the SBT model, both workspaces
    strategies = []
    print(f"1. Jacobian strategies, U-shape from t = 0 to {T_STRATEGY:g}, aspect {ASPECT:g} (error: max |Pi - Pi_ref| / max |Pi_ref|)")
    print(f"{'strategy':>50s} {'N':>4s} {'t reached':>10s} {'steps':>6s} {'rej':>5s} {'jacs':>5s} {'LUs':>5s} {'mean step':>10s} {'wall s':>7s} {'error':>9s}")
    for n in STRATEGY_SIZES:
        ref = _run(n, T_STRATEGY, 1e-10, 1e-13)["state"].values
        rows = [rosenbrock(n, ref, T_STRATEGY, "(a)")[0], *(bdf(n, ref, key) for key in ("(b)", "(b')", "(c)")),
                *(rosenbrock(n, ref, T_STRATEGY, key)[0] for key in ("(d)", "(e)"))]  # fmt: skip
        for row in rows:
            strategies.append(row)
            err = "-" if row["error"] is None else f"{row['error']:.2e}"
            rej = "-" if row["rejected"] is None else str(row["rejected"])
            print(f"{row['strategy']:>50s} {n:4d} {row['t_reached']:10.3g} {row['steps']:6d} {rej:>5s} {row['jacobians']:5d} {row['lu']:5d} "
                  f"{row['mean_step']:10.2e} {row['wall_s']:7.2f} {err:>9s}", flush=True)  # fmt: skip
    print(f"\n2. U-shape N = 100 to t = 0.5, {args.repeats} interleaved repeats (errors against (c) at rtol 1e-10)")
    race = u_shape(args.repeats)
    for key, wall in race["median_s"].items():
        e = race["errors"].get(key, {})
        text = "" if not e else f", error {e['state']:.2e}" + (f", speed {e['speed_mean']:.2e}" if "speed_mean" in e else "")
        ratio = "" if key == "local" else f", {race['ratio'][key]:.1f} x local"
        print(f"   {key:>5s}: {wall:.3f} s, {race['steps'][key]} steps, {race['jacobians'][key]} Jacobians, {race['lu'][key]} LUs{ratio}{text}")
    print(f"   goal: SBT < 10 x local; the package's path (c): {race['ratio']['(c)']:.1f}")
    print(f"\n3. Cost of the package's SBT path (c), U-shape to t = {T_COST:g}; the former path (b) alongside")
    rows = [cost(n) for n in COST_SIZES]
    keys = ("rhs_ms", "jacobian_ms", "difference_jacobian_ms", "exact_jacobian_ms", "lu_ms", "per_step_ms", "former_per_step_ms")
    for key in keys:
        for r, e in zip(rows, _exponents(rows, key)):
            r[f"{key}_exponent"] = e
    print(f"{'N':>4s} {'unknowns':>8s} {'rhs ms':>7s} {'jac ms':>7s} {'diff ms':>8s} {'exact ms':>9s} {'LU ms':>7s} {'steps':>6s} {'jacs':>5s} "
          f"{'LUs':>5s} {'ms/step':>8s} {'exp':>5s} {'(b) ms/step':>11s}")  # fmt: skip
    for r in rows:
        e = r["per_step_ms_exponent"]
        print(f"{r['n']:4d} {r['unknowns']:8d} {r['rhs_ms']:7.3f} {r['jacobian_ms']:7.2f} {r['difference_jacobian_ms']:8.1f} {r['exact_jacobian_ms']:9.1f} "
              f"{r['lu_ms']:7.2f} {r['steps']:6d} {r['jacobians']:5d} {r['lu']:5d} {r['per_step_ms']:8.2f} {'-' if e is None else f'{e:5.2f}'} "
              f"{r['former_per_step_ms']:11.2f}")  # fmt: skip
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
