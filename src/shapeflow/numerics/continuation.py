"""Newton's method and pseudo-arclength continuation of F(x, p) = 0, with fold, branch-point,
real-crossing and Hopf detection. Generic: nothing here knows about rods.

A problem supplies ``residual(x, p)`` (n,), ``jacobian(x, p)`` dF/dx (n, n) (dense array or
scipy sparse matrix) and ``residual_p(x, p)`` dF/dp (n,); x is an unknown vector (n,) and p a
scalar parameter. Optionally ``spectrum(x, p)`` returns the leading eigenvalues of the
linearised dynamics about the solution (neutral symmetry modes already removed): then every
point of a branch carries its stability.

Continuation (Keller's pseudo-arclength) works in the scaled norm
|(dx, dp)|^2 = sum_i w_i dx_i^2 + dp^2 (default w_i = 1/n): from a point (x_i, p_i) with unit
tangent t_i the predictor is (x_i, p_i) + ds t_i, and the corrector solves F(x, p) = 0 together
with t_i . ((x, p) - predictor) = 0 by Newton on the bordered matrix [[F_x, F_p], [w t_x^T, t_p]].
Events between consecutive points:

- ``fold``: the tangent's p-component t_p changes sign (the branch turns back); located where
  t_p = 0 by root finding along the arclength between the two points;
- ``branch point``: the sign of det [[F_x, F_p], [t_x^T, t_p]] changes without a fold;
- ``real crossing`` / ``hopf``: the number of eigenvalues with positive real part changes, by a
  real eigenvalue or by a complex pair crossing the imaginary axis; located by linear
  interpolation of the crossing eigenvalue's real part (at the fold, for a real crossing there).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.sparse
import scipy.sparse.linalg

#: Relative Newton step size below which a solve has converged: |dx|_inf <= XTOL max(1, |x|_inf).
XTOL = 1e-10
MAX_ITER = 25
#: Newton stops as diverged when max |F| exceeds DIVERGED times its start value.
DIVERGED = 1e6
#: Real parts above this count as unstable [units of the eigenvalues].
UNSTABLE_TOL = 1e-6
#: Smallest cosine between consecutive tangents accepted (larger turns are retried with smaller steps).
MIN_TANGENT_COSINE = 0.9
#: Halvings of a fold's bracket along the branch before the fold is located on its chord.
FOLD_HALVINGS = 4


class Problem(Protocol):
    """F(x, p) = 0: residual (n,), its Jacobian dF/dx (n, n) and dF/dp (n,)."""

    def residual(self, x: np.ndarray, p: float) -> np.ndarray: ...

    def jacobian(self, x: np.ndarray, p: float) -> np.ndarray | scipy.sparse.spmatrix: ...

    def residual_p(self, x: np.ndarray, p: float) -> np.ndarray: ...


class ConvergenceError(RuntimeError):
    """Newton or the continuation failed. ``residual``: max |F| reached; ``hint``: what to try."""

    def __init__(self, message: str, residual: float, hint: str) -> None:
        super().__init__(f"{message}; residual max|F| = {residual:.3e}. Hint: {hint}")
        self.residual = residual
        self.hint = hint


# ----------------------------------------------------------------------------
# Linear algebra for dense and sparse Jacobians
# ----------------------------------------------------------------------------


class Factorization:
    """LU of a square dense or sparse matrix with ``solve(b)`` and ``det_sign``; ``ok`` is False
    when the matrix is singular to working precision."""

    def __init__(self, A: np.ndarray | scipy.sparse.spmatrix) -> None:
        self.ok = True
        if scipy.sparse.issparse(A):
            try:
                self._lu = scipy.sparse.linalg.splu(scipy.sparse.csc_matrix(A))
            except RuntimeError:  # "Factor is exactly singular"
                self.ok = False
                return
            d = self._lu.U.diagonal()
            self.det_sign = int(np.prod(np.sign(d))) * _parity(self._lu.perm_r) * _parity(self._lu.perm_c)
            self.ok = bool(np.all(np.isfinite(d)) and np.all(d != 0))
        else:
            lu, piv = scipy.linalg.lu_factor(A, check_finite=False)
            d = np.diag(lu)
            swaps = int(np.count_nonzero(piv != np.arange(piv.size)))
            self.det_sign = int(np.prod(np.sign(d))) * (-1) ** swaps
            self.ok = bool(np.all(np.isfinite(d)) and np.all(d != 0))
            self._lu = (lu, piv)

    def solve(self, b: np.ndarray) -> np.ndarray:
        if isinstance(self._lu, tuple):
            return scipy.linalg.lu_solve(self._lu, b, check_finite=False)
        return self._lu.solve(b)


def _parity(perm: np.ndarray) -> int:
    """Sign (+1 / -1) of a permutation given as an index array."""
    seen = np.zeros(perm.size, dtype=bool)
    sign = 1
    for i in range(perm.size):
        if not seen[i]:
            j, length = i, 0
            while not seen[j]:
                seen[j] = True
                j = perm[j]
                length += 1
            sign *= -1 if length % 2 == 0 else 1
    return sign


def bordered(A: np.ndarray | scipy.sparse.spmatrix, column: np.ndarray, row: np.ndarray, corner: float):
    """[[A, column], [row^T, corner]], sparse (CSC) when A is sparse."""
    if scipy.sparse.issparse(A):
        return scipy.sparse.bmat([[A, column[:, None]], [row[None, :], np.array([[corner]])]], format="csc")
    return np.block([[A, column[:, None]], [row[None, :], np.array([[corner]])]])


# ----------------------------------------------------------------------------
# Newton
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class NewtonResult:
    """x: the solution; iterations; residual: max |F| at x."""

    x: np.ndarray
    iterations: int
    residual: float


def newton(
    residual: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], np.ndarray | scipy.sparse.spmatrix],
    x0: np.ndarray,
    xtol: float = XTOL,
    max_iter: int = MAX_ITER,
) -> NewtonResult:
    """Solve residual(x) = 0 from x0 by Newton's method (full steps, exact Jacobian).

    Converged when the step satisfies |dx|_inf <= xtol max(1, |x|_inf) (the residual's round-off
    floor depends on the problem's scaling; the step does not). Raises :class:`ConvergenceError`
    on a singular Jacobian, divergence (max |F| above DIVERGED times its start), non-finite values
    or ``max_iter`` iterations without convergence.
    """
    x = np.array(x0, dtype=float)
    r = residual(x)
    r0 = float(np.max(np.abs(r)))
    how = "did not converge in"
    for k in range(1, max_iter + 1):
        lu = Factorization(jacobian(x))
        if not lu.ok or not np.all(np.isfinite(r)):
            how = "met a singular Jacobian after"
            break
        dx = lu.solve(-r)
        x = x + dx
        r = residual(x)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r))) or np.max(np.abs(r)) > DIVERGED * max(r0, 1.0):
            how = "diverged after"
            break
        if np.max(np.abs(dx)) <= xtol * max(1.0, float(np.max(np.abs(x)))):
            return NewtonResult(x, k, float(np.max(np.abs(r))))
    reached = float(np.max(np.abs(r))) if np.all(np.isfinite(r)) else math.inf
    raise ConvergenceError(
        f"Newton {how} {k} iterations (start residual {r0:.3e})",
        reached,
        "start closer to the steady shape (a converged simulation, or a point of a traced branch) "
        "or use a smaller continuation step",
    )


# ----------------------------------------------------------------------------
# Pseudo-arclength continuation
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Point:
    """A solution on a branch: x (n,), p, unit tangent (tx (n,), tp) in the scaled norm, the sign
    of the bordered Jacobian's determinant, and (when a spectrum is given) the leading eigenvalues."""

    x: np.ndarray
    p: float
    tx: np.ndarray
    tp: float
    det_sign: int
    eigenvalues: np.ndarray | None = None

    @property
    def n_unstable(self) -> int | None:
        """Eigenvalues with real part > UNSTABLE_TOL (None without a spectrum)."""
        return None if self.eigenvalues is None else int(np.count_nonzero(self.eigenvalues.real > UNSTABLE_TOL))


@dataclass(frozen=True)
class Event:
    """A detected special point between points ``index`` and ``index + 1``: kind ('fold',
    'branch point', 'real crossing', 'hopf', or one added by a ``stop`` callback), its located
    parameter p, and for crossings the eigenvalue at the nearer point and the change in the
    number of unstable eigenvalues."""

    kind: str
    index: int
    p: float
    eigenvalue: complex | None = None
    change: int = 0

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"kind": self.kind, "index": self.index, "p": self.p, "change": self.change}
        if self.eigenvalue is not None:
            out["eigenvalue"] = [self.eigenvalue.real, self.eigenvalue.imag]
        return out


