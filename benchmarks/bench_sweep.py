"""Benchmark: sweep throughput of the local pool, 1 against 2 workers, and the Fig. 3g grid.

1. Scaling: the same points (every ``--stride``-th point of the Fig. 3g grid) into fresh stores
   with ``LocalExecutor(1)`` and ``LocalExecutor(2)``. Each pool is warmed up first (workers
   spawned, compiled code loaded: one tiny point per worker), so the timing is the steady-state
   throughput a long sweep sees. Besides wall-clock throughput it reports the CPU time per point
   and the cores the pool actually got (CPU seconds of all points / wall), since on a shared
   machine other processes take cores the workers would use.
2. The Fig. 3g grid, alpha 40:120:17 x beta 0:6:13 at t = 0.5 (N = ``--n``), on all workers:
   points per minute, counts by class, and the classified plane with the stability curves
   (benchmarks/results/sweep_fig3g.png).
3. The projected wall time of 10^4 such points on a 64-core Dask cluster: 10^4 x (mean cost of a
   point on one core) / (64 x the parallel efficiency measured in 1.), plus the measured
   per-point cost of the Dask path (scheduler round trip, measured on a local cluster of one
   worker with tiny points).

Prints a table and writes JSON (default benchmarks/results/sweep.json). Usage::

    python benchmarks/bench_sweep.py [--n 100] [--stride 8] [--parts scaling grid dask] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from shapeflow.sweep import driver as sw
from shapeflow.viz.phase_plots import (
    class_counts,
    phase_diagram_figure,
    stability_curves,
)

GRID = {"alpha": "40:120:17", "beta": "0:6:13"}
TINY = sw.SweepSettings(t_end=0.01, n=16, n_out=10)
CLUSTER_CORES, CLUSTER_POINTS = 64, 10_000
PARTS = ("scaling", "grid", "dask")


def fig3g_points() -> list[dict]:
    return sw.grid_points({name: sw.parse_values(spec, name) for name, spec in GRID.items()})


def warm(executor: sw.Executor, workers: int) -> None:
    """Start every worker and load its compiled code (tiny points, not timed)."""
    futures = [executor.submit({"alpha": 1.0 + k}, TINY, 1) for k in range(2 * workers)]
    while futures:
        done = executor.wait(futures, 1.0)
        futures = [f for f in futures if f not in done]


def timed_sweep(points: list[dict], settings: sw.SweepSettings, executor: sw.Executor, where: Path) -> dict:
    store = sw.SweepStore(where, settings)
    start = time.perf_counter()
    report = sw.run_sweep(store, points, executor)
    wall = time.perf_counter() - start
    runs = [r["run"] for r in store.records().values()]
    cpu = sum(r["cpu_s"] for r in runs)
    return {
        "points": report.computed,
        "failed": report.failed,
        "wall_s": wall,
        "points_per_min": 60.0 * report.computed / wall,
        "mean_point_s": statistics.fmean(r["wall_s"] for r in runs),
        "mean_point_cpu_s": cpu / len(runs),
        "cores_used": cpu / wall,
        "load_average": os.getloadavg(),
        "store": store,
    }


def rules(store: sw.SweepStore) -> dict:
    """Counts by class, the paper's rule against the invariant one, and why points were undetermined."""
    records = list(store.records().values())
    pairs = [(r["classification"], r.get("classification_paper")) for r in records]
    return {
        "counts": class_counts(store.view()),
        "paper_rule_agrees": sum(a == b for a, b in pairs),
        "paper_rule_differs": sorted({f"{a} -> paper {b}": pairs.count((a, b)) for a, b in pairs if a != b}.items()),
        "undetermined": [
            {"alpha": r["params"]["alpha"], "beta": r["params"]["beta"], "reason": r["reason"]}
            for r in records
            if r["classification"] == "undetermined"
        ],
    }


def scaling(points: list[dict], settings: sw.SweepSettings, tmp: Path) -> dict:
    out = {}
    for workers in (1, 2):
        with sw.LocalExecutor(workers) as pool:
            warm(pool, workers)
            result = timed_sweep(points, settings, pool, tmp / f"scaling{workers}.zarr")
        result.pop("store")
        out[workers] = result
    out["speedup"] = out[2]["points_per_min"] / out[1]["points_per_min"]
    out["efficiency"] = out["speedup"] / 2
    # per core obtained: the speedup two free cores would give, CPU per point being what was measured
    out["speedup_on_free_cores"] = out["speedup"] * out[1]["cores_used"] / out[2]["cores_used"] * 2
    out["cpu_per_point_ratio"] = out[2]["mean_point_cpu_s"] / out[1]["mean_point_cpu_s"]
    return out


