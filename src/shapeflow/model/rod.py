"""The active rod as a model for the compiled steppers (:mod:`shapeflow.model.interface`).

:class:`Rod` packs what the rod's compiled functions need into one tuple of arrays: the
coefficient table (constant or interpolated in time), the grid spacings, the shape-channel
weights and the workspaces. The functions are those of :mod:`shapeflow.model.dynamics`; the
per-step record is (v, Omega) at u = 0, extrapolated from the two first midpoints (or the end's
own, at a clamp or hinge), and the
shape channels with their rates (:class:`StepRecord`, grown by the caller).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from shapeflow.model import interface
from shapeflow.model.coefficients import CoefficientTable
from shapeflow.model.dynamics import (
    SHAPE_CHANNELS,
    jacobian_into,
    rhs_into,
    shape_channel_weights,
    shape_channels_into,
    uniform_flow,
)
from shapeflow.model.ends import CLAMPED, FREE, Layout
from shapeflow.model.grid import Grid
from shapeflow.model.params import Params

#: Imaginary step of the complex-step Jacobian-vector product (exact to round-off for any tiny step).
STEP = 1e-30


class Rod(NamedTuple):
    """The rod model: coef (13, N+1) the coefficients now (rewritten by ``set_time`` when the
    table is time-dependent), rows/knots/poly their time dependence
    (:class:`~shapeflow.model.coefficients.CoefficientTable`), dm (N,), dn (N-1,) the grid
    spacings [L], ends (2, 3) the end table (:mod:`shapeflow.model.ends`), chan_w (8, n_blocks)
    the shape-channel weights (0 rows: no channels recorded), then workspaces. The state is
    n_blocks blocks (w, Pi) of 6 (the interior nodes, N-1, for the paper's free ends), after the
    base frame's block (r0, theta) when a flow or gravity acts on a rod free at u = 0
    (:mod:`shapeflow.model.fields`)."""

    coef: np.ndarray
    rows: np.ndarray
    knots: np.ndarray
    poly: np.ndarray
    dm: np.ndarray
    dn: np.ndarray
    ends: np.ndarray  # (2, 3) the end table of shapeflow.model.ends
    chan_w: np.ndarray
    V: np.ndarray  # (N, 6) midpoint velocities of the last rhs evaluation
    B: np.ndarray  # (N, 2, 6, 6) Jacobian workspace
    Vc: np.ndarray  # (N, 6) complex
    yc: np.ndarray  # (n,) complex
    fc: np.ndarray  # (n,) complex
    Tl: np.ndarray  # (N-1, 6, 6) x 3: Jacobian workspace of J'(y)[w]
    Td: np.ndarray
    Tu: np.ndarray
    ys: np.ndarray  # (n,)

    BLOCK = 6

    @property
    def n_blocks(self) -> int:
        return self.yc.shape[0] // 6


def rod(table: CoefficientTable, grid: Grid, t: float, params: Params | None = None, channels: bool = True) -> Rod:
    """The rod model of ``grid`` with coefficients ``table`` set to time t [T] and the ends and
    loads of ``params`` (default the paper's free ends); ``channels``: record the shape
    channels after every step."""
    layout = Layout.of(grid, params)
    n, nb = grid.n, layout.n_blocks
    chan_w = shape_channel_weights(grid, params) if channels else np.empty((0, nb))
    return Rod(
        table.at(t), table.rows, table.knots, table.poly, grid.dm, grid.dn, layout.ends, chan_w,
        np.empty((n, 6)), np.zeros((n, 2, 6, 6)), np.empty((n, 6), dtype=np.complex128),
        np.empty(6 * nb, dtype=np.complex128), np.empty(6 * nb, dtype=np.complex128),
        np.empty((nb, 6, 6)), np.empty((nb, 6, 6)), np.empty((nb, 6, 6)), np.empty(6 * nb),
    )  # fmt: skip


class StepRecord:
    """The solver's own record after every accepted step (exact, not interpolated): t, (v, Omega)
    at u = 0 for reconstructing the rigid motion between saved frames, and the shape channels
    with their rates (:data:`shapeflow.model.dynamics.SHAPE_CHANNELS`) for observables independent of
    the output schedule. Grows as needed; ``t`` (k,), ``V`` (k, 6), ``G`` (k, 2K) are the
    entries so far (G is NaN for steps taken by a version without the channels)."""

    def __init__(
        self, capacity: int = 4096, t: np.ndarray | None = None, V: np.ndarray | None = None, G: np.ndarray | None = None
    ):
        k = 0 if t is None else len(t)
        self._t = np.empty(max(capacity, 2 * k))
        self._V = np.empty((self._t.size, 6))
        self._G = np.full((self._t.size, 2 * len(SHAPE_CHANNELS)), np.nan)
        self._n = np.array([k], dtype=np.int64)
        if k:
            self._t[:k], self._V[:k] = t, V
            if G is not None:
                self._G[:k] = G

    def append(self, t: float, V: np.ndarray, G: np.ndarray) -> None:
        if self.full:
            self.grow()
        self._t[self._n[0]], self._V[self._n[0]], self._G[self._n[0]] = t, V, G
        self._n[0] += 1

    def grow(self) -> None:
        k = int(self._n[0])
        t, V, G = self._t[:k], self._V[:k], self._G[:k]
        self._t = np.empty(2 * self._t.size)
        self._V = np.empty((self._t.size, 6))
        self._G = np.empty((self._t.size, G.shape[1]))
        self._t[:k], self._V[:k], self._G[:k] = t, V, G

    def truncate(self, k: int) -> None:
        """Forget the entries after the first k."""
        self._n[0] = min(k, int(self._n[0]))

    def __len__(self) -> int:
        return int(self._n[0])

    def upto(self, t: float) -> "StepRecord":
        """A copy holding the entries at times <= t."""
        k = int(np.searchsorted(self.t, t, side="right"))
        return StepRecord(t=self._t[:k].copy(), V=self._V[:k].copy(), G=self._G[:k].copy())

    @property
    def full(self) -> bool:
        return int(self._n[0]) == self._t.size

    def buffers(self) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """(rec_t, rec_n, (V, G)) for :func:`shapeflow.numerics.rodas.advance` (the last: ``rec`` of
        :func:`record`)."""
        return self._t, self._n, (self._V, self._G)

    @property
    def t(self) -> np.ndarray:
        return self._t[: self._n[0]].copy()

    @property
    def V(self) -> np.ndarray:
        return self._V[: self._n[0]].copy()

    @property
    def G(self) -> np.ndarray:
        return self._G[: self._n[0]].copy()


@njit(cache=True, error_model="numpy")
def coef_at(t, coef, rows, knots, poly):
    """Overwrite the time-dependent rows of coef (13, N+1) with their values at t (see
    :class:`shapeflow.model.coefficients.CoefficientTable`); no-op when rows is empty."""
    if rows.shape[0] == 0:
        return
    m = knots.shape[0]
    lo, hi = 0, m - 1
    while hi - lo > 1:  # bisection for knots[lo] <= t < knots[hi]
        mid = (lo + hi) // 2
        if knots[mid] <= t:
            lo = mid
        else:
            hi = mid
    s = t - knots[lo]
    for r in range(rows.shape[0]):
        row = rows[r]
        for j in range(coef.shape[1]):
            coef[row, j] = ((poly[lo, 0, r, j] * s + poly[lo, 1, r, j]) * s + poly[lo, 2, r, j]) * s + poly[lo, 3, r, j]


@njit(cache=True, error_model="numpy", inline="always")
def set_time(m, t):
    coef_at(t, m.coef, m.rows, m.knots, m.poly)


@njit(cache=True, error_model="numpy", inline="always")
def time_step(m):
    """A 1e-4 of the knot spacing [T] (0: autonomous)."""
    return 1e-4 * (m.knots[1] - m.knots[0]) if m.rows.shape[0] > 0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def rhs(m, y, out):
    rhs_into(y, m.coef, m.dm, m.dn, m.ends, m.V, out)


@njit(cache=True, error_model="numpy", inline="always")
def jacobian(m, y, lower, diag, upper):
    jacobian_into(y, m.coef, m.dm, m.dn, m.ends, m.V, m.B, lower, diag, upper)


@njit(cache=True, error_model="numpy", inline="always")
def jvp(m, y, w, out):
    """out = J(y) w by a complex step through the compiled right-hand side."""
    yc, fc = m.yc, m.fc
    for j in range(y.shape[0]):
        yc[j] = complex(y[j], STEP * w[j])
    rhs_into(yc, m.coef, m.dm, m.dn, m.ends, m.Vc, fc)
    for j in range(y.shape[0]):
        out[j] = fc[j].imag / STEP


@njit(cache=True, error_model="numpy", inline="always")
def jacobian_derivative(m, y, w, Hl, Hd, Hu):
    """H = J'(y)[w] = (J(y + e w) - J(y - e w)) / (2 e): exact for any e, J being quadratic in y
    (the right-hand side is a cubic polynomial)."""
    ys = m.ys
    wmax = np.max(np.abs(w))
    e = max(1.0, np.max(np.abs(y))) / wmax if wmax > 0 else 1.0
    for j in range(y.shape[0]):
        ys[j] = y[j] + e * w[j]
    jacobian_into(ys, m.coef, m.dm, m.dn, m.ends, m.V, m.B, Hl, Hd, Hu)
    for j in range(y.shape[0]):
        ys[j] = y[j] - e * w[j]
    jacobian_into(ys, m.coef, m.dm, m.dn, m.ends, m.V, m.B, m.Tl, m.Td, m.Tu)
    s = 0.5 / e
    Hl -= m.Tl
    Hd -= m.Td
    Hu -= m.Tu
    Hl *= s
    Hd *= s
    Hu *= s


@njit(cache=True, error_model="numpy", inline="always")
def record(m, y, f, rec, q):
    """rec = (V (M, 6), G (M, 2K)): the lab (v, Omega) at u = 0 (from the midpoint velocities V of the
    rhs evaluation of f, with :func:`shapeflow.model.dynamics.uniform_flow`; the end's own at a clamp (0) or hinge (v = 0)) and the shape channels
    with rates."""
    rec_v, rec_g = rec
    dm, V = m.dm, m.V
    c_base = 0.5 * dm[0] / (0.5 * (dm[0] + dm[1]))  # linear extrapolation of midpoints 0, 1 to u = 0
    fixed = 0 if m.ends[0, 0] == FREE else (6 if m.ends[0, 0] == CLAMPED else 3)  # components held at 0
    W = np.zeros((2, 3))
    uniform_flow(y, m.coef, dm, m.ends, W)  # lab velocities: the base's uniform flow added
    for r in range(6):
        v0, v1 = (V[0, r] + W[0, r], V[1, r] + W[1, r]) if r < 3 else (V[0, r], V[1, r])
        rec_v[q, r] = 0.0 if r < fixed else v0 - c_base * (v1 - v0)
    if m.chan_w.shape[0] > 0:
        shape_channels_into(y, f, m.chan_w, rec_g[q])


interface.implement(
    Rod, set_time=set_time, time_step=time_step, rhs=rhs, jacobian=jacobian, jvp=jvp,
    jacobian_derivative=jacobian_derivative, record=record,
)  # fmt: skip
