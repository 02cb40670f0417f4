"""The rotation group SO(3) and the rigid-motion group SE(3): hat map, exponentials, log.

Layout (paper, SM "Reconstruction"): a rigid motion phi = [[1, 0], [r, R]] is stored as the
pair ``(R, r)``, R (..., 3, 3) with columns e1, e2, e3 (lab components) and r (..., 3); an
element [[0, 0], [v, hat(w)]] of the Lie algebra se(3) as the 6-vector ``xi = (v, w)``
(..., 6). ``hat(a)_ij = eps_ikj a_k``, so ``hat(a) @ b = a x b``. All functions broadcast
over leading axes.
"""

from __future__ import annotations

import math

import numpy as np

#: Below this angle [rad] the exponential's coefficients come from their Taylor series, whose
#: truncation after theta^18 leaves < 1e-19; above it the closed forms lose < 1e-15 to cancellation.
SERIES_ANGLE = 1.0

# Taylor coefficients in theta^2 of sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3: (-1)^k / (2k + m)!.
_SERIES = np.array([[(-1) ** k / math.factorial(2 * k + m) for k in range(10)] for m in (1, 2, 3)])


def hat(a: np.ndarray) -> np.ndarray:
    """The antisymmetric matrix (..., 3, 3) of a (..., 3): ``hat(a) @ b = a x b``."""
    a = np.asarray(a, dtype=float)
    out = np.zeros(a.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -a[..., 2], a[..., 1]
    out[..., 1, 0], out[..., 1, 2] = a[..., 2], -a[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -a[..., 1], a[..., 0]
    return out


def vee(A: np.ndarray) -> np.ndarray:
    """The vector (..., 3) of the antisymmetric part of A (..., 3, 3); inverse of :func:`hat`."""
    return 0.5 * np.stack([A[..., 2, 1] - A[..., 1, 2], A[..., 0, 2] - A[..., 2, 0], A[..., 1, 0] - A[..., 0, 1]], axis=-1)


def exp_coefficients(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3 at angles ``theta`` >= 0, accurate to
    round-off everywhere (series below :data:`SERIES_ANGLE`)."""
    theta = np.asarray(theta, dtype=float)
    small = theta < SERIES_ANGLE
    t = np.where(small, 1.0, theta)  # keeps the closed forms finite where the series is used
    closed = (np.sin(t) / t, (1.0 - np.cos(t)) / t**2, (t - np.sin(t)) / t**3)
    t2 = theta * theta
    return tuple(np.where(small, np.polynomial.polynomial.polyval(t2, c), f) for c, f in zip(_SERIES, closed))


def _rodrigues(w: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """I + A hat(w) + B hat(w)^2, with hat(w)^2 = w w^T - |w|^2 I."""
    W2 = w[..., :, None] * w[..., None, :] - np.einsum("...i,...i->...", w, w)[..., None, None] * np.eye(3)
    return np.eye(3) + A[..., None, None] * hat(w) + B[..., None, None] * W2


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrix exp(hat(w)) (..., 3, 3) of a rotation vector w (..., 3) [rad] (Rodrigues)."""
    w = np.asarray(w, dtype=float)
    A, B, _ = exp_coefficients(np.linalg.norm(w, axis=-1))
    return _rodrigues(w, A, B)


def se3_exp(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """exp of xi = (v, w) (..., 6) in se(3), as ``(R, r)``: R = exp(hat(w)) and
    r = (I + B hat(w) + C hat(w)^2) v, the closed form of the 4x4 matrix exponential."""
    xi = np.asarray(xi, dtype=float)
    v, w = xi[..., :3], xi[..., 3:]
    theta2 = np.einsum("...i,...i->...", w, w)
    A, B, C = exp_coefficients(np.sqrt(theta2))
    wv = np.einsum("...i,...i->...", w, v)
    r = v + B[..., None] * np.cross(w, v) + C[..., None] * (wv[..., None] * w - theta2[..., None] * v)
    return _rodrigues(w, A, B), r


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector w (..., 3) with exp(hat(w)) = R, for rotation angles |w| < pi
    (the axis loses accuracy as eps / (pi - |w|) towards pi)."""
    s = vee(R)  # sin(theta) n
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)  # cos(theta)
    theta = np.arctan2(np.linalg.norm(s, axis=-1), c)
    A, _, _ = exp_coefficients(theta)
    return s / A[..., None]


def bracket(xi: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """Lie bracket [xi, eta] = xi eta - eta xi in se(3), xi = (v, w), eta = (u, z) (..., 6):
    (w x u - z x v, w x z)."""
    v, w = xi[..., :3], xi[..., 3:]
    u, z = eta[..., :3], eta[..., 3:]
    return np.concatenate([np.cross(w, u) - np.cross(z, v), np.cross(w, z)], axis=-1)


def compose(R1: np.ndarray, r1: np.ndarray, R2: np.ndarray, r2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The product phi1 phi2 = (R1 R2, r1 + R1 r2) of two rigid motions."""
    return R1 @ R2, r1 + np.einsum("...ij,...j->...i", R1, r2)
