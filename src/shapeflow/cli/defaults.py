"""Defaults and ranges that the help texts show, mirrored from the numerical modules so that
``shapeflow --help`` and argument errors do not import them (tests/test_hardening.py checks
that every value here equals its source), and the run lengths of ``run`` (T_END, PRESET_T_END)."""

MIN_SIZE, MAX_SIZE = 8, 400  #: shapeflow.solve.stability.MIN_SIZE, MAX_SIZE (Galerkin basis sizes)
STABILITY_SIZE = 40  #: shapeflow.solve.stability.DEFAULT_SIZE
PROFILE_SIZE = 64  #: shapeflow.solve.stability_profiles.DEFAULT_SIZE
STEADY_SIZE = 32  #: shapeflow.solve.steady.DEFAULT_SIZE (Chebyshev intervals of the filament model)
SHAPES = ("u", "hairpin")  #: the keys of shapeflow.solve.steady.SHAPES
METHOD = "rodas5"  #: shapeflow.numerics.stepping.SolverSettings().method (the default time stepper)
FIELDS_METHOD = "ros34pw2"  #: shapeflow.numerics.stepping.FIELDS_METHOD (the default with flow or gravity)
T_END = 0.5  #: the final time [T] of ``run`` without --t-end (the phase-diagram rule's)
#: The final time [T] of ``run --preset P`` without --t-end where T_END shows too little: the
#: column's buckling grows at ~3/T from a 1e-3 perturbation (docs/howto/ends-and-loads.md).
PRESET_T_END = {"column": 6.0}
