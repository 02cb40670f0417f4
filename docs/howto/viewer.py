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
# # Using the viewer
#
# {py:func}`shapeflow.viz.viewer.write_viewer` turns a run into **one self-contained HTML file**
# (no library, no network): the rod in 3D as a tube shaded by curvature, which you can orbit by
# dragging and zoom with the wheel, play, pause and scrub with a time slider; the kymograph
# with the current time marked (click it to jump); and the run's parameters and summary. Send
# the file to a colleague; it opens in any browser. From the command line:
#
# ```bash
# shapeflow run --preset limit-cycle --t-end 0.5 --n-out 2000 --out lc.nc
# shapeflow view lc.nc --out lc.html
# ```
#
# The page carries at most `max_frames` frames (evenly spaced saved times, default
# {py:data}`~shapeflow.viz.viewer.MAX_FRAMES`, about 40 kB each at N = 100).

# %%
import html

from IPython.display import HTML

import shapeflow as sf
from shapeflow.viz import viewer

ds = sf.simulate(sf.Params.preset("limit-cycle"), t_end=0.5, n_out=2000)
path = viewer.write_viewer(ds.sel(t=slice(0.45, None)), "limit-cycle.html", max_frames=80)
print(path, f"{path.stat().st_size / 1e3:.0f} kB")

# %% [markdown]
# Here is that file, embedded in this page (drag to orbit, wheel to zoom, the buttons to play and pause):

# %%
HTML(f'<div class="shapeflow-viewer"><iframe srcdoc="{html.escape(path.read_text())}" style="width: 100%; height: 840px; border: 1px solid #ccc"></iframe></div>')

# %% [markdown]
# In Python, {py:func}`~shapeflow.viz.viewer.viewer_html` returns the page as a string and
# {py:func}`~shapeflow.viz.viewer.viewer_data` the data it draws (base64 float32 arrays of the
# centreline, directors and curvature), if you want to build your own front end.
