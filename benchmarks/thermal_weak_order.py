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
its stiff reset) and :func:`redraw_with_drift` (the reset's drift subtracted; in the system
:data:`STIFFER`, the constrained drift added: :class:`StiffLimitDrift`).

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
    persistence_length,
    tangent_correlation,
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
#: Stiffer strains and twist (rates 3e4-2.5e6 / T, bending 203-8170 / T): at dt = 1e-4 the stiff
#: fields are unresolved (lambda dt = 3-250) and every bending mode resolved, as at N = 50, dt = 1e-3
#: for the first bending pair; for the stiff limit's constrained drift (:class:`StiffLimitDrift`).
STIFFER = Params(kT_par=1e4, kT_perp=1e4, kR_par=1e2, gR=0.03)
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


class StiffLimitDrift:
    """Drifts of the stiff limit as ``midpoint-redraw`` takes it, on dense matrices (small N).
    A(y) is affine in y, so A(y) = A(0) + sum_i y_i dA_i with constant dA_i.

    ``reset``: resetting the stiff fields z = (w, Pi1) to 0 before each step, at steps that
    resolve them: within the step z answers the noise (z_mid ~ dt A_z xi / 2), so the soft rates
    keep the Stratonovich term kB T sum_l d_(z_l) M_(x z_l) of the z-x coupling, while the drift of
    z's stress fluctuations that cancels it at equilibrium (from z ~ Boltzmann in M_xz(z) H_z z) is
    gone: the leftover drift is s(x) = kB T sum_(l, k) (dA_(z_l))_(x, k) A_(z_l, k)(x, 0) / (g dm)_k
    (M = A (g dm)^-1 A^T; A_x d_(z_l) A_(z_l) vanishes, the noise fields being divergence-free).

    ``constrained``: at steps far above the stiff relaxation times the reset acts as a penalty
    constraint, the soft noise fields are f_k = A_x P (g dm)^-1/2 e_k (P: the (g dm)-orthogonal
    projection onto the kernel of A_z), not divergence-free, and the Stratonovich midpoint lacks
    the drift kB T sum_k f_k div f_k of kB T d_j M_eff,ij (docs/theory.md, finding (i); div by
    central differences)."""

    def __init__(self, params: Params, grid: Grid = GRID, temperature: float = TEMPERATURE):
        coef = params.coefficients(grid.n + 1)
        self.temperature = temperature
        self.stiff = np.arange(grid.n_unknowns) % 6 < N_STIFF
        self.gi = 1.0 / (midpoint_drags(coef) * grid.dm[:, None]).reshape(-1)
        self.A0 = kinematic_matrix(np.zeros(grid.n_unknowns), coef, grid.dm, grid.dn)
        self.dA = np.array([kinematic_matrix(e, coef, grid.dm, grid.dn) - self.A0 for e in np.eye(grid.n_unknowns)])
        self.H = equilibrium_std(coef, grid.dn, 1.0) ** -2  # diag(k dn)

    def kinematics(self, y: np.ndarray) -> np.ndarray:
        """A(y) (6 (N-1), 6 N)."""
        return self.A0 + np.tensordot(y, self.dA, axes=1)

    def reset(self, y: np.ndarray) -> np.ndarray:
        """s (soft unknowns,) at the soft part of y."""
        A = self.kinematics(np.where(self.stiff, 0.0, y))
        dA = self.dA[self.stiff][:, ~self.stiff]
        return self.temperature * np.einsum("lik,lk->i", dA, A[self.stiff] * self.gi)

    def reset_in_step(self, y: np.ndarray, dt: float) -> np.ndarray:
        """``reset`` as a midpoint step of dt leaves it: z's answer to the noise is damped by
        R = (I + dt M_zz H_z / 2)^-1 (M_zz at the soft part of y), s_dt = kB T sum (dA_(z_l))_(x, k) (R A_z)_(l k) / (g dm)_k;
        -> ``reset`` as dt -> 0, -> 0 for stiff fields far from resolved."""
        A = self.kinematics(np.where(self.stiff, 0.0, y))
        Az = A[self.stiff]
        R = np.linalg.inv(np.eye(Az.shape[0]) + 0.5 * dt * ((Az * self.gi) @ Az.T) * self.H[self.stiff][None, :])
        dA = self.dA[self.stiff][:, ~self.stiff]
        return self.temperature * np.einsum("lik,lk->i", dA, (R @ Az) * self.gi)

    def fields(self, y: np.ndarray) -> np.ndarray:
        """f (soft unknowns, 6 N) at y."""
        A = self.kinematics(y)
        Az = A[self.stiff]
        P = np.eye(A.shape[1]) - (self.gi[:, None] * Az.T) @ np.linalg.solve((Az * self.gi) @ Az.T, Az)
        return A[~self.stiff] @ P * np.sqrt(self.gi)

    def constrained(self, y: np.ndarray, eps: float = 1e-6) -> np.ndarray:
        """kB T sum_k f_k div f_k (soft unknowns,) at the soft part of y."""
        x = np.where(self.stiff, 0.0, y)
        div = np.zeros(self.A0.shape[1])
        for a, i in enumerate(np.flatnonzero(~self.stiff)):
            up, down = x.copy(), x.copy()
            up[i] += eps
            down[i] -= eps
            div += (self.fields(up)[a] - self.fields(down)[a]) / (2.0 * eps)
        return self.temperature * self.fields(x) @ div


