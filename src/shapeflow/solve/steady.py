"""Steady shapes of the active rod: rigidly moving configurations as fixed points of the shape
dynamics, in the full six-field model and in the filament limit, their stability, and the
branches they form (paper main text "Fixed points"; SM "Self-propulsion speed at fixed points",
"Weakly nonlinear analysis", "Linear stability analysis").

The shape E = (h, Pi) is invariant under rigid motions, so a rod translating and rotating
rigidly is a *fixed point* of the shape dynamics: its steady shape is a zero of the right-hand
side, found directly, with no co-moving frame. Its rigid motion (v, Omega in frame components,
constant norms for a rigid motion) comes with it.

Both models are equivariant under a rotation of the cross-section frame about e1 (all frame
components rotated about e1 together): a non-straight steady shape is one of a circle of them,
and the linearisation has a neutral (zero) mode along T E, T a = e1 x a. Each problem therefore
carries a fixed phase vector c = T E_ref (from a reference shape) and solves

    F(E; p) - s c = 0,   <c, E> = 0,                     x = (E, s),

with the slack s (zero at a fixed point; checked) making the system square and regular. The
spectrum is that of the plain linearisation dF/dE, with the neutral mode identified by its
eigenvector (parallel to T E) and removed.

- :class:`FullModel`: E = the interior state y of :mod:`shapeflow.model.dynamics` (6 (N-1),); F its
  compiled right-hand side, the Jacobian its exact block-tridiagonal one (sparse LU).
- :class:`FilamentModel`: the inextensible, unshearable, untwistable rod (h = e1, Pi1 = 0; the
  contact force F and twisting moment M1 are Lagrange multipliers) moving rigidly: the
  first-order boundary-value problem in u for z = (Pi2, Pi3, M1, F, v, Omega),

      F' = gT v - Pi x F - f,        M' = gR Omega - Pi x M - e1 x F - m,   M = (M1, kb Pi2, kb Pi3),
      v' = -Pi x v - e1 x Omega,     Omega' = -Pi x Omega  (+ s c: dPi/dt = D Omega),

  F = M = 0 at u = 0, 1 (12 conditions for 12 fields). The rigid motion (v, Omega at u = 0:
  the speed and rotation rate) are the BVP's eigen-parameters, fixed by the boundary conditions.
  The rotational drag gR is kept: M1' = gR Omega1 is what fixes the spin about the centreline
  (at gR = 0 the two M1 conditions coincide). For the planar translating U the filament limit
  is exact for the full model with isotropic kT (h x F = e1 x F, Omega = 0), so the two differ
  only by the grid's O(N^-2) error; the rotating hairpin feels the finite stiffness and gR
  (a few percent at the paper's ratio 1e4).
  Solved by rectangular Chebyshev collocation (Driscoll & Hale 2016: the ODE at n first-kind
  points, the n + 1 Lobatto values as unknowns, spectral accuracy) with an exact dense Jacobian
  (complex-step derivative of the polynomial right-hand side). Its stability is the generalised
  eigenproblem J dz = zeta B dz, B picking dPi2, dPi3 in the rows of D Omega = dPi/dt.

Branches start at the straight rod's threshold along its critical eigenvector (:func:`trace_from_threshold`)
and are followed by :func:`shapeflow.numerics.continuation.trace`. Shapes: ``"u"`` is the U-shape branch in
alpha (supercritical pitchfork at alpha_c), ``"hairpin"`` the branch in delta (it bifurcates
backwards from delta_c and turns at a fold; the hairpin is its part beyond the fold).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
import scipy.sparse.linalg
import xarray as xr
from scipy.optimize import brentq

from shapeflow.io.runfile import grid_of, params_of
from shapeflow.model import dynamics
from shapeflow.model.chebyshev import Chebyshev
from shapeflow.model.ends import PAPER_ENDS
from shapeflow.model.grid import Grid, mean_speed
from shapeflow.model.initial import pack, unpack
from shapeflow.model.params import ACTIVITIES, ParameterError, Params
from shapeflow.model.physics import (
    active_density,
    curvature_rate,
    elastic_force,
    elastic_moment,
    force_balance,
    strain_rate,
    torque_balance,
)
from shapeflow.model.symmetry import e1_cross, symmetry_generator
from shapeflow.numerics import continuation
from shapeflow.numerics.continuation import Branch, ConvergenceError, Factorization
from shapeflow.numerics.interpolation import cubic_interpolation_matrix
from shapeflow.solve import stability
from shapeflow.solve.paper_rod import require_paper_rod

MODELS = ("full", "filament")
#: The computation the refusals of other rods name (:func:`shapeflow.solve.paper_rod.require_paper_rod`).
STEADY = "steady shapes and their branches (shapeflow steady, continue)"
#: The activity each shape's branch is traced in, and how many folds precede the shape on it.
SHAPES: dict[str, tuple[str, int]] = {"u": ("alpha", 0), "hairpin": ("delta", 1)}
SPECTRUM_SIZE = 12  #: eigenvalues computed per point (nearest SPECTRUM_SHIFT)
SPECTRUM_SHIFT = 1.0  #: shift of the shift-invert Arnoldi [1/T] (off 0: the neutral mode sits there)
STRAIGHT_KAPPA = 1e-6  #: max curvature [1/L] below which a solution counts as the straight rod
RETURN_KAPPA = 1e-2  #: max curvature [1/L] at which a traced branch counts as back on the straight rod
MOTION_TOL = 1e-6  #: a shape rotates when rotation_rate L > MOTION_TOL speed
DEFAULT_SIZE = 32  #: Chebyshev intervals of the filament collocation (hairpin rotation rate converged to 5e-9)
FINE_POINTS = 2001  #: points on which the filament's max curvature is taken


class NoSteadyShape(RuntimeError):
    """The requested steady shape does not exist or was not reached; the message says why."""


# ----------------------------------------------------------------------------
# Spectra (shared by both models)
# ----------------------------------------------------------------------------


def eigenpairs(J, B, k: int = SPECTRUM_SIZE, sigma: float = SPECTRUM_SHIFT) -> tuple[np.ndarray, np.ndarray]:
    """The k finite eigenvalues of J v = zeta B v nearest sigma and their eigenvectors (n, k),
    by shift-invert Arnoldi on (J - sigma B)^-1 B; decreasing real part. J, B: dense or sparse (n, n)."""
    lu = Factorization(J - sigma * B)
    if not lu.ok:
        raise ConvergenceError(f"J - {sigma} B is singular", math.nan, "shift the spectrum (SPECTRUM_SHIFT)")
    n = J.shape[0]
    op = scipy.sparse.linalg.LinearOperator((n, n), matvec=lambda v: lu.solve(B @ v), dtype=float)
    theta, V = scipy.sparse.linalg.eigs(op, k=min(k, n - 2), which="LM", tol=1e-13, v0=np.ones(n))
    finite = np.abs(theta) > 1e-12 * np.max(np.abs(theta))
    zeta = sigma + 1.0 / theta[finite]
    order = np.argsort(-zeta.real, kind="stable")
    return zeta[order], V[:, finite][:, order]


def drop_neutral(zeta: np.ndarray, V: np.ndarray, neutral: np.ndarray) -> np.ndarray:
    """zeta without the symmetry mode: the eigenvalue whose eigenvector is most parallel to
    ``neutral`` (T E at the steady shape), if that |cos| exceeds 1/2; all of zeta when
    ``neutral`` vanishes (the straight rod has no such mode)."""
    norm = np.linalg.norm(neutral)
    if norm == 0.0 or zeta.size == 0:
        return zeta
    cos = np.abs(V.conj().T @ neutral) / (np.linalg.norm(V, axis=0) * norm)
    i = int(np.argmax(cos))
    return np.delete(zeta, i) if cos[i] > 0.5 else zeta


# ----------------------------------------------------------------------------
# Steady shapes: the result
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class SteadyShape:
    """A steady shape and its rigid motion.

    u (m,) [L]: nodes; h, Pi, v, Omega (m, 3): frame components there [1, 1/L, L/T, 1/T].
    speed = mean |v| over the rod [L/T]; rotation_rate = mean |Omega| [1/T] (|Omega| is constant
    along the rod for a rigid rotation); kappa_bar = int kappa du, kappa_max [1/L];
    drift: the phase slack s (~0 at a fixed point); residual: max |F| of the last solve;
    eigenvalues: leading ones of the linearisation, neutral mode removed (None if not computed).
    """

    model: str
    parameter: str
    params: Params
    u: np.ndarray
    h: np.ndarray
    Pi: np.ndarray
    v: np.ndarray
    Omega: np.ndarray
    speed: float
    rotation_rate: float
    kappa_bar: float
    kappa_max: float
    drift: float
    residual: float
    eigenvalues: np.ndarray | None = None

    @property
    def p(self) -> float:
        return getattr(self.params, self.parameter)

    @property
    def n_unstable(self) -> int | None:
        """Eigenvalues with real part above continuation.UNSTABLE_TOL (None if not computed)."""
        return None if self.eigenvalues is None else int(np.sum(self.eigenvalues.real > continuation.UNSTABLE_TOL))

    @property
    def stable(self) -> bool | None:
        return None if self.eigenvalues is None else self.n_unstable == 0

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {
            "model": self.model,
            "parameter": self.parameter,
            self.parameter: self.p,
            "speed": self.speed,
            "rotation_rate": self.rotation_rate,
            "kappa_bar": self.kappa_bar,
            "kappa_max": self.kappa_max,
            "drift": self.drift,
            "residual": self.residual,
            "params": self.params.as_dict(),
        }
        if self.eigenvalues is not None:
            out["stable"] = self.stable
            out["eigenvalues"] = [[z.real, z.imag] for z in self.eigenvalues]
        return out


def _observables(weights: np.ndarray, v: np.ndarray, Omega: np.ndarray, Pi: np.ndarray) -> dict[str, float]:
    """speed, rotation_rate (:func:`shapeflow.model.grid.mean_speed`) and kappa_bar from node
    values (m, 3), with the model's quadrature weights (m,) over u in [0, L]."""
    return {
        "speed": mean_speed(v, weights),
        "rotation_rate": mean_speed(Omega, weights),
        "kappa_bar": float(np.hypot(Pi[:, 1], Pi[:, 2]) @ weights),
    }