def dask_overhead(tmp: Path, n_points: int = 40) -> float:
    """Seconds per point of the Dask path beyond the point itself: tiny points through a local
    cluster of one single-thread worker, minus the same points run inline."""
    from distributed import LocalCluster

    points = [{"alpha": 1.0 + 0.01 * k} for k in range(n_points)]
    inline = timed_sweep(points, TINY, sw.InlineExecutor(), tmp / "inline.zarr")["wall_s"]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with sw.DaskExecutor(cluster.scheduler_address) as executor:
            warm(executor, 1)
            dask = timed_sweep(points, TINY, executor, tmp / "dask.zarr")["wall_s"]
    return max(dask - inline, 0.0) / n_points


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100, help="grid intervals N of every point")
    parser.add_argument("--stride", type=int, default=8, help="every k-th Fig. 3g point for the scaling runs")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), help="what to measure")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "sweep.json")
    args = parser.parse_args()
    settings = sw.SweepSettings(n=args.n)
    points = fig3g_points()
    result = json.loads(args.out.read_text()) if args.out.exists() else {}
    result.update(
        machine={"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()}
    )
    result["settings"] = settings.as_dict()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if "scaling" in args.parts:
            scale = scaling(points[:: args.stride], settings, tmp)
            result["scaling"] = {"points": len(points[:: args.stride]), **{str(k): v for k, v in scale.items()}}
        if "grid" in args.parts:
            workers = sw.cores()
            with sw.LocalExecutor(workers) as pool:
                warm(pool, workers)
                full = timed_sweep(points, settings, pool, tmp / "fig3g.zarr")
            store = full.pop("store")
            view = store.write_view()
            figure = args.out.parent / "sweep_fig3g.png"
            phase_diagram_figure(view, figure, boundaries=stability_curves(view))
            result["fig3g"] = {
                "grid": GRID,
                "workers": workers,
                **full,
                **rules(store),
                "figure": str(figure),
            }
        if "dask" in args.parts:
            result["dask_overhead_s_per_point"] = dask_overhead(tmp)
    result["projection"] = projection(result)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print_table(result)
    print(f"wrote {args.out}")


def projection(result: dict) -> dict | None:
    """10^4 points on 64 cores from the measured cost per point on one core (Fig. 3g mix), the
    measured two-worker efficiency and the Dask overhead per point."""
    if not {"scaling", "fig3g", "dask_overhead_s_per_point"} <= result.keys():
        return None
    per_core = result["fig3g"]["mean_point_cpu_s"] + result["dask_overhead_s_per_point"]
    out = {"points": CLUSTER_POINTS, "cores": CLUSTER_CORES, "point_s_one_core": per_core}
    for name, efficiency in (("measured", result["scaling"]["efficiency"]), ("free_cores", 1.0)):
        out[f"wall_s_{name}_efficiency"] = CLUSTER_POINTS * per_core / (CLUSTER_CORES * efficiency)
    out["efficiency"] = result["scaling"]["efficiency"]
    return out


def print_table(result: dict) -> None:
    print(f"{'run':<22}{'points':>7}{'wall s':>9}{'points/min':>12}{'s/point':>9}{'cpu s/pt':>10}{'cores got':>10}")
    rows = []
    if "scaling" in result:
        rows += [("scaling, 1 worker", result["scaling"]["1"]), ("scaling, 2 workers", result["scaling"]["2"])]
    if "fig3g" in result:
        rows.append(("Fig. 3g grid", result["fig3g"]))
    for label, r in rows:
        print(
            f"{label:<22}{r['points']:>7}{r['wall_s']:>9.1f}{r['points_per_min']:>12.1f}{r['mean_point_s']:>9.3f}"
            f"{r['mean_point_cpu_s']:>10.3f}{r['cores_used']:>10.2f}"
        )
    if "scaling" in result:
        s = result["scaling"]
        print(
            f"speedup 2 vs 1 worker: {s['speedup']:.2f}x wall (efficiency {s['efficiency']:.2f}); "
            f"{s['speedup_on_free_cores']:.2f}x on free cores; CPU per point x{s['cpu_per_point_ratio']:.2f}"
        )
    if "fig3g" in result:
        g = result["fig3g"]
        print(f"classes: {g['counts']}")
        print(f"the paper's rule agrees on {g['paper_rule_agrees']} points; differs: {g['paper_rule_differs']}")
    if "dask_overhead_s_per_point" in result:
        print(f"Dask overhead: {1e3 * result['dask_overhead_s_per_point']:.1f} ms/point")
    p = result.get("projection")
    if p:
        measured, free = p["wall_s_measured_efficiency"] / 60, p["wall_s_free_cores_efficiency"] / 60
        print(
            f"projected {p['points']} points on {p['cores']} cores: {measured:.1f} min at the measured efficiency "
            f"{p['efficiency']:.2f}, {free:.1f} min on free cores ({p['point_s_one_core']:.3f} s/point/core)"
        )


if __name__ == "__main__":
    main()
