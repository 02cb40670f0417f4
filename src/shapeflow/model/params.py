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

Ends and loads (docs/theory.md, "Ends and loads"); the defaults are the paper's free rod:

- ``left, right``  end conditions at u = 0 and u = L: ``free`` (F = M = 0 unless loaded),
  ``clamped`` (v = Omega = 0: position and frame fixed in the lab), ``hinged`` (v = 0, M = 0)
- ``tip_force``   compressive tip force f at u = L (which must be free) [kR_perp / L^2]:
  F(L) = -f e1 (``follower``) or -f E1 in the lab (``dead``, E1 the clamp's tangent)
- ``tip_torque``  twisting tip torque tau at u = L [kR_perp / L]: M(L) = tau e1 or tau E1
- ``tip_load``    ``follower`` (along the tip's tangent) or ``dead`` (fixed in the lab)
- ``p``           tangential active force density f = p e1 + ... [kR_perp / L^3]
- ``drag_ratio``      g_par / g_perp of the translational drag gT = gT diag(ratio, 1, 1), default 1
  (resistive force theory: 1/2); ``gT`` is the perpendicular drag
- ``rot_drag_ratio``  the same for the rotational drag gR = gR diag(ratio, 1, 1), default 1

Lab-frame fields (docs/theory.md, "Flows and gravity"); default zero, the paper's rod:

- ``flow``     the velocity gradient G (9 numbers, row by row: G11 G12 G13 G21 ... G33) of the
  background flow u_inf(x) = G x in the lab [1/T]; e.g. simple shear u = RATE y e_x has G12 = RATE
- ``gravity``  a uniform body force density g (3 lab components) [kR_perp / L^3] (force per length)

Either puts the pose of the rod's first cell (the base frame) into the state.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np

#: The paper's regimes (main text, Figs. 2-4), as activity overrides of the defaults, and two
#: classic clamped rods (docs/howto/ends-and-loads.md): ``cilium``, clamped at u = 0 with a
#: follower tip force above the flutter threshold (~37.7 kR_perp/L^2 for local drag), which
#: flutters (from a 3D perturbation it whirls about the clamp's axis); ``column``, clamped at u = 0 with a dead tip load above Euler's buckling load
#: pi^2/4 kR_perp/L^2 = 2.47, which buckles to a bent fixed point.
PRESETS: dict[str, dict[str, float | str]] = {
    "straight": {"alpha": 30.0},
    "u-shape": {"alpha": 50.0},
    "hairpin": {"delta": 10.0},
    "limit-cycle": {"alpha": 100.0, "beta": 5.0},
    "chaos": {"delta": 15.0, "beta": 3.5},
    "cilium": {"left": "clamped", "right": "free", "tip_force": 45.0, "tip_load": "follower"},
    "column": {"left": "clamped", "right": "free", "tip_force": 3.0, "tip_load": "dead"},
}

#: End conditions and tip-load kinds (docs/theory.md, "Ends and loads").
END_CONDITIONS = ("free", "clamped", "hinged")
TIP_LOADS = ("follower", "dead")
#: Fields that are words, with their allowed values.
CHOICES: dict[str, tuple[str, ...]] = {"left": END_CONDITIONS, "right": END_CONDITIONS, "tip_load": TIP_LOADS}
RATIOS = ("drag_ratio", "rot_drag_ratio")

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
    p: float = 0.0
    drag_ratio: float = 1.0
    rot_drag_ratio: float = 1.0
    left: str = "free"
    right: str = "free"
    tip_force: float = 0.0
    tip_torque: float = 0.0
    tip_load: str = "follower"
    # the drag law (docs/theory.md, "Slender-body theory in the integrator"); defaults: the paper's local drag
    hydro: str = "local"
    aspect: float = 0.01
    radius_profile: str = "uniform"
    flow: tuple[float, ...] = (0.0,) * 9
    gravity: tuple[float, ...] = (0.0,) * 3

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in CHOICES:
                if value not in CHOICES[f.name]:
                    raise ParameterError(f"parameter {f.name}={value!r}; allowed: {', '.join(CHOICES[f.name])}")
                continue
            if f.name in VECTORS:
                object.__setattr__(self, f.name, _vector(f.name, value, len(f.default)))
                continue
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"parameter {f.name}={value!r} is not a number; a finite real number is required"
                ) from None
            object.__setattr__(self, f.name, value)
            if not math.isfinite(value):
                raise ParameterError(f"parameter {f.name}={value} is not finite; a finite real number is required")
            if (f.name in STIFFNESS_AND_DRAG or f.name in RATIOS) and value <= 0.0:
                raise ParameterError(f"parameter {f.name}={value} must be > 0 (a stiffness, drag or length)")
            if f.name == "temperature" and value < 0.0:
                raise ParameterError(f"parameter temperature={value} must be >= 0 (kB T in units of kR_perp / L)")
        self._check_hydro()
        self._check_ends()

    def _check_ends(self) -> None:
        """Refuse loads that the ends cannot carry (docs/theory.md, "Ends and loads")."""
        loaded = self.tip_force != 0.0 or self.tip_torque != 0.0
        if loaded and self.right != "free":
            raise ParameterError(
                f"tip_force/tip_torque act at u = L, which is {self.right}; a tip load needs right='free' "
                "(clamp or hinge the left end instead)"
            )
        if loaded and self.tip_load == "dead" and self.left == "free":
            raise ParameterError(
                "tip_load='dead' needs the left end clamped or hinged (left='clamped' or 'hinged'): "
                "a dead load is fixed in the lab, which a free-free rod does not define"
            )
        if abs(sum(self.flow[0::4])) > 1e-12 * max(abs(g) for g in self.flow):
            raise ParameterError(f"flow={self.flow}: the trace G11 + G22 + G33 must be 0 (an incompressible flow)")
        if self.has_fields and (self.left == "hinged" or (self.left == "free" and self.right != "free")):
            raise ParameterError(
                f"flow/gravity need left='free' with right='free', or left='clamped' (the base frame is then "
                f"the clamp's); got left={self.left!r}, right={self.right!r}"
            )
        beyond = {k: v for k, v in self.extensions().items() if k not in RATIOS}  # the thermal model takes anisotropic drags
        if self.temperature > 0.0 and beyond:
            raise ParameterError(
                "temperature > 0 needs the paper's rod, its drags anisotropic or not (free ends, no loads, p = 0, local "
                f"drag, no flow or gravity); got {', '.join(f'{k}={v!r}' for k, v in beyond.items())}"
            )

    def _check_hydro(self) -> None:
        """Refuse drag-law settings that do not go together (docs/theory.md, "Slender-body theory in the integrator")."""
        check_aspect(self.aspect)
        if self.hydro == "local":
            if self.aspect != 0.01 or self.radius_profile != "uniform":
                raise ParameterError("aspect and radius_profile set the slender-body drag: they need hydro='sbt'")
            return
        refused = {
            "temperature > 0": (self.temperature > 0.0, "the thermal noise of SBT (covariance 2 kB T times the mobility) is not implemented"),
            f"left={self.left!r}, right={self.right!r}": (
                self.left != "free" or self.right != "free",
                (
                    "a clamp or hinge holds the rod by a reaction force at the end, a point force on the fluid that the "
                    "discretised mobility does not carry; SBT needs free ends (tip loads at a free end are allowed)"
                ),
            ),
            f"drag_ratio={self.drag_ratio}": (self.drag_ratio != 1.0, "SBT sets the translational drag and its anisotropy"),
        }
        for what, (bad, why) in refused.items():
            if bad:
                raise ParameterError(f"hydro='sbt' with {what}: {why}")

    def extensions(self) -> dict[str, float | str]:
        """The fields beyond the paper's model that differ from their defaults (ends, loads, p, drag ratios; the drag
        law's three fields together when it is not the local one)."""
        defaults = {f.name: f.default for f in fields(self) if f.name in EXTENSIONS}
        sbt = self.hydro != "local"  # then all of the drag law's fields: the aspect ratio even at its default
        return {k: getattr(self, k) for k, d in defaults.items() if getattr(self, k) != d or (sbt and k in HYDRO_FIELDS)}

    @property
    def has_fields(self) -> bool:
        """True when a background flow or gravity acts (the base frame then joins the state)."""
        return any(self.flow) or any(self.gravity)

    @property
    def is_paper_rod(self) -> bool:
        """True for the paper's model: free ends, no tip loads, no tangential force, isotropic drag."""
        return not self.extensions()

    @classmethod
    def preset(cls, name: str, **overrides: float | str | None) -> "Params":
        """The named regime of the paper, with any non-None ``overrides`` applied."""
        if name not in PRESETS:
            raise ParameterError(f"unknown preset {name!r}; allowed: {', '.join(PRESETS)}")
        values = dict(PRESETS[name])
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)

    def replace(self, **changes: float | str) -> "Params":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float | str]:
        """The fields; temperature and the :data:`EXTENSIONS` only when not at their defaults, so
        that the paper's runs keep their run-file attributes and sweep digests."""
        d = dataclasses.asdict(self)
        if d["temperature"] == 0.0:
            del d["temperature"]
        for name in EXTENSIONS:
            if name not in self.extensions():
                del d[name]
            elif name in VECTORS:
                d[name] = list(d[name])
        return d

    def coefficients(self, n_nodes: int) -> np.ndarray:
        """Per-node coefficient table, shape (13, n_nodes), rows in :data:`COEF_ROWS` order."""
        row = np.array([getattr(self, name) for name in COEF_ROWS[:-2]] + [self.gT_par, self.gR_par])
        return np.repeat(row[:, None], n_nodes, axis=1)

    @property
    def gT_par(self) -> float:
        """Translational drag along the tangent, drag_ratio * gT."""
        return self.drag_ratio * self.gT

    @property
    def gR_par(self) -> float:
        """Rotational drag about the tangent, rot_drag_ratio * gR."""
        return self.rot_drag_ratio * self.gR


