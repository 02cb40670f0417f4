"""Benchmark: the canonical runs at N = 100, rtol = 1e-6, atol = 1e-9 against a plain baseline.

Baseline (measured in the same run): scipy's BDF (the solver of ``solve_ivp(method="BDF")``) with the numpy
right-hand side (``dynamics.rhs_numpy``) and a finite-difference Jacobian restricted to the
block-tridiagonal ``jac_sparsity``. shapeflow: the compiled Rosenbrock steppers with the analytic
Jacobian, each method of ``shapeflow.numerics.rodas.ALL_METHODS``; ``shapeflow`` in the JSON is the default
method (``SolverSettings().method``), ``methods`` holds all of them.

Prints a table and writes JSON (default benchmarks/results/solver.json). Medians of
``--repeats`` runs (default 3). Usage::

    python benchmarks/bench_solver.py [--repeats 3] [--cases u-shape limit-cycle chaos] [--out FILE]

``--reuse`` measures instead the Jacobian-reuse policies of the Rosenbrock-W methods
(``rodas.Reuse``; :data:`REUSE_POLICIES`) on the U-shape (t 0.5), the limit cycle (t 0.5), the
chaos case (t 0.1) and the hairpin (t 0.3) at rtol 1e-4 and 1e-6 (atol 1e-3 rtol), against RODAS5
in the same run: steps, rejections, Jacobians, factorisations, reused factorisations, wall time
(median of interleaved repeats) and the relative error of the final state and of the case's
observable (speed, period, rotation rate) against RODAS5 at rtol 1e-11. Writes
benchmarks/results/reuse.json::

    python benchmarks/bench_solver.py --reuse [--repeats 3] [--reuse-cases u-shape hairpin]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import BDF
from scipy.linalg import lapack

import shapeflow as sf
from shapeflow.model import dynamics, initial
from shapeflow.model.ends import PAPER_ENDS
from shapeflow.model.grid import mean_speed
from shapeflow.numerics import rodas
from shapeflow.numerics.stepping import output_times
from shapeflow.solve.integrate import integrate

CASES = {"u-shape": (0.5, 200), "limit-cycle": (0.5, 2000), "chaos": (0.1, 200)}
REUSE_CASES = {**CASES, "hairpin": (0.3, 60)}
#: The policies measured by --reuse (the W-methods' own, rodas.W_REUSE, is added per method).
REUSE_POLICIES = {
    "every step": rodas.EVERY_STEP,
    "J kept 20, refactor every try": rodas.Reuse(20, 1.0, 1.0),
    "J, LU kept 20": rodas.Reuse(20, 0.5, 1.4),
    "J, LU kept 20, refresh at err > 0.3": rodas.Reuse(20, 0.5, 1.4, 0.3),
    "J, LU kept 100, refresh at err > 0.5": rodas.Reuse(100, 0.5, 1.4, 0.5),
}
REUSE_RTOLS = (1e-4, 1e-6)
N, RTOL, ATOL = 100, 1e-6, 1e-9
DEFAULT_METHOD = sf.SolverSettings().method


def period(t: np.ndarray, signal: np.ndarray) -> float | None:
    """Mean spacing of upward zero crossings of signal - mean over the second half of the run;
    None for a signal that is flat there (a steady state: its crossings are round-off)."""
    keep = t >= t[0] + 0.5 * (t[-1] - t[0])
    t, x = t[keep], signal[keep] - signal[keep].mean()
    if np.ptp(x) <= 1e-6 * np.abs(signal[keep]).max():
        return None
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    if i.size < 3:
        return None
    crossings = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    return float(np.mean(np.diff(crossings)))


def observables(grid: sf.Grid, params: sf.Params, t: np.ndarray, Y: np.ndarray) -> dict[str, float | None]:
    """Final mean speed and the period of the midpoint Pi3."""
    v, _ = dynamics.node_velocities(Y[-1], params.coefficients(grid.n + 1), grid)
    mid = Y[:, 6 * (grid.n // 2 - 1) + 5]
    return {"speed": mean_speed(v, grid.weights), "period": period(t, mid)}


def run_shapeflow(params: sf.Params, grid: sf.Grid, t_out: np.ndarray, method: str) -> dict:
    traj = integrate(params, grid, initial.paper(grid), t_out, sf.SolverSettings(rtol=RTOL, atol=ATOL, method=method))
    s = traj.stats
    return {
        "wall_s": s["solver_wall_s"],
        "steps": s["n_steps"],
        "rhs": s["n_rhs_evals"],
        "jac": s["n_jac_evals"],
        **observables(grid, params, traj.t, traj.Y),
    }


def reuse_study(cases: list[str], repeats: int) -> dict:
    """The --reuse measurement (module text): per case, rtol, method and policy, the counters, the
    median wall time and the errors against the rtol 1e-11 reference."""
    grid = sf.Grid(N)
    runs = [("rodas5", "every step", rodas.EVERY_STEP)]
    for name, tab in rodas.W_METHODS.items():
        own = rodas.default_reuse(tab)
        runs += [(name, f"default: {own.describe()}", own)] + [(name, k, v) for k, v in REUSE_POLICIES.items()]
    out: dict[str, dict] = {}
    for case in cases:
        t_end, n_out = REUSE_CASES[case]
        params, t_out = sf.Params.preset(case), output_times(t_end, n_out)
        ref = integrate(params, grid, initial.paper(grid), t_out, sf.SolverSettings(rtol=1e-11, atol=1e-14))
        ref_obs = _observable(case, grid, params, ref.t, ref.Y)
        rows: dict[tuple[float, str, str], dict] = {}
        for _ in range(repeats):  # interleaved
            for rtol in REUSE_RTOLS:
                for method, label, policy in runs:
                    settings = sf.SolverSettings(rtol=rtol, atol=1e-3 * rtol, method=method)
                    traj = integrate(params, grid, initial.paper(grid), t_out, settings, reuse=policy)
                    st = traj.stats
                    row = rows.setdefault((rtol, method, label), {"wall_s_all": []})
                    row["wall_s_all"].append(st["solver_wall_s"])
                    obs = _observable(case, grid, params, traj.t, traj.Y)
                    row |= {k: st[k] for k in ("n_steps", "n_rejected", "n_jac_evals", "n_lu", "n_factor_reused")}
                    row["state_error"] = float(np.linalg.norm(traj.Y[-1] - ref.Y[-1]) / np.linalg.norm(ref.Y[-1]))
                    row["observable_error"] = None if obs is None or ref_obs is None else abs(obs / ref_obs - 1)
        for (rtol, method, label), row in rows.items():
            row["wall_s"] = statistics.median(row["wall_s_all"])
            row["wall_vs_rodas5"] = row["wall_s"] / statistics.median(rows[rtol, "rodas5", "every step"]["wall_s_all"])
            key = f"{case} rtol={rtol:.0e} {method} [{label}]"
            print(f"{key}: {row['wall_s']:.3f} s ({row['wall_vs_rodas5']:.2f} x rodas5), steps {row['n_steps']}, rejected "
                  f"{row['n_rejected']}, J {row['n_jac_evals']}, LU {row['n_lu']}, reused {row['n_factor_reused']}, "
                  f"state error {row['state_error']:.1e}, observable error {_e(row['observable_error'])}", file=sys.stderr)
            out[key] = row
    return out


def _e(v: float | None) -> str:
    return "-" if v is None else f"{v:.1e}"


def _observable(case: str, grid: sf.Grid, params: sf.Params, t: np.ndarray, Y: np.ndarray) -> float | None:
    """The case's observable: the limit cycle's period, the hairpin's rotation rate, else the speed."""
    if case == "limit-cycle":
        return observables(grid, params, t, Y)["period"]
    v, Omega = dynamics.node_velocities(Y[-1], params.coefficients(grid.n + 1), grid)
    return mean_speed(Omega if case == "hairpin" else v, grid.weights)


