"""shapeflow: shape-space dynamics of nonreciprocal active slender bodies.

Quick use::

    import shapeflow as sf
    ds = sf.simulate(sf.Params.preset("u-shape"), t_end=0.5)
    print(sf.summary(ds)["speed_mean"])
"""

from __future__ import annotations

import importlib

from shapeflow import _kernel_cache
from shapeflow._version import __version__

_kernel_cache.ensure_fresh()  # before any kernel loads from numba's cache

#: The public API, imported on first use (``shapeflow --help`` need not load numpy, numba, xarray).
_PUBLIC = {
    "summary": "shapeflow.analysis.summary",
    "load": "shapeflow.io.runfile",
    "save": "shapeflow.io.runfile",
    "Grid": "shapeflow.model.grid",
    "PRESETS": "shapeflow.model.params",
    "ParameterError": "shapeflow.model.params",
    "Params": "shapeflow.model.params",
    "SolverFailure": "shapeflow.numerics.stepping",
    "SolverSettings": "shapeflow.numerics.stepping",
    "simulate": "shapeflow.solve.simulate",
}


def __getattr__(name: str) -> object:
    """The public names and the subpackages (``sf.io``), imported when first asked for."""
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
    elif name in ("analysis", "cli", "io", "model", "numerics", "paper", "solve", "sweep", "viz"):
        value = importlib.import_module(f"shapeflow.{name}")
    else:
        raise AttributeError(f"module 'shapeflow' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_PUBLIC])


__all__ = [
    "Grid",
    "PRESETS",
    "ParameterError",
    "Params",
    "SolverFailure",
    "SolverSettings",
    "__version__",
    "load",
    "save",
    "simulate",
    "summary",
]
