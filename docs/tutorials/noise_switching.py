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
# # Noise-induced switching between the straight rod and the hairpin
#
# With the chiral active torque $\delta$ alone, the straight rod loses stability at
# $\delta_c \approx 8.99$ by a subcritical bifurcation: the small branch of hairpins leaves
# $\delta_c$ backwards and turns at a fold, so that between the fold and $\delta_c$ the straight
# rod and the rotating hairpin are *both* stable ({doc}`hairpin`, {ref}`theory <hairpin>`). A
# thermal rod in that window does not stay where it started: noise carries it over the barrier
# between the two attractors, back and forth. This tutorial measures the residence times in
# each state and the switching rates against the temperature, with the thermal model of
# {ref}`Thermal fluctuations <thermal-fluctuations>`.
#
# To stay within about two minutes of computing (measured below; the machine that built these
# pages may have been shared), the rod is coarse ($N = 20$) and the runs are 40 $T$ at each of
# three temperatures with the stepper's step $\Delta t = 10^{-3}$. The temperatures keep the
# persistence length $\ell_p = k^R_\perp/k_BT$ at 25 $L$ and more: the thermal stepper has a known
# bias at strong noise ($\ell_p \lesssim 5L$, see the warning in the theory page), which
# these runs stay clear of.

# %%
import time

import matplotlib.pyplot as plt
import numpy as np

import shapeflow as sf
from shapeflow.analysis import thermal
from shapeflow.model.initial import pack
from shapeflow.solve import stability, steady
from shapeflow.solve.brownian import brownian

start = time.perf_counter()
N, DELTA, DT, T_RUN = 20, 8.6, 1e-3, 40.0
TEMPERATURES = (0.03, 0.035, 0.04)
grid = sf.Grid(N)

# %% [markdown]
# ## The two attractors at $\delta = 8.6$
#
# The straight rod's leading eigenvalue (slow-manifold operator) is negative below $\delta_c$;
# the hairpin at the same $\delta$, found by Newton on this grid, is stable too, and folded
# back on itself: its end-to-end distance is a fraction of $L$. The end-to-end distance
# $|r(L) - r(0)|$ is therefore the order parameter.

# %%
delta_c = stability.delta_threshold()
zeta = stability.spectrum(1j * DELTA, 0.0)[0]
hairpin = steady.steady_state(sf.Params(delta=DELTA), "hairpin", n=N)
e2e_hairpin = thermal.end_to_end_distance(pack(hairpin.h, hairpin.Pi, grid)[None], grid)[0]
print(f"delta_c = {delta_c:.4f}; at delta = {DELTA}: straight rod's leading eigenvalue {zeta.real:+.2f} 1/T")
print(f"hairpin (N = {N}): stable {hairpin.stable}, rotation rate {hairpin.rotation_rate:.0f} 1/T, "
      f"end-to-end distance {e2e_hairpin:.3f} L")

# %% [markdown]
# ## Thermal runs
#
# Each run starts straight; the end-to-end distance is recorded every 0.01 $T$.

# %%
runs = {}
for temperature in TEMPERATURES:
    run = brownian(sf.Params(delta=DELTA), T_RUN, DT, temperature, seed=2, grid=grid, n_out=int(T_RUN / 0.01))
    runs[temperature] = (run.t, thermal.end_to_end_distance(run.states, grid), run.halved)
    print(f"kB T = {temperature}: l_p = {1 / temperature:.0f} L, {len(run.energies)} steps ({run.halved} retried as half steps)")

# %%
fig, axes = plt.subplots(len(TEMPERATURES), 1, figsize=(9, 5), sharex=True, layout="constrained")
for ax, (temperature, (t, d, _)) in zip(axes, runs.items()):
    ax.plot(t, d, lw=0.6)
    ax.axhline(e2e_hairpin, color="k", ls=":", lw=0.8)
    ax.set_ylabel("|r(L) - r(0)| / L")
    ax.set_title(f"kB T = {temperature}", fontsize=9, loc="left")
axes[-1].set_xlabel("t / T");

# %% [markdown]
# The rod sits near $L$ (straight, with thermal wiggles) or near the hairpin's value (dotted),
# and jumps between them. The distribution of the order parameter has two peaks:

# %%
fig, ax = plt.subplots(figsize=(5, 3), layout="constrained")
for temperature, (t, d, _) in runs.items():
    ax.hist(d, bins=40, range=(0, 1), histtype="step", density=True, label=f"kB T = {temperature}")
ax.set_xlabel("|r(L) - r(0)| / L")
ax.set_ylabel("density")
ax.legend(fontsize=8);

