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
# # Modulated activity
#
# Any stiffness, drag or activity may vary along the rod and in time: a number, an array on the
# nodes, a Python function `f(u, t)`, or a safe expression in `u` [L], `t` [T], `L` and `pi`
# ({py:mod}`shapeflow.model.coefficients`). Expressions are stored in the run file, so such a run can
# be resumed and reproduced from the file alone. This tutorial
#
# 1. drives the U-shape with an activity that oscillates in time and watches the speed follow,
# 2. steers the swimming U-shape with a short pulse of the polar torque $\beta(t)$
#    ({py:mod}`shapeflow.paper.examples` has this and other worked examples as functions),
# 3. makes only half of the rod active, finds the new threshold from the slow-manifold operator
#    with varying coefficients ({py:mod}`shapeflow.solve.stability_profiles`), and checks it against
#    simulations on both sides.

# %%
import matplotlib.pyplot as plt
import numpy as np

import shapeflow as sf
from shapeflow.paper import examples
from shapeflow.solve import stability_profiles

# %% [markdown]
# ## An activity that oscillates in time
#
# $\alpha(t) = 50 + 20 \sin(2\pi t / 0.1)$ from the start. The `profiles` argument overrides
# the same field of `params`; the stored Dataset gets a variable `profile_alpha` (t, u) with the
# values used at every saved time.

# %%
ds = sf.simulate(sf.Params(), t_end=0.5, n_out=500, profiles={"alpha": "50 + 20*sin(2*pi*t/0.1)"})
t = ds["t"].values
speed = np.linalg.norm(ds["v"].values, axis=-1).mean(axis=1)
alpha_t = ds["profile_alpha"].values[:, 0]

fig, ax = plt.subplots(figsize=(6, 3.4), layout="constrained")
ax.plot(t, speed, label="mean speed $|v|$ [L/T]")
ax.plot(t, alpha_t, "--", label=r"$\alpha(t)$")
ax.set(xlabel="t [T]", xlim=(0, 0.5))
ax.legend(fontsize=8)
print(ds.attrs["config_json"][ds.attrs["config_json"].index('"profiles"'):][:80])

# %% [markdown]
# Once the U-shape has formed the speed follows the activity with a lag: the shape relaxes on
# the bending time scale, comparable with the period here. The same run from the command line:
#
# ```bash
# shapeflow run --alpha "50 + 20*sin(2*pi*t/0.1)" --t-end 0.5 --n-out 500 --out modulated.nc
# ```
#
# ## Steering with a pulse of polar torque
#
# A swimming U-shape has no polar torque; a brief pulse
# $\beta(t) = (2S/w)\sin^2(\pi(t - t_0)/w)$ of integral $S$ tilts it, and it swims on in a new
# direction. {py:func}`~shapeflow.paper.examples.pulse_turns` settles the U-shape, applies one pulse per
# strength (as the expression {py:func}`~shapeflow.paper.examples.pulse_expression` writes it), and
# measures the turn of the centre-of-mass velocity in the reconstructed motion:

# %%
print("beta(t) =", examples.pulse_expression(0.01, 0.1, 0.1))
turns = examples.pulse_turns(strengths=(-0.02, -0.01, 0.005, 0.01, 0.02), n=50, n_out=400)
fig, ax = plt.subplots(figsize=(4.5, 3.2), layout="constrained")
ax.plot(turns.strengths, np.degrees(turns.angles), "o-")
ax.axhline(0, color="0.6", lw=0.8)
ax.set(xlabel=r"pulse strength $S = \int \beta\, dt$", ylabel="turn [degrees]")
print("turn per unit strength [rad]:", np.round(turns.angles / turns.strengths, 3))

# %% [markdown]
# For small pulses the turn is proportional to the strength and flips with its sign; the speed
# after the turn is the speed before it.
#
# ## Half an active rod: a new threshold
#
# Let only the rear half be active, $\alpha(u) = A\, \mathrm{step}(u - 1/2)$. The straight rod's
# leading eigenvalue with this coefficient profile
# ({py:func}`~shapeflow.solve.stability_profiles.profile_spectrum`) crosses zero at the amplitude
# {py:func}`~shapeflow.solve.stability_profiles.profile_threshold` finds; with the uniform profile it
# recovers $4\pi^2$.

# %%
uniform = stability_profiles.profile_threshold(lambda A: {"alpha": A}, 1.0, 400.0, steps=20)
half = stability_profiles.profile_threshold(lambda A: {"alpha": f"{A}*step(u - 0.5)"}, 1.0, 400.0, steps=20)
print(f"uniform activity: A_c = {uniform.amplitude:.8f} (4 pi^2 = {4 * np.pi**2:.8f})")
print(f"rear half active: A_c = {half.amplitude:.6f}, leading eigenvalue there {half.zeta:.1e}")

# %% [markdown]
# The jump of the coefficient converges algebraically in the Galerkin size, so compare two sizes:

# %%
for size in (48, 64, 96):
    z = stability_profiles.profile_spectrum({"alpha": f"{half.amplitude}*step(u - 0.5)"}, size=size, k=1)[0]
    print(f"size {size:3d}: zeta_1 = {z.real:+.3e}")

# %% [markdown]
# Now simulate 10% below and 10% above that threshold from the paper's perturbation. While the
# perturbation is small, $\bar\kappa$ grows or decays at the rate of the leading eigenvalue of
# the operator with the same profile:

# %%
def growth_rate(spec: dict) -> float:
    """Exponential rate of kappa_bar over t in [0.01, 0.03] (past the fast initial relaxation)."""
    run = sf.simulate(sf.Params(), t_end=0.03, n_out=30, profiles=spec)
    t, kappa_bar = run["t"].values, run["kappa"].integrate("u").values
    keep = t >= 0.01
    return float(np.polyfit(t[keep], np.log(kappa_bar[keep]), 1)[0])


for factor in (0.9, 1.1):
    spec = {"alpha": f"{factor * half.amplitude}*step(u - 0.5)"}
    zeta_1 = stability_profiles.profile_spectrum(spec, k=1)[0].real
    print(f"A = {factor:.1f} A_c: simulated growth rate {growth_rate(spec):+8.2f} 1/T, leading eigenvalue {zeta_1:+8.2f} 1/T")

# %% [markdown]
# Below the threshold the perturbation decays, above it it grows, at the predicted rates (to
# the $\sim 2\%$ that the finite stiffness and the remaining faster modes leave). Profiles of the
# other fields (`kR_perp`, `gT`, `beta`, `delta`, `eps`) work the same way; see
# {py:class}`shapeflow.model.coefficients.Profiles` for what an expression may contain.
