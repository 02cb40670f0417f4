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
# # The rotating hairpin
#
# With the apolar, chiral active torque $\delta$ alone the straight rod loses stability at
# $\delta_c \approx 8.99$, the first root of $\delta/2 = \tan(\delta/2)$, by helical buckling.
# Unlike the U-shape there is no small-amplitude branch: the rod jumps to a finite **hairpin**
# that rotates rigidly about its centre (paper Fig. 2(b), (g)–(j); {ref}`theory <hairpin>`).
# This tutorial simulates the paper's run at $\delta = 10$, measures the rotation in shape space
# and in the lab, shows the jump, and explains it with the steady branch and its fold.

# %%
import matplotlib.pyplot as plt
import numpy as np

import shapeflow as sf
from shapeflow.analysis import attractors, reconstruct
from shapeflow.viz import plot
from shapeflow.solve import stability, steady

# %% [markdown]
# ## The threshold
#
# From the spectrum of the slow-manifold operator and from the SM's characteristic equation:

# %%
delta_c = stability.delta_threshold()
print(f"delta_c = {delta_c:.10f} (spectrum), {stability.analytic_thresholds().delta_c:.10f} (characteristic equation)")

# %% [markdown]
# ## The run
#
# The hairpin turns at $|\underline\Omega| \approx 2100$ rad per $T$, so the reconstruction in
# space needs frames closer than the time the rod takes to turn by a fraction of a radian: save
# 3000 frames over $t \le 0.6$.

# %%
ds = sf.simulate(sf.Params.preset("hairpin"), t_end=0.6, n_out=3000)
s = sf.summary(ds)
print(f"|Omega| in shape space   {s['angular_speed_mean']:.2f} 1/T (spread along the rod {s['angular_speed_spread']:.1e})")
print(f"rotation rate in the lab {s['rotation_rate']:.2f} 1/T, centre of mass speed {s['com_speed']:.2e} L/T")
print(f"kappa_bar {s['kappa_bar']:.4f}; attractor: {attractors.classify(ds).classification}")

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2), layout="constrained")
plot.kymograph(ds, ax=ax1)
plot.curvature_profiles(ds, ax=ax2);

# %% [markdown]
# A fixed point in shape space (the kymograph is constant once the shape has formed) that turns
# rigidly about a fixed centre of mass. Three snapshots of the reconstructed rod over the last
# 7 saved frames, about half a turn:

# %%
rod = reconstruct.reconstruct_dataset(ds.isel(t=slice(-8, None)))
fig = plt.figure(figsize=(5, 4.5))
plot.rod_snapshots(rod, ax=fig.add_subplot(projection="3d"), indices=[0, 3, 7]);

# %% [markdown]
# ## The jump
#
# Short simulations (N = 50) on both sides of $\delta_c$: below it the perturbation decays,
# just above it the rod lands directly on a large hairpin.

# %%
deltas = np.array([7.0, 8.0, 8.8, 9.2, 10.0, 11.0])
omega = []
for delta in deltas:
    run = sf.simulate(sf.Params(delta=delta), t_end=0.6, n_out=20, grid=sf.Grid(50))
    omega.append(sf.summary(run)["angular_speed_mean"])
omega = np.array(omega)
print(np.column_stack([deltas, omega.round(1)]))

# %% [markdown]
# ## Why it jumps: the steady branch and its fold
#
# {py:func}`~shapeflow.solve.steady.branch_from_threshold` traces the steady hairpins of the filament
# model from the straight rod's threshold. The branch leaves $\delta_c$ *backwards* (unstable,
# subcritical), turns at a fold near $\delta \approx 8.27$, and comes back as the stable hairpin:
# between the fold and $\delta_c$ the straight rod and the hairpin are both stable.

# %%
branch = steady.branch_from_threshold(sf.Params(), "hairpin", 11.0, model="filament")
p = np.array([shape.p for shape in branch.shapes])
rate = np.array([shape.rotation_rate for shape in branch.shapes])
stable = np.array([bool(shape.stable) for shape in branch.shapes])
for event in branch.events:
    print(f"{event.kind:>14} at delta = {event.p:.4f}")

fig, ax = plt.subplots(figsize=(5, 3.5), layout="constrained")
ax.plot(p, np.where(stable, rate, np.nan), "-", color="tab:blue", lw=2, label="steady hairpin, stable")
ax.plot(p, np.where(~stable, rate, np.nan), "--", color="tab:blue", lw=1, label="unstable")
ax.plot(deltas, omega, "o", color="tab:orange", label="simulations (N = 50)")
ax.axvline(delta_c, color="0.5", ls=":", lw=1)
ax.annotate(r"$\delta_c$", (delta_c, 0), xytext=(3, 5), textcoords="offset points")
ax.set(xlabel=r"$\delta$", ylabel=r"rotation rate $|\Omega|$ [1/T]")
ax.legend(fontsize=8);

# %% [markdown]
# The simulated rates sit on the stable part of the branch; at $\delta = 8.8$, inside the
# bistable window, the paper's small initial perturbation stays on the straight rod.
#
# **Next:** {doc}`the limit cycle <limit_cycle>`, where a polar torque makes the shape itself
# oscillate.