# ----------------------------------------------------------------------------
# The full six-field model
# ----------------------------------------------------------------------------


class _SteadyProblem:
    """What both models share: x = (state, s), the activity ``parameter`` continued in, the
    spectrum with the neutral mode removed. Subclasses define ``eigenpairs`` and ``rotated``."""

    params: Params
    parameter: str

    def _p(self, p: float) -> Params:
        """``params`` with the continued activity set to p."""
        return self.params.replace(**{self.parameter: p})

    def pad(self, vector: np.ndarray) -> np.ndarray:
        """A state vector as an x-vector (slack component 0)."""
        return np.concatenate([vector, [0.0]])

    def spectrum(self, x: np.ndarray, p: float) -> np.ndarray:
        """Leading eigenvalues of the linearisation about x [1/T], neutral mode removed."""
        return drop_neutral(*self.eigenpairs(x, p), self.rotated(x))


@dataclass(frozen=True, eq=False)
class FullModel(_SteadyProblem):
    """Fixed points of the discretised six-field model in the activity ``parameter``.

    x = (y, s): y the interior state (6 (N-1),) of :mod:`shapeflow.model.dynamics`, s the phase slack.
    phase: c = T y_ref (6 (N-1),), normalised to unit RMS (set by :meth:`with_reference`).
    """

    params: Params
    parameter: str
    grid: Grid = field(default_factory=Grid)
    phase: np.ndarray | None = None
    name = "full"

    def __post_init__(self) -> None:
        if self.parameter not in ACTIVITIES:
            raise ParameterError(f"continuation parameter {self.parameter!r}; allowed: {', '.join(ACTIVITIES)}")

    def straight(self) -> np.ndarray:
        return np.zeros(self.grid.n_unknowns + 1)

    @property
    def arclength_weights(self) -> np.ndarray:
        """Weights of the continuation norm: |dx|^2 = int |dPi|^2 du (trapezoid), (6 (N-1) + 1,)."""
        w = np.zeros((self.grid.n - 1, 6))
        w[:, 3:] = self.grid.weights[1:-1, None]
        return np.concatenate([w.reshape(-1), [0.0]])

    def rotated(self, x: np.ndarray) -> np.ndarray:
        """T y: the state's tangent to its orbit under rotations about e1 (6 (N-1),)."""
        return symmetry_generator(x[:-1])

    def with_reference(self, x_ref: np.ndarray) -> "FullModel":
        c = self.rotated(x_ref)
        return dataclasses.replace(self, phase=c / math.sqrt(np.mean(c**2)))

    def _coef(self, p: float) -> np.ndarray:
        return self._p(p).coefficients(self.grid.n + 1)

    def _rhs(self, y: np.ndarray, p: float) -> np.ndarray:
        return dynamics.rhs(np.ascontiguousarray(y), self._coef(p), self.grid.dm, self.grid.dn, PAPER_ENDS)

    def _state_jacobian(self, x: np.ndarray, p: float) -> scipy.sparse.csc_matrix:
        y = np.ascontiguousarray(x[:-1])
        return dynamics.blocks_to_sparse(*dynamics.jacobian_blocks(y, self._coef(p), self.grid.dm, self.grid.dn, PAPER_ENDS))

    def residual(self, x: np.ndarray, p: float) -> np.ndarray:
        y, s = x[:-1], x[-1]
        return np.concatenate([self._rhs(y, p) - s * self.phase, [self.phase @ y]])

    def jacobian(self, x: np.ndarray, p: float) -> scipy.sparse.csc_matrix:
        return continuation.bordered(self._state_jacobian(x, p), -self.phase, self.phase, 0.0)

    def residual_p(self, x: np.ndarray, p: float) -> np.ndarray:
        """dF/dp, exact: the right-hand side is affine in each activity."""
        y = x[:-1]
        return np.concatenate([self._rhs(y, p + 1.0) - self._rhs(y, p), [0.0]])

    def eigenpairs(self, x: np.ndarray, p: float, k: int = SPECTRUM_SIZE) -> tuple[np.ndarray, np.ndarray]:
        """Leading eigenvalues [1/T] and eigenvectors of dF/dy at x (no phase condition)."""
        J = self._state_jacobian(x, p)
        return eigenpairs(J, scipy.sparse.identity(J.shape[0], format="csc"), k)

    def from_run(self, run: xr.Dataset) -> np.ndarray:
        """x from the last frame of a run (:func:`shapeflow.solve.simulate`) on the same grid."""
        if grid_of(run) != self.grid:
            raise ParameterError(f"the start run's grid {grid_of(run).as_dict()} differs from the model's {self.grid.as_dict()}")
        last = run.isel(t=-1)
        return self.pad(pack(last["h"].values, last["Pi"].values, self.grid))

    def shape(self, x: np.ndarray, p: float, residual: float = math.nan, eigenvalues: np.ndarray | None = None) -> SteadyShape:
        y = np.ascontiguousarray(x[:-1])
        h, Pi = unpack(y, self.grid)
        v, Omega = dynamics.node_velocities(y, self._coef(p), self.grid)
        return SteadyShape(
            self.name, self.parameter, self._p(p), self.grid.u, h, Pi, v, Omega,
            **_observables(self.grid.weights, v, Omega, Pi), kappa_max=float(np.max(np.hypot(Pi[:, 1], Pi[:, 2]))),
            drift=float(x[-1]), residual=residual, eigenvalues=eigenvalues,
        )  # fmt: skip


