"""Benchmark of the thermal stepper (issue 17): one noisy passive run of 1 T at N = 100 (all
modes at equilibrium), its steps, wall time and cost per step, against the deterministic
RODAS5 stepper on the same machine (the paper's U-shape to t = 0.5, per accepted step).

Run: PYTHONPATH=src python benchmarks/bench_thermal.py [--repeats 3] [--scheme midpoint-redraw]; writes
benchmarks/results/thermal.json. Medians of interleaved repeats; the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import shapeflow as sf
from shapeflow.numerics.stochastic import SCHEMES
from shapeflow.solve.brownian import DEFAULT_SCHEME, brownian


def thermal(dt: float, scheme: str) -> dict[str, float]:
    start = time.perf_counter()
    run = brownian(sf.Params(), 1.0, dt, temperature=0.2, seed=1, grid=sf.Grid(100), scheme=scheme)
    wall = time.perf_counter() - start
    steps = len(run.energies)
    return {"wall_s": wall, "steps": steps, "per_step_ms": 1e3 * wall / steps,
            "newton_per_step": run.newton / steps, "halved": run.halved}  # fmt: skip


def deterministic() -> dict[str, float]:
    ds = sf.simulate(sf.Params(alpha=50.0), 0.5, n_out=20, grid=sf.Grid(100))
    wall, steps = float(ds.attrs["stat_solver_wall_s"]), int(ds.attrs["stat_n_steps"])
    return {"wall_s": wall, "steps": steps, "per_step_ms": 1e3 * wall / steps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scheme", default=DEFAULT_SCHEME, choices=SCHEMES)
    args = parser.parse_args()
    thermal(1e-3, args.scheme), deterministic()  # compile (cached afterwards)
    rows: dict[str, list[dict[str, float]]] = {"thermal_dt_1e-4": [], "thermal_dt_1e-3": [], "rodas5_u_shape": []}
    for _ in range(args.repeats):
        rows["thermal_dt_1e-4"].append(thermal(1e-4, args.scheme))
        rows["thermal_dt_1e-3"].append(thermal(1e-3, args.scheme))
        rows["rodas5_u_shape"].append(deterministic())
    result = {name: {key: float(np.median([r[key] for r in runs])) for key in runs[0]} for name, runs in rows.items()}
    base = result["rodas5_u_shape"]["per_step_ms"]
    for name in ("thermal_dt_1e-4", "thermal_dt_1e-3"):
        result[name]["cost_per_step_vs_rodas5"] = result[name]["per_step_ms"] / base
    result["note"] = f"medians of interleaved repeats on a shared 2-core machine; thermal: kB T = 0.2, N = 100, 1 T, scheme {args.scheme}"
    out = Path(__file__).parent / "results" / "thermal.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
