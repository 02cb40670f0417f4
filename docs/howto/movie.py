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
# # Making a movie
#
# {py:func}`shapeflow.viz.animate.animate` draws one frame per saved time (or `n_frames` of them,
# evenly spaced): the rod in 3D shaded by curvature, beside the kymograph with a line at the
# current time, and encodes them as MP4 (H.264, through `imageio-ffmpeg`) or GIF (Pillow). From
# the command line:
#
# ```bash
# shapeflow run --preset limit-cycle --t-end 0.5 --n-out 2000 --out lc.nc
# shapeflow animate lc.nc --out lc.mp4
# ```
#
# The output spacing of the run is the movie's time resolution: save finely enough to resolve
# the motion (the hairpin turns by ~0.4 rad per $2\times10^{-4}\,T$).

# %%
from IPython.display import Video

import shapeflow as sf
from shapeflow.viz import animate

# %% [markdown]
# Two frame periods of the limit cycle (one full gait, see {doc}`/tutorials/limit_cycle`),
# 40 frames at 15 frames per second; the camera follows the centre of mass:

# %%
ds = sf.simulate(sf.Params.preset("limit-cycle"), t_end=0.5, n_out=2000)
cycle = ds.sel(t=slice(0.5 - 0.0262, None))
settings = animate.MovieSettings(fps=15, n_frames=40, camera="follow")
path = animate.animate(cycle, "limit-cycle.mp4", settings)
print(path, f"{path.stat().st_size / 1e3:.0f} kB")
Video(str(path), embed=True, html_attributes="controls loop muted playsinline")

# %% [markdown]
# {py:class}`~shapeflow.viz.animate.MovieSettings` chooses the frame rate, the camera (`"follow"`, a
# cube of `half_width` around the centre of mass, or `"fixed"`, one cube holding the whole
# path), the resolution of the drawing (`dpi`; the frame is always
# {py:data}`~shapeflow.viz.animate.FRAME_PIXELS`), the number of frames and the worker processes
# that render them (in parallel from {py:data}`~shapeflow.viz.animate.PARALLEL_MIN_FRAMES` frames
# on). A `.gif` suffix writes a GIF instead, about seven times larger.
