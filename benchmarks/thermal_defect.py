"""Diagnosis of the thermal stepper's strong-noise defect (issue 17; docs/theory.md, "Thermal
fluctuations"): the stationary statistics of the shifted drift-implicit Euler step, of three
variants of it that take the stiff fields (w, Pi1) out of the redraw, and of the default scheme
``midpoint-redraw``, at l_p = L.

Variants (the last three with the kernel :func:`shapeflow.numerics.stochastic.step`, theta = c = 1):

- ``midpoint-redraw``, ``shifted-euler``: the schemes of :func:`shapeflow.solve.brownian.brownian`.
- ``stiff-redraw``: before each step the stiff fields are redrawn from Boltzmann (a Gibbs move,
  exact for the product target) and that draw is also their shift, so the step keeps them where
  they are: A(y_mid) sees the stiff fields independently of the step's redraw and no stiff jump
  moves the soft fields.
- ``stiff-limit``: the stiff fields are 0 in the dynamics (the step's stiff rows act as penalty
  constraints, A(y_mid) at w = Pi1 = 0) and drawn independently for the stored state: the stiff
  limit, the constrained dynamics of the soft fields.
- ``stiff-limit+div``: as ``stiff-limit`` plus the drift kB T sum_k f_k div f_k of the
  constrained noise fields f_k = A_soft P Gamma^-1/2 e_k (P: the Gamma-orthogonal projection of
  the velocities onto the kernel of the stiff rows), which the Stratonovich midpoint lacks because
  those fields are not divergence-free (finite differences on dense matrices; N <= 20, slow).

Each row: N, kB T, dt, T run, seed, the fitted l_p kB T / kR_perp (1 is Boltzmann), the variance
of the rod-summed curvature sum_i dn_i Pi_{2,3} over its Boltzmann value kB T sum dn, the mean
energy per field over equipartition, Newton iterations per step and halved steps.

Run: PYTHONPATH=src python benchmarks/thermal_defect.py [--quick] [--seeds 40 41] [--variants ...];
updates benchmarks/results/thermal_defect.json (rows keyed by variant, N, kB T, dt, seed). Not a timing benchmark (statistics only).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from numba import njit

from shapeflow.analysis.thermal import equipartition, persistence_length, tangent_correlation
from shapeflow.model.dynamics import rhs_from_velocities
from shapeflow.model.ends import PAPER_ENDS
from shapeflow.model.grid import Grid
from shapeflow.model.noise import elastic_energies, equilibrium_std, midpoint_drags, velocity_noise_std
from shapeflow.model.params import Params
from shapeflow.numerics.stochastic import N_STIFF, step, workspace
from shapeflow.solve.brownian import brownian, mean_energy

VARIANTS = ("midpoint-redraw", "shifted-euler", "stiff-redraw", "stiff-limit", "stiff-limit+div")
#: Stored states per run (after a burn-in of a fifth).
N_STATES = 2000


@njit(cache=True, error_model="numpy")
def _variant_step(y, z, s, xi, coef, dm, dn, dt, scale, ws, energy, redraw_only):
    """One step of a variant from y (in place): z the step's stiff Boltzmann draw (6 (N-1),, only
    its stiff entries used), s the soft shift. ``redraw_only``: stiff fields = z during the step
    (``stiff-redraw``), else 0 during the step and z afterwards (``stiff-limit``). Returns
    Newton's iterations or -1."""
    y1 = np.empty_like(y)
    for q in range(y.shape[0]):
        if q % 6 < N_STIFF:
            y[q] = z[q] if redraw_only else 0.0
            s[q] = y[q]
    it = step(y, y1, s, xi, coef, dm, dn, dt, 1.0, 1.0, scale, ws)
    if it < 0:
        return -1
    y[:] = y1
    if not redraw_only:
        for q in range(y.shape[0]):
            if q % 6 < N_STIFF:
                y[q] = z[q]
    elastic_energies(y, coef, dn, energy)
    return it


class ConstrainedFields:
    """Dense kinematics of the stiff limit on a small grid: the constrained noise fields and the
    drift kB T sum_k f_k div f_k that a Stratonovich midpoint of them lacks."""

    def __init__(self, params: Params, grid: Grid, temperature: float):
        self.coef, self.grid, self.temperature = params.coefficients(grid.n + 1), grid, temperature
        self.g = (midpoint_drags(self.coef) * grid.dm[:, None]).reshape(-1)
        self.stiff = np.arange(grid.n_unknowns) % 6 < N_STIFF

    def kinematics(self, y: np.ndarray) -> np.ndarray:
        """A(y) (6 (N-1), 6 N): dy/dt = A(y) V."""
        grid = self.grid
        A, V, out = np.zeros((grid.n_unknowns, 6 * grid.n)), np.zeros((grid.n, 6)), np.empty(grid.n_unknowns)
        for q in range(6 * grid.n):
            V[:] = 0.0
            V.flat[q] = 1.0
            rhs_from_velocities(y, self.coef, grid.dm, grid.dn, PAPER_ENDS, V, out)
            A[:, q] = out
        return A

    def fields(self, y: np.ndarray) -> np.ndarray:
        """f (soft unknowns, 6 N) = A_soft P Gamma^-1/2."""
        A = self.kinematics(y)
        Az, gi = A[self.stiff], 1.0 / self.g
        P = np.eye(A.shape[1]) - (gi[:, None] * Az.T) @ np.linalg.solve((Az * gi) @ Az.T, Az)
        return A[~self.stiff] @ P * np.sqrt(gi)

    def divergence(self, y: np.ndarray, eps: float = 1e-6) -> np.ndarray:
        """div f_k over the soft unknowns (6 N,), central differences."""
        soft = np.flatnonzero(~self.stiff)
        div = np.zeros(6 * self.grid.n)
        for a, i in enumerate(soft):
            up, down = y.copy(), y.copy()
            up[i] += eps
            down[i] -= eps
            div += (self.fields(up)[a] - self.fields(down)[a]) / (2 * eps)
        return div

    def drift_velocity(self, y: np.ndarray) -> np.ndarray:
        """Midpoint velocities (N, 6) whose kinematics A(y) adds kB T sum_k f_k div f_k to the soft
        rates and nothing to the stiff ones."""
        d = np.zeros(self.grid.n_unknowns)
        d[~self.stiff] = self.temperature * self.fields(y) @ self.divergence(y)
        A, gi = self.kinematics(y), 1.0 / self.g
        return (gi * (A.T @ np.linalg.solve((A * gi) @ A.T, d))).reshape(self.grid.n, 6)


