"""End conditions and tip loads, and the state layout they imply (docs/theory.md, "Ends and loads").

An end of the rod is one of

- ``free``: F = M = 0, or a follower load F = -f e1, M = tau e1 (frame components). h and Pi are
  then known at the end node (h = e1 - f / kT_par e1, Pi = tau / kR_par e1): no unknowns there;
- ``clamped``: v = Omega = 0 (position and frame fixed in the lab). h and Pi at the end node are
  unknown; the end node's finite volume is the half cell next to the end, whose outer flux is
  the end's velocity (zero); F and M there are the reaction force and torque;
- ``hinged``: v = 0 and M = 0. Pi = 0 at the end node (kept in the state, with rate 0), h
  unknown, and the half cell's rotation rate is that of the cell next to it;
- free with a dead load (``tip_load="dead"``): F and M at the end node are a load fixed in the
  lab, whose frame components turn with the tip, dF/dt = F x Omega_tip, the tip's rotation
  rate being that of the last cell (the rate of the trapezoidal tip angle, exactly, for small
  shapes). They are unknowns of the state, stored as h - e1 = F / kT and Pi = M / kR.

The kernels of :mod:`shapeflow.model.dynamics` take the ends as a table (2, 3): per end (row 0
at u = 0, row 1 at u = L) its kind code (:data:`FREE`, :data:`CLAMPED`, :data:`HINGED`,
:data:`DEAD`), the compressive force f [kR_perp / L^2] and the twisting torque tau
[kR_perp / L] of its load. The state holds one block of six per unknown node, nodes
``first .. last`` in order (:class:`Layout`); the paper's rod has the interior nodes 1 .. N-1.

Lab-frame fields (a background flow, gravity; docs/theory.md, "Flows and gravity") extend the
table to (6, 3): rows 2-4 the velocity gradient G (lab, [1/T]), row 5 the body force density g
(lab). With a free end at u = 0 the state then starts with one more block, the base frame: the
position r0 (lab) and the rotation vector theta (R0 = exp(hat theta)) of the first cell's
midpoint frame; a clamped end at u = 0 is the base frame itself (at the origin, identity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from shapeflow.model.grid import Grid
from shapeflow.model.params import Params

#: Kind codes of an end in the kernels' end table (floats, as the table is).
FREE, CLAMPED, HINGED, DEAD = 0.0, 1.0, 2.0, 3.0
_CODES = {"free": FREE, "clamped": CLAMPED, "hinged": HINGED}
#: The end table of the paper's free, unloaded ends.
PAPER_ENDS = np.zeros((2, 3))
#: Rows of an end table that carries lab-frame fields: the two ends, G (3 rows), g.
FIELD_ROWS = 6


def end_table(params: Params | None = None) -> np.ndarray:
    """The kernels' end table of ``params`` (default: the paper's free ends): (2, 3), or
    (:data:`FIELD_ROWS`, 3) with the flow's velocity gradient G and gravity g when they act."""
    table = np.zeros((FIELD_ROWS if params is not None and params.has_fields else 2, 3))
    if params is None:
        return table
    if params.has_fields:
        table[2:5] = np.reshape(params.flow, (3, 3))
        table[5] = params.gravity
    table[0, 0] = _CODES[params.left]
    table[1, 0] = _CODES[params.right]
    if params.tip_force != 0.0 or params.tip_torque != 0.0:
        table[1, 0] = DEAD if params.tip_load == "dead" else FREE
        table[1, 1], table[1, 2] = params.tip_force, params.tip_torque
    return table


@dataclass(frozen=True)
class Layout:
    """Which nodes of ``grid`` are unknowns for ``ends`` (:func:`end_table`): ``first`` .. ``last``."""

    grid: Grid
    ends: np.ndarray

    @classmethod
    def of(cls, grid: Grid, params: Params | None = None) -> Layout:
        return cls(grid, end_table(params))

    @property
    def base(self) -> int:
        """Blocks of the base frame at the start of the state: 1 with lab-frame fields and a free end at u = 0, else 0."""
        return int(self.ends.shape[0] > 2 and self.ends[0, 0] == FREE)

    @property
    def first(self) -> int:
        """Grid index of the first unknown node (the state's block ``base``)."""
        return 0 if self.ends[0, 0] != FREE else 1

    @property
    def last(self) -> int:
        return self.grid.n if self.ends[1, 0] != FREE else self.grid.n - 1

    @property
    def nodes(self) -> np.ndarray:
        """Grid indices of the unknown nodes (n_blocks,)."""
        return np.arange(self.first, self.last + 1)

    @property
    def n_blocks(self) -> int:
        """Blocks of the state: the base frame's (if any) and the unknown nodes'."""
        return self.base + self.last - self.first + 1

    @property
    def n_unknowns(self) -> int:
        return 6 * self.n_blocks

    @property
    def weights(self) -> np.ndarray:
        """Quadrature weights [L] of the state's blocks (n_blocks,): the trapezoidal ones of the
        unknown nodes, 0 for the base frame's block (not a shape)."""
        return np.concatenate([np.zeros(self.base), self.grid.weights[self.first : self.last + 1]])

    def shape_part(self, Y: np.ndarray) -> np.ndarray:
        """The node blocks of states Y (..., 6 n_blocks): without the base frame's block."""
        return np.asarray(Y)[..., 6 * self.base :]

    def with_base(self, y_nodes: np.ndarray, r0: np.ndarray | None = None, theta: np.ndarray | None = None) -> np.ndarray:
        """The state (6 n_blocks,) of node blocks ``y_nodes`` with the base frame's block (r0, theta)
        (default: the first cell at the origin with the identity frame) when the layout has one."""
        if not self.base:
            return np.asarray(y_nodes, dtype=float)
        base = np.concatenate([np.zeros(3) if r0 is None else r0, np.zeros(3) if theta is None else theta])
        return np.concatenate([base.astype(float), np.asarray(y_nodes, dtype=float)])

    def end_values(self, kT_par: float, kR_par: float) -> np.ndarray:
        """(w, Pi) (2, 6) at the two end nodes when they are known (free ends, follower loads)."""
        out = np.zeros((2, 6))
        out[:, 0] = 0.0 - self.ends[:2, 1] / kT_par
        out[:, 3] = self.ends[:2, 2] / kR_par
        return out

    def tip_rotation(self, Pi: np.ndarray) -> Rotation:
        """The frame at u = L relative to u = 0 from the node curvatures Pi (N+1, 3): the product
        of the cells' rotations exp(hat(cell-mean Pi) du)."""
        mean = 0.5 * (Pi[1:] + Pi[:-1]) * self.grid.dm[:, None]
        rotation = Rotation.identity()
        for step in Rotation.from_rotvec(mean):
            rotation = rotation * step
        return rotation

    def dead_load_state(self, Pi: np.ndarray, kT: np.ndarray, kR: np.ndarray) -> np.ndarray:
        """(w, Pi) (6,) at a dead-loaded tip for the shape Pi (N+1, 3): the lab load -f E1, tau E1
        (E1 the tangent at u = 0) in the tip frame, divided by the stiffnesses kT, kR (3,)."""
        e1_tip = self.tip_rotation(Pi).inv().apply([1.0, 0.0, 0.0])
        return np.concatenate([-self.ends[1, 1] * e1_tip / kT, self.ends[1, 2] * e1_tip / kR])