# ----------------------------------------------------------------------------
# The filament limit: Chebyshev collocation of the rigid-motion BVP
# ----------------------------------------------------------------------------


# Fields of the filament BVP in the order of the unknown vector (field-major):
# Pi2, Pi3, M1, F1, F2, F3, v1, v2, v3, Omega1, Omega2, Omega3.
_PI, _M1, _F, _V, _OM = slice(0, 2), 2, slice(3, 6), slice(6, 9), slice(9, 12)
_BC_FIELDS = (0, 1, 2, 3, 4, 5)  # Pi2, Pi3, M1, F1, F2, F3 vanish at both ends (M = F = 0)
_VECTOR_FIELDS = ([2, 0, 1], [3, 4, 5], [6, 7, 8], [9, 10, 11])  # M = (M1, kb Pi2, kb Pi3), F, v, Omega


def filament_ode(z: np.ndarray, p: Params) -> np.ndarray:
    """dz/du of the rigid-motion BVP (see the module docstring); z (12, m), real or complex.

    The balance and compatibility laws of :mod:`shapeflow.model.physics` at h = e1, Pi1 = 0,
    solved for the derivatives: F' = gT v - (Pi x F + f), M' = gR Omega - (Pi x M + e1 x F + m),
    v' = -(Pi x v + e1 x Omega), Omega' = -Pi x Omega (dPi/dt = 0; the slack enters the residual).
    """
    zero = np.zeros_like(z[0])
    Pi, e1 = (zero, z[0], z[1]), (zero + 1.0, zero, zero)
    _, M2, M3 = elastic_moment(p.kR_par, p.kR_perp, zero, z[0], z[1])
    M = (z[2], M2, M3)  # M1: the twisting moment, a Lagrange multiplier
    F, v, Om = tuple(z[_F]), tuple(z[_V]), tuple(z[_OM])
    f = (zero, *active_density(p.alpha, p.eps, z[0], z[1]))
    m = (zero, *active_density(p.delta, p.beta, z[0], z[1]))
    none = (zero, zero, zero)  # each law with its u-derivative left out, then solved for it
    dF = p.gT * z[_V] - np.array(force_balance(none, Pi, F, f))
    dM = p.gR * z[_OM] - np.array(torque_balance(none, Pi, M, e1, F, m))
    dv = -np.array(strain_rate(none, Pi, v, e1, Om))
    dOm = -np.array(curvature_rate(none, Pi, Om))
    return np.concatenate([dM[1:] / p.kR_perp, dM[:1], dF, dv, dOm])


