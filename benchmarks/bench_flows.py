"""Benchmark of flows and gravity (issue 18): the Jacobian strategy. The stepper's block-tridiagonal
Jacobian keeps every term but the fields' dependence on the poses of the cells (the base frame and
the upstream strains; docs/theory.md, "Flows and gravity"). Measured here: (1) the size of the
left-out terms against the kept ones; (2) steps, wall time and error of a stiff rod tumbling in
shear (Jeffery, against the analytic angle) at rtol 1e-6 .. 1e-9; (3) the same for a filament
buckling in compressional flow (eta = 1.1 eta_c), error against a run at rtol 1e-10; baseline in the
same run: the free U-shape (no fields) at N = 100, per step.

Run: PYTHONPATH=src python benchmarks/bench_flows.py [--repeats 3]; prints tables and writes
benchmarks/results/flows.json. Medians of interleaved repeats; the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import shapeflow as sf
from shapeflow.model.dynamics import jacobian_dense, jacobian_sparsity
from shapeflow.model.ends import Layout
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve import stability_flows

RTOLS = (1e-6, 1e-7, 1e-8, 1e-9)
RATE, PHI0, T_SHEAR = 2.0, 1.0, 1.5


def _shear_run(rtol: float) -> dict[str, float]:
    """The Jeffery case of tests/test_flows.py (N = 20, gR = 1e-8: B = 1) at ``rtol``."""
    grid = sf.Grid(20)
    params = sf.Params(flow=(0.0, RATE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), gR=1e-8)
    layout = Layout.of(grid, params)
    t = np.array([np.cos(PHI0), np.sin(PHI0), 0.0])
    y0 = layout.with_base(np.zeros(layout.n_unknowns - 6), -(0.5 - 0.5 * grid.dm[0]) * t, [0.0, 0.0, PHI0])
    ds = sf.simulate(params, T_SHEAR, n_out=15, grid=grid, y0=y0, settings=SolverSettings(rtol=rtol, atol=1e-3 * rtol))
    e1 = Rotation.from_rotvec(ds["base_theta"].values).apply([1.0, 0.0, 0.0])
    exact = np.arctan2(1.0, 1.0 / np.tan(PHI0) + RATE * ds["t"].values)
    error = float(np.abs(np.arctan2(e1[:, 1], e1[:, 0]) - exact).max())
    return {"steps": int(ds.attrs["stat_n_steps"]), "wall_s": float(ds.attrs["stat_solver_wall_s"]), "error_rad": error}


def _buckling_runs(rtols: tuple[float, ...]) -> dict[str, dict[str, float]]:
    """The growing mode at 1.1 eta_c (N = 50, t = 0.06): curvature error against rtol 1e-10."""
    grid = sf.Grid(50)
    eta = 1.1 * stability_flows.buckling_threshold(0.5)
    params = sf.Params(flow=(eta, 0.0, 0.0, 0.0, -eta, 0.0, 0.0, 0.0, 0.0), drag_ratio=0.5)
    _, vector, y = stability_flows.full_model_growth(params, grid)
    y0 = y + 1e-4 * vector / np.abs(vector[6:]).max()

    def run(rtol: float) -> tuple[np.ndarray, dict[str, float]]:
        ds = sf.simulate(params, 0.06, n_out=6, grid=grid, y0=y0, settings=SolverSettings(rtol=rtol, atol=1e-3 * rtol))
        return ds["Pi"].values, {"steps": int(ds.attrs["stat_n_steps"]), "wall_s": float(ds.attrs["stat_solver_wall_s"])}

    reference, _ = run(1e-10)
    out = {}
    for rtol in rtols:
        Pi, stats = run(rtol)
        out[f"{rtol:g}"] = stats | {"error_rel": float(np.abs(Pi - reference).max() / np.abs(reference).max())}
    return out


def _left_out() -> dict[str, float]:
    """Largest entry of the exact Jacobian, of its kept (banded) error and of the left-out terms (shear RATE, N = 20)."""
    grid = sf.Grid(20)
    params = sf.Params(alpha=10.0, flow=(0.0, RATE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), gravity=(0.0, 0.0, -1.0))
    y = np.random.default_rng(1).normal(size=Layout.of(grid, params).n_unknowns) * 1e-2
    exact = stability_flows.exact_jacobian(params, grid, y)
    diff = np.abs(jacobian_dense(params, grid, y) - exact)
    band = jacobian_sparsity(y.size // 6)
    return {"max_entry": float(np.abs(exact).max()), "left_out_in_band": float(diff[band].max()), "left_out_off_band": float(diff[~band].max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    sf.simulate(sf.Params(alpha=50.0), 1e-3, n_out=1, grid=sf.Grid(20))  # compile (cached afterwards)
    _shear_run(1e-5)
    shear: dict[str, list[dict[str, float]]] = {f"{r:g}": [] for r in RTOLS}
    baseline: list[float] = []
    for _ in range(args.repeats):
        for rtol in RTOLS:
            shear[f"{rtol:g}"].append(_shear_run(rtol))
        ds = sf.simulate(sf.Params(alpha=50.0), 0.5, n_out=20, grid=sf.Grid(100))
        baseline.append(1e3 * float(ds.attrs["stat_solver_wall_s"]) / int(ds.attrs["stat_n_steps"]))
    result: dict[str, object] = {"jacobian": _left_out()}
    result["shear_jeffery"] = {k: {key: float(np.median([r[key] for r in runs])) for key in runs[0]} for k, runs in shear.items()}
    result["buckling_1.1"] = _buckling_runs(RTOLS[:3])
    result["u_shape_ms_per_step"] = float(np.median(baseline))
    print("Jacobian:", result["jacobian"])
    print(f"{'rtol':>6s} {'steps':>8s} {'wall [s]':>9s} {'ms/step':>8s} {'error':>10s}   (shear, Jeffery)")
    for k, r in result["shear_jeffery"].items():
        print(f"{k:>6s} {r['steps']:8.0f} {r['wall_s']:9.3f} {1e3 * r['wall_s'] / r['steps']:8.3f} {r['error_rad']:10.2e}")
    for k, r in result["buckling_1.1"].items():
        print(f"{k:>6s} {r['steps']:8.0f} {r['wall_s']:9.3f} {r['error_rel']:10.2e}   (buckling, N = 50)")
    print(f"U-shape (no fields), N = 100: {result['u_shape_ms_per_step']:.3f} ms/step")
    result["note"] = f"medians of {args.repeats} interleaved repeats (shear and baseline); shared 2-core machine"
    out = Path(__file__).parent / "results" / "flows.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
