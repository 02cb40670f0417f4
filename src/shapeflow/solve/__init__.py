"""Stage 4, solvers: time integration and the one-call API, steady shapes, linear stability, the
weakly nonlinear amplitude equation."""