@dataclass(frozen=True, eq=False)
class FilamentModel(_SteadyProblem):
    """Rigidly moving steady shapes of the filament limit in the activity ``parameter``, by
    Chebyshev collocation on ``size`` intervals. x = (z (12, size+1) field-major, s).
    phase: c = T z_ref on the nodes (12, size+1), unit RMS over its Pi rows."""

    params: Params
    parameter: str
    size: int = DEFAULT_SIZE
    phase: np.ndarray | None = None
    cheb: Chebyshev = field(init=False, repr=False)
    name = "filament"

    def __post_init__(self) -> None:
        if self.parameter not in ACTIVITIES:
            raise ParameterError(f"continuation parameter {self.parameter!r}; allowed: {', '.join(ACTIVITIES)}")
        if isinstance(self.size, bool) or not isinstance(self.size, (int, np.integer)) or not 8 <= self.size <= 200:
            raise ParameterError(f"collocation size={self.size!r} must be an integer in [8, 200]")
        if self.params.L != 1.0:
            raise ParameterError(f"the filament model is written for L = 1 (the paper's units); got L={self.params.L}")
        object.__setattr__(self, "cheb", Chebyshev(int(self.size)))

    @property
    def n_state(self) -> int:
        return 12 * (self.size + 1)

    def straight(self) -> np.ndarray:
        return np.zeros(self.n_state + 1)

    def fields(self, x: np.ndarray) -> np.ndarray:
        """The node values z (12, size+1) of x."""
        return x[: self.n_state].reshape(12, self.size + 1)

    @property
    def arclength_weights(self) -> np.ndarray:
        """Weights of the continuation norm: |dx|^2 = int |dPi|^2 du (Clenshaw-Curtis), (12 (size+1) + 1,)."""
        w = np.zeros((12, self.size + 1))
        w[_PI] = self.cheb.w
        return np.concatenate([w.reshape(-1), [0.0]])

    def rotated(self, x: np.ndarray) -> np.ndarray:
        """T z: every frame vector (M, F, v, Omega) rotated infinitesimally about e1, flattened."""
        z = self.fields(x)
        out = np.zeros_like(z)
        for part in _VECTOR_FIELDS:
            out[part] = e1_cross(z[part].T).T
        return out.reshape(-1)

    def with_reference(self, x_ref: np.ndarray) -> "FilamentModel":
        c = self.rotated(x_ref).reshape(12, -1)
        c[2:] = 0.0  # the phase condition and slack act on Pi only
        return dataclasses.replace(self, phase=c / math.sqrt(np.mean(c[_PI] ** 2)))

    def _ode_residual(self, z: np.ndarray, params: Params) -> np.ndarray:
        P, D = self.cheb.P, self.cheb.D
        return (z @ (P @ D).T - filament_ode(z @ P.T, params)).reshape(-1)

    def _drift(self) -> np.ndarray:
        """The slack's column in the ODE rows: dPi/dt = s c in the rows of D Omega (12 n,)."""
        col = np.zeros((12, self.size))
        col[10:12] = self.phase[_PI] @ self.cheb.P.T
        return col.reshape(-1)

    def residual(self, x: np.ndarray, p: float) -> np.ndarray:
        z, s = self.fields(x), x[-1]
        bc = np.concatenate([z[_BC_FIELDS, 0], z[_BC_FIELDS, -1]])
        phase = np.sum(self.cheb.w * self.phase * z)
        return np.concatenate([self._ode_residual(z, self._p(p)) - s * self._drift(), bc, [phase]])

    def _state_jacobian(self, x: np.ndarray, p: float) -> scipy.sparse.csc_matrix:
        """d(ODE rows, BC rows)/dz, (12 (size+1), 12 (size+1)), ~30% nonzero, stored sparse (SuperLU
        factors it about as fast as dense LAPACK, and is immune to BLAS thread contention); the
        ODE's derivative exactly by complex step."""
        z, params, P = self.fields(x), self._p(p), self.cheb.P
        Z = (z @ P.T).astype(complex)  # (12, n)
        A = np.empty((self.size, 12, 12))  # A[k, f, g] = d ode_f / d z_g at point k
        for g in range(12):
            Z[g] += 1e-30j
            A[:, :, g] = filament_ode(Z, params).imag.T / 1e-30
            Z[g] -= 1e-30j
        n1 = self.size + 1
        ode = np.einsum("fg,kj->fkgj", np.eye(12), P @ self.cheb.D) - np.einsum("kfg,kj->fkgj", A, P)
        bc = np.zeros((2 * len(_BC_FIELDS), 12, n1))
        for i, f in enumerate(_BC_FIELDS):
            bc[i, f, 0] = 1.0
            bc[len(_BC_FIELDS) + i, f, -1] = 1.0
        return scipy.sparse.csc_matrix(np.vstack([ode.reshape(12 * self.size, 12 * n1), bc.reshape(-1, 12 * n1)]))

    def jacobian(self, x: np.ndarray, p: float) -> scipy.sparse.csc_matrix:
        column = np.concatenate([-self._drift(), np.zeros(2 * len(_BC_FIELDS))])
        return continuation.bordered(self._state_jacobian(x, p), column, (self.cheb.w * self.phase).reshape(-1), 0.0)

    def residual_p(self, x: np.ndarray, p: float) -> np.ndarray:
        """dF/dp, exact: the ODE is affine in each activity."""
        z = self.fields(x)
        ode = self._ode_residual(z, self._p(p + 1.0)) - self._ode_residual(z, self._p(p))
        return np.concatenate([ode, np.zeros(2 * len(_BC_FIELDS) + 1)])

    def _mass(self) -> scipy.sparse.csc_matrix:
        """B: dPi2/dt, dPi3/dt (interpolated to the collocation points) in the rows of D Omega2, D Omega3."""
        n, n1 = self.size, self.size + 1
        B = np.zeros((12, n, 12, n1))
        B[10, :, 0, :] = self.cheb.P
        B[11, :, 1, :] = self.cheb.P
        return scipy.sparse.csc_matrix(np.vstack([B.reshape(12 * n, 12 * n1), np.zeros((2 * len(_BC_FIELDS), 12 * n1))]))

    def eigenpairs(self, x: np.ndarray, p: float, k: int = SPECTRUM_SIZE) -> tuple[np.ndarray, np.ndarray]:
        """Leading eigenvalues [1/T] and eigenvectors of the linearised filament dynamics about x."""
        return eigenpairs(self._state_jacobian(x, p), self._mass(), k)

    def from_run(self, run: xr.Dataset) -> np.ndarray:
        """x from the last frame of a run (:func:`shapeflow.solve.simulate`), interpolated (cubic) onto
        the Chebyshev nodes: M1 = kR_par Pi1 and F = kT (h - e1) with the run's stiffness."""
        last, p = run.isel(t=-1), params_of(run)
        W = cubic_interpolation_matrix(run["u"].values, self.cheb.u)
        h, Pi, v, Omega = (last[name].values for name in ("h", "Pi", "v", "Omega"))
        F = np.array(elastic_force(p.kT_par, p.kT_perp, h[:, 0] - 1.0, h[:, 1], h[:, 2]))
        M1 = elastic_moment(p.kR_par, p.kR_perp, *Pi.T)[0]
        z = np.concatenate([Pi[:, 1:].T, M1[None], F, v.T, Omega.T]) @ W.T
        return self.pad(z.reshape(-1))

    def shape(self, x: np.ndarray, p: float, residual: float = math.nan, eigenvalues: np.ndarray | None = None) -> SteadyShape:
        z = self.fields(x)
        u = self.cheb.u
        zero = np.zeros(u.size)
        Pi = np.stack([zero, z[0], z[1]], axis=-1)
        h = np.stack([zero + 1.0, zero, zero], axis=-1)
        v, Omega = z[_V].T, z[_OM].T
        fine = self.cheb.interpolation(np.linspace(0.0, 1.0, FINE_POINTS)) @ z[_PI].T
        return SteadyShape(
            self.name, self.parameter, self._p(p), u, h, Pi, v, Omega, **_observables(self.cheb.w, v, Omega, Pi),
            kappa_max=float(np.max(np.hypot(fine[:, 0], fine[:, 1]))), drift=float(x[-1]), residual=residual,
            eigenvalues=eigenvalues,
        )  # fmt: skip


