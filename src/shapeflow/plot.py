"""Figures of a run: curvature kymograph, curvature profiles, midpoint curvature traces."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402


def _title(ds: xr.Dataset) -> str:
    names = ("alpha", "beta", "delta", "eps")
    active = [f"{name}={ds.attrs[f'param_{name}']:g}" for name in names if ds.attrs[f"param_{name}"] != 0]
    return ", ".join(active) or "passive rod"


def kymograph(ds: xr.Dataset, ax: plt.Axes | None = None) -> plt.Axes:
    """Scalar curvature kappa(u, t) as a colour map (paper Figs. 2c, 2g, 3b)."""
    ax = ax or plt.figure(figsize=(5, 3.5)).gca()
    mesh = ax.pcolormesh(ds["t"], ds["u"], ds["kappa"].T, shading="auto", cmap="viridis")
    ax.figure.colorbar(mesh, ax=ax, label=r"$\kappa$")
    ax.set(xlabel="t", ylabel="u", title=_title(ds))
    return ax


def curvature_profiles(ds: xr.Dataset, ax: plt.Axes | None = None, n_curves: int = 8) -> plt.Axes:
    """kappa(u) at evenly spaced times, coloured by time (paper Fig. 2d)."""
    ax = ax or plt.figure(figsize=(5, 3.5)).gca()
    picks = np.unique(np.linspace(0, ds.sizes["t"] - 1, n_curves).astype(int))
    colours = plt.cm.plasma(np.linspace(0, 0.9, picks.size))
    for colour, k in zip(colours, picks):
        ax.plot(ds["u"], ds["kappa"][k], color=colour, label=f"t={float(ds['t'][k]):.3g}")
    ax.set(xlabel="u", ylabel=r"$\kappa$", title=_title(ds))
    ax.legend(fontsize="x-small", ncols=2)
    return ax


def midpoint_traces(ds: xr.Dataset, ax: plt.Axes | None = None) -> plt.Axes:
    """Pi2 and Pi3 at the node nearest u = L/2 against t (paper Fig. 3a)."""
    ax = ax or plt.figure(figsize=(5, 3.5)).gca()
    mid = ds.sel(u=float(ds["u"][-1]) / 2, method="nearest")
    ax.plot(ds["t"], mid["Pi"].sel(component=2), label=r"$\Pi_2$")
    ax.plot(ds["t"], mid["Pi"].sel(component=3), label=r"$\Pi_3$")
    ax.set(xlabel="t", ylabel="midpoint curvature", title=_title(ds))
    ax.legend()
    return ax


def overview(ds: xr.Dataset, path: str | Path) -> Path:
    """Kymograph, curvature profiles and midpoint traces side by side, saved to ``path``."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4), layout="constrained")
    kymograph(ds, axes[0])
    curvature_profiles(ds, axes[1])
    midpoint_traces(ds, axes[2])
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