#: Fields beyond the paper's model (ends, loads, tangential force, drag anisotropy).
EXTENSIONS = ("p", "drag_ratio", "rot_drag_ratio", "left", "right", "tip_force", "tip_torque", "tip_load", "flow", "gravity")
#: Fields that are tuples of numbers (lab-frame fields), with their lengths as their defaults'.
VECTORS = ("flow", "gravity")


def _vector(name: str, value: object, size: int) -> tuple[float, ...]:
    """``value`` as a tuple of ``size`` finite floats, or ParameterError naming ``name``."""
    try:
        out = tuple(float(x) for x in np.asarray(value, dtype=float).reshape(-1))
    except (TypeError, ValueError):
        raise ParameterError(f"parameter {name}={value!r} is not a list of numbers; {size} finite numbers are required") from None
    if len(out) != size or not all(math.isfinite(x) for x in out):
        raise ParameterError(f"parameter {name}={value!r}: {size} finite numbers are required")
    return out
#: Row order of the coefficient table passed to the compiled kernels: gT and gR are the
#: perpendicular drags, gT_par and gR_par (derived, :attr:`Params.gT_par`) the parallel ones.
COEF_ROWS = (
    "kT_par", "kT_perp", "kR_par", "kR_perp", "gT", "gR", "alpha", "beta", "delta", "eps", "p", "gT_par", "gR_par",
)  # fmt: skip
#: Row index of each coefficient in that table, e.g. ``coef[ROW["alpha"]]``.
ROW: dict[str, int] = {name: i for i, name in enumerate(COEF_ROWS)}


