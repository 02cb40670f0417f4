"""Figures of the linear stability analysis (paper Figs. 2(e), 2(i), 3(d), 3(g)).

Uses matplotlib's object API (``matplotlib.figure.Figure``, Agg canvas): no pyplot state, safe
in scripts and workers. Eigenvalues zeta in 1/T, activities nondimensional (see
:mod:`shapeflow.solve.stability`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from shapeflow.solve import stability
from shapeflow.solve.stability import DEFAULT_SIZE, Boundaries
from shapeflow.viz.style import new_figure, save_figure

MuNu = Callable[[float], tuple[complex, complex]]


def leading_eigenvalues(path: MuNu, values: np.ndarray, k: int, size: int = DEFAULT_SIZE) -> np.ndarray:
    """The k leading eigenvalues along a one-parameter family (mu, nu) = path(x): (len(values), k)."""
    return np.array([stability.spectrum(*path(x), size)[:k] for x in values])


def _mark(ax: Axes, x: float, label: str) -> None:
    ax.axvline(x, color="0.5", lw=0.8, ls=":")
    ax.annotate(
        label, (x, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -12), textcoords="offset points", fontsize=8
    )


def plot_spectrum_vs_alpha(ax: Axes, alpha_max: float = 200.0, k: int = 3, size: int = DEFAULT_SIZE) -> None:
    """Fig. 2(e): the k leading (real) eigenvalues against alpha at beta = delta = eps = 0."""
    alpha = np.linspace(0.0, alpha_max, 401)
    zeta = leading_eigenvalues(lambda a: (0.0, a), alpha, k, size).real
    for n in range(k):
        ax.plot(alpha, zeta[:, n], label=rf"$\zeta_{n + 1}$")
    th = stability.thresholds(size, u_modes=1)
    _mark(ax, th.alpha_c, r"$\alpha_c$")
    _mark(ax, th.alpha_S, r"$\alpha_S$")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set(
        xlabel=r"$\alpha$",
        ylabel=r"$\zeta$",
        ylim=(-4000.0, 3000.0),
        title=r"leading eigenvalues, $\beta=\delta=\epsilon=0$",
    )
    ax.legend(fontsize=8, loc="lower right")


def plot_spectrum_vs_delta(ax: Axes, delta_max: float = 20.0, k: int = 3, size: int = DEFAULT_SIZE) -> None:
    """Fig. 2(i): the k leading (real) eigenvalues against delta at alpha = beta = eps = 0."""
    delta = np.linspace(0.0, delta_max, 401)
    zeta = leading_eigenvalues(lambda d: (1j * d, 0.0), delta, k, size).real
    for n in range(k):
        ax.plot(delta, zeta[:, n], label=rf"$\zeta_{n + 1}$")
    _mark(ax, stability.delta_threshold(size), r"$\delta_c$")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set(
        xlabel=r"$\delta$",
        ylabel=r"$\zeta$",
        ylim=(-8000.0, 2000.0),
        title=r"leading eigenvalues, $\alpha=\beta=\epsilon=0$",
    )
    ax.legend(fontsize=8, loc="lower left")


def plot_leading_pair(
    ax_re: Axes, ax_im: Axes, beta: float = 5.0, alpha_max: float = 150.0, size: int = DEFAULT_SIZE
) -> None:
    """Fig. 3(d): real and imaginary parts of the two leading eigenvalues against alpha at fixed beta."""
    alpha = np.linspace(0.0, alpha_max, 601)
    zeta = leading_eigenvalues(lambda a: (beta, a), alpha, 2, size)
    for n, style in enumerate(("-", "--")):
        ax_re.plot(alpha, zeta[:, n].real, style, label=rf"$\zeta_{n + 1}$")
        ax_im.plot(alpha, zeta[:, n].imag, style, label=rf"$\zeta_{n + 1}$")
    hopf = stability.hopf_point(beta, size)
    for ax in (ax_re, ax_im):
        _mark(ax, hopf.alpha, "Hopf")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.legend(fontsize=8)
    ax_re.set(xlabel=r"$\alpha$", ylabel=r"Re $\zeta$", ylim=(-1500.0, 1000.0), title=rf"$\beta={beta:g}$")
    ax_im.set(xlabel=r"$\alpha$", ylabel=r"Im $\zeta$")


def plot_boundaries(ax: Axes, boundaries: Boundaries) -> None:
    """Fig. 3(g) lines: first (dashed) and second (dotted) eigenvalue crossing zero while real,
    their collision (solid), the Hopf line (dash-dot) and the exceptional point."""
    b = boundaries
    ax.plot(*b.first_zero.T, "k--", label=r"$\zeta_1 = 0$ (real)")
    ax.plot(*b.second_zero.T, "k:", label=r"$\zeta_2 = 0$ (real)")
    ax.plot(*b.collision.T, "k-", label=r"$\zeta_1 = \zeta_2$ (become complex)")
    ax.plot(b.hopf[:, 0], b.hopf[:, 1], "-.", color="tab:red", label=r"Hopf: Re $\zeta_{1,2} = 0$")
    ax.plot(b.ep.alpha, b.ep.beta, "o", color="tab:blue", label=rf"EP ({b.ep.alpha:.2f}, {b.ep.beta:.3f})")
    ax.set(xlim=(0.0, b.box.alpha_max), ylim=(0.0, b.box.beta_max), xlabel=r"$\alpha$", ylabel=r"$\beta$")
    ax.set_title(r"linear stability boundaries, $\delta=\epsilon=0$")
    ax.legend(fontsize=8, loc="upper left")


def boundaries_figure(boundaries: Boundaries, path: Path) -> Path:
    """Draw :func:`plot_boundaries` into ``path`` (PNG, SVG, PDF... by suffix)."""
    fig = new_figure((6.0, 4.5))
    plot_boundaries(fig.add_subplot(), boundaries)
    return save_figure(fig, path)


def stability_figures(outdir: Path, size: int = DEFAULT_SIZE) -> list[Path]:
    """Write the four stability figures (Figs. 2(e), 2(i), 3(d), 3(g)) as PNGs into ``outdir``."""
    outdir = Path(outdir)
    fig_e = new_figure((5.0, 4.0))
    plot_spectrum_vs_alpha(fig_e.add_subplot(), size=size)
    fig_i = new_figure((5.0, 4.0))
    plot_spectrum_vs_delta(fig_i.add_subplot(), size=size)
    fig_d = new_figure((9.0, 4.0))
    ax_re, ax_im = fig_d.subplots(1, 2)
    plot_leading_pair(ax_re, ax_im, size=size)
    return [
        save_figure(fig_e, outdir / "fig2e_spectrum_alpha.png"),
        save_figure(fig_i, outdir / "fig2i_spectrum_delta.png"),
        save_figure(fig_d, outdir / "fig3d_leading_pair_beta5.png"),
        boundaries_figure(stability.stability_boundaries(size), outdir / "fig3g_boundaries.png"),
    ]
