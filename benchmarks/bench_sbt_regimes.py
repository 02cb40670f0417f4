"""The paper's regimes with slender-body drag (docs/theory.md, "Slender-body theory in the
integrator", the regimes table): the U-shape's speed (alpha = 50), the hairpin's rotation rate
(delta = 10) and the Hopf point at beta = 5 (first alpha where the leading complex pair of the
straight rod's full-model spectrum crosses zero), for the paper's local drag, resistive-force
theory with SBT's ln coefficients (``drag_ratio`` (c + 1)/(2c - 2)) and SBT at aspect ratios
1e-3, 1e-2, 3e-2 (uniform radius), on two grids.

The Hopf point: the straight rod's SBT mobility is a fixed matrix, so the linearisation is the
exact dense Jacobian of the SBT right-hand side at y = 0 (:func:`shapeflow.model.sbt.jacobian_dense`),
whose eigenvalues are computed densely; for the local drags, the analytic Jacobian.

Run: PYTHONPATH=src python benchmarks/bench_sbt_regimes.py [--n 50 100]; prints a markdown table and
writes benchmarks/results/sbt_regimes.json.
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # before numpy loads BLAS

import argparse
import json
import math
from pathlib import Path

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

import shapeflow as sf
from shapeflow.model import dynamics, sbt
from shapeflow.model.params import Params
from shapeflow.solve.stability import hopf_point

ASPECTS = (1e-3, 1e-2, 3e-2)
HOPF_BETA = 5.0
T_END = 0.5


def drag_laws() -> dict[str, dict[str, object]]:
    """The drag laws compared, as Params overrides, by name."""
    laws: dict[str, dict[str, object]] = {"local (paper)": {}}
    for aspect in ASPECTS:
        laws[f"RFT ln, aspect {aspect:g}"] = {"drag_ratio": sbt.local_drag_ratio(aspect)}
        laws[f"SBT, aspect {aspect:g}"] = {"hydro": "sbt", "aspect": aspect}
    return laws


def leading_pair_real(params: Params, grid: sf.Grid) -> float:
    """Real part of the leading complex eigenvalue pair of the straight rod's Jacobian [1/T] (-inf: none)."""
    J = sbt.jacobian_dense(params, grid) if params.hydro == "sbt" else dynamics.jacobian_dense(params, grid)
    zeta = scipy.linalg.eigvals(J)
    complex_ = zeta[np.abs(zeta.imag) > 1e-6 * np.maximum(1.0, np.abs(zeta))]
    return float(np.max(complex_.real)) if complex_.size else -math.inf


def hopf_alpha(overrides: dict[str, object], grid: sf.Grid, lo: float = 60.0, hi: float = 200.0, step: float = 10.0) -> float | None:
    """The first alpha in [lo, hi] where the leading complex pair crosses zero at beta = HOPF_BETA."""
    def s_of(alpha: float) -> float:
        return leading_pair_real(Params(alpha=alpha, beta=HOPF_BETA, **overrides), grid)

    a, sa = lo, s_of(lo)
    while a < hi:
        b = a + step
        sb = s_of(b)
        if sa < 0.0 <= sb:  # no complex pair at a (before the exceptional point): march on finer
            return float(brentq(s_of, a, b, xtol=1e-6)) if math.isfinite(sa) else hopf_alpha(overrides, grid, a, b, step / 10.0)
        a, sa = b, sb
    return None


def regime(overrides: dict[str, object], grid: sf.Grid) -> dict[str, float | None]:
    """U-shape speed and hairpin rotation rate at t = T_END, and the Hopf alpha."""
    u = sf.summary(sf.simulate(Params.preset("u-shape", **overrides), T_END, n_out=50, grid=grid))
    hp = sf.summary(sf.simulate(Params.preset("hairpin", **overrides), T_END, n_out=50, grid=grid))
    return {
        "u_shape_speed": u["speed_mean"], "u_shape_class": u["classification"],
        "hairpin_rotation_rate": hp["rotation_rate"], "hairpin_class": hp["classification"],
        "hopf_alpha": hopf_alpha(overrides, grid),
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[50, 100])
    args = parser.parse_args()
    rows: dict[str, dict[str, dict]] = {}
    for name, overrides in drag_laws().items():
        rows[name] = {}
        for n in args.n:
            rows[name][f"N = {n}"] = regime(overrides, sf.Grid(n))
            print(name, n, rows[name][f"N = {n}"], flush=True)
    slow = hopf_point(HOPF_BETA).alpha
    print(f"\nslow-manifold Hopf point at beta = {HOPF_BETA:g}: alpha = {slow:.3f}\n")
    grids = [f"N = {n}" for n in args.n]
    print("| drag | " + " | ".join(f"U speed ({g})" for g in grids) + " | " + " | ".join(f"hairpin rate ({g})" for g in grids)
          + " | " + " | ".join(f"Hopf alpha ({g})" for g in grids) + " |")  # fmt: skip
    print("|---" * (1 + 3 * len(grids)) + "|")

    def fmt(x: float | None, digits: int) -> str:
        return "-" if x is None else f"{x:.{digits}f}"

    for name, by_grid in rows.items():
        cells = [fmt(by_grid[g]["u_shape_speed"], 2) for g in grids]
        cells += [fmt(by_grid[g]["hairpin_rotation_rate"], 2) for g in grids]
        cells += [fmt(by_grid[g]["hopf_alpha"], 2) for g in grids]
        print(f"| {name} | " + " | ".join(cells) + " |")
    out = Path(__file__).parent / "results" / "sbt_regimes.json"
    out.write_text(json.dumps({"t_end": T_END, "hopf_beta": HOPF_BETA, "slow_manifold_hopf_alpha": slow, "rows": rows}, indent=1))
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