Model = FullModel | FilamentModel


def make_model(params: Params, parameter: str, model: str = "full", n: int = 100, size: int = DEFAULT_SIZE) -> Model:
    """The steady-state problem of ``model`` ("full": Grid(n); "filament": ``size`` Chebyshev intervals)
    of the paper's free rod (other ends, loads or drags are refused: the boundary-value problems are free-free)."""
    require_paper_rod(params, STEADY)
    if model == "full":
        return FullModel(params, parameter, Grid(n, L=params.L))
    if model == "filament":
        return FilamentModel(params, parameter, size)
    raise ParameterError(f"model={model!r}; allowed: {', '.join(MODELS)}")


# ----------------------------------------------------------------------------
# Thresholds, branches and single steady shapes
# ----------------------------------------------------------------------------


def _slow_manifold_threshold(parameter: str) -> float:
    """The straight rod's threshold on the slow manifold (:mod:`shapeflow.solve.stability`)."""
    if parameter == "alpha":
        return stability.alpha_threshold(1)
    if parameter == "delta":
        return stability.delta_threshold()
    raise ParameterError(f"thresholds are known for alpha and delta (others zero); got {parameter!r}")


def threshold(model: Model, relative_bracket: float = 0.02) -> tuple[float, np.ndarray]:
    """(p_c, phi): where the straight rod's leading eigenvalue crosses zero in ``model`` (brentq in
    +-relative_bracket around the slow-manifold value), and its critical eigenvector as an
    x-vector of unit RMS (real)."""
    guess = _slow_manifold_threshold(model.parameter)
    x0 = model.straight()

    def leading(p: float) -> float:
        return float(model.eigenpairs(x0, p, k=4)[0][0].real)

    p_c = brentq(leading, guess * (1 - relative_bracket), guess * (1 + relative_bracket), xtol=1e-12, rtol=1e-13)
    _, V = model.eigenpairs(x0, p_c, k=4)
    phi = V[:, 0].real if np.linalg.norm(V[:, 0].real) >= np.linalg.norm(V[:, 0].imag) else V[:, 0].imag
    phi = model.pad(phi)
    return p_c, phi / math.sqrt(np.mean(phi**2))


