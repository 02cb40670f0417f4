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
# # Chaos and its Lyapunov exponent
#
# A polar, chiral rod ($\beta = 3.5$, $\delta = 15$) never settles: the chiral torque keeps
# injecting curvature, the polar torque advects it, and the waves reflect at the free ends
# (paper Fig. 4). This tutorial simulates that run, looks at it the way the paper does
# (midpoint curvature, kymograph, PCA), and then measures what makes it chaos: a positive
# largest Lyapunov exponent ({ref}`theory <lyapunov>`).
#
# This is the longest tutorial (about half a minute): the dynamics is fast (steps of
# $\sim 4\times10^{-6}\,T$), and the Lyapunov exponent integrates the run twice more.

# %%
import matplotlib.pyplot as plt
import numpy as np

import shapeflow as sf
from shapeflow.analysis import attractors
from shapeflow.model import initial
from shapeflow.viz import plot
from shapeflow.solve.integrate import integrate
from shapeflow.numerics.stepping import output_times
from shapeflow.io.runfile import grid_of, params_of

# %% [markdown]
# ## The run

# %%
ds = sf.simulate(sf.Params.preset("chaos"), t_end=0.1, n_out=1000)
fig, axes = plt.subplots(1, 3, figsize=(13, 3.4), layout="constrained")
plot.midpoint_traces(ds, ax=axes[0])
plot.kymograph(ds, ax=axes[1])
plot.midpoint_plane(ds, ax=axes[2]);

# %% [markdown]
# Projected on its three leading principal components (of $\Pi_2$, second half of the run) the
# trajectory fills a bounded, low-dimensional set (Fig. 4(d)):

# %%
fig = plt.figure(figsize=(5, 4.5))
plot.pca_projection(ds, ax=fig.add_subplot(projection="3d"), k=3);

# %% [markdown]
# Without an exponent the classifier cannot tell chaos from quasi-periodic motion; it says so:

# %%
print(attractors.classify(ds).reason)

# %% [markdown]
# ## Two neighbouring trajectories
#
# Continue the run from its last state, once as it is and once displaced by $10^{-8}$ (a smooth
# random field, {py:func}`~shapeflow.model.initial.random`), with the solver's own stepper
# ({py:func}`~shapeflow.solve.integrate.integrate`). Their distance grows exponentially until it is
# as large as the attractor.

# %%
params, grid = params_of(ds), grid_of(ds)
y0 = ds["state"].values
offset = initial.random(grid, seed=1, amplitude=1e-8)
t_out = float(ds["t"].values[-1]) + output_times(0.04, 200)
a = integrate(params, grid, y0, t_out).Y
b = integrate(params, grid, y0 + offset, t_out).Y
distance = np.sqrt((grid.dn * ((a - b).reshape(a.shape[0], -1, 6) ** 2).sum(axis=-1)).sum(axis=-1))

# %% [markdown]
# ## The largest Lyapunov exponent
#
# {py:func}`~shapeflow.analysis.attractors.largest_lyapunov` does this properly (Benettin): it keeps the
# neighbour at distance $d_0 = 10^{-6}$ by renormalising every $\tau = 2\times10^{-3}$, removes the
# neutral direction (rotation about $\boldsymbol e_1$), drops the first 10% as transient, and gives
# a 95% interval from 10 block means. The paper's question, chaos or not, needs the lower end of
# that interval above zero. (The tests run it four times longer and check convergence in run
# length and in $\tau$.)

# %%
lyapunov = attractors.largest_lyapunov(ds, t_run=0.2, tau=2e-3)
lo, hi = lyapunov.ci
print(f"lambda_1 = {lyapunov.exponent:.1f} 1/T, 95% interval [{lo:.1f}, {hi:.1f}] from {lyapunov.rates.size} intervals")
half = lyapunov.running(0.5)
print(f"from the first half of the intervals: {half.exponent:.1f} +- {half.stderr:.1f}")
verdict = attractors.classify(ds, lyapunov=lyapunov)
print(verdict.classification, "-", verdict.reason)

# %%
fig, ax = plt.subplots(figsize=(5, 3.4), layout="constrained")
t = t_out - t_out[0]
ax.semilogy(t, distance, label="distance of the two runs")
ax.semilogy(t, distance[1] * np.exp(lyapunov.exponent * (t - t[1])), "--", label=rf"$e^{{\lambda_1 t}}$, $\lambda_1 = {lyapunov.exponent:.0f}/T$")
ax.set(xlabel=r"$t - t_0$ [T]", ylabel="L2 distance over the rod")
ax.legend(fontsize=8);

# %% [markdown]
# **Next:** {doc}`a phase diagram <phase_diagram>` classifies whole planes of parameters this way.
