"""Coefficients that vary along the rod and in time: profiles, safe expressions, the stepper's table.

A *profile* replaces one field of :class:`~shapeflow.model.params.Params` (any stiffness, drag or
activity) by one of

- a number (constant),
- an array over the N+1 grid nodes,
- a Python callable ``f(u, t)`` vectorised over u (u: (N+1,) [L], t: float [T]) returning (N+1,),
- an expression string in ``u``, ``t``, ``L`` and ``pi`` (e.g. ``"50 + 20*sin(2*pi*t/0.1)"``,
  ``"60*step(u - 0.5)"``, ``"ramp(t, 0, 1)*80"``), parsed with :mod:`ast` and evaluated with
  numpy: no Python ``eval``; only the names and functions of :data:`FUNCTIONS` exist.

Profiles that do not depend on t are folded into a constant (13, N+1) table, and the
stepper runs exactly as for a uniform rod. Time-dependent ones are sampled on a grid of
times and interpolated monotonically (PCHIP, C1, no overshoot at steps) inside the
compiled stepper.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator

from shapeflow.model.grid import Grid
from shapeflow.model.params import COEF_ROWS, STIFFNESS_AND_DRAG, ParameterError, Params

#: Rows derived from a profiled drag: gT_par = drag_ratio * gT, gR_par = rot_drag_ratio * gR.
PARALLEL = {"gT": ("gT_par", "drag_ratio"), "gR": ("gR_par", "rot_drag_ratio")}
#: The fields a profile may replace: every coefficient row but the derived parallel drags.
PROFILED = tuple(name for name in COEF_ROWS if name not in {par for par, _ in PARALLEL.values()})



def set_row(coef: np.ndarray, params: Params, name: str, values: np.ndarray) -> None:
    """coef[name] = values (N+1,) in a coefficient table (13, N+1), and, for gT or gR, their
    parallel row (:data:`PARALLEL`) = ratio * values."""
    coef[COEF_ROWS.index(name)] = values
    if name in PARALLEL:
        par, ratio = PARALLEL[name]
        coef[COEF_ROWS.index(par)] = getattr(params, ratio) * values


Spec = float | np.ndarray | Callable[[np.ndarray, float], np.ndarray] | str


def _step(x: np.ndarray) -> np.ndarray:
    """Heaviside step, 1/2 at 0."""
    return np.heaviside(x, 0.5)


def _ramp(x: np.ndarray, start: float = 0.0, end: float = 1.0) -> np.ndarray:
    """0 before ``start``, 1 after ``end``, linear between."""
    return np.clip((np.asarray(x, float) - start) / (end - start), 0.0, 1.0)


#: Functions an expression may call.
FUNCTIONS: dict[str, Callable] = {
    "sin": np.sin, "cos": np.cos, "tan": np.tan, "exp": np.exp, "log": np.log, "sqrt": np.sqrt,
    "tanh": np.tanh, "abs": np.abs, "min": np.minimum, "max": np.maximum, "step": _step, "ramp": _ramp,
}  # fmt: skip
#: How many arguments each function takes (fewest, most): exactly its mathematical arity, so that
#: no argument can reach numpy as an output array.
ARITY: dict[str, tuple[int, int]] = {**{name: (1, 1) for name in FUNCTIONS}, "min": (2, 2), "max": (2, 2), "ramp": (1, 3)}
VARIABLES = ("u", "t", "L", "pi")
#: Bounds on an expression: characters, nesting depth of its tree, and nodes of its tree.
MAX_LENGTH, MAX_DEPTH, MAX_NODES = 2000, 200, 1000
_BINARY = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply, ast.Div: np.divide, ast.Pow: np.power}
_UNARY = {ast.USub: np.negative, ast.UAdd: np.positive}


class ExpressionError(ParameterError):
    """A malformed or unsafe expression; the message points at the offending text."""


def _point(text: str, node: ast.AST | None, why: str) -> ExpressionError:
    """The error ``why`` with the text (at most 60 characters around the offending column) and a caret."""
    col = getattr(node, "col_offset", 0) if node is not None else 0
    start = max(0, min(col - 30, len(text) - 60))
    shown = ("..." if start else "") + text[start : start + 60] + ("..." if start + 60 < len(text) else "")
    return ExpressionError(f"{why}\n  {shown}\n  {' ' * (col - start + (3 if start else 0))}^")


def _check_size(body: ast.AST) -> None:
    """Refuse a tree deeper than :data:`MAX_DEPTH` or larger than :data:`MAX_NODES` (iteratively:
    no recursion on an attacker's depth)."""
    stack, count = [(body, 1)], 0
    while stack:
        node, depth = stack.pop()
        count += 1
        if depth > MAX_DEPTH:
            raise ExpressionError(f"expression nested too deeply; allowed: at most {MAX_DEPTH} levels")
        if count > MAX_NODES:
            raise ExpressionError(f"expression too large; allowed: at most {MAX_NODES} terms and operations")
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node) if not isinstance(child, (ast.operator, ast.unaryop, ast.expr_context)))