def _straight_stop(model: Model) -> Callable[[Branch], str | None]:
    """stop(branch) for continuation: the branch has come back to the straight rod, either onto
    it (max curvature below RETURN_KAPPA) or through it (the last two shapes' curvatures Pi point
    opposite ways, <Pi_a, Pi_b> < 0: the pitchfork's mirror half). The crossing is recorded as a
    "straight rod" event, located by the fold detected there (p(A) is even in the amplitude A), or
    else by the quadratic p(A) through the last three points at A = 0."""
    w = model.arclength_weights

    def stop(branch: Branch) -> str | None:
        points = branch.points[-3:]
        if len(points) < 3:
            return None
        a, b = points[-2], points[-1]
        index = len(branch.points) - 2
        if model.shape(b.x, b.p).kappa_max < RETURN_KAPPA:
            p = b.p
        elif np.sum(w * a.x * b.x) < 0.0:
            if branch.events and branch.events[-1].kind == "fold" and branch.events[-1].index == index:
                p = branch.events.pop().p  # p(A) is even about A = 0: the "fold" is this crossing
            else:
                amplitude = [np.sum(w * q.x * a.x) / math.sqrt(np.sum(w * a.x * a.x)) for q in points]
                p = float(np.polyval(np.polyfit(amplitude, [q.p for q in points], 2), 0.0))
        else:
            return None
        branch.events.append(continuation.Event("straight rod", index, p))
        return f"returned to the straight rod at {model.parameter} = {p:.8g}"

    return stop


