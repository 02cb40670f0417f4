"""Stage 2, numerical methods that know no physics: block-tridiagonal LU, Rosenbrock steppers and
their settings and records, continuation, SE(3), interpolation."""
