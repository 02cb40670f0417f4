"""Benchmark: slow-manifold stability analysis (shapeflow.solve.stability).

Times, as the median of ``--repeats`` (default 5, at least 5):

- one spectrum at the default Galerkin size, complex mu, nu (target < 5 ms) and real mu, nu;
- the thresholds (alpha_c, alpha_S, delta_c, three U-modes), the exceptional point, one Hopf point;
- the full boundary figure: :func:`~shapeflow.solve.stability.stability_boundaries` plus drawing and
  saving Fig. 3(g) (target < 30 s);
- the full-model comparison at stiffness ratio 1e4 (three grids, shift-invert ARPACK).

A spectrum's sample is the mean of ``--calls`` calls (default 200). Prints a table and writes
JSON (default benchmarks/results/stability.json). Usage::

    python benchmarks/bench_stability.py [--repeats 5] [--calls 200] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from shapeflow.model.params import Params
from shapeflow.solve import stability
from shapeflow.viz.stability_plots import boundaries_figure

SPECTRUM_TARGET_S, FIGURE_TARGET_S = 5e-3, 30.0


def timed(func: Callable[[], object], repeats: int, calls: int = 1) -> list[float]:
    """Seconds per call: ``repeats`` samples, each the mean over ``calls`` calls (after one warm-up)."""
    func()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            func()
        samples.append((time.perf_counter() - start) / calls)
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--calls", type=int, default=200)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "stability.json")
    args = parser.parse_args()
    if args.repeats < 5 or args.calls < 1:
        parser.error("--repeats must be >= 5 and --calls >= 1")

    with tempfile.TemporaryDirectory() as tmp:
        figure = Path(tmp) / "fig3g.png"
        cases: dict[str, tuple[Callable[[], object], int, float | None]] = {
            "spectrum, complex mu nu": (lambda: stability.spectrum(3 + 2j, 50 - 10j), args.calls, SPECTRUM_TARGET_S),
            "spectrum, real mu nu": (lambda: stability.spectrum(3.0, 50.0), args.calls, SPECTRUM_TARGET_S),
            "thresholds": (stability.thresholds, 1, None),
            "exceptional point": (stability.exceptional_point, 1, None),
            "Hopf point, beta = 5": (lambda: stability.hopf_point(5.0), 1, None),
            "boundary figure": (
                lambda: boundaries_figure(stability.stability_boundaries(), figure),
                1,
                FIGURE_TARGET_S,
            ),
            "full model vs slow manifold": (
                lambda: stability.compare_with_full_model(Params(alpha=20.0, beta=1.0, delta=2.0, eps=3.0)),
                1,
                None,
            ),
        }
        results: dict[str, object] = {
            "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
            "settings": {"size": stability.DEFAULT_SIZE, "repeats": args.repeats, "calls": args.calls},
            "cases": {},
        }
        for name, (func, calls, target) in cases.items():
            samples = timed(func, args.repeats, calls)
            median = statistics.median(samples)
            results["cases"][name] = {
                "median_s": median,
                "samples_s": samples,
                "target_s": target,
                "meets_target": None if target is None else median < target,
            }

    print(f"Galerkin size {stability.DEFAULT_SIZE}, median of {args.repeats} repeats")
    print(f"{'case':<30} {'median':>11} {'min':>11} {'max':>11} {'target':>9} {'ok':>5}")
    for name, r in results["cases"].items():
        t = r["samples_s"]
        target = "" if r["target_s"] is None else f"{r['target_s']:.3g} s"
        ok = "" if r["meets_target"] is None else str(r["meets_target"])
        print(f"{name:<30} {r['median_s']:>9.4g} s {min(t):>9.4g} s {max(t):>9.4g} s {target:>9} {ok:>5}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
