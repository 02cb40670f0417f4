"""Parameters of an active rod: stiffness, drag, length and the four activities.

Units are the paper's nondimensional ones (docs/theory.md, "Units and nondimensionalisation"): lengths in L, times in
T = gT L^4 / kR_perp, so that by default kR_perp = gT = L = 1.

Names (used throughout the package):

- ``kT_par, kT_perp``  stretch and shear stiffness (force),            default 1e4
- ``kR_par, kR_perp``  twist and bending stiffness (force * length^2), default 1e4, 1
- ``gT, gR``           translational / rotational resistive drag,      default 1, 1e-4
- ``alpha``  apolar achiral active force  f = e1 x (alpha Pi + ...)   [kR_perp / L^2]
- ``eps``    polar chiral ("odd") force   f = ... + eps e1 x (Pi x e1)  [kR_perp / L^2]
- ``delta``  apolar chiral active torque  m = e1 x (delta Pi + ...)   [kR_perp / L]
- ``beta``   polar achiral active torque  m = ... + beta e1 x (Pi x e1) [kR_perp / L]
- ``temperature``  kB T [kR_perp / L] (persistence length kR_perp / kB T), default 0: the
  deterministic model; > 0 runs the thermal model (docs/theory.md, "Thermal fluctuations")
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np

#: The paper's regimes (main text, Figs. 2-4), as activity overrides of the defaults.
PRESETS: dict[str, dict[str, float]] = {
    "straight": {"alpha": 30.0},
    "u-shape": {"alpha": 50.0},
    "hairpin": {"delta": 10.0},
    "limit-cycle": {"alpha": 100.0, "beta": 5.0},
    "chaos": {"delta": 15.0, "beta": 3.5},
}

STIFFNESS_AND_DRAG = ("kT_par", "kT_perp", "kR_par", "kR_perp", "gT", "gR", "L")
ACTIVITIES = ("alpha", "beta", "delta", "eps")


class ParameterError(ValueError):
    """A parameter outside its allowed range; the message names it and the range."""


@dataclass(frozen=True)
class Params:
    """Physical parameters of a uniform active rod (nondimensional; docs/theory.md, "Units and nondimensionalisation")."""

    kT_par: float = 1e4
    kT_perp: float = 1e4
    kR_par: float = 1e4
    kR_perp: float = 1.0
    gT: float = 1.0
    gR: float = 1e-4
    L: float = 1.0
    alpha: float = 0.0
    beta: float = 0.0
    delta: float = 0.0
    eps: float = 0.0
    temperature: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"parameter {f.name}={value!r} is not a number; a finite real number is required"
                ) from None
            object.__setattr__(self, f.name, value)
            if not math.isfinite(value):
                raise ParameterError(f"parameter {f.name}={value} is not finite; a finite real number is required")
            if f.name in STIFFNESS_AND_DRAG and value <= 0.0:
                raise ParameterError(f"parameter {f.name}={value} must be > 0 (a stiffness, drag or length)")
            if f.name == "temperature" and value < 0.0:
                raise ParameterError(f"parameter temperature={value} must be >= 0 (kB T in units of kR_perp / L)")

    @classmethod
    def preset(cls, name: str, **overrides: float | None) -> "Params":
        """The named regime of the paper, with any non-None ``overrides`` applied."""
        if name not in PRESETS:
            raise ParameterError(f"unknown preset {name!r}; allowed: {', '.join(PRESETS)}")
        values = dict(PRESETS[name])
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)

    def replace(self, **changes: float) -> "Params":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """The fields; temperature only when nonzero, so that deterministic runs keep their
        run-file attributes and sweep digests."""
        d = dataclasses.asdict(self)
        if d["temperature"] == 0.0:
            del d["temperature"]
        return d

    def coefficients(self, n_nodes: int) -> np.ndarray:
        """Per-node coefficient table, shape (10, n_nodes), rows in :data:`COEF_ROWS` order."""
        row = np.array([getattr(self, name) for name in COEF_ROWS], dtype=float)
        return np.repeat(row[:, None], n_nodes, axis=1)


#: Row order of the coefficient table passed to the compiled kernels.
COEF_ROWS = ("kT_par", "kT_perp", "kR_par", "kR_perp", "gT", "gR", "alpha", "beta", "delta", "eps")
#: Row index of each coefficient in that table, e.g. ``coef[ROW["alpha"]]``.
ROW: dict[str, int] = {name: i for i, name in enumerate(COEF_ROWS)}
