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
# # Resuming a run
#
# A run can stop before its end: you press Ctrl-C, the batch system sends SIGTERM, the machine
# dies. shapeflow writes what it has computed so far (the frames and the exact stepper state)
# and continues it later **exactly** as if it had not stopped: the resumed run gives the same
# numbers, bit for bit, as one that ran through.
#
# ## On the command line
#
# ```bash
# shapeflow run --preset limit-cycle --t-end 0.5 --checkpoint-every 0.05 --out lc.nc
# # ... Ctrl-C (or SIGTERM): the frames so far are written to lc.nc, flagged "interrupted",
# #     and the exit code is 130 (143 for SIGTERM)
# shapeflow run --resume lc.nc          # continues to t = 0.5 and rewrites lc.nc
# shapeflow run --resume lc.nc --t-end 1.0   # a finished (or stopped) run goes on to t = 1.0
# ```
#
# `--checkpoint-every DT` also writes the file every DT of simulated time while running, so a
# run killed with `kill -9` loses at most DT (its temporary file is removed by the next write).
# The file defines the run: `--resume` refuses, by name, every option the file fixes (`--preset`,
# the activities, `--profile`, `--n`, `--spacing`, `--rtol`, `--atol`, `--method`, `--n-out`,
# `--dt-out`, `--ic`, `--seed`, `--max-steps`); a later `--t-end` extends the run at the same
# output interval (it must be a whole number of intervals). The file's checksum covers its
# metadata too: an edited parameter is refused, never run. `--resume` rewrites its own file;
# another existing `--out` needs `--overwrite`. The same, from Python:

# %%
import tempfile
from pathlib import Path

import numpy as np

import shapeflow as sf
from shapeflow.solve.simulate import resume

folder = Path(tempfile.mkdtemp())
params = sf.Params.preset("limit-cycle")

# %% [markdown]
# ## Checkpoints and an interruption
#
# `checkpoint(partial)` is called every `checkpoint_every` [T] with the run so far; saving it is
# the caller's choice. `should_stop()` is polled after every output; returning a reason stops
# the run (this is how the command line turns SIGINT into a clean stop). Here the run stops
# itself at $t \ge 0.2$:

# %%
path = folder / "lc.nc"
times = []


def stop_at_0_2():
    return "stopped by the example" if times and times[-1] >= 0.2 else None


try:
    sf.simulate(
        params, 0.5, n_out=500,
        progress=times.append,
        checkpoint=lambda partial: sf.save(partial, path), checkpoint_every=0.05,
        should_stop=stop_at_0_2,
    )
except sf.SolverFailure as stopped:
    sf.save(stopped.dataset, path)
    print(stopped)

partial = sf.load(path)
print(partial.attrs["status"], "-", partial.sizes["t"], "frames, up to t =", float(partial["t"][-1]))

# %% [markdown]
# `progress(t)` is called every `SolverSettings.chunk` outputs (20 by default). A
# {py:class}`~shapeflow.numerics.stepping.SolverFailure` carries the partial trajectory in `.dataset`,
# both when the run was interrupted (status `"interrupted"`, resumable) and when the solver
# failed (status `"failed"`, with the diagnosis in the message).
#
# ## Resume and compare

# %%
finished = resume(partial)
straight_through = sf.simulate(params, 0.5, n_out=500)
print(finished.attrs["status"], finished.sizes["t"], "frames")
print("identical to the uninterrupted run:", np.array_equal(finished["Pi"].values, straight_through["Pi"].values))

# %% [markdown]
# Only `"interrupted"` runs resume; a `"failed"` one is refused with the reason (rerun it with
# other settings instead). A damaged or edited file is refused on load: its SHA-256 checksum no
# longer matches ({py:func}`shapeflow.io.runfile.load`).
