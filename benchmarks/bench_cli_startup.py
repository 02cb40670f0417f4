"""Start-up time of the command line: ``--help``, ``--version`` and a usage error.

Usage: python benchmarks/bench_cli_startup.py [BASELINE_SRC] [--repeats K]

Each command runs K times (default 7) as ``python -m shapeflow ...`` with this checkout's
``src`` on PYTHONPATH and, given BASELINE_SRC (e.g. the src folder of another checkout), with
that one too, interleaved; prints the median wall time [s] of each and their ratio.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

COMMANDS = (["--help"], ["--version"], ["run", "--help"], ["run", "--n", "abc"])
HERE = Path(__file__).resolve().parents[1] / "src"


def wall(src: Path, args: list[str]) -> float:
    env = {**os.environ, "PYTHONPATH": str(src)}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "shapeflow", *args], env=env, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", nargs="?", type=Path)
    parser.add_argument("--repeats", type=int, default=7)
    options = parser.parse_args()
    sources = {"this": HERE} | ({"baseline": options.baseline} if options.baseline else {})
    for args in COMMANDS:
        times: dict[str, list[float]] = {name: [] for name in sources}
        for _ in range(options.repeats):
            for name, src in sources.items():
                times[name].append(wall(src, args))
        medians = {name: statistics.median(t) for name, t in times.items()}
        line = "  ".join(f"{name} {m:.3f} s" for name, m in medians.items())
        if "baseline" in medians:
            line += f"  ratio {medians['baseline'] / medians['this']:.1f}x"
        print(f"{' '.join(args):<16} {line}")


if __name__ == "__main__":
    main()
