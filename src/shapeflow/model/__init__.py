"""Stage 1, the model: parameters and presets, the grid, coefficients varying in u and t, initial
conditions, and the shape-space right-hand side with its Jacobian (the physics).

Layers, lowest first: model < numerics < io < solve < analysis < sweep < viz < paper < cli;
a module imports only from its own layer or lower ones (checked by tests/test_layers.py).
"""