def _towards(target: float, folds: int) -> Callable[[Branch], str | None]:
    """stop(branch): after ``folds`` folds, the branch (its tangent) heads away from p = target."""

    def stop(branch: Branch) -> str | None:
        last = branch.points[-1]
        if len(branch.folds()) >= folds and last.tp * (target - last.p) < 0.0:
            return f"turned away from p = {target:g} at p = {last.p:.8g}"
        return None

    return stop


def trace_from_threshold(
    model: Model,
    p_stop: float | None = None,
    folds_before_stop: int = 0,
    ds: float = 0.1,
    ds_max: float = 1.0,
    max_points: int = 300,
    with_stability: bool = True,
    stop: Callable[[Branch], str | None] | None = None,
) -> tuple[Model, Branch, float]:
    """The branch bifurcating from the straight rod at its threshold p_c, started along the
    critical eigenvector (x, p) = (0, p_c) + ds (phi, 0), traced until p_stop (once
    ``folds_before_stop`` folds are passed), out of p_c +- (2 |p_stop - p_c| + |p_c|), after
    max_points, or on ``stop``. Returns the model with its phase vector (c = T phi), the branch
    and p_c."""
    p_c, phi = threshold(model)
    model = model.with_reference(phi)
    span = 2.0 * abs((p_c if p_stop is None else p_stop) - p_c) + abs(p_c)
    branch = continuation.trace(
        model, model.straight(), p_c, initial_tangent=(phi, 0.0), ds=ds, ds_max=ds_max, p_stop=p_stop,
        folds_before_stop=folds_before_stop, p_bounds=(p_c - span, p_c + span), max_points=max_points,
        spectrum=model.spectrum if with_stability else None, stop=stop, weights=model.arclength_weights,
    )  # fmt: skip
    return model, branch, p_c


Start = np.ndarray | xr.Dataset | None


def solve(
    params: Params, shape: str, model: str = "full", n: int = 100, size: int = DEFAULT_SIZE, start: Start = None
) -> tuple[Model, np.ndarray, float]:
    """The steady ``shape`` at ``params`` as (problem with its phase vector, x, residual max|F|),
    for continuing it (:func:`shapeflow.numerics.continuation.trace`); see :func:`steady_state`."""
    if shape not in SHAPES:
        raise ParameterError(f"shape={shape!r}; allowed: {', '.join(SHAPES)}")
    parameter, folds = SHAPES[shape]
    problem = make_model(params, parameter, model, n, size)
    target = getattr(params, parameter)
    if start is not None:
        if isinstance(start, xr.Dataset):
            require_paper_rod(params_of(start), f"{STEADY}, started from a run,")
        start = problem.from_run(start) if isinstance(start, xr.Dataset) else np.asarray(start, dtype=float)
        problem = problem.with_reference(start)
        result = continuation.newton(lambda x: problem.residual(x, target), lambda x: problem.jacobian(x, target), start)
        x = result.x
    else:
        problem, branch, p_c = trace_from_threshold(problem, target, folds, with_stability=False, stop=_towards(target, folds))
        if not branch.end.startswith("reached"):
            turns = "".join(f"; it turns at {parameter} = {e.p:.8g}" for e in branch.folds())
            raise NoSteadyShape(
                f"no {shape} shape at {parameter} = {target:g} in the {model} model: the branch from the "
                f"threshold {parameter}_c = {p_c:.8g} did not reach it{turns} ({branch.end})"
            )
        x = branch.points[-1].x
    found = problem.shape(x, target)
    wrong = _mismatch(shape, found)
    if wrong:
        raise NoSteadyShape(
            f"Newton converged to {wrong}, not a {shape} shape, at {parameter} = {target:g}; "
            "start closer to the shape (e.g. from a converged simulation) or omit the start"
        )
    return problem, x, float(np.max(np.abs(problem.residual(x, target))))


def _mismatch(shape: str, found: SteadyShape) -> str | None:
    """What the steady shape is instead of ``shape``, or None: the straight rod (max curvature
    below STRAIGHT_KAPPA), or a shape with the wrong rigid motion (the U translates, the hairpin
    rotates: rotation_rate L against MOTION_TOL speed)."""
    if found.kappa_max < STRAIGHT_KAPPA:
        return "the straight rod"
    rotates = found.rotation_rate * found.params.L > MOTION_TOL * found.speed
    if rotates != (shape == "hairpin"):
        return f"a {'rotating' if rotates else 'non-rotating'} shape (rotation rate {found.rotation_rate:.3g}, speed {found.speed:.3g})"
    return None