def redraw_with_drift(drift: str, params: Params, t_end: float, dt: float, seed: int, reference: bool, grid: Grid = GRID) -> dict:
    """``midpoint-redraw`` plus the explicit drift ``drift`` (:class:`StiffLimitDrift`: ``reset`` or
    ``reset-in-step`` subtracted, ``constrained`` added, or ``reset-in-step+constrained``;
    ``constrained-resolved``: the constrained drift without its fast-mode components; ``none``:
    the scheme itself) after each step: the
    moments' biases and, with ``reference``, their gaps to ``midpoint`` on the same noise."""
    coef, drifts = params.coefficients(grid.n + 1), StiffLimitDrift(params, grid)
    phi, psi = fast_modes(coef, grid.dm, grid.dn, dt)
    scale = equilibrium_std(coef, grid.dn, TEMPERATURE)
    std = velocity_noise_std(coef, grid.dm, TEMPERATURE, dt)
    y0 = boltzmann_states(1, seed, params, grid)[0]
    n_steps, nz = round(t_end / dt), 6 * grid.n
    W = np.random.Generator(np.random.PCG64(seed)).standard_normal((n_steps, nz + grid.n_unknowns))  # brownian's stream
    Z, S = np.ascontiguousarray(W[:, :nz]).reshape(n_steps, grid.n, 6), np.ascontiguousarray(W[:, nz:])
    y, ws, pose, energy = y0.copy(), workspace(grid.n), np.vstack([np.eye(3), np.zeros((1, 3))]), np.empty((1, 4))
    states = np.empty((n_steps, grid.n_unknowns))
    terms = {"none": (), "reset": (("reset", -1.0),), "reset-in-step": (("reset_in_step", -1.0),),
             "constrained": (("constrained", 1.0),), "reset-in-step+constrained": (("reset_in_step", -1.0), ("constrained", 1.0)),
             "constrained-resolved": (("constrained", 1.0),)}[drift]  # fmt: skip
    resolved_only = drift == "constrained-resolved"

    def total(y: np.ndarray) -> np.ndarray | float:
        d = sum((sign * (getattr(drifts, name)(y, dt) if name == "reset_in_step" else getattr(drifts, name)(y)) for name, sign in terms), 0.0)
        return d - phi @ (psi.T @ d) if resolved_only else d  # no drift on the redrawn fast amplitudes psi^T x

    for k in range(n_steps):
        s = total(y)
        if run_steps(y, Z[k : k + 1], S[k : k + 1], std, scale, coef, grid.dm, grid.dn, dt, 0.5, 0.0, ws, energy, pose,
                     True, phi, psi, TEMPERATURE) < 0:  # fmt: skip
            raise RuntimeError(f"Newton failed at step {k}")
        y[~drifts.stiff] += dt * s
        states[k] = y
    mine = moments(states, params, grid)
    out = {"variant": f"midpoint-redraw, drift {drift}", "params": {f: getattr(params, f) for f in ("kT_par", "kT_perp", "kR_par", "gR")},
           "n": grid.n, "dt": dt, "t_end": t_end, "seed": seed, "n_fast": int(phi.shape[1]),
           "l_p_ratio": round(persistence_length(tangent_correlation(states[len(states) // 5 :: 10], grid, grid.n // 2), grid.dm[0]) * TEMPERATURE / params.kR_perp, 4)}  # fmt: skip
    for name in ("bending", "summed_curvature"):
        mean, error = block_mean(mine[name])
        out[f"{name}_bias"] = [round(mean - 1.0, 5), round(error, 5)]
    if reference:
        theirs = moments(brownian(params, t_end, dt, TEMPERATURE, seed, grid, n_out=n_steps, y0=y0, scheme="midpoint").states[1:], params, grid)
        out["bending_gap"] = [round(v, 5) for v in block_mean(mine["bending"] - theirs["bending"])]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--schemes", nargs="+", choices=list(LEVELS), default=list(LEVELS))
    parser.add_argument("--t-end", type=float, default=2.0, help="length of each level's run [T]")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1])
    parser.add_argument("--reference-draws", type=int, default=400_000)
    parser.add_argument("--diagnosis", action="store_true", help="only the midpoint-redraw variants (first seed; ~30 min)")
    args = parser.parse_args()
    out = Path(__file__).parent / "results" / "thermal_weak_order.json"
    if args.diagnosis:
        seed = args.seeds[0]
        rows = [fast_modes_only(2.0, 2e-4, seed)]
        rows += [redraw_with_drift(drift, PARAMS, t_end, dt, seed, True)
                 for drift, t_end, dt in (("reset", 2.0, 1e-4), ("reset", 1.0, 2.5e-5), ("reset-in-step", 2.0, 1e-4))]  # fmt: skip
        rows += [redraw_with_drift(drift, PARAMS, 2.0, 1e-4, seed + 1, True) for drift in ("reset-in-step", "none")]
        rows += [redraw_with_drift(drift, STIFFER, 2.0, 1e-4, seed, False)
                 for drift in ("none", "reset-in-step", "constrained", "reset-in-step+constrained")]  # fmt: skip
        rows += [redraw_with_drift(drift, Params(), t_end, 1e-4, seed, False, Grid(10))
                 for drift, t_end in (("none", 4.0), ("reset-in-step", 4.0), ("none", 1.0), ("constrained", 1.0),
                                      ("constrained-resolved", 1.0))]  # fmt: skip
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