def run_baseline(params: sf.Params, grid: sf.Grid, t_out: np.ndarray) -> dict:
    """scipy BDF stepped by hand (as solve_ivp does) to count its steps; outputs from its dense output."""
    coef = params.coefficients(grid.n + 1)
    start = time.perf_counter()
    solver = BDF(
        lambda t, y: dynamics.rhs_numpy(y, coef, grid.dm, grid.dn, PAPER_ENDS),
        t_out[0],
        initial.paper(grid),
        t_out[-1],
        rtol=RTOL,
        atol=ATOL,
        jac_sparsity=dynamics.jacobian_sparsity(grid.n_interior),
    )
    Y = np.empty((t_out.size, grid.n_unknowns))
    Y[0] = solver.y
    i, steps = 1, 0
    while solver.status == "running":
        message = solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"baseline failed: {message}")
        steps += 1
        if i < t_out.size and t_out[i] <= solver.t:
            dense = solver.dense_output()
            while i < t_out.size and t_out[i] <= solver.t:
                Y[i] = dense(t_out[i])
                i += 1
    wall = time.perf_counter() - start
    return {
        "wall_s": wall,
        "steps": steps,
        "rhs": int(solver.nfev),
        "jac": int(solver.njev),
        **observables(grid, params, t_out, Y),
    }