@dataclass
class Branch:
    """Points in continuation order, the events between them, and why the trace ended."""

    points: list[Point] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    end: str = ""

    @property
    def p(self) -> np.ndarray:
        return np.array([q.p for q in self.points])

    def folds(self) -> list[Event]:
        return [e for e in self.events if e.kind == "fold"]


@dataclass(frozen=True, eq=False)
class _Arclength:
    """Predictor, corrector, tangent and event location for one problem, in the scaled norm
    |(dx, dp)|^2 = sum(weights dx^2) + dp^2."""

    problem: Problem
    weights: np.ndarray
    xtol: float

    def dot(self, ax: np.ndarray, ap: float, bx: np.ndarray, bp: float) -> float:
        return float(np.sum(self.weights * ax * bx)) + ap * bp

    def unit(self, tx: np.ndarray, tp: float) -> tuple[np.ndarray, float]:
        norm = math.sqrt(self.dot(tx, tp, tx, tp))
        return tx / norm, tp / norm

    def tangent(self, x: np.ndarray, p: float, reference: tuple[np.ndarray, float]) -> tuple[np.ndarray, float, int]:
        """Unit tangent (tx, tp) at a solution (x, p), oriented along ``reference`` (a previous
        tangent, or (0, +-1) for increasing / decreasing p), and the sign of
        det [[F_x, F_p], [weights r_x^T, r_p]]. Raises ConvergenceError when that is singular."""
        rx, rp = reference
        lu = Factorization(bordered(self.problem.jacobian(x, p), self.problem.residual_p(x, p), self.weights * rx, rp))
        if not lu.ok:
            raise ConvergenceError(
                f"singular bordered Jacobian at p = {p:.10g} (a branch point or a bad reference direction)",
                float(np.max(np.abs(self.problem.residual(x, p)))),
                "start slightly away from the singular point or give the tangent explicitly",
            )
        rhs = np.zeros(x.size + 1)
        rhs[-1] = 1.0
        t = lu.solve(rhs)
        tx, tp = self.unit(t[:-1], float(t[-1]))
        if self.dot(tx, tp, rx, rp) < 0:
            tx, tp = -tx, -tp
        return tx, tp, lu.det_sign

    def correct(self, start: Point, h: float, max_iter: int) -> tuple[np.ndarray, float, int]:
        """Corrector from the predictor start + h (tangent), on the hyperplane normal to the tangent."""
        return self._correct_on(start.x + h * start.tx, start.p + h * start.tp, start.tx, start.tp, max_iter)

    def _correct_on(self, xp: np.ndarray, pp: float, tx: np.ndarray, tp: float, max_iter: int) -> tuple[np.ndarray, float, int]:
        """Newton from the predictor (xp, pp) on the hyperplane through it normal to (tx, tp)."""

        def residual(z: np.ndarray) -> np.ndarray:
            x, p = z[:-1], z[-1]
            return np.concatenate([self.problem.residual(x, p), [self.dot(tx, tp, x - xp, p - pp)]])

        def jacobian(z: np.ndarray):
            x, p = z[:-1], z[-1]
            return bordered(self.problem.jacobian(x, p), self.problem.residual_p(x, p), self.weights * tx, tp)

        result = newton(residual, jacobian, np.concatenate([xp, [pp]]), self.xtol, max_iter)
        return result.x[:-1], float(result.x[-1]), result.iterations

    def solve_at(self, x0: np.ndarray, p: float) -> np.ndarray:
        """Newton at fixed p."""
        return newton(lambda x: self.problem.residual(x, p), lambda x: self.problem.jacobian(x, p), x0, self.xtol).x

    def _distance(self, a: Point, x: np.ndarray, p: float) -> float:
        """Distance from the point a to (x, p) in the scaled norm."""
        return math.sqrt(self.dot(x - a.x, p - a.p, x - a.x, p - a.p))

    def _chord(self, a: Point, b: Point) -> tuple[float, np.ndarray, float]:
        """Length d of the chord from a to b in the scaled norm, and its unit direction (cx, cp)."""
        d = self._distance(a, b.x, b.p)
        return d, (b.x - a.x) / d, (b.p - a.p) / d

    def _between(self, a: Point, b: Point) -> Point:
        """A point of the branch between a and b (closer than the chord's length to both): the
        chord's midpoint corrected on the hyperplane normal to the chord, or else the predictor of
        a's tangent, or of b's backwards, over half the chord, corrected on the hyperplane normal
        to that tangent. Raises the last ConvergenceError when none converges between them."""
        d, cx, cp = self._chord(a, b)
        tries = ((a.x + 0.5 * d * cx, a.p + 0.5 * d * cp, cx, cp), (a.x + 0.5 * d * a.tx, a.p + 0.5 * d * a.tp, a.tx, a.tp),
                 (b.x - 0.5 * d * b.tx, b.p - 0.5 * d * b.tp, b.tx, b.tp))  # fmt: skip
        failure = ConvergenceError(f"no point of the branch found between p = {a.p:.10g} and {b.p:.10g}", math.inf, "use a smaller continuation step")
        for xp, pp, nx, npp in tries:
            try:
                x, p, _ = self._correct_on(xp, pp, nx, npp, MAX_ITER)
            except ConvergenceError as error:
                failure = error
                continue
            if max(self._distance(a, x, p), self._distance(b, x, p)) < d:
                tx, tp, sign = self.tangent(x, p, (a.tx, a.tp))
                return Point(x, p, tx, tp, sign)
        raise failure

    def fold_location(self, a: Point, b: Point) -> float:
        """The parameter where t_p = 0 between two points with tangents of opposite t_p: the bracket
        halved :data:`FOLD_HALVINGS` times along the branch (:meth:`_between`), then brentq on
        t_p(sigma) of the point of the branch on the hyperplane normal to the chord from ``a`` to
        ``b`` at distance sigma along it (both ends are the points themselves, so that every
        corrector starts between two converged points; on a long chord across a fold a hyperplane
        normal to it can touch the branch, where Newton converges only linearly)."""
        for _ in range(FOLD_HALVINGS):
            mid = self._between(a, b)
            a, b = (mid, b) if mid.tp * a.tp > 0.0 else (a, mid)
        d, cx, cp = self._chord(a, b)
        found: dict[str, float] = {}

        def tp_at(sigma: float) -> float:
            x, p, _ = self._correct_on(a.x + sigma * cx, a.p + sigma * cp, cx, cp, MAX_ITER)
            found["p"] = p
            return self.tangent(x, p, (a.tx, a.tp))[1]

        scipy.optimize.brentq(tp_at, 0.0, d, xtol=1e-12 * max(d, 1e-300), rtol=1e-12, maxiter=50)
        return found["p"]

    def detect(self, branch: Branch) -> None:
        """Append the events between the last two points of ``branch``."""
        i = len(branch.points) - 2
        a, b = branch.points[i], branch.points[i + 1]
        if a.tp * b.tp < 0.0:
            branch.events.append(Event("fold", i, self.fold_location(a, b)))
        elif a.det_sign * b.det_sign < 0:
            branch.events.append(Event("branch point", i, 0.5 * (a.p + b.p)))
        if a.eigenvalues is None or b.eigenvalues is None or a.n_unstable == b.n_unstable:
            return
        za, zb = _crossing_pair(a.eigenvalues, b.eigenvalues)
        w = za.real / (za.real - zb.real) if za.real != zb.real else 0.5
        kind = "hopf" if min(abs(za.imag), abs(zb.imag)) > UNSTABLE_TOL * max(1.0, abs(za)) else "real crossing"
        p = float(a.p + w * (b.p - a.p))
        folds_here = [e.p for e in branch.events if e.kind == "fold" and e.index == i]
        if kind == "real crossing" and folds_here:
            p = folds_here[0]  # a real eigenvalue crosses zero exactly at a fold
        nearer = za if abs(za.real) < abs(zb.real) else zb
        branch.events.append(Event(kind, i, p, complex(nearer), b.n_unstable - a.n_unstable))