# %% [markdown]
# ## Residence times and rates
#
# A state is *entered* when the order parameter reaches its core: above `STRAIGHT` for the
# straight rod, below `HAIRPIN` for the hairpin (thresholds between the two peaks, with a gap
# so that a crossing that turns back does not count as a switch). A residence lasts from
# entering a state to entering the other; the first (started by hand) and the last (cut by the
# end of the run) are dropped. The rate out of a state is one over its mean residence time,
# with the error of an exponential waiting time (rate / sqrt(count)).

# %%
STRAIGHT, HAIRPIN = 0.75, 0.45


def residences(t: np.ndarray, d: np.ndarray) -> dict[str, np.ndarray]:
    """Residence times [T] in each state ("straight", "hairpin") from the core crossings of d."""
    state, entered, out = None, None, {"straight": [], "hairpin": []}
    for time_k, value in zip(t, d):
        now = "straight" if value > STRAIGHT else "hairpin" if value < HAIRPIN else state
        if now != state:
            if state is not None and entered is not None:
                out[state].append(time_k - entered)
            entered = time_k if state is not None else None  # the first state was set by the start
            state = now
    return {k: np.array(v) for k, v in out.items()}


rates = {}
for temperature, (t, d, _) in runs.items():
    res = residences(t, d)
    rates[temperature] = {k: (1 / v.mean(), 1 / v.mean() / np.sqrt(v.size), v.size) for k, v in res.items()}
    print(f"kB T = {temperature}: " + "; ".join(
        f"{k}: {n} residences, mean {1 / r:.2f} T, rate {r:.3f} +- {e:.3f} 1/T" for k, (r, e, n) in rates[temperature].items()))

# %% [markdown]
# ## Arrhenius plot
#
# For escape over a barrier $\Delta U$ the rate goes as $k \propto e^{-\Delta U / k_BT}$ (Kramers):
# $\ln k$ is linear in $1/k_BT$ with slope $-\Delta U$. A weighted line through the points gives an
# effective barrier for each direction (in units of $k^R_\perp/L$; with only three temperatures
# and some tens of switches in all, the barriers are rough):

# %%
inv_T = 1 / np.array(TEMPERATURES)
fig, ax = plt.subplots(figsize=(5, 3.4), layout="constrained")
for state, marker in (("straight", "o"), ("hairpin", "s")):
    k = np.array([rates[T][state][0] for T in TEMPERATURES])
    err = np.array([rates[T][state][1] for T in TEMPERATURES])
    w2 = (k / err) ** 2  # 1 / var(ln k)
    slope, intercept = np.polyfit(inv_T, np.log(k), 1, w=np.sqrt(w2))
    slope_err = 1 / np.sqrt(np.sum(w2 * (inv_T - np.sum(w2 * inv_T) / np.sum(w2)) ** 2))
    ax.errorbar(inv_T, k, yerr=err, fmt=marker, label=f"out of the {state} rod" if state == "straight" else "out of the hairpin")
    ax.plot(inv_T, np.exp(intercept + slope * inv_T), "k:", lw=0.8)
    print(f"out of the {state}: effective barrier {-slope:.3f} +- {slope_err:.3f} kR_perp/L "
          f"= {-slope / TEMPERATURES[0]:.1f} +- {slope_err / TEMPERATURES[0]:.1f} kB T at kB T = {TEMPERATURES[0]}")
ax.set_yscale("log")
ax.set_xlabel(r"$1 / k_BT$ [$L / k^R_\perp$]")
ax.set_ylabel(r"switching rate [$1/T$]")
ax.legend(fontsize=8);

# %%
for temperature, (t, d, _) in runs.items():
    hairpin_time = np.mean(d < 0.5 * (STRAIGHT + HAIRPIN))
    print(f"kB T = {temperature}: fraction of the time folded (|r(L) - r(0)| below the midway threshold) {hairpin_time:.2f}")
print(f"compute time of this page: {time.perf_counter() - start:.0f} s")

# %% [markdown]
# The straight rod's escape is the activated one: its rate grows steeply with the temperature
# and its effective barrier is several $k_BT$. The hairpin's escape depends far less on the
# temperature in this range: its barrier comes out small against $k_BT$ and is not resolved
# from zero by these runs, so colder or longer runs (or $\delta$ further from the fold) would be
# needed to see it activated. As the temperature drops, the straight rod therefore holds the rod
# for a growing share of the time. Close to $\delta_c$ the straight rod's barrier shrinks to
# zero (the unstable branch of small hairpins shrinks onto it); close to the fold the hairpin's does.
# For ensembles of such runs over seeds and temperatures, see
# `shapeflow sweep --temperature a:b:k --seeds K` ({ref}`cli-shapeflow-sweep`), which stores the
# mean and standard error of every outcome over the seeds.
