"""shapeflow: shape-space dynamics of nonreciprocal active slender bodies.

Quick use::

    import shapeflow as sf
    ds = sf.simulate(sf.Params.preset("u-shape"), t_end=0.5)
    print(sf.summary(ds)["speed_mean"])
"""

__version__ = "0.1.0"

from .grid import Grid  # noqa: E402
from .integrate import SolverFailure, SolverSettings  # noqa: E402
from .model import PRESETS, ParameterError, Params  # noqa: E402
from .simulate import simulate  # noqa: E402
from .analysis import summary  # noqa: E402
from .io import load, save  # noqa: E402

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
