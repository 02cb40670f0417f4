"""What a model supplies to the compiled steppers (docs/howto/adding-a-model.md).

A model is a ``NamedTuple`` class whose instance holds everything its compiled functions need
(parameters, grids, workspaces) as arrays: one argument, so that the steppers of
:mod:`shapeflow.numerics.rodas` take any model without knowing its fields. The class is bound
to its compiled functions with :func:`implement`, which registers them as numba overloads of
the stubs below; a stepper compiled for one model class is specialised to it (the class is part
of the type), and numba's on-disk cache keeps it between processes (functions passed as
arguments or captured by a closure would key the cache on a per-process object and recompile
every time). The state y is ``n_blocks`` blocks of ``block`` unknowns, the block size being that of
the Jacobian's blocks in the stepper's workspace (:func:`shapeflow.numerics.rodas.workspace`): 6 for
the finite-volume rod (the block solver of :mod:`shapeflow.numerics.linalg` is compiled with the
constant size), all unknowns in one dense block for the spectral rod (:mod:`shapeflow.model.spectral`).

Every model function takes the model instance ``m`` first:

- ``set_time(m, t)``: make the coefficients those at time t (no-op for an autonomous model);
- ``time_step(m)``: the step of the centred difference for d rhs / dt at fixed y, 0 when autonomous;
- ``rhs(m, y, out)``: out = dy/dt (n,);
- ``jacobian(m, y, lower, diag, upper)``: the block-tridiagonal d rhs / dy, blocks (n_blocks, block, block);
- ``jvp(m, y, w, out)``: out = J(y) w, exact to round-off;
- ``jacobian_derivative(m, y, w, lower, diag, upper)``: J'(y)[w] (for tangent vectors);
- ``record(m, y, f, rec, q)``: write row q of the per-step record ``rec`` (a tuple of arrays
  the model defines) for the accepted state y with rate f = rhs(y), just evaluated.

Numba's cache does not follow edits of a model's module into a stepper compiled for it: after
changing a model function, clear the ``__pycache__`` folders of :mod:`shapeflow.numerics`.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

from numba import types
from numba.extending import overload


def set_time(m, t):
    raise NotImplementedError("compiled only: bind the model's functions with implement()")


def time_step(m):
    raise NotImplementedError("compiled only: bind the model's functions with implement()")


def rhs(m, y, out):
    raise NotImplementedError("compiled only: bind the model's functions with implement()")


def jacobian(m, y, lower, diag, upper):
    raise NotImplementedError("compiled only: bind the model's functions with implement()")


def jvp(m, y, w, out):
    raise NotImplementedError("compiled only: bind the model's functions with implement()")


def jacobian_derivative(m, y, w, lower, diag, upper):
    raise NotImplementedError("compiled only: bind the model's functions with implement()")


def record(m, y, f, rec, q):
    raise NotImplementedError("compiled only: bind the model's functions with implement()")


#: The functions a model supplies, by name.
FUNCTIONS: dict[str, Callable] = {
    f.__name__: f for f in (set_time, time_step, rhs, jacobian, jvp, jacobian_derivative, record)
}


def _bind(stub: Callable, model_class: type, compiled: Callable) -> None:
    """Register ``compiled`` as the overload of ``stub`` for ``model_class``, inlined into the
    caller (the model tuple is then not passed as arguments at every call). numba needs the
    typing and implementing functions with the stub's own argument list, hence the generated code."""
    names = ", ".join(inspect.signature(stub).parameters)
    scope = {"compiled": compiled, "types": types, "model_class": model_class}
    exec(  # noqa: S102 - fixed template, names from the stub's signature
        f"def typer({names}):\n"
        f"    if isinstance(m, types.BaseNamedTuple) and m.instance_class is model_class:\n"
        f"        return lambda {names}: compiled({names})\n",
        scope,
    )
    overload(stub, inline="always")(scope["typer"])


def implement(model_class: type, **compiled: Callable) -> type:
    """Bind the compiled functions (njit dispatchers, keyword = a name of :data:`FUNCTIONS`, all
    of them) to the NamedTuple ``model_class``; returns the class."""
    missing, unknown = set(FUNCTIONS) - set(compiled), set(compiled) - set(FUNCTIONS)
    if missing or unknown:
        raise TypeError(f"a model supplies exactly {', '.join(FUNCTIONS)}; missing {sorted(missing)}, unknown {sorted(unknown)}")
    for name, function in compiled.items():
        _bind(FUNCTIONS[name], model_class, function)
    return model_class