def trace(
    problem: Problem,
    x0: np.ndarray,
    p0: float,
    direction: float = 1.0,
    initial_tangent: tuple[np.ndarray, float] | None = None,
    ds: float = 0.1,
    ds_min: float = 1e-5,
    ds_max: float = 1.0,
    p_stop: float | None = None,
    folds_before_stop: int = 0,
    p_bounds: tuple[float, float] = (-math.inf, math.inf),
    max_points: int = 200,
    spectrum: Callable[[np.ndarray, float], np.ndarray] | None = None,
    stop: Callable[[Branch], str | None] | None = None,
    weights: np.ndarray | None = None,
    xtol: float = XTOL,
) -> Branch:
    """Trace the branch of F(x, p) = 0 through the solution (x0, p0).

    The first step goes along ``initial_tangent`` (tx, tp) when given (needed at a branch point,
    where the tangent is not unique: e.g. (critical eigenvector, 0)), else along the computed
    tangent oriented towards sign(direction) in p. Steps ds, in the norm with ``weights`` (n,)
    (default 1/n each), adapt between ds_min and ds_max. The trace ends at p_stop (solved there
    exactly by Newton at fixed p, once ``folds_before_stop`` folds are passed), on leaving
    p_bounds, after max_points points, or when ``stop(branch)`` returns a reason (it may append
    an Event locating it). Every point gets
    the eigenvalues from ``spectrum`` if given. Raises ConvergenceError when the step falls below
    ds_min.
    """
    x0 = np.array(x0, dtype=float)
    arc = _Arclength(problem, np.full(x0.size, 1.0 / x0.size) if weights is None else np.asarray(weights, dtype=float), xtol)
    if initial_tangent is None:
        tx, tp, sign = arc.tangent(x0, p0, (np.zeros_like(x0), math.copysign(1.0, direction)))
    else:
        (tx, tp), sign = arc.unit(np.asarray(initial_tangent[0], dtype=float), float(initial_tangent[1])), 0
    branch = Branch()
    branch.points.append(Point(x0, float(p0), tx, tp, sign, spectrum(x0, p0) if spectrum else None))
    h = ds
    while len(branch.points) < max_points:
        last = branch.points[-1]
        try:
            x, p, iterations = arc.correct(last, h, 8)
            tx, tp, sign = arc.tangent(x, p, (last.tx, last.tp))
            turned, residual = arc.dot(tx, tp, last.tx, last.tp) < MIN_TANGENT_COSINE, 0.0
        except ConvergenceError as failure:
            turned, residual = True, failure.residual
        if turned:
            h /= 2.0
            if h < ds_min:
                raise ConvergenceError(
                    f"continuation step fell below ds_min = {ds_min:g} at p = {last.p:.10g}",
                    residual,
                    "use a smaller continuation step (ds), or restart closer to the branch",
                )
            continue
        armed = p_stop is not None and len(branch.folds()) >= folds_before_stop
        if armed and ((p - p_stop) * (last.p - p_stop) < 0.0 or p == p_stop):
            w = (p_stop - last.p) / (p - last.p)
            p = float(p_stop)
            x = arc.solve_at((1.0 - w) * last.x + w * x, p)
            tx, tp, sign = arc.tangent(x, p, (last.tx, last.tp))
            branch.end = f"reached p = {p_stop:g}"
        branch.points.append(Point(x, p, tx, tp, sign, spectrum(x, p) if spectrum else None))
        arc.detect(branch)
        if branch.end:
            break
        if not p_bounds[0] <= p <= p_bounds[1]:
            branch.end = f"left p in [{p_bounds[0]:g}, {p_bounds[1]:g}]"
            break
        reason = stop(branch) if stop else None
        if reason:
            branch.end = reason
            break
        h = min(ds_max, 1.5 * h) if iterations <= 3 else (h if iterations <= 5 else h / 2.0)
    if not branch.end:
        branch.end = f"max_points = {max_points} reached"
    return branch


# ----------------------------------------------------------------------------
# Event detection helpers
# ----------------------------------------------------------------------------


def _crossing_pair(za: np.ndarray, zb: np.ndarray) -> tuple[complex, complex]:
    """The eigenvalue that changed side of the imaginary axis, at both points: among the pairs
    (nearest-neighbour matched) with opposite signs of the real part, the one nearest the axis."""
    best, best_size = (za[0], zb[0]), math.inf
    for z in za:
        w = zb[np.argmin(np.abs(zb - z))]
        if (z.real - UNSTABLE_TOL) * (w.real - UNSTABLE_TOL) <= 0 and abs(z.real) + abs(w.real) < best_size:
            best, best_size = (complex(z), complex(w)), abs(z.real) + abs(w.real)
    return best
