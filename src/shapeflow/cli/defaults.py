"""Defaults and ranges that the help texts show, mirrored from the numerical modules so that
``shapeflow --help`` and argument errors do not import them (tests/test_hardening.py checks
that every value here equals its source)."""

MIN_SIZE, MAX_SIZE = 8, 400  #: shapeflow.solve.stability.MIN_SIZE, MAX_SIZE (Galerkin basis sizes)
STABILITY_SIZE = 40  #: shapeflow.solve.stability.DEFAULT_SIZE
PROFILE_SIZE = 64  #: shapeflow.solve.stability_profiles.DEFAULT_SIZE
STEADY_SIZE = 32  #: shapeflow.solve.steady.DEFAULT_SIZE (Chebyshev intervals of the filament model)
SHAPES = ("u", "hairpin")  #: the keys of shapeflow.solve.steady.SHAPES
METHOD = "rodas5"  #: shapeflow.numerics.stepping.SolverSettings().method (the default time stepper)
