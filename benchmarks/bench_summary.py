"""Benchmark: ``shapeflow summary`` of default runs (issue 13), and the cost of the tangent-linear equation.

Cases: ``shapeflow run --preset P --out f.nc`` with every default, then ``shapeflow summary f.nc
--json`` in a subprocess, as a user runs it (numba's cache warm; the limit cycle also in process,
without the interpreter's start and imports): the limit cycle (no Lyapunov run)
and chaos (the tangent-linear Lyapunov exponent, by default until its 95% interval is within
+-15%; ``--chaos-lyapunov-t`` fixes its length instead). Also, in process, the cost of
integrating the trajectory with one tangent vector against the plain trajectory over the same
0.05 T of chaos (the ratio is what the Lyapunov run costs per unit of simulated time).

Medians of interleaved repeats; prints a table and writes JSON (default
benchmarks/results/summary.json). The machine may be shared: compare ratios, not seconds. Usage::

    python benchmarks/bench_summary.py [--repeats 3] [--chaos-repeats 1] [--chaos-lyapunov-t T] [--out FILE]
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

import shapeflow as sf
from shapeflow.analysis import attractors
from shapeflow.analysis.summary import extended_summary
from shapeflow.io.runfile import grid_of, load, params_of
from shapeflow.solve.integrate import integrate


def shapeflow(*args: str) -> tuple[float, str]:
    """Run the CLI; returns (wall seconds, stdout)."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "shapeflow", *args], capture_output=True, text=True, check=True)
    return time.perf_counter() - start, done.stdout


def tangent_ratio(path: Path, span: float = 0.05) -> tuple[float, float]:
    """(plain s, trajectory + one tangent vector s) over ``span`` [T] continuing the run."""
    ds = load(path)
    times = float(ds["t"].values[-1]) + np.linspace(0.0, span, 26)
    start = time.perf_counter()
    integrate(params_of(ds), grid_of(ds), ds["state"].values, times)
    plain = time.perf_counter() - start
    start = time.perf_counter()
    attractors.tangent_rates(ds, span, span / 25)
    return plain, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chaos-repeats", type=int, default=1)
    parser.add_argument("--chaos-lyapunov-t", type=float, default=None)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "summary.json")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    files = {p: folder / f"{p}.nc" for p in ("limit-cycle", "chaos")}
    run_s = {p: shapeflow("run", "--preset", p, "--out", str(f), "--quiet")[0] for p, f in files.items()}
    chaos_args = [] if args.chaos_lyapunov_t is None else ["--lyapunov-t", str(args.chaos_lyapunov_t)]
    times: dict[str, list[float]] = {"limit-cycle": [], "limit-cycle in process": [], "chaos": [], "plain": [], "tangent": []}
    results = {}
    for k in range(max(args.repeats, args.chaos_repeats)):
        if k < args.repeats:
            s, out = shapeflow("summary", str(files["limit-cycle"]), "--json")
            times["limit-cycle"].append(s)
            results["limit-cycle"] = json.loads(out)
            start = time.perf_counter()
            extended_summary(load(files["limit-cycle"]))
            times["limit-cycle in process"].append(time.perf_counter() - start)
            plain, tangent = tangent_ratio(files["chaos"])
            times["plain"].append(plain)
            times["tangent"].append(tangent)
        if k < args.chaos_repeats:
            s, out = shapeflow("summary", str(files["chaos"]), "--json", *chaos_args)
            times["chaos"].append(s)
            results["chaos"] = json.loads(out)
    med = {k: statistics.median(v) for k, v in times.items()}
    lc, ch = results["limit-cycle"], results["chaos"]
    ly = ch["lyapunov"]
    rows = [
        ("summary, limit cycle, in process", med["limit-cycle in process"], "load + summary, no interpreter start"),
        ("summary, limit cycle (default run)", med["limit-cycle"], f"{lc['classification']}, period {lc['period']:.7g} +- {lc['period_error']:.2g} T"),
        ("summary, chaos (default run)", med["chaos"],
         f"{ch['classification']}, lyapunov {ly['exponent']:.4g} [{ly['ci'][0]:.4g}, {ly['ci'][1]:.4g}] /T over {ly['t_run']:.3g} T"),
        ("plain trajectory, 0.05 T of chaos", med["plain"], ""),
        ("trajectory + tangent, 0.05 T of chaos", med["tangent"], f"ratio {med['tangent'] / med['plain']:.2f}"),
    ]  # fmt: skip
    print(f"{'case':<40} {'median s':>9}  result")
    for name, seconds, note in rows:
        print(f"{name:<40} {seconds:9.2f}  {note}")
    record = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "shared": True},
        "shapeflow": sf.__version__,
        "repeats": {"limit-cycle": args.repeats, "chaos": args.chaos_repeats},
        "run_s": run_s,
        "median_s": med,
        "tangent_over_plain": med["tangent"] / med["plain"],
        "limit_cycle": {k: lc[k] for k in ("classification", "period", "period_error", "frame_period", "frame_period_error")},
        "chaos": {"classification": ch["classification"], "lyapunov": ly},
        "targets_s": {"limit-cycle": 2.0, "chaos": 20.0},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
