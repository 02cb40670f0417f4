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
# # The U-shape and its speed law
#
# A rod with the apolar, achiral active force $\alpha$ alone stays straight up to
# $\alpha_c = 4\pi^2 \approx 39.5$. Beyond it the straight rod buckles into a **U-shape** that
# swims at constant speed: a fixed point of the shape dynamics that is a rigid translation in
# space (paper Fig. 2(a), (c), (d), (f)). This tutorial
#
# 1. simulates the paper's run at $\alpha = 50$ and looks at its curvature,
# 2. checks the exact speed law $v = 2\alpha \sin(\bar\kappa/2)$ ({ref}`theory <speed-law>`),
# 3. reconstructs the rod in space and measures its swimming speed there,
# 4. compares the speed near onset with the weakly nonlinear law $v \simeq C\sqrt{\alpha - \alpha_c}$,
#    $C = 14.2595$ ({ref}`theory <weakly-nonlinear>`), and with the steady branch.
#
# Everything runs in a few seconds (the grids are the default N = 100, or N = 50 for the scan).

# %%
import matplotlib.pyplot as plt
import numpy as np

import shapeflow as sf
from shapeflow.viz import plot
from shapeflow.analysis import reconstruct
from shapeflow.solve import stability, steady, weakly_nonlinear

# %% [markdown]
# ## The run
#
# {py:meth}`Params.preset("u-shape") <shapeflow.model.params.Params.preset>` is $\alpha = 50$ with the
# paper's stiffness and drag; {py:func}`~shapeflow.solve.simulate.simulate` starts from the paper's
# perturbation of the straight rod ($\varepsilon_0 = 10^{-3}$) and saves 100 frames.

# %%
params = sf.Params.preset("u-shape")
ds = sf.simulate(params, t_end=0.5, n_out=100)
ds

# %% [markdown]
# The curvature grows from $10^{-3}$, saturates by $t \approx 0.15$ and then stays put: a
# kymograph of $\kappa(u, t)$ and the profiles $\kappa(u)$ at a few times (Fig. 2(c), (d)).

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2), layout="constrained")
plot.kymograph(ds, ax=ax1)
plot.curvature_profiles(ds, ax=ax2);

# %% [markdown]
# ## The exact speed law
#
# {py:func}`sf.summary <shapeflow.analysis.summary.summary>` reports the speed $|\underline v|$ (mean and
# relative spread along the rod) and $\bar\kappa = \int_0^1 \kappa\, du$ at the last frame. A
# rigid translation has the same speed everywhere and no rotation.

# %%
s = sf.summary(ds)
law = 2 * params.alpha * np.sin(s["kappa_bar"] / 2)
print(f"speed          {s['speed_mean']:.5f}  (spread along the rod {s['speed_spread']:.1e})")
print(f"2 a sin(k/2)   {law:.5f}  (relative difference {abs(s['speed_mean'] / law - 1):.1e})")
print(f"angular speed  {s['angular_speed_mean']:.2e}")

# %% [markdown]
# The law is exact for the inextensible filament; the full model, with stretch and shear stiff
# but finite ($10^4$), satisfies it to $\sim 10^{-5}$.
#
# ## The rod in space
#
# {py:func}`~shapeflow.analysis.reconstruct.reconstruct_dataset` integrates the kinematics on SE(3) and
# adds the centreline `r` and the directors `frames` (lab components). The rod swims along its
# axis of symmetry; the centre of mass moves at the shape-space speed.

# %%
rod = reconstruct.reconstruct_dataset(ds)
fig = plt.figure(figsize=(5, 4.5))
plot.rod_snapshots(rod, ax=fig.add_subplot(projection="3d"))
motion = reconstruct.rigid_motion(rod)
print(f"centre-of-mass speed {np.linalg.norm(motion.velocity):.5f}, rotation rate {np.linalg.norm(motion.angular_velocity):.1e}")

# %% [markdown]
# ## Speed against activity
#
# Near onset the weakly nonlinear analysis predicts $v \simeq C\sqrt{\alpha - \alpha_c}$. Compute
# $C$ from the solvability integral ({py:func}`~shapeflow.solve.weakly_nonlinear.amplitude_equation`) and
# the threshold from the spectrum ({py:func}`~shapeflow.solve.stability.thresholds`):

# %%
amplitude = weakly_nonlinear.amplitude_equation()
alpha_c = stability.thresholds().alpha_c
print(f"alpha_c = {alpha_c:.10f} (4 pi^2 = {4 * np.pi**2:.10f})")
print(f"C       = {amplitude.speed_constant:.4f}  (the formula 4 pi^2 / sqrt(35/8 + pi^2/3) = {4 * np.pi**2 / np.sqrt(35 / 8 + np.pi**2 / 3):.4f})")

# %% [markdown]
# (The paper writes $C \approx 14.676$ for the same formula: an arithmetic slip, see the
# {ref}`theory page <weakly-nonlinear>`.) Now a scan of short simulations at N = 50 (closer to onset
# the growth is slower, so those runs are longer), and the steady U-shape branch of the filament
# model traced by continuation from $\alpha_c$ ({py:func}`~shapeflow.solve.steady.branch_from_threshold`),
# which needs no time stepping at all:

# %%
alphas = np.array([41.0, 42.0, 44.0, 47.0, 50.0, 55.0, 60.0, 70.0])
speeds = []
for alpha in alphas:
    run = sf.simulate(sf.Params(alpha=alpha), t_end=2.5 if alpha < 43 else 0.8, n_out=5, grid=sf.Grid(50))
    speeds.append(sf.summary(run)["speed_mean"])
speeds = np.array(speeds)

branch = steady.branch_from_threshold(sf.Params(), "u", 72.0, model="filament")
branch_alpha = np.array([shape.p for shape in branch.shapes])
branch_speed = np.array([shape.speed for shape in branch.shapes])

a = np.linspace(alpha_c, 72.0, 200)
fig, ax = plt.subplots(figsize=(5, 3.5), layout="constrained")
ax.plot(branch_alpha, branch_speed, "-", color="0.6", lw=3, label="steady branch (filament)")
ax.plot(alphas, speeds, "o", label="simulations (N = 50)")
ax.plot(a, amplitude.speed(a), "--", label=rf"$C\sqrt{{\alpha-\alpha_c}}$, $C = {amplitude.speed_constant:.4f}$")
ax.set(xlabel=r"$\alpha$", ylabel="speed $v$ [L/T]", xlim=(35, 72))
ax.legend(fontsize=8);

# %% [markdown]
# The onset law is tangent to the data at $\alpha_c$ and falls below it further out, where the
# amplitude is no longer small; simulations and the continued branch agree everywhere.
#
# **Next:** {doc}`the hairpin <hairpin>`, the chiral counterpart that rotates instead of swimming.
# The full list of run observables is in {py:func}`shapeflow.analysis.summary.summary`; the same run
# from the command line is `shapeflow run --preset u-shape --out run.nc` followed by
# `shapeflow summary run.nc` ({doc}`/getting-started`).
