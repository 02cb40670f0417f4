# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Choosing N and tolerances
#
# Two numbers control accuracy: the grid intervals `N` ({py:class}`~shapeflow.model.grid.Grid`, the
# spatial error, second order) and the local error tolerances `rtol`, `atol`
# ({py:class}`~shapeflow.numerics.stepping.SolverSettings`, the time-stepping error). The numbers on this
# page are computed when the documentation is built.
#
# **Rule of thumb.** The defaults (N = 100, rtol = 1e-6, atol = 1e-9) give speeds and periods to
# a few $10^{-3}$ relative, dominated by the grid. For three or four digits use N = 200;
# Richardson extrapolation of N and 2N gives more. Tighten rtol only together with N: at the
# defaults the time-stepping error is orders of magnitude below the grid error.

# %%
import time

import numpy as np

import shapeflow as sf
from shapeflow.analysis import attractors

# %% [markdown]
# ## Convergence in N: the U-shape speed
#
# The paper's U-shape ($\alpha = 50$) to $t = 0.5$ at the default tolerances:

# %%
def u_speed(n: int, rtol: float = 1e-6, atol: float = 1e-9) -> tuple[float, int, float]:
    """Final mean speed, steps and solver time of the U-shape run at N = n."""
    ds = sf.simulate(sf.Params.preset("u-shape"), 0.5, n_out=10, grid=sf.Grid(n), settings=sf.SolverSettings(rtol=rtol, atol=atol))
    s = sf.summary(ds)
    return s["speed_mean"], s["n_steps"], s["solver_wall_s"]


ns = (50, 100, 200, 400)
rows = [u_speed(n) for n in ns]
speeds = np.array([r[0] for r in rows])
for n, (v, steps, wall) in zip(ns, rows):
    print(f"N = {n:4d}: speed {v:.5f} L/T   ({steps} steps, {wall:.3f} s)")

# %% [markdown]
# The differences shrink by four each time N doubles (second order), so Richardson extrapolation
# of each pair, $v_\infty \approx (4 v_{2N} - v_N) / 3$, removes the leading error:

# %%
differences = np.diff(speeds)
orders = np.log2(np.abs(differences[:-1] / differences[1:]))
richardson = (4 * speeds[1:] - speeds[:-1]) / 3
print("observed orders:", np.round(orders, 3))
print("extrapolated from (50, 100), (100, 200), (200, 400):", np.round(richardson, 5))
for n, v in zip(ns, speeds):
    print(f"N = {n:4d}: relative error {abs(v / richardson[-1] - 1):.1e}")

# %% [markdown]
# ## Tolerances
#
# For a steady state the tolerances only shape the transient: the U-shape speed at the end is
# the same to round-off for any rtol (atol = rtol / 1000), while the cost grows:

# %%
rtols = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
by_rtol = {rtol: u_speed(100, rtol=rtol, atol=rtol * 1e-3) for rtol in rtols}
reference = by_rtol[rtols[-1]][0]
for rtol, (v, steps, wall) in by_rtol.items():
    print(f"rtol = {rtol:.0e}: speed {v:.8f}, relative change to rtol = 1e-8: {abs(v / reference - 1):.1e}   ({steps:5d} steps, {wall:.3f} s)")

# %% [markdown]
# ## Oscillating runs
#
# For a time-dependent run both matter. The shape period of the limit cycle ($\alpha = 100$,
# $\beta = 5$, to $t = 0.3$) against N at the default tolerances, and against rtol at N = 100:

# %%
def period(n: int = 100, rtol: float = 1e-6) -> tuple[float, float]:
    start = time.perf_counter()
    ds = sf.simulate(sf.Params.preset("limit-cycle"), 0.3, n_out=1200, grid=sf.Grid(n), settings=sf.SolverSettings(rtol=rtol, atol=rtol * 1e-3))
    return attractors.classify(ds).period.period, time.perf_counter() - start


by_n = {n: period(n=n) for n in (50, 100, 200)}
for n, (p, wall) in by_n.items():
    print(f"N = {n:3d}: shape period {p:.7f} T  ({wall:.1f} s)")
by_rtol = {rtol: period(rtol=rtol) for rtol in (1e-4, 1e-5, 1e-6, 1e-7)}
for rtol, (p, wall) in by_rtol.items():
    print(f"rtol = {rtol:.0e}: shape period {p:.7f} T, relative change to rtol = 1e-7: {abs(p / by_rtol[1e-7][0] - 1):.1e}  ({wall:.1f} s)")

# %% [markdown]
# Again the grid error (about $2\times10^{-3}$ at N = 100) dominates the time-stepping error at
# the default rtol = 1e-6.
#
# For chaos no trajectory converges: compare statistics (the Lyapunov exponent, time averages)
# rather than states, and check them at two N.
#
# ## Other knobs
#
# - `Grid(n, spacing="clustered")` refines towards the ends, where a boundary layer of width
#   $\sqrt{\gamma^R/\gamma^T} = 10^{-2} L$ sits in the shear; it helps the stresses near the ends
#   more than the global observables.
# - `SolverSettings(max_steps=...)` bounds the work of a run; a run that exhausts it stops as
#   failed, with its partial trajectory ({doc}`resume`).
# - `SolverSettings(max_strain=0.5)` stops a run whose strain $|h - e_1|$ leaves the range where
#   the harmonic elasticity means anything.
# - On the command line: `shapeflow run --n 200 --rtol 1e-7 --atol 1e-10 ...`.