@dataclass(frozen=True)
class Expression:
    """A parsed expression in u, t, L, pi; call it as ``expr(u, t, L)``."""

    text: str
    tree: ast.Expression = field(repr=False, compare=False)

    @classmethod
    def parse(cls, text: str) -> "Expression":
        """Parse and check ``text``; raises :class:`ExpressionError` (bounded: :data:`MAX_LENGTH`
        characters, :data:`MAX_DEPTH` levels, :data:`MAX_NODES` nodes)."""
        text = str(text).strip()
        if len(text) > MAX_LENGTH:
            raise ExpressionError(f"expression of {len(text)} characters; allowed: at most {MAX_LENGTH}")
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError as exc:
            col = exc.offset - 1 if exc.offset else len(text)  # offset 0: the end of the text
            raise _point(text, ast.Constant(0, col_offset=col), f"malformed expression ({exc.msg})") from None
        except (RecursionError, MemoryError, ValueError) as exc:
            raise ExpressionError(f"malformed expression ({type(exc).__name__}: nested too deeply)") from None
        _check_size(tree.body)
        expr = cls(text, tree)
        expr._check(tree.body)
        return expr

    def _check(self, node: ast.AST) -> None:
        if isinstance(node, ast.Constant):
            if not isinstance(node.value, (int, float)) or isinstance(node.value, bool):
                raise _point(self.text, node, f"only numbers are allowed as constants, not {node.value!r}")
            try:
                finite = np.isfinite(float(node.value))
            except OverflowError:
                finite = False
            if not finite:
                raise _point(self.text, node, f"number too large (|x| < {np.finfo(float).max:.3g})")
        elif isinstance(node, ast.Name):
            if node.id not in VARIABLES:
                raise _point(self.text, node, f"unknown name {node.id!r}; allowed: {', '.join(VARIABLES)}")
        elif isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            self._check(node.left)
            self._check(node.right)
        elif isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            self._check(node.operand)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
            if node.func.id not in FUNCTIONS:
                raise _point(self.text, node, f"unknown function {node.func.id!r}; allowed: {', '.join(FUNCTIONS)}")
            fewest, most = ARITY[node.func.id]
            if not fewest <= len(node.args) <= most:
                takes = str(fewest) if fewest == most else f"{fewest} to {most}"
                raise _point(self.text, node, f"{node.func.id} takes {takes} argument{'s' * (most > 1)}, not {len(node.args)}")
            for arg in node.args:
                self._check(arg)
        else:
            raise _point(self.text, node, f"{type(node).__name__} is not allowed in an expression")

    @property
    def depends_on_t(self) -> bool:
        return any(isinstance(n, ast.Name) and n.id == "t" for n in ast.walk(self.tree))

    def __call__(self, u: np.ndarray, t: float, L: float = 1.0) -> np.ndarray:
        u = np.array(u, float)  # a private, read-only copy: nothing in an expression can write to the caller's arrays
        u.flags.writeable = False
        env = {"u": u, "t": float(t), "L": float(L), "pi": np.pi}
        with np.errstate(all="ignore"):
            value = np.broadcast_to(np.asarray(self._eval(self.tree.body, env), float), np.shape(u)).copy()
            if not np.all(np.isfinite(value)):
                raise self._not_finite(env)
        return value

    def _not_finite(self, env: dict) -> ExpressionError:
        """Point at the innermost operation or call whose value is not finite although its
        operands are (the last such in breadth-first order)."""
        nodes = [n for n in ast.walk(self.tree.body) if isinstance(n, (ast.BinOp, ast.UnaryOp, ast.Call))]
        values = [np.broadcast_to(self._eval(n, env), np.shape(env["u"])) for n in nodes]
        bad_nodes = [k for k, v in enumerate(values) if not np.all(np.isfinite(v))]
        if not bad_nodes:  # a non-finite constant or name
            return _point(self.text, None, f"expression is not finite at t={env['t']:.4g}")
        i = bad_nodes[-1]
        bad = np.flatnonzero(~np.isfinite(values[i]))[0]
        u = np.broadcast_to(env["u"], values[i].shape).ravel()[bad]
        return _point(self.text, nodes[i], f"expression is not finite at u={u:.4g}, t={env['t']:.4g}")

    def _eval(self, node: ast.AST, env: dict) -> np.ndarray | float:
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            return env[node.id]
        if isinstance(node, ast.BinOp):
            return _BINARY[type(node.op)](self._eval(node.left, env), self._eval(node.right, env))
        if isinstance(node, ast.UnaryOp):
            return _UNARY[type(node.op)](self._eval(node.operand, env))
        try:
            return FUNCTIONS[node.func.id](*(self._eval(a, env) for a in node.args))
        except TypeError as exc:
            raise _point(self.text, node, f"bad call of {node.func.id}: {exc}") from None


