"""The rotation of the cross-section frame about e1, the symmetry of both rod models (transversely
isotropic stiffness and drag; the activities are covariant; docs/theory.md "Adjoint and symmetry
classes"): all frame components rotate about e1 together, and its generator is T a = e1 x a."""

from __future__ import annotations

import numpy as np


def e1_cross(a: np.ndarray) -> np.ndarray:
    """e1 x a = (0, -a3, a2) for vectors along the last axis (..., 3): the generator of rotations about e1."""
    out = np.zeros_like(a)
    out[..., 1], out[..., 2] = -a[..., 2], a[..., 1]
    return out


def symmetry_generator(y: np.ndarray) -> np.ndarray:
    """The tangent (6 (N-1),) of the rotation of the frame about e1 at the interior state y
    (:mod:`shapeflow.model.dynamics`): (w, Pi) -> (e1 x w, e1 x Pi) = (0, -w3, w2, 0, -Pi3, Pi2)
    at every node (an exact solution of the variational equation)."""
    return e1_cross(y.reshape(-1, 2, 3)).reshape(-1)
