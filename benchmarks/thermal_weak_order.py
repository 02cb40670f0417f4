"""Weak order of the thermal stepper's stationary moments under step refinement (issue 17;
docs/theory.md, "Thermal fluctuations", "Weak order under step refinement").

A tiny system where every mode is resolvable: N = 8, the strain and twist stiffnesses lowered
to kT_par = kT_perp = 30, kR_par = 1 and the rotational drag raised to gR = 0.03 (the linear
relaxation rates then span 189-8356 / T instead of 5e2-2.5e10 / T), kB T = 1 (l_p = L, strains of
~50%: the nonlinear terms matter). Its Boltzmann distribution is known exactly (independent
Gaussians per node and component), so each moment's bias m(dt) - m_Boltzmann is known:

- ``strain``: stretch + shear energy over its equipartition value (exact reference 1);
- ``bending``: bending energy over equipartition (1);
- ``summed_curvature``: the variance of the rod-summed curvature sum_i dn_i Pi_{2,3} over
  kB T sum dn / kR_perp (1);
- ``end_to_end``: <|r(L) - r(0)|^2> [L^2] of :func:`shapeflow.analysis.thermal.end_to_end_distance`,
  its reference by Monte Carlo over exact Boltzmann draws through the same reconstruction.

Each scheme runs the levels dt_max / 2^j on one Brownian path
(:func:`shapeflow.solve.brownian.refinement_levels`) from a Boltzmann draw (a stationary start:
no burn-in), so the changes between levels have small errors (20 block means); the weak order p
is the fit of those changes, C dt^p (1 - 2^-p) (:func:`shapeflow.analysis.thermal.weak_order_fit`).
The linearised schemes' stationary variances (:func:`shapeflow.numerics.stochastic.linear_variance_ratio`)
give each energy's bias in the linear limit: drift-implicit Euler's is 1 / (1 + lambda dt / 2) per
mode, the shifted Euler and midpoint schemes' is 0 (their bias is nonlinear).

The diagnosis of ``midpoint-redraw`` (``--diagnosis``): :func:`fast_modes_only` (the redraw without
its stiff reset) and :func:`reset_drift_removed` (the reset's drift, :class:`ResetDrift`, subtracted).

Run: PYTHONPATH=src python benchmarks/thermal_weak_order.py [--schemes ...] [--t-end 2] [--seeds 1 2]
[--diagnosis]; writes benchmarks/results/thermal_weak_order.json (rows per scheme and seed; the
diagnosis rows under "diagnosis"). Statistics, not timings.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from shapeflow.analysis.thermal import (
    end_to_end_distance,
    field_energy_ratios,
    weak_order_fit,
)
from shapeflow.model.grid import Grid
from shapeflow.model.noise import (
    N_STIFF,
    equilibrium_std,
    fast_modes,
    kinematic_matrix,
    midpoint_drags,
    velocity_noise_std,
)
from shapeflow.model.params import Params
from shapeflow.numerics.stochastic import (
    REDRAWN,
    linear_variance_ratio,
    run_steps,
    step,
    unresolved_to,
    workspace,
)
from shapeflow.solve.brownian import brownian, refinement_levels

#: The tiny resolvable system (module text).
PARAMS = Params(kT_par=30.0, kT_perp=30.0, kR_par=1.0, gR=0.03)
GRID = Grid(8)
TEMPERATURE = 1.0
#: Largest step and number of levels per scheme: the finest step has lambda_max dt <= 0.2-0.4.
LEVELS = {"euler": (1e-4, 4), "shifted-euler": (2e-4, 4), "midpoint": (2e-4, 4), "midpoint-redraw": (2e-4, 4)}
MOMENTS = ("strain", "bending", "summed_curvature", "end_to_end")
#: Block means per level (the slowest mode relaxes in 1/189 T: a block of 2 T / 20 holds ~20).
BLOCKS = 20


def moments(states: np.ndarray, params: Params = PARAMS, grid: Grid = GRID, temperature: float = TEMPERATURE) -> dict[str, np.ndarray]:
    """The moments of the module text per state (n,) of states (n, 6 (N-1))."""
    r = field_energy_ratios(states, params.coefficients(grid.n + 1), grid, temperature)
    summed = np.einsum("tia,i->ta", states.reshape(len(states), grid.n_interior, 6)[:, :, 4:], grid.dn)
    return {"strain": (r[:, 2] + 2.0 * r[:, 3]) / 3.0, "bending": r[:, 0],
            "summed_curvature": np.sum(summed**2, axis=1) / 2.0 * params.kR_perp / (temperature * grid.dn.sum()),
            "end_to_end": end_to_end_distance(states, grid) ** 2}  # fmt: skip


def boltzmann_states(n: int, seed: int, params: Params = PARAMS, grid: Grid = GRID, temperature: float = TEMPERATURE) -> np.ndarray:
    """n exact Boltzmann draws of the state (n, 6 (N-1))."""
    scale = equilibrium_std(params.coefficients(grid.n + 1), grid.dn, temperature)
    return np.random.default_rng(seed).standard_normal((n, grid.n_unknowns)) * scale


def block_mean(x: np.ndarray, blocks: int = BLOCKS) -> tuple[float, float]:
    """Mean of x and its standard error from ``blocks`` block means."""
    b = x[: len(x) // blocks * blocks].reshape(blocks, -1).mean(axis=1)
    return float(b.mean()), float(b.std(ddof=1) / np.sqrt(blocks))


def linear_energies(dt: float, scheme: str, params: Params = PARAMS, grid: Grid = GRID) -> dict[str, float]:
    """The strain and bending moments of the linearised scheme (exact Boltzmann: 1)."""
    if scheme in REDRAWN:
        return {}
    r = linear_variance_ratio(params.coefficients(grid.n + 1), grid.dm, grid.dn, dt, scheme).reshape(-1, 6)
    return {"strain": float(r[:, :3].mean()), "bending": float(r[:, 4:].mean())}


def study(scheme: str, t_end: float, seed: int, references: dict[str, float]) -> dict:
    """One scheme's levels on one path: per level and moment the mean, its error, the linear
    prediction; per moment the changes between levels and the fitted weak order."""
    dt_max, levels = LEVELS[scheme]
    start = time.perf_counter()
    runs = refinement_levels(PARAMS, t_end, dt_max, levels, TEMPERATURE, seed, GRID, boltzmann_states(1, seed)[0], scheme)
    wall = time.perf_counter() - start
    values = [moments(states) for states in runs]
    dts = [dt_max / 2**j for j in range(levels)]
    out = {"scheme": scheme, "seed": seed, "t_end": t_end, "dt": dts, "wall_s": round(wall, 1), "moments": {}}
    for name in MOMENTS:
        means = [block_mean(v[name]) for v in values]
        changes = [block_mean(values[j][name] - values[j + 1][name]) for j in range(levels - 1)]
        row = {"reference": references[name], "bias": [round(mu - references[name], 5) for mu, _ in means],
               "error": [round(e, 5) for _, e in means], "change": [round(d, 5) for d, _ in changes],
               "change_error": [round(e, 5) for _, e in changes]}  # fmt: skip
        linear = [linear_energies(h, scheme).get(name) for h in dts]
        if linear[0] is not None:
            row["linear_bias"] = [round(v - 1.0, 5) for v in linear]
        d, e = np.array(changes).T
        if np.all(np.abs(d) > 2 * e) and (np.all(d > 0) or np.all(d < 0)):  # a power law only through resolved changes
            p, p_err, c = weak_order_fit(np.array(dts[:-1]), d, e)
            row |= {"p": round(p, 3), "p_error": round(p_err, 3), "C": round(c, 4)}
        out["moments"][name] = row
    return out


def fast_modes_only(t_end: float, dt: float, seed: int) -> dict:
    """``midpoint-redraw`` without its stiff limit, against ``midpoint`` on the same noise: each
    step the fast bending modes (:func:`shapeflow.model.noise.fast_modes`) are set to 0, the full
    model's midpoint step is taken with the stiff fields dynamic (not reset), and the fast
    amplitudes are redrawn (shape only, no pose). The bending and strain ratios' gap to
    ``midpoint`` (coupled error) says whether the fast-mode redraw alone biases the measure."""
    coef = PARAMS.coefficients(GRID.n + 1)
    phi, psi = fast_modes(coef, GRID.dm, GRID.dn, dt)
    scale = equilibrium_std(coef, GRID.dn, TEMPERATURE)
    std = velocity_noise_std(coef, GRID.dm, TEMPERATURE, dt)
    y0 = boltzmann_states(1, seed)[0]
    n_steps, nz = round(t_end / dt), 6 * GRID.n
    reference = brownian(PARAMS, t_end, dt, TEMPERATURE, seed, GRID, n_out=n_steps, y0=y0, scheme="midpoint").states[1:]
    W = np.random.Generator(np.random.PCG64(seed)).standard_normal((n_steps, nz + GRID.n_unknowns))  # brownian's stream
    y, y1, nil, ws, states = y0.copy(), np.empty_like(y0), np.zeros_like(y0), workspace(GRID.n), np.empty((n_steps, GRID.n_unknowns))
    for k in range(n_steps):
        unresolved_to(y, phi, psi, np.zeros(phi.shape[1]), y.copy())
        if step(y, y1, nil, std * W[k, :nz].reshape(GRID.n, 6), coef, GRID.dm, GRID.dn, dt, 0.5, 0.0, scale, ws) < 0:
            raise RuntimeError(f"Newton failed at step {k}")
        fresh = np.sqrt(TEMPERATURE) * W[k, nz + 6 * (np.arange(phi.shape[1]) // 2) + 4 + np.arange(phi.shape[1]) % 2]
        unresolved_to(y1, phi, psi, fresh, y1.copy())
        y[:] = y1
        states[k] = y
    mine, theirs = moments(states), moments(reference)
    return {"variant": "fast-modes-only", "dt": dt, "t_end": t_end, "seed": seed, "n_fast": int(phi.shape[1]),
            **{f"{name}_gap": [round(v, 5) for v in block_mean(mine[name] - theirs[name])] for name in ("strain", "bending")},
            **{f"{name}_bias": [round(v - 1.0 if i == 0 else v, 5) for i, v in enumerate(block_mean(mine[name]))] for name in ("strain", "bending")}}  # fmt: skip


class ResetDrift:
    """The drift that resetting the stiff fields z = (w, Pi1) to 0 before each step leaves: within
    the step z answers the noise (z_mid ~ dt A_z xi / 2), so the soft rates keep the Stratonovich
    term kB T sum_l d_(z_l) M_(x z_l) of the z-x coupling, while the drift of z's stress
    fluctuations that cancels it at equilibrium (-kB T sum_l d_(z_l) M_(x z_l), from z ~ Boltzmann)
    is gone. A(y) is affine in y, so d(A)/d(z_l) is a constant matrix; the drift at x is
    s(x) = kB T sum_(l, k) d_(z_l) A_(x, k) A_(z_l, k)(x, 0) / (g dm)_k (M = A (g dm)^-1 A^T;
    the term A_x d_(z_l) A_(z_l) vanishes: the noise fields are divergence-free)."""

    def __init__(self, params: Params = PARAMS, grid: Grid = GRID, temperature: float = TEMPERATURE):
        self.coef, self.grid, self.temperature = params.coefficients(grid.n + 1), grid, temperature
        self.stiff = np.arange(grid.n_unknowns) % 6 < N_STIFF
        self.gi = 1.0 / (midpoint_drags(self.coef) * grid.dm[:, None]).reshape(-1)
        A0 = self.kinematics(np.zeros(grid.n_unknowns))
        unit = np.eye(grid.n_unknowns)
        self.dA = np.array([(self.kinematics(unit[l]) - A0)[~self.stiff] for l in np.flatnonzero(self.stiff)])

    def kinematics(self, y: np.ndarray) -> np.ndarray:
        return kinematic_matrix(y, self.coef, self.grid.dm, self.grid.dn)

    def drift(self, y: np.ndarray) -> np.ndarray:
        """s at the soft part of y (stiff fields taken as 0), over the soft unknowns."""
        A = self.kinematics(np.where(self.stiff, 0.0, y))
        return self.temperature * np.einsum("lik,lk->i", self.dA, A[self.stiff] * self.gi)


def reset_drift_removed(t_end: float, dt: float, seed: int) -> dict:
    """``midpoint-redraw`` with the reset's drift (:class:`ResetDrift`) subtracted (dt s(x0) after
    each step, explicit), against ``midpoint`` on the same noise: if the bending and strain gaps
    vanish, the reset's drift is the whole of the redraw's bias at resolved steps."""
    coef, fix = PARAMS.coefficients(GRID.n + 1), ResetDrift()
    phi, psi = fast_modes(coef, GRID.dm, GRID.dn, dt)
    scale = equilibrium_std(coef, GRID.dn, TEMPERATURE)
    std = velocity_noise_std(coef, GRID.dm, TEMPERATURE, dt)
    y0 = boltzmann_states(1, seed)[0]
    n_steps, nz = round(t_end / dt), 6 * GRID.n
    reference = brownian(PARAMS, t_end, dt, TEMPERATURE, seed, GRID, n_out=n_steps, y0=y0, scheme="midpoint").states[1:]
    W = np.random.Generator(np.random.PCG64(seed)).standard_normal((n_steps, nz + GRID.n_unknowns))  # brownian's stream
    Z, S = np.ascontiguousarray(W[:, :nz]).reshape(n_steps, GRID.n, 6), np.ascontiguousarray(W[:, nz:])
    y, ws, pose, energy = y0.copy(), workspace(GRID.n), np.vstack([np.eye(3), np.zeros((1, 3))]), np.empty((1, 4))
    states = np.empty((n_steps, GRID.n_unknowns))
    for k in range(n_steps):
        s = fix.drift(y)
        if run_steps(y, Z[k : k + 1], S[k : k + 1], std, scale, coef, GRID.dm, GRID.dn, dt, 0.5, 0.0, ws, energy, pose,
                     True, phi, psi, TEMPERATURE) < 0:  # fmt: skip
            raise RuntimeError(f"Newton failed at step {k}")
        y[~fix.stiff] -= dt * s
        states[k] = y
    mine, theirs = moments(states), moments(reference)
    return {"variant": "reset-drift-removed", "dt": dt, "t_end": t_end, "seed": seed, "n_fast": int(phi.shape[1]),
            **{f"{name}_gap": [round(v, 5) for v in block_mean(mine[name] - theirs[name])] for name in ("strain", "bending")},
            **{f"{name}_bias": [round(v - 1.0 if i == 0 else v, 5) for i, v in enumerate(block_mean(mine[name]))] for name in ("strain", "bending")}}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--schemes", nargs="+", choices=list(LEVELS), default=list(LEVELS))
    parser.add_argument("--t-end", type=float, default=2.0, help="length of each level's run [T]")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1])
    parser.add_argument("--reference-draws", type=int, default=400_000)
    parser.add_argument("--diagnosis", action="store_true", help="only the midpoint-redraw variants (first seed)")
    args = parser.parse_args()
    out = Path(__file__).parent / "results" / "thermal_weak_order.json"
    if args.diagnosis:
        rows = [fast_modes_only(2.0, 2e-4, args.seeds[0]), reset_drift_removed(2.0, 1e-4, args.seeds[0]),
                reset_drift_removed(1.0, 2.5e-5, args.seeds[0])]  # fmt: skip
        for row in rows:
            print(json.dumps(row), flush=True)
        stored = json.loads(out.read_text()) | {"diagnosis": rows}
        out.write_text(json.dumps(stored, indent=2) + "\n")
        return
    draws = moments(boltzmann_states(args.reference_draws, 0))
    e2e, e2e_err = float(draws["end_to_end"].mean()), float(draws["end_to_end"].std() / np.sqrt(args.reference_draws))
    references = {"strain": 1.0, "bending": 1.0, "summed_curvature": 1.0, "end_to_end": e2e}
    print(f"end-to-end reference <|r(L)-r(0)|^2> = {e2e:.5f} +- {e2e_err:.5f} ({args.reference_draws} Boltzmann draws)")
    stored = json.loads(out.read_text()) if out.exists() else {}
    kept = stored.get("rows", [])
    rows = []
    for seed in args.seeds:
        for scheme in args.schemes:
            rows.append(study(scheme, args.t_end, seed, references))
            r = rows[-1]
            print(f"{scheme} seed {seed} ({r['wall_s']} s): dt = " + ", ".join(f"{h:.3g}" for h in r["dt"]))
            for name, m in r["moments"].items():
                fit = f"p = {m['p']} +- {m['p_error']}" if "p" in m else "no power law"
                lin = f" linear {m['linear_bias']}" if "linear_bias" in m else ""
                print(f"  {name:17s} bias {m['bias']} +- {m['error']} change {m['change']} +- {m['change_error']}: {fit}{lin}", flush=True)
    new = {(r["scheme"], r["seed"], r["t_end"]) for r in rows}
    rows = [r for r in kept if (r["scheme"], r["seed"], r["t_end"]) not in new] + rows
    stored |= {"end_to_end_reference": [e2e, e2e_err], "rows": rows, "note": "statistics, not timings; shared 2-core machine"}
    out.write_text(json.dumps(stored, indent=2) + "\n")


if __name__ == "__main__":
    main()
