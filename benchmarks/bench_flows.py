"""Benchmark of flows and gravity (issue 18): the Jacobian strategy and the time stepper. The
stepper's block-tridiagonal Jacobian keeps every term but the fields' dependence on the poses of
the cells (the base frame and the upstream strains; docs/theory.md, "Flows and gravity"). Measured
here: (1) the size of the left-out terms against the kept ones; for each method (RODAS5, RODAS4 and
the Rosenbrock-W methods ROS34PW2, ROS34PW3) at rtol 1e-4 .. 1e-8 (atol = 1e-3 rtol), steps, wall
time and error of (2) a stiff rod tumbling in shear (Jeffery, against the analytic angle), (3) a
filament buckling in compressional flow (eta = 1.1 eta_c), error against W-method runs at rtol
1e-10 (their agreement and RODAS5's at 1e-10 reported), (4) a tilted rod sedimenting (against the
mobility drift); baseline in the same run: the free U-shape (no fields) at N = 100, per step.

Run: PYTHONPATH=src python benchmarks/bench_flows.py [--repeats 3]; prints tables and writes
benchmarks/results/flows.json. Medians of interleaved repeats; the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import shapeflow as sf
from shapeflow.model.dynamics import jacobian_dense, jacobian_sparsity
from shapeflow.model.ends import Layout
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve import stability_flows

METHODS = ("rodas5", "rodas4", "ros34pw2", "ros34pw3")
RTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
EXTRA = {"rodas5": (1e-9,)}  # what RODAS5 needs for the rigid motion in shear
RATE, PHI0, T_SHEAR = 2.0, 1.0, 1.5
Case = Callable[[float, str], dict[str, float]]


def _settings(rtol: float, method: str) -> SolverSettings:
    return SolverSettings(rtol=rtol, atol=1e-3 * rtol, method=method)


def _stats(ds) -> dict[str, float]:
    return {"steps": int(ds.attrs["stat_n_steps"]), "wall_s": float(ds.attrs["stat_solver_wall_s"])}


def _straight(params: sf.Params, grid: sf.Grid, phi: float) -> np.ndarray:
    """The straight rod in the x-y plane at angle phi to x, centred on the origin."""
    layout = Layout.of(grid, params)
    t = np.array([np.cos(phi), np.sin(phi), 0.0])
    return layout.with_base(np.zeros(layout.n_unknowns - 6), -(0.5 - 0.5 * grid.dm[0]) * t, [0.0, 0.0, phi])


def _angle(ds) -> np.ndarray:
    e1 = Rotation.from_rotvec(ds["base_theta"].values).apply([1.0, 0.0, 0.0])
    return np.arctan2(e1[:, 1], e1[:, 0])


def _shear_run(rtol: float, method: str) -> dict[str, float]:
    """The Jeffery case of tests/test_flows.py (N = 20, gR = 1e-8: B = 1): max angle error [rad]."""
    grid = sf.Grid(20)
    params = sf.Params(flow=(0.0, RATE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), gR=1e-8)
    ds = sf.simulate(params, T_SHEAR, n_out=15, grid=grid, y0=_straight(params, grid, PHI0), settings=_settings(rtol, method))
    exact = np.arctan2(1.0, 1.0 / np.tan(PHI0) + RATE * ds["t"].values)
    return _stats(ds) | {"error_rad": float(np.abs(_angle(ds) - exact).max())}


def _sediment_run(rtol: float, method: str) -> dict[str, float]:
    """The tilted rod of tests/test_flows.py (theta = 1, g_par = g_perp / 2, N = 20, t = 0.2): max
    error of the drift [L/T] against the mobility law, and of the angle [rad] (it must not turn)."""
    grid, theta = sf.Grid(20), 1.0
    params = sf.Params(gravity=(0.0, -3.0, 0.0), drag_ratio=0.5)
    phi = -np.pi / 2 + theta
    ds = sf.simulate(params, 0.2, n_out=4, grid=grid, y0=_straight(params, grid, phi), settings=_settings(rtol, method))
    t, e = np.array([np.cos(phi), np.sin(phi), 0.0]), np.array([0.0, -1.0, 0.0])
    U = 3.0 * (t * (t @ e) / params.gT_par + (e - t * (t @ e)) / params.gT)
    drift = np.diff(ds["base_r"].values, axis=0) / np.diff(ds["t"].values)[:, None]
    return _stats(ds) | {"error_drift": float(np.abs(drift - U).max()), "error_rad": float(np.abs(_angle(ds) - phi).max())}


def _buckling_case() -> tuple[Case, dict[str, float]]:
    """The growing mode at 1.1 eta_c (N = 50, t = 0.06): the run, and its references at rtol 1e-10
    (ROS34PW2, checked against ROS34PW3 and RODAS5: relative differences of the curvature)."""
    grid = sf.Grid(50)
    eta = 1.1 * stability_flows.buckling_threshold(0.5)
    params = sf.Params(flow=(eta, 0.0, 0.0, 0.0, -eta, 0.0, 0.0, 0.0, 0.0), drag_ratio=0.5)
    _, vector, y = stability_flows.full_model_growth(params, grid)
    y0 = y + 1e-4 * vector / np.abs(vector[6:]).max()

    def pi(rtol: float, method: str):
        return sf.simulate(params, 0.06, n_out=6, grid=grid, y0=y0, settings=_settings(rtol, method))

    ref = {m: pi(1e-10, m)["Pi"].values for m in ("ros34pw2", "ros34pw3", "rodas5")}
    scale = np.abs(ref["ros34pw2"]).max()
    checks = {f"reference_vs_{m}": float(np.abs(ref[m] - ref["ros34pw2"]).max() / scale) for m in ("ros34pw3", "rodas5")}

    def run(rtol: float, method: str) -> dict[str, float]:
        ds = pi(rtol, method)
        return _stats(ds) | {"error_rel": float(np.abs(ds["Pi"].values - ref["ros34pw2"]).max() / scale)}

    return run, checks


def _left_out() -> dict[str, float]:
    """Largest entry of the exact Jacobian, of its kept (banded) error and of the left-out terms (shear RATE, N = 20)."""
    grid = sf.Grid(20)
    params = sf.Params(alpha=10.0, flow=(0.0, RATE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), gravity=(0.0, 0.0, -1.0))
    y = np.random.default_rng(1).normal(size=Layout.of(grid, params).n_unknowns) * 1e-2
    exact = stability_flows.exact_jacobian(params, grid, y)
    diff = np.abs(jacobian_dense(params, grid, y) - exact)
    band = jacobian_sparsity(y.size // 6)
    return {"max_entry": float(np.abs(exact).max()), "left_out_in_band": float(diff[band].max()), "left_out_off_band": float(diff[~band].max())}


def _sweep(case: Case, repeats: int) -> dict[str, dict[str, dict[str, float]]]:
    """Every method at every rtol, methods interleaved within each repeat: medians per entry."""
    runs: dict[str, dict[str, list[dict[str, float]]]] = {m: {f"{r:g}": [] for r in RTOLS + EXTRA.get(m, ())} for m in METHODS}
    for _ in range(repeats):
        for method in METHODS:
            for rtol in RTOLS + EXTRA.get(method, ()):
                runs[method][f"{rtol:g}"].append(case(rtol, method))
    return {m: {k: {key: float(np.median([r[key] for r in rs])) for key in rs[0]} for k, rs in by.items()} for m, by in runs.items()}


def _print(title: str, table: dict[str, dict[str, dict[str, float]]], errors: tuple[str, ...]) -> None:
    print(f"\n{title}\n{'method':>9s} {'rtol':>6s} {'steps':>7s} {'wall [s]':>9s} {'ms/step':>8s}" + "".join(f" {e:>11s}" for e in errors))
    for method, by in table.items():
        for k, r in by.items():
            cols = "".join(f" {r[e]:11.2e}" for e in errors)
            print(f"{method:>9s} {k:>6s} {r['steps']:7.0f} {r['wall_s']:9.3f} {1e3 * r['wall_s'] / r['steps']:8.3f}{cols}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    sf.simulate(sf.Params(alpha=50.0), 1e-3, n_out=1, grid=sf.Grid(20))  # compile (cached afterwards)
    for method in METHODS:
        _shear_run(1e-5, method)
    baseline = []
    for _ in range(args.repeats):
        ds = sf.simulate(sf.Params(alpha=50.0), 0.5, n_out=20, grid=sf.Grid(100))
        baseline.append(1e3 * float(ds.attrs["stat_solver_wall_s"]) / int(ds.attrs["stat_n_steps"]))
    buckling, checks = _buckling_case()
    result: dict[str, object] = {"jacobian": _left_out()}
    result["shear_jeffery"] = _sweep(_shear_run, args.repeats)
    result["buckling_1.1"] = _sweep(buckling, args.repeats)
    result["buckling_references"] = checks
    result["sedimentation"] = _sweep(_sediment_run, args.repeats)
    result["u_shape_ms_per_step"] = float(np.median(baseline))
    print("Jacobian:", result["jacobian"])
    _print("shear, Jeffery (N = 20, t = 1.5)", result["shear_jeffery"], ("error_rad",))
    _print("buckling at 1.1 eta_c (N = 50, t = 0.06)", result["buckling_1.1"], ("error_rel",))
    print("references at rtol 1e-10:", checks)
    _print("sedimentation (N = 20, t = 0.2)", result["sedimentation"], ("error_drift", "error_rad"))
    print(f"U-shape (no fields), N = 100: {result['u_shape_ms_per_step']:.3f} ms/step")
    result["note"] = f"medians of {args.repeats} interleaved repeats (methods interleaved per repeat); shared 2-core machine"
    out = Path(__file__).parent / "results" / "flows.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