def reference_step_cost(params: sf.Params, grid: sf.Grid, repeats: int = 2000) -> float:
    """Seconds for one banded LAPACK LU (dgbtrf) of I - gamma J plus one compiled right-hand side."""
    coef = params.coefficients(grid.n + 1)
    y = initial.random(grid, amplitude=1.0)
    J = dynamics.blocks_to_dense(*dynamics.jacobian_blocks(y, coef, grid.dm, grid.dn, PAPER_ENDS))
    A = np.eye(J.shape[0]) - 1e-5 * J
    kl = ku = 11
    ab = np.zeros((2 * kl + ku + 1, A.shape[0]))
    for j in range(A.shape[0]):
        for i in range(max(0, j - ku), min(A.shape[0], j + kl + 1)):
            ab[kl + ku + i - j, j] = A[i, j]
    samples = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeats):
            lapack.dgbtrf(ab, kl, ku)
            dynamics.rhs(y, coef, grid.dm, grid.dn, PAPER_ENDS)
        samples.append((time.perf_counter() - start) / repeats)
    return statistics.median(samples)


def cold_compile_seconds() -> float:
    """Wall time of a first small run in a fresh process with an empty numba cache."""
    code = "import shapeflow as sf; sf.simulate(sf.Params(alpha=50), 0.01, n_out=2, grid=sf.Grid(20))"
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=env)
        return time.perf_counter() - start


def median_of(runs: list[dict]) -> dict:
    out = {}
    for key in runs[0]:
        values = [r[key] for r in runs if r[key] is not None]
        out[key] = statistics.median(values) if values else None
    out["wall_s_all"] = [r["wall_s"] for r in runs]
    return out