def _variant_run(variant: str, params: Params, grid: Grid, temperature: float, dt: float, t_end: float, seed: int):
    """States (every n_steps / N_STATES steps), energies (steps, 4), Newton iterations, halvings."""
    coef = params.coefficients(grid.n + 1)
    scale = equilibrium_std(coef, grid.dn, temperature)
    fields = ConstrainedFields(params, grid, temperature) if variant == "stiff-limit+div" else None
    ws, rng = workspace(grid.n), np.random.Generator(np.random.PCG64(seed))
    n_steps = round(t_end / dt)
    every = max(1, n_steps // N_STATES)
    y, energies, states, halved = np.zeros(grid.n_unknowns), np.zeros((n_steps, 4)), [], [0]

    def advance(h: float, Z: np.ndarray, depth: int, row: np.ndarray) -> int:
        z, s = scale * rng.standard_normal(grid.n_unknowns), scale * rng.standard_normal(grid.n_unknowns)
        xi = velocity_noise_std(coef, grid.dm, temperature, h) * Z
        if fields is not None:
            y_dyn = np.where(fields.stiff, 0.0, y)
            xi = xi + fields.drift_velocity(y_dyn)
        y_start = y.copy()
        it = _variant_step(y, z, s, xi, coef, grid.dm, grid.dn, h, scale, ws, row, variant == "stiff-redraw")
        if it >= 0:
            return it
        if depth >= 6:
            raise RuntimeError(f"{variant}: a step failed after 6 halvings")
        y[:] = y_start
        halved[0] += 1
        eta = rng.standard_normal(Z.shape)
        return sum(advance(0.5 * h, (Z + sign * eta) / np.sqrt(2.0), depth + 1, row) for sign in (1.0, -1.0))

    newton = 0
    for k in range(n_steps):
        newton += advance(dt, rng.standard_normal((grid.n, 6)), 0, energies[k])
        if k % every == every - 1:
            states.append(y.copy())
    return np.array(states), energies, newton, halved[0]


def measure(variant: str, n: int, temperature: float, dt: float, t_end: float, seed: int) -> dict:
    """One row of the study (see the module text)."""
    params, grid = Params(), Grid(n)
    if variant in ("midpoint-redraw", "shifted-euler"):
        run = brownian(params, t_end, dt, temperature, seed, grid, n_out=min(N_STATES, round(t_end / dt)), scheme=variant)
        states, energies, newton, halved = run.states, run.energies, run.newton, run.halved
    else:
        states, energies, newton, halved = _variant_run(variant, params, grid, temperature, dt, t_end, seed)
    states = states[len(states) // 5 :]
    curvature = states.reshape(len(states), n - 1, 6)[:, :, 4:]
    summed = np.einsum("tia,i->ta", curvature, grid.dn)
    l_p = persistence_length(tangent_correlation(states, grid, n // 2), grid.dm[0])
    ratios = equipartition(mean_energy(energies), grid, temperature)
    return {"variant": variant, "n": n, "temperature": temperature, "dt": dt, "t_end": t_end, "seed": seed,
            "l_p_ratio": round(l_p * temperature / params.kR_perp, 4),
            "summed_curvature_ratio": round(float(summed.var(axis=0).mean() / (temperature * grid.dn.sum())), 3),
            "equipartition": {f: round(r[0], 3) for f, r in ratios.items()},
            "newton_per_step": round(newton / len(energies), 2), "halved": int(halved)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 10, l_p = L, dt = 1e-3 only")
    parser.add_argument("--seeds", type=int, nargs="+", default=[40, 41])
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    args = parser.parse_args()
    out = Path(__file__).parent / "results" / "thermal_defect.json"
    key = ("variant", "n", "temperature", "dt", "seed")
    kept = json.loads(out.read_text())["rows"] if out.exists() else []  # rows of other variants and seeds stay
    cases = [(10, 1.0, 1e-3, 2.0), (10, 1.0, 1e-4, 1.0)]
    cases = cases[:1] if args.quick else cases
    rows = []
    for n, temperature, dt, t_end in cases:
        for seed in args.seeds:
            for variant in args.variants:
                rows.append(measure(variant, n, temperature, dt, t_end, seed))
                print(json.dumps(rows[-1]), flush=True)
    new = {tuple(r[k] for k in key) for r in rows}
    rows = [r for r in kept if tuple(r[k] for k in key) not in new] + rows
    out.write_text(json.dumps({"rows": rows, "note": "statistics, not timings; one seed per row; shared 2-core machine"}, indent=2) + "\n")


if __name__ == "__main__":
    main()
