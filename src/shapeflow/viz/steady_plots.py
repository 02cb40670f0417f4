"""Figures of the steady shapes: the U-shape's speed against alpha (paper Fig. 2(f)), the
hairpin's rotation rate against delta with its jump (Fig. 2(j)), a traced branch with simulated
points over it, and the threshold mode shapes of SM Figs. S1 and S3.

The functions draw what they are given (traced branches, simulated points: computed by the
caller, e.g. :mod:`shapeflow.paper.panels`) and return a Figure of :mod:`shapeflow.viz.style`,
saved with :func:`shapeflow.viz.style.save_figure`. Speeds in L/T, rotation rates in 1/T.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from shapeflow.analysis.reconstruct import integrate_phi
from shapeflow.solve import stability, steady, weakly_nonlinear
from shapeflow.viz.style import new_figure, styled

#: Observable plotted for each shape's branch.
QUANTITY = {"u": "speed", "hairpin": "rotation_rate"}
LABEL = {"speed": "speed $v$ [$L/T$]", "rotation_rate": r"rotation rate $|\Omega|$ [$1/T$]"}


def plot_branch(ax: Axes, result: steady.BranchResult, quantity: str, simulated: dict[str, np.ndarray] | None = None, label: str = "steady branch") -> None:
    """``quantity`` (a SteadyShape attribute) against the branch parameter: solid where stable,
    dashed where unstable; folds and stability changes marked; simulated points as circles."""
    parameter = result.shapes[0].parameter
    p, y, stable = result.p, np.array([getattr(s, quantity) for s in result.shapes]), result.stable
    for i in range(len(p) - 1):
        both = stable[i] and stable[i + 1]
        ax.plot(p[i : i + 2], y[i : i + 2], color="C0", ls="-" if both else "--", lw=1.8 if both else 1.2,
                label=label if i == 0 else None)  # fmt: skip
    marks: dict[float, list[str]] = {}
    for e in result.events:
        marks.setdefault(round(e.p, 8), []).append(e.kind)
    for at, kinds in marks.items():
        ax.axvline(at, color="0.6", lw=0.7, ls=":")
        ax.annotate(f"{' / '.join(kinds)} {at:.5g}", (at, 0.02), xycoords=("data", "axes fraction"), fontsize=7, rotation=90)
    if simulated is not None:
        ax.plot(simulated[parameter], simulated[quantity], "o", mfc="none", color="C3", label="simulation")
    ax.set(xlabel=rf"$\{parameter}$", ylabel=LABEL.get(quantity, quantity))
    ax.legend(fontsize=8)


@styled
def speed_figure(result: steady.BranchResult, simulated: dict[str, np.ndarray] | None = None) -> Figure:
    """Fig. 2(f): the U-shape's speed on its branch ``result`` (from alpha_c, with stability), with
    the weakly nonlinear law v = C sqrt(alpha - alpha_c), the exact v = 2 alpha sin(kappa_bar / 2)
    on the branch and the ``simulated`` points ({"alpha", "speed"})."""
    fig = new_figure()
    ax = fig.add_subplot()
    plot_branch(ax, result, "speed", simulated)
    law = weakly_nonlinear.amplitude_equation()
    alpha = np.linspace(law.alpha_c, result.p.max(), 300)
    ax.plot(alpha, law.speed(alpha), "k--", lw=0.9, label=rf"${law.speed_constant:.4g}\sqrt{{\alpha-\alpha_c}}$ (weakly nonlinear)")
    exact = [2.0 * s.p * np.sin(s.kappa_bar / 2.0) / s.params.gT for s in result.shapes]
    ax.plot(result.p, exact, "x", color="C2", ms=4, label=r"$2\alpha\sin(\bar\kappa/2)$")
    ax.set_title(f"U-shape speed ({result.shapes[0].model} model)")
    ax.legend(fontsize=7)
    return fig


@styled
def rotation_figure(result: steady.BranchResult, simulated: dict[str, np.ndarray] | None = None) -> Figure:
    """Fig. 2(j): the hairpin branch ``result`` from delta_c (subcritical, through its fold) and the
    straight rod (rotation rate 0, stable below delta_c): the jump at delta_c. The title names the
    threshold of the model drawn and that of the slow manifold (:func:`shapeflow.solve.stability.delta_threshold`)."""
    delta_c = result.shapes[0].p
    fig = new_figure()
    ax = fig.add_subplot()
    plot_branch(ax, result, "rotation_rate", simulated, label="hairpin branch")
    low = min(result.p.min(), delta_c) - 0.5
    ax.plot([low, delta_c], [0.0, 0.0], color="C1", lw=1.8, label="straight rod")
    ax.plot([delta_c, result.p.max()], [0.0, 0.0], color="C1", lw=1.2, ls="--")
    jump = np.interp(delta_c, *_upper(result))
    ax.annotate("", (delta_c, jump), (delta_c, 0.0), arrowprops={"arrowstyle": "->", "color": "C3"})
    model = result.shapes[0].model
    ax.set_title(
        f"hairpin rotation rate, jump at the threshold\n"
        rf"$\delta_c$ = {delta_c:.5f} ({model} model), {stability.delta_threshold():.5f} (slow manifold)"
    )
    ax.legend(fontsize=7, title="solid: stable, dashed: unstable", title_fontsize=7)
    return fig


def _upper(result: steady.BranchResult) -> tuple[np.ndarray, np.ndarray]:
    """(p, rotation_rate) of the branch beyond its first fold (p increasing there)."""
    start = result.events[[e.kind for e in result.events].index("fold")].index + 1
    return result.p[start:], np.array([s.rotation_rate for s in result.shapes[start:]])


def _centreline(Pi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Centreline (m, 3) [L] of an inextensible rod (h = e1) with curvature-twist Pi (m, 3)."""
    h = np.zeros_like(Pi)
    h[:, 0] = 1.0
    zero = (np.zeros(3), np.zeros(3))
    return integrate_phi(np.zeros(1), u, h[None], Pi[None], lambda t: zero)[1][0]


