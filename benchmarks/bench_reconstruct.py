"""Benchmark: reconstruction in physical space of a 2000-frame trajectory on N = 100 intervals.

Times :func:`shapeflow.analysis.reconstruct.reconstruct_dataset` (both schemes, default spline V0) on a
simulated U-shape run (alpha = 50, t_end = 0.5, 2000 saved frames, 101 nodes), and the
observables of :func:`~shapeflow.analysis.reconstruct.reconstruction_summary` on its result. Target:
reconstruction under 1 s (median of ``--repeats``, default 5). Prints a table and writes JSON
(default benchmarks/results/reconstruct.json). Usage::

    python benchmarks/bench_reconstruct.py [--repeats 5] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import shapeflow as sf
from shapeflow.analysis.reconstruct import (
    SCHEMES,
    reconstruct_dataset,
    reconstruction_summary,
)

N, FRAMES, T_END, TARGET_S = 100, 2000, 0.5, 1.0


def timed(func: Callable[[], object], repeats: int) -> list[float]:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        samples.append(time.perf_counter() - start)
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "reconstruct.json")
    args = parser.parse_args()
    if args.repeats < 3:
        parser.error("--repeats must be >= 3")

    ds = sf.simulate(sf.Params.preset("u-shape"), t_end=T_END, n_out=FRAMES - 1, grid=sf.Grid(N))
    results: dict[str, object] = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "settings": {"frames": ds.sizes["t"], "nodes": ds.sizes["u"], "repeats": args.repeats, "target_s": TARGET_S},
        "schemes": {},
    }
    for scheme in SCHEMES:
        out = reconstruct_dataset(ds, scheme)  # warm-up
        rec = timed(lambda: reconstruct_dataset(ds, scheme), args.repeats)
        obs = timed(lambda: reconstruction_summary(out), args.repeats)
        median = statistics.median(rec)
        results["schemes"][scheme] = {
            "reconstruct_s": median,
            "reconstruct_s_all": rec,
            "ns_per_node_frame": 1e9 * median / (ds.sizes["t"] * ds.sizes["u"]),
            "summary_s": statistics.median(obs),
            "meets_target": median < TARGET_S,
        }

    print(f"{ds.sizes['t']} frames x {ds.sizes['u']} nodes, median of {args.repeats} (target {TARGET_S} s)")
    print(f"{'scheme':>10} {'reconstruct s':>14} {'min s':>8} {'max s':>8} {'ns/(node frame)':>16} {'summary s':>10} {'< target':>9}")
    for scheme, r in results["schemes"].items():
        print(
            f"{scheme:>10} {r['reconstruct_s']:14.3f} {min(r['reconstruct_s_all']):8.3f} {max(r['reconstruct_s_all']):8.3f} "
            f"{r['ns_per_node_frame']:16.0f} {r['summary_s']:10.4f} {str(r['meets_target']):>9}"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
