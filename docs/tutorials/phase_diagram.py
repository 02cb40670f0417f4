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
# # A phase diagram on a laptop and on a Dask cluster
#
# The paper's Fig. 3(g) classifies the $(\alpha, \beta)$ plane at $\delta = \epsilon = 0$ by
# simulating every point to $t = 0.5$ ({ref}`the rule <phase-rule>`) and draws the linear
# stability boundaries over it. {py:mod}`shapeflow.sweep.driver` does this with one pure function per
# point ({py:func}`~shapeflow.sweep.driver.run_point`), a store that commits every finished point at
# once (so an interrupted sweep loses nothing and a rerun computes only what is missing), and
# interchangeable executors: a local process pool or a Dask cluster.
#
# To stay quick this tutorial uses a coarse 5 x 4 grid at N = 50 (2000 saved frames per run); the
# {doc}`how-to </howto/cluster>` gives the settings of a full-size diagram.

# %%
import logging
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from shapeflow.viz import phase_plots
from shapeflow.solve import stability
from shapeflow.sweep import driver as sweep

# %% [markdown]
# ## Settings and points
#
# {py:class}`~shapeflow.sweep.driver.SweepSettings` holds everything but the parameters that decides a
# point's record (run length, grid, solver, classifier); one store holds one settings.
# {py:func}`~shapeflow.sweep.driver.grid_points` makes the Cartesian product of the axes.

# %%
settings = sweep.SweepSettings(t_end=0.5, n=50, n_out=2000)
points = sweep.grid_points({"alpha": np.linspace(20.0, 140.0, 5), "beta": np.linspace(0.0, 7.5, 4)})
store = sweep.SweepStore(Path(tempfile.mkdtemp()) / "sweep.zarr", settings)
print(len(points), "points, store", store.path.name)

# %% [markdown]
# ## On a laptop: a local process pool
#
# {py:class}`~shapeflow.sweep.driver.LocalExecutor` starts one worker process per core (here two).

# %%
with sweep.LocalExecutor(workers=2) as executor:
    report = sweep.run_sweep(store, points, executor)
print(report.as_dict())

# %% [markdown]
# The store's view ({py:meth}`~shapeflow.sweep.driver.SweepStore.view`) is an xarray Dataset with one
# entry per point (also written as a zarr store beside the point files by
# {py:meth}`~shapeflow.sweep.driver.SweepStore.write_view`):

# %%
view = store.view()
print(phase_plots.class_counts(view))
view[["classification", "period", "speed", "rotation_rate"]].to_dataframe().drop(columns=["delta", "eps", "key"])

# %% [markdown]
# Each point's record also keeps the paper's rule. Where the two differ, the invariant rule has
# declined to guess and says why (`reason`): output too sparse for a fast oscillation, or
# aperiodic motion without a Lyapunov exponent to tell chaos from quasi-periodicity
# (`SweepSettings(lyapunov_t=...)` computes one per point). The paper's threshold on
# $|\partial_t\kappa|$ calls every moving shape a limit cycle.

# %%
for record in sorted(store.records().values(), key=lambda r: (r["params"]["beta"], r["params"]["alpha"])):
    if record["classification"] != record["classification_paper"]:
        print(f"alpha = {record['params']['alpha']:5.1f}, beta = {record['params']['beta']:4.2f}: "
              f"{record['classification']} (invariants; {record['reason']}) vs {record['classification_paper']} (paper)")

# %% [markdown]
# ## On a Dask cluster
#
# {py:class}`~shapeflow.sweep.driver.DaskExecutor` connects to a running Dask scheduler by address. On a
# real cluster that is the address your scheduler prints (`tcp://HOST:8786`), and every worker
# needs shapeflow installed. Here a {py:class}`distributed.LocalCluster` on this machine stands in
# for one. Refine the grid: the 20 points already in the store are skipped, only the new ones run.

# %%
from distributed import LocalCluster

finer = sweep.grid_points({"alpha": np.linspace(20.0, 140.0, 9), "beta": np.linspace(0.0, 7.5, 4)})
with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=logging.ERROR) as cluster:
    with sweep.DaskExecutor(cluster.scheduler_address) as executor:
        report = sweep.run_sweep(store, finer, executor)
print(report.as_dict())

# %% [markdown]
# ## The diagram
#
# {py:func}`~shapeflow.viz.phase_plots.plot_phase_diagram` colours the classified points;
# {py:func}`~shapeflow.viz.phase_plots.plot_boundaries_over` adds the curves of
# {py:func}`~shapeflow.solve.stability.stability_boundaries`: where the first and second real
# eigenvalues cross zero, where they collide, the Hopf line, and the exceptional point where
# they meet.

# %%
view = store.view()
fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
phase_plots.plot_phase_diagram(ax, view)
phase_plots.plot_boundaries_over(ax, stability.stability_boundaries(box=stability.Box(140.0, 7.5)));

# %% [markdown]
# The fixed points (U-shapes, tilted and rotating for $\beta > 0$) sit between the first
# crossing and the Hopf line; the limit cycles lie beyond the Hopf line. The same sweep from
# the command line, and its settings for a full-resolution diagram, are in
# {doc}`/howto/cluster`.