def steady_state(
    params: Params,
    shape: str,
    model: str = "full",
    n: int = 100,
    size: int = DEFAULT_SIZE,
    start: Start = None,
    with_stability: bool = True,
) -> SteadyShape:
    """The steady ``shape`` ("u": in alpha; "hairpin": in delta, past its branch's fold) at ``params``.

    Without ``start`` it is reached along its branch from the straight rod's threshold; with
    ``start`` (a run Dataset, whose last frame is used, or an x-vector of the model) by Newton
    from there. model: "full" (Grid(n)) or "filament" (``size`` Chebyshev intervals). Raises
    ConvergenceError (residual reached and a hint) or NoSteadyShape; never returns the straight rod.
    """
    problem, x, residual = solve(params, shape, model, n, size, start)
    p = getattr(params, problem.parameter)
    return problem.shape(x, p, residual, problem.spectrum(x, p) if with_stability else None)


@dataclass(frozen=True)
class BranchResult:
    """A traced branch: its steady shapes (with eigenvalues) in continuation order, the detected
    events (:class:`shapeflow.numerics.continuation.Event`, p located) and why the trace ended."""

    shapes: list[SteadyShape]
    events: list[continuation.Event]
    end: str

    @property
    def p(self) -> np.ndarray:
        return np.array([s.p for s in self.shapes])

    @property
    def stable(self) -> np.ndarray:
        return np.array([bool(s.stable) for s in self.shapes])


def _result(problem: Model, traced: Branch) -> BranchResult:
    shapes = [problem.shape(q.x, q.p, float(np.max(np.abs(problem.residual(q.x, q.p)))), q.eigenvalues) for q in traced.points]
    return BranchResult(shapes, traced.events, traced.end)


def branch(
    params: Params,
    shape: str,
    p_end: float,
    model: str = "full",
    n: int = 100,
    size: int = DEFAULT_SIZE,
    ds: float = 0.1,
    ds_max: float = 1.0,
    max_points: int = 200,
    start: Start = None,
) -> BranchResult:
    """The branch of ``shape`` from its steady shape at ``params`` to its parameter = p_end, with
    the stability of every point. It ends at p_end, where it returns to the straight rod, or
    after max_points; folds, branch points and stability changes on the way are in ``events``."""
    problem, x, _ = solve(params, shape, model, n, size, start)
    p0 = getattr(params, problem.parameter)
    traced = continuation.trace(
        problem, x, p0, direction=p_end - p0, ds=ds, ds_max=ds_max, p_stop=p_end, max_points=max_points,
        spectrum=problem.spectrum, stop=_straight_stop(problem), weights=problem.arclength_weights,
    )  # fmt: skip
    return _result(problem, traced)


def branch_from_threshold(params: Params, shape: str, p_end: float, model: str = "full", n: int = 100, size: int = DEFAULT_SIZE) -> BranchResult:
    """The whole branch of ``shape`` from the straight rod's threshold (the other activities of
    ``params`` fixed) to p_end (after the shape's folds, :data:`SHAPES`), with stability."""
    parameter, folds = SHAPES[shape] if shape in SHAPES else (None, 0)
    if parameter is None:
        raise ParameterError(f"shape={shape!r}; allowed: {', '.join(SHAPES)}")
    problem, traced, _ = trace_from_threshold(make_model(params, parameter, model, n, size), p_end, folds, stop=_towards(p_end, folds))
    return _result(problem, traced)


def branch_dataset(result: BranchResult, shape: str) -> xr.Dataset:
    """A traced branch as a Dataset: per point (dim ``point``) the parameter (named after it),
    speed [L/T], rotation_rate [1/T], kappa_bar, kappa_max [1/L], drift, residual, stable (1/0),
    n_unstable, the leading eigenvalues (point, mode) [1/T] (real and imaginary parts, NaN-padded)
    and the shapes h, Pi, v, Omega (point, u, component); attrs: shape, model, parameter, params
    (JSON), events (JSON), end."""
    first = result.shapes[0]
    scalars = ("speed", "rotation_rate", "kappa_bar", "kappa_max", "drift", "residual")
    width = max(len(s.eigenvalues) for s in result.shapes)
    eig = np.full((len(result.shapes), width), np.nan, dtype=complex)
    for i, s in enumerate(result.shapes):
        eig[i, : len(s.eigenvalues)] = s.eigenvalues
    fields = {name: (("point", "u", "component"), np.array([getattr(s, name) for s in result.shapes])) for name in ("h", "Pi", "v", "Omega")}
    data = {name: ("point", np.array([getattr(s, name) for s in result.shapes])) for name in scalars}
    ds = xr.Dataset(
        {
            first.parameter: ("point", result.p),
            **data,
            "stable": ("point", result.stable.astype(np.int8)),
            "n_unstable": ("point", np.array([s.n_unstable for s in result.shapes])),
            "eigenvalue_real": (("point", "mode"), eig.real),
            "eigenvalue_imag": (("point", "mode"), eig.imag),
            **fields,
        },
        coords={"point": np.arange(len(result.shapes)), "u": first.u, "component": [1, 2, 3]},
    )
    ds.attrs = {
        "kind": "steady-branch",
        "shape": shape,
        "model": first.model,
        "parameter": first.parameter,
        "params_json": json.dumps(first.params.as_dict()),
        "events_json": json.dumps([e.as_dict() for e in result.events]),
        "end": result.end,
    }
    return ds