# ----------------------------------------------------------------------------
# The drag law: local (the paper's) or slender-body theory (docs/theory.md,
# "Slender-body theory in the integrator").
# ----------------------------------------------------------------------------

#: Drag laws (``Params.hydro``): the local resistive drag gT, gR or slender-body theory.
HYDRO = ("local", "sbt")
#: Radius profiles a(s) of slender-body theory: uniform a = aspect L, spheroid a = 2 aspect sqrt(s (L - s)).
RADIUS_PROFILES = ("uniform", "spheroid")
#: Allowed aspect ratios radius / length at the middle: slender (SBT's error is O(aspect^2)).
ASPECT_RANGE = (1e-6, 0.1)


def check_aspect(value: float, name: str = "aspect") -> float:
    """``value`` if it is an allowed aspect ratio (:data:`ASPECT_RANGE`), else ParameterError naming
    ``name`` (``--aspect`` on the command line) and the range: the one check of ``Params.aspect``,
    ``shapeflow run --aspect`` and ``shapeflow drag --aspect``."""
    lo, hi = ASPECT_RANGE
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ParameterError(
            f"{name} {value:g}: the aspect ratio radius/length must be in [{lo:g}, {hi:g}] "
            "(a slender rod: slender-body theory's error is O(aspect^2))"
        )
    return value


#: The drag-law fields, beyond the paper's model when not at their defaults.
HYDRO_FIELDS = ("hydro", "aspect", "radius_profile")
CHOICES.update(hydro=HYDRO, radius_profile=RADIUS_PROFILES)
EXTENSIONS += HYDRO_FIELDS

