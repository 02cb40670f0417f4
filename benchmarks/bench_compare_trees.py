"""Benchmark: the solver of two source trees on the canonical runs, interleaved, in one run.

For a change that must not change the numbers (a refactor): each tree's ``src`` is put first on
PYTHONPATH of a fresh worker process, which runs the cases of ``bench_solver.py`` (N = 100,
rtol = 1e-6, atol = 1e-9) with every method of ``rodas.METHODS``, and each again with two tangent
vectors over a fifth of the run (:func:`shapeflow.solve.integrate.tangent_flow`). Workers of the
two trees alternate (``--repeats`` each, order swapped every round). Prints, per run: the step
counts of both trees, max |final state difference| (and of the tangent vectors), and the ratio
of the median solver wall times (new / base). Usage::

    python benchmarks/bench_compare_trees.py BASE_TREE NEW_TREE [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CASES = {"u-shape": (0.5, 200), "limit-cycle": (0.5, 2000), "chaos": (0.1, 200)}
N, RTOL, ATOL = 100, 1e-6, 1e-9


def worker(out: Path) -> None:
    """Run every case and method in this process's shapeflow; pickle {run: (steps, final, wall_s)}."""
    import shapeflow as sf
    from shapeflow.model import initial
    from shapeflow.numerics import rodas
    from shapeflow.numerics.stepping import output_times
    from shapeflow.solve.integrate import integrate, tangent_flow

    grid = sf.Grid(N)
    results = {}
    for case, (t_end, n_out) in CASES.items():
        params = sf.Params.preset(case)
        for method in rodas.METHODS:
            settings = sf.SolverSettings(rtol=RTOL, atol=ATOL, method=method)
            traj = integrate(params, grid, initial.paper(grid), output_times(t_end, n_out), settings)
            results[f"{case} {method}"] = (traj.stats["n_steps"], traj.Y[-1], traj.stats["solver_wall_s"])
            W = np.ascontiguousarray(np.random.default_rng(0).standard_normal((2, grid.n_unknowns)))
            start = time.perf_counter()
            for _, y, W in tangent_flow(params, grid, initial.paper(grid), np.linspace(0, t_end / 5, 11), W, settings):
                pass
            wall = time.perf_counter() - start
            results[f"{case} {method} tangents"] = (None, np.concatenate([y, W.ravel()]), wall)
    out.write_bytes(pickle.dumps(results))


def run_tree(tree: Path, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    subprocess.run([sys.executable, __file__, "--worker", str(out)], check=True, env=env)
    return pickle.loads(out.read_bytes())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="*", type=Path)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--worker", type=Path)
    args = parser.parse_args()
    if args.worker is not None:
        return worker(args.worker)
    base, new = args.trees
    runs: dict[str, list[dict]] = {"base": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        for tree in (base, new):  # fill numba's cache first
            run_tree(tree, Path(tmp) / "warm.pkl")
        for r in range(args.repeats):
            for name in ("base", "new") if r % 2 == 0 else ("new", "base"):
                runs[name].append(run_tree(base if name == "base" else new, Path(tmp) / f"{name}.pkl"))
    print(f"{'run':28s} {'steps base':>10s} {'steps new':>10s} {'max |diff|':>11s} {'wall new/base':>14s}")
    for key in runs["base"][0]:
        b, n = runs["base"][0][key], runs["new"][0][key]
        diff = max(float(np.max(np.abs(r[key][1] - n[1]))) for r in runs["base"] + runs["new"])
        ratio = statistics.median(r[key][2] for r in runs["new"]) / statistics.median(r[key][2] for r in runs["base"])
        print(f"{key:28s} {str(b[0]):>10s} {str(n[0]):>10s} {diff:11.3g} {ratio:14.3f}")
    total = [sum(r[k][2] for k in r) for r in runs["new"]], [sum(r[k][2] for k in r) for r in runs["base"]]
    print(f"all runs: median wall new/base = {statistics.median(total[0]) / statistics.median(total[1]):.3f} "
          f"({args.repeats} interleaved repeats; per-round ratios "
          f"{', '.join(f'{a / b:.3f}' for a, b in zip(*total))})")


if __name__ == "__main__":
    main()