@dataclass
class CoefficientTable:
    """The per-node coefficients the stepper uses, possibly time-dependent.

    base (13, N+1): the coefficients (rows as :data:`~shapeflow.model.params.COEF_ROWS`) for the
    constant rows; rows (R,) the indices of the time-dependent rows; knots (m,) [T] and
    poly (m-1, 4, R, N+1) their piecewise-cubic (PCHIP) coefficients in powers of t - knot
    (highest first). R = 0 (the default) means time-independent.
    """

    base: np.ndarray
    rows: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    knots: np.ndarray = field(default_factory=lambda: np.zeros(0))
    poly: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 0, 0)))

    @property
    def autonomous(self) -> bool:
        return self.rows.size == 0

    def at(self, t: float) -> np.ndarray:
        """Coefficients (13, N+1) at time t [T]."""
        coef = self.base.copy()
        if not self.autonomous:
            k = int(np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, self.knots.size - 2))
            s = t - self.knots[k]
            c = self.poly[k]
            coef[self.rows] = ((c[0] * s + c[1]) * s + c[2]) * s + c[3]
        return coef


@dataclass(frozen=True)
class Profiles:
    """Field name -> profile (number, node array, callable f(u, t), or expression string)."""

    specs: Mapping[str, Spec] = field(default_factory=dict)
    _tables: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        parsed = {}
        for name, spec in self.specs.items():
            if name not in PROFILED:
                raise ParameterError(f"profile for {name!r}: not a coefficient; allowed: {', '.join(PROFILED)}")
            parsed[name] = Expression.parse(spec) if isinstance(spec, str) else spec
        object.__setattr__(self, "specs", parsed)

    def __bool__(self) -> bool:
        return bool(self.specs)

    def describe(self) -> dict[str, object]:
        """JSON-able record of the profiles (expressions as text, arrays as lists, callables by name)."""
        out: dict[str, object] = {}
        for name, spec in self.specs.items():
            if isinstance(spec, Expression):
                out[name] = {"expression": spec.text}
            elif callable(spec):
                out[name] = {"callable": getattr(spec, "__qualname__", repr(spec))}
            else:
                out[name] = {"values": np.asarray(spec, float).tolist()}
        return out

    def _values(self, name: str, spec: object, grid: Grid, t: float) -> np.ndarray:
        if isinstance(spec, Expression):
            try:
                value = spec(grid.u, t, grid.L)
            except ExpressionError as exc:
                raise ExpressionError(f"profile for {name}: {exc}") from None
        elif callable(spec):
            value = np.asarray(spec(grid.u, t), float)
        else:
            value = np.asarray(spec, float)
        value = np.broadcast_to(value, (grid.n + 1,)) if value.ndim == 0 else value
        if value.shape != (grid.n + 1,):
            raise ParameterError(f"profile for {name}: shape {value.shape}, expected (n+1,) = ({grid.n + 1},)")
        if not np.all(np.isfinite(value)):
            bad = int(np.flatnonzero(~np.isfinite(value))[0])
            where = f" (expression {spec.text!r})" if isinstance(spec, Expression) else ""
            raise ParameterError(f"profile for {name}{where} is not finite at u={grid.u[bad]:.4g}, t={t:.4g}")
        if name in STIFFNESS_AND_DRAG and np.any(value <= 0):
            raise ParameterError(f"profile for {name} must be > 0 everywhere (a stiffness or drag), min {value.min():.3g}")
        return value

    def _time_dependent(self, spec: object, grid: Grid, t_end: float) -> bool:
        if isinstance(spec, Expression):
            return spec.depends_on_t
        if callable(spec):
            first = np.asarray(spec(grid.u, 0.0), float)
            return any(not np.array_equal(np.asarray(spec(grid.u, t), float), first) for t in np.linspace(0, t_end, 7)[1:])
        return False

    def table(self, params: Params, grid: Grid, t_end: float, n_knots: int = 2001) -> CoefficientTable:
        """The stepper's coefficient table on [0, t_end], checked once (shape, finite, positive).

        Built once per (params, grid, t_end, n_knots) and cached: a run's checkpoints and its
        final Dataset reuse the table instead of sampling the profiles again."""
        key = (params, repr(sorted(grid.as_dict().items())), float(t_end), int(n_knots))
        if key not in self._tables:
            if len(self._tables) >= 4:
                self._tables.pop(next(iter(self._tables)))
            self._tables[key] = self._build(params, grid, t_end, n_knots)
        return self._tables[key]

    def _build(self, params: Params, grid: Grid, t_end: float, n_knots: int) -> CoefficientTable:
        base = params.coefficients(grid.n + 1)
        targets = []  # (row, name, spec, scale): a profile of gT or gR also sets its parallel row
        for name, spec in self.specs.items():
            targets.append((COEF_ROWS.index(name), name, spec, 1.0))
            if name in PARALLEL:
                par, ratio = PARALLEL[name]
                targets.append((COEF_ROWS.index(par), name, spec, getattr(params, ratio)))
        varying = []
        for row, name, spec, scale in targets:
            base[row] = scale * self._values(name, spec, grid, 0.0)
            if self._time_dependent(spec, grid, t_end):
                varying.append((row, name, spec, scale))
        if not varying:
            return CoefficientTable(base)
        knots = np.linspace(0.0, t_end, n_knots)
        samples = np.array([[scale * self._values(name, spec, grid, t) for (_, name, spec, scale) in varying] for t in knots])
        pchip = PchipInterpolator(knots, samples, axis=0)
        poly = np.ascontiguousarray(np.moveaxis(pchip.c, 0, 1))  # (m-1, 4, R, N+1)
        rows = np.array([row for row, _, _, _ in varying], dtype=np.int64)
        return CoefficientTable(base, rows, knots, poly)
