"""Buckling in compressional flow with slender-body theory (docs/theory.md, "Flows and gravity:
buckling"): the threshold eta_c = g_perp E L^4 / kR_perp (g_perp = 8 pi mu / (c + 1), the runs'
convention) of the displacement operator of :mod:`shapeflow.solve.stability_flows` with the SBT
mobility, in-plane and out of plane, for the uniform and spheroidal radius profiles at aspect
ratios 1/20 to 1/1000 and grids N = 50 ... 400, beside the same operator with local drag (ratio
1/2: resistive-force theory's slender limit), whose exact value is the Chebyshev tau threshold.

Run: PYTHONPATH=src python benchmarks/sbt_buckling.py [--n 50 100 200 400]; prints a markdown
table and writes benchmarks/results/sbt_buckling.json.
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # before numpy loads BLAS

import argparse
import json
import time
from pathlib import Path

from shapeflow.model.sbt import log_coefficient
from shapeflow.solve import stability_flows as sfl

ASPECTS = (0.05, 0.01, 0.001)
PROFILES = ("uniform", "spheroid")
AXES = ("in-plane", "out-of-plane")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[50, 100, 200, 400])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "sbt_buckling.json")
    args = parser.parse_args()
    rows = []
    for n in args.n:
        start = time.perf_counter()
        op = {axis: sfl.displacement_operator(sfl.local_mobility(0.5), n, axis) for axis in AXES}
        rows.append({"drag": "local 1/2", "aspect": None, "c": None, "n": n, **{axis: sfl.displacement_threshold(op[axis]) for axis in AXES}})
        for profile in PROFILES:
            for aspect in ASPECTS:
                mob = sfl.sbt_mobility(aspect, profile)
                values = {axis: sfl.displacement_threshold(sfl.displacement_operator(mob, n, axis)) for axis in AXES}
                rows.append({"drag": f"sbt {profile}", "aspect": aspect, "c": log_coefficient(aspect), "n": n, **values})
        print(f"N = {n}: {time.perf_counter() - start:.1f} s", flush=True)
    exact = {axis: sfl.buckling_threshold(0.5, axis) for axis in AXES}
    print("| drag | aspect | N | in-plane eta_c | out-of-plane eta_c |\n|---|---|---|---|---|")
    for row in sorted(rows, key=lambda r: (r["drag"], -(r["aspect"] or 1.0), r["n"])):
        print(f"| {row['drag']} | {row['aspect'] or '-'} | {row['n']} | {row['in-plane']:.4f} | {row['out-of-plane']:.4f} |")
    print(f"| local 1/2, Chebyshev tau | - | - | {exact['in-plane']:.4f} | {exact['out-of-plane']:.4f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"rows": rows, "tau_local_half": exact}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
