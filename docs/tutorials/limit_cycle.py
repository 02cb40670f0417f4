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
# # The limit cycle and its gait
#
# A polar, achiral rod ($\alpha$ and $\beta$, $\delta = \epsilon = 0$) can settle on a
# **limit cycle** in shape space: the curvature oscillates periodically along the rod, and each
# cycle moves the rod by a net displacement, an autonomous swimming *gait* (paper Fig. 3). This
# tutorial finds the Hopf bifurcation of the straight rod, simulates the paper's run at
# $\alpha = 100$, $\beta = 5$, measures its period and principal components, and reconstructs the
# gait in space.

# %%
import matplotlib.pyplot as plt
import numpy as np

import shapeflow as sf
from shapeflow.analysis import attractors, reconstruct
from shapeflow.viz import plot, stability_plots
from shapeflow.solve import stability

# %% [markdown]
# ## The Hopf bifurcation
#
# At $\beta = 5$ the two leading eigenvalues of the slow-manifold operator collide and become a
# complex pair, which crosses the imaginary axis as $\alpha$ grows (Fig. 3(d); {ref}`theory <exceptional-point>`):

# %%
hopf = stability.hopf_point(5.0)
print(f"Hopf point at beta = 5: alpha = {hopf.alpha:.6f}, frequency omega = {hopf.omega:.4f} 1/T "
      f"(period 2 pi / omega = {2 * np.pi / hopf.omega:.5f} T)")
fig, (ax_re, ax_im) = plt.subplots(1, 2, figsize=(9, 3.4), layout="constrained")
stability_plots.plot_leading_pair(ax_re, ax_im, beta=5.0);

# %% [markdown]
# ## The run
#
# $\alpha = 100$ is well beyond the Hopf point. 2000 saved frames over $t \le 0.5$ resolve the
# oscillation (its period is below $0.01\,T$).

# %%
ds = sf.simulate(sf.Params.preset("limit-cycle"), t_end=0.5, n_out=2000)
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2), layout="constrained")
plot.midpoint_traces(ds, ax=ax1)
ax1.set_xlim(0.4, 0.5)
plot.kymograph(ds, ax=ax2);

# %% [markdown]
# ## Classification and period
#
# {py:func}`~shapeflow.analysis.attractors.classify` works on *shape invariants* (curvature, twist and the
# relative orientation of neighbouring curvature vectors), which ignore rigid motion and rotations
# of the frame about $\boldsymbol e_1$. Their Poincaré section recurs after one period; the frame
# components themselves repeat only after two, because each cycle turns the frame by $\pi$
# about $\boldsymbol e_1$ (a relative periodic orbit).

# %%
attractor = attractors.classify(ds)
period = attractor.period
print(attractor.classification, "-", attractor.reason)
print(f"shape period {period.period:.6f} T (+- {period.error:.1e}), frame rotation per period {period.phase_shift:+.4f} rad, "
      f"frame period {period.frame_period:.6f} T")
print("the paper's rule:", attractors.paper_classification(ds))

# %% [markdown]
# ## Principal components
#
# The oscillation is low-dimensional: two modes of $\Pi_2$ carry nearly all of its variance, and
# the trajectory projected on them is a closed loop (Fig. 3(c), (f)).

# %%
modes = attractors.pca(ds, components=(2,), n_modes=3, t_index=slice(1000, None))
print("variance fractions:", np.round(modes["variance_fraction"].values, 4))
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4), layout="constrained")
plot.pca_modes(ds, ax=ax1)
plot.pca_projection(ds, ax=ax2);

# %% [markdown]
# ## The gait
#
# Reconstructing the rod in space turns the shape cycle into motion: the rod swims while it
# beats (Fig. 3(e)). The net displacement over one full frame period divided by that period is
# the gait's speed. The rigid-motion fit over the last 10% of the run (less than one frame
# period) measures the instantaneous swimming speed, which oscillates about it; the swimming
# direction itself turns slowly (the rotation rate).

# %%
rod = reconstruct.reconstruct_dataset(ds)
step = reconstruct.displacement_per_period(rod, period.frame_period)
s = sf.summary(ds)
print(f"displacement per frame period {np.linalg.norm(step):.5f} L -> gait speed {np.linalg.norm(step) / period.frame_period:.3f} L/T")
print(f"centre-of-mass speed over the last 10%: {s['com_speed']:.3f} L/T, rotation rate {s['rotation_rate']:.3f} 1/T")
fig = plt.figure(figsize=(11, 2.6))
plot.cycle_snapshots(rod, fig=fig, period=period.period);

# %% [markdown]
# Over one shape period the rod comes back to the same shape turned by $\pi$ about its axis,
# so the snapshots at $0$ and $P$ differ only by that rotation.
#
# **Next:** {doc}`chaos <chaos>`, where the oscillation never repeats.