def _mode(mu: complex, nu: complex) -> tuple[np.ndarray, np.ndarray]:
    """(u, Pi) of the slow-manifold eigenfunction with the eigenvalue nearest 0, Pi = Pi2 + i Pi3
    normalised to max |Pi| = 1."""
    modes = stability.modes(mu, nu)
    n = int(np.argmin(np.abs(modes.zeta)))
    u = np.linspace(0.0, 1.0, 401)
    Pi = modes.Pi(u)[:, n]
    return u, Pi / Pi[np.argmax(np.abs(Pi))]


@styled
def mode_shapes_figure(amplitude: float = 2.0 * np.pi) -> Figure:
    """SM Figs. S1 and S3: the critical curvature profiles at the thresholds of the straight rod
    and the shapes they bend into (max curvature ``amplitude``). Top: alpha only, the U-modes
    (even, alpha = 4 pi^2 n^2) and S-modes (odd, sqrt(alpha)/2 = tan(sqrt(alpha)/2)), n = 1, 2;
    bottom: delta only, the first two roots of delta/2 = tan(delta/2) (= sqrt(alpha_S,n))."""
    fig = new_figure((11.0, 6.5))
    axes = fig.subplots(2, 4)
    alpha_modes = [(rf"U$_{n}$", stability.alpha_threshold(n, "even")) for n in (1, 2)]
    alpha_modes += [(rf"S$_{n}$", stability.alpha_threshold(n, "odd")) for n in (1, 2)]
    for (name, alpha), ax in zip(alpha_modes, axes[0]):
        u, Pi = _mode(0.0, alpha)
        r = _centreline(amplitude * np.stack([0 * u, 0 * u, Pi.real], axis=-1), u)
        ax.plot(u, Pi.real, label=r"$\Pi_3$")
        inset = ax.inset_axes([0.55, 0.55, 0.42, 0.42])
        inset.plot(r[:, 0], r[:, 1], color="k")
        inset.set(aspect="equal", xticks=[], yticks=[])
        ax.set(title=rf"{name}: $\alpha$ = {alpha:.4f}", xlabel="$u$")
    for n, ax_pair in zip((1, 2), (axes[1, :2], axes[1, 2:])):
        delta = np.sqrt(stability.alpha_threshold(n, "odd"))
        u, Pi = _mode(1j * delta, 0.0)
        r = _centreline(amplitude * np.stack([0 * u, Pi.real, Pi.imag], axis=-1), u)
        ax_pair[0].plot(u, Pi.real, label=r"$\Pi_2$")
        ax_pair[0].plot(u, Pi.imag, label=r"$\Pi_3$")
        ax_pair[0].plot(u, np.abs(Pi), "k:", label=r"$\kappa$")
        ax_pair[0].set(title=rf"$\delta_{n}$ = {delta:.4f}", xlabel="$u$")
        ax_pair[0].legend(fontsize=7)
        ax_pair[1].plot(r[:, 0], r[:, 1], label="x-y")
        ax_pair[1].plot(r[:, 0], r[:, 2], label="x-z")
        ax_pair[1].set(aspect="equal", title="shape (projections)")
        ax_pair[1].legend(fontsize=7)
    return fig


@styled
def branch_figure(result: steady.BranchResult, shape: str, simulated: dict[str, np.ndarray] | None = None) -> Figure:
    """A traced branch (speed for the U, rotation rate for the hairpin) with simulated points."""
    fig = new_figure()
    ax = fig.add_subplot()
    plot_branch(ax, result, QUANTITY[shape], simulated)
    ax.set_title(f"{shape} branch ({result.shapes[0].model} model): {result.end}", fontsize=8)
    return fig