def compare(ours: dict, base: dict, ref: float) -> dict:
    """Speed-up, cost per step and the agreement of the observables with the baseline."""
    per_step = ours["wall_s"] / ours["steps"]
    row = {"speedup": base["wall_s"] / ours["wall_s"], "us_per_step": 1e6 * per_step, "per_step_vs_reference": per_step / ref}
    if ours["period"] and base["period"]:
        row["period_rel_diff"] = abs(ours["period"] / base["period"] - 1)
    row["speed_rel_diff"] = abs(ours["speed"] / base["speed"] - 1)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--out", type=Path, default=None, help="default: results/solver.json (--reuse: results/reuse.json)")
    parser.add_argument("--reuse", action="store_true", help="measure the W-methods' Jacobian-reuse policies instead")
    parser.add_argument("--reuse-cases", nargs="+", default=list(REUSE_CASES), choices=list(REUSE_CASES))
    args = parser.parse_args()
    if args.reuse:
        sf.simulate(sf.Params(alpha=50), 0.01, n_out=2, grid=sf.Grid(N))
        start = time.perf_counter()
        rows = reuse_study(args.reuse_cases, args.repeats)
        results = {
            "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
                        "load": "shared with other busy sessions (timings indicative; ratios from interleaved runs)"},
            "settings": {"N": N, "rtols": list(REUSE_RTOLS), "atol_per_rtol": 1e-3, "repeats": args.repeats, "reference": "rodas5, rtol 1e-11",
                         "cases": {c: {"t_end": REUSE_CASES[c][0], "n_out": REUSE_CASES[c][1]} for c in args.reuse_cases}},
            "runs": rows,
            "total_runtime_s": time.perf_counter() - start,
        }
        out = args.out or Path(__file__).parent / "results" / "reuse.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=1))
        print(f"wrote {out}")
        return
    args.out = args.out or Path(__file__).parent / "results" / "solver.json"

    grid = sf.Grid(N)
    sf.simulate(sf.Params(alpha=50), 0.01, n_out=2, grid=grid)  # load the compiled kernels
    results: dict[str, object] = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "settings": {"N": N, "rtol": RTOL, "atol": ATOL, "repeats": args.repeats},
        "cold_compile_s": cold_compile_seconds(),
        "cases": {},
    }
    ref = reference_step_cost(sf.Params.preset("limit-cycle"), grid)
    results["reference_step_s"] = ref
    for case in args.cases:
        t_end, n_out = CASES[case]
        params = sf.Params.preset(case)
        t_out = output_times(t_end, n_out)
        runs: dict[str, list[dict]] = {"baseline": [], **{m: [] for m in rodas.ALL_METHODS}}
        for _ in range(args.repeats):  # interleaved, so that a change in machine load hits all alike
            runs["baseline"].append(run_baseline(params, grid, t_out))
            for method in rodas.ALL_METHODS:
                runs[method].append(run_shapeflow(params, grid, t_out, method))
        base = median_of(runs["baseline"])
        methods = {}
        for method in rodas.ALL_METHODS:
            ours = median_of(runs[method])
            methods[method] = {**ours, **compare(ours, base, ref)}
            print(f"{case} {method}: {ours['wall_s']:.3g} s vs baseline {base['wall_s']:.3g} s", file=sys.stderr)
        default = methods[DEFAULT_METHOD]
        results["cases"][case] = {
            "t_end": t_end,
            "method": DEFAULT_METHOD,
            "shapeflow": {k: default[k] for k in ("wall_s", "steps", "rhs", "jac", "speed", "period", "wall_s_all")},
            "baseline": base,
            **{k: default[k] for k in ("speedup", "us_per_step", "per_step_vs_reference", "period_rel_diff", "speed_rel_diff") if k in default},
            "methods": {m: {k: v for k, v in r.items() if k != "wall_s_all"} for m, r in methods.items()},
        }

    print(f"cold compile (first run, empty cache): {results['cold_compile_s']:.1f} s")
    print(f"reference step (dgbtrf + one rhs): {1e6 * ref:.0f} us")
    header = f"{'case':>12} {'method':>7} {'ours s':>8} {'base s':>8} {'speedup':>8} {'steps':>7} {'rhs':>8} {'jac':>6} {'base steps':>10} {'base rhs':>8} {'base jac':>8} {'us/step':>8} {'x ref':>6} {'speed':>9} {'period':>10} {'d period':>9}"
    print(header)
    for case, r in results["cases"].items():
        b = r["baseline"]
        for method, o in r["methods"].items():
            period_text = f"{o['period']:.6g}" if o["period"] else "-"
            dp = f"{o['period_rel_diff']:.1e}" if "period_rel_diff" in o else "-"
            print(
                f"{case:>12} {method:>7} {o['wall_s']:8.3f} {b['wall_s']:8.2f} {o['speedup']:8.1f} {o['steps']:7.0f} {o['rhs']:8.0f} "
                f"{o['jac']:6.0f} {b['steps']:10.0f} {b['rhs']:8.0f} {b['jac']:8.0f} {o['us_per_step']:8.0f} {o['per_step_vs_reference']:6.2f} "
                f"{o['speed']:9.5g} {period_text:>10} {dp:>9}"
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
