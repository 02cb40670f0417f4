"""shapeflow: shape-space dynamics of nonreciprocal active slender bodies.

Quick use::

    import shapeflow as sf
    ds = sf.simulate(sf.Params.preset("u-shape"), t_end=0.5)
    print(sf.summary(ds)["speed_mean"])
"""

from shapeflow._version import __version__
from shapeflow.analysis.summary import summary
from shapeflow.io.runfile import load, save
from shapeflow.model.grid import Grid
from shapeflow.model.params import PRESETS, ParameterError, Params
from shapeflow.numerics.stepping import SolverFailure, SolverSettings
from shapeflow.solve.simulate import simulate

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
