"""Reconstruction of the rod in physical space from its shape-space trajectory, and its rigid motion.

Kinematics (paper Eq. (1), SM "Reconstruction from shape space trajectory"): with
phi = [[1, 0], [r, R]] in SE(3), R = (e1 e2 e3) the directors in lab components,

    d(phi)/dt = phi V,  V = (v, Omega);      d(phi)/du = phi E,  E = (h, Pi),

all four fields in frame components. The pose phi(t_0, 0) is chosen by the user (default:
r = 0, R = identity). phi(t, 0) is stepped in time from V(t, 0), then phi(t, u) along u from
E(t, u) at every saved time. A supported end (docs/theory.md, "Ends and loads") is then held
where it starts, so that it cannot drift with the integration error (:func:`anchor`): a
clamped end keeps its pose phi(t_0, end), a hinged end its position; the left end is the
anchor when it is supported, else the right one. Schemes (same in t and u), on the given (possibly non-uniform)
grids x_0 < x_1 < ...:

- ``"lie-euler"`` (the paper's): phi_{k+1} = phi_k exp(A(x_k) dx_k), first order;
- ``"magnus4"``: phi_{k+1} = phi_k exp(dx/2 (A_1 + A_2) + sqrt(3)/12 dx^2 [A_1, A_2]) with
  A_1, A_2 at the Gauss points x_k + (1/2 -+ sqrt(3)/6) dx_k, fourth order. Along u, A at the
  Gauss points comes from local cubic (4-node Lagrange) interpolation of the node values;
  along t, from ``V0(t)``.

Observables: centre of mass (trajectory, velocity), end-to-end vector, the rigid motion
best fitting the rod over a time window, net displacement per period.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import xarray as xr
from scipy.interpolate import CubicSpline

from shapeflow.analysis import observables
from shapeflow.io.runfile import params_of
from shapeflow.model.grid import trapezoid_weights
from shapeflow.model.params import ParameterError
from shapeflow.numerics.interpolation import cubic_interpolation_matrix
from shapeflow.numerics.se3 import bracket, compose, se3_exp, so3_exp, so3_log

SCHEMES = ("magnus4", "lie-euler")

#: Gauss-Legendre points of [0, 1] (two-point rule).
GAUSS = (0.5 - np.sqrt(3.0) / 6.0, 0.5 + np.sqrt(3.0) / 6.0)

#: Weight of the directors against the centreline in the rigid fit, as a squared length in
#: units of (rod length)^2: 1/12, a straight rod's squared radius of gyration. Exact rigid
#: motions are recovered whatever its value; it makes the fit unique for a straight rod.
DIRECTOR_WEIGHT = 1.0 / 12.0

#: Rotation between two saved frames [rad] above which the fitted angular velocity may alias.
MAX_FRAME_ROTATION = 0.5 * np.pi

VelocityAtBase = Callable[[float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class Pose:
    """phi(t_0, 0): directors R (3, 3) (columns e1, e2, e3, lab components) and position r (3,) [L]."""

    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    r: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        R, r = np.asarray(self.R, dtype=float), np.asarray(self.r, dtype=float)
        if R.shape != (3, 3) or r.shape != (3,):
            raise ParameterError(f"pose needs R of shape (3, 3) and r of shape (3,); got {R.shape}, {r.shape}")
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(r))):
            raise ParameterError("pose R and r must be finite")
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-10 or np.linalg.det(R) < 0:
            raise ParameterError("pose R must be a rotation matrix (orthonormal, det +1)")
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "r", r)


class RigidMotion(NamedTuple):
    """Mean rigid motion over a time window: centre-of-mass velocity (3,) [L/T] and angular
    velocity (3,) [1/T], both in lab components."""

    velocity: np.ndarray
    angular_velocity: np.ndarray


# ----------------------------------------------------------------------------
# Lie-group integration
# ----------------------------------------------------------------------------


def _increments(x: np.ndarray, sample: Callable[[np.ndarray], np.ndarray], scheme: str) -> np.ndarray:
    """Lie-algebra steps xi_k, phi(x_{k+1}) = phi(x_k) exp(xi_k), for phi' = phi A(x) on the
    grid ``x`` (n,); ``sample(y)`` returns A as 6-vectors at the n - 1 points y, shape
    (..., n - 1, 6). Returns xi of the same shape."""
    step = np.diff(x)[:, None]
    if scheme == "lie-euler":
        return step * sample(x[:-1])
    A1, A2 = (sample(x[:-1] + c * step[:, 0]) for c in GAUSS)
    return 0.5 * step * (A1 + A2) + (np.sqrt(3.0) / 12.0) * step**2 * bracket(A1, A2)




def _accumulate(R0: np.ndarray, r0: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """phi_0 = (R0, r0) (..., 3, 3), (..., 3) and phi_{k+1} = phi_k exp(xi_k), xi (n, ..., 6):
    returns R (n + 1, ..., 3, 3), r (n + 1, ..., 3)."""
    dR, dr = se3_exp(xi)
    R = np.empty((xi.shape[0] + 1,) + np.shape(R0))
    r = np.empty((xi.shape[0] + 1,) + np.shape(r0))
    R[0], r[0] = R0, r0
    for k in range(xi.shape[0]):
        R[k + 1], r[k + 1] = compose(R[k], r[k], dR[k], dr[k])
    return R, r


def integrate_phi(
    t: np.ndarray,
    u: np.ndarray,
    h: np.ndarray,
    Pi: np.ndarray,
    V0: VelocityAtBase,
    scheme: str = "magnus4",
    pose: Pose | None = None,
    t_base: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """phi(t, u) from the strain fields and the velocity at u = 0.

    t (n_t,) [T], u (N+1,) [L]: increasing grids; h, Pi (n_t, N+1, 3): frame components at
    the nodes [1], [1/L]; V0(t) -> (v (3,) [L/T], Omega (3,) [1/T]) at u = 0, called at the
    step points of the scheme (with an array of times if it accepts one, returning (m, 3)
    each); pose: phi(t[0], 0) (default identity); t_base: extra times at which the motion of
    u = 0 is stepped between the saved ones (e.g. the solver's steps). Returns R
    (n_t, N+1, 3, 3) (columns e1, e2, e3) and r (n_t, N+1, 3) [L], lab components.
    """
    if scheme not in SCHEMES:
        raise ParameterError(f"reconstruction scheme {scheme!r}; allowed: {', '.join(SCHEMES)}")
    pose = Pose() if pose is None else pose

    def velocity(times: np.ndarray) -> np.ndarray:
        try:
            v, w = V0(times)
            if np.shape(v) == (times.size, 3) and np.shape(w) == (times.size, 3):
                return np.concatenate([v, w], axis=-1)
        except (TypeError, ValueError):
            pass
        return np.array([np.concatenate(V0(s)) for s in times]).reshape(-1, 6)

    steps = t if t_base is None else np.union1d(t, t_base[(t_base > t[0]) & (t_base < t[-1])])
    R_steps, r_steps = _accumulate(pose.R, pose.r, _increments(steps, velocity, scheme))
    saved = np.searchsorted(steps, t)
    return along_u(R_steps[saved], r_steps[saved], u, h, Pi, scheme)


def along_u(
    R_base: np.ndarray, r_base: np.ndarray, u: np.ndarray, h: np.ndarray, Pi: np.ndarray, scheme: str = "magnus4"
) -> tuple[np.ndarray, np.ndarray]:
    """phi(t, u) (R (n_t, N+1, 3, 3), r (n_t, N+1, 3)) from phi(t, 0) = (R_base (n_t, 3, 3), r_base
    (n_t, 3)) and the node fields h, Pi (n_t, N+1, 3) on the grid u (N+1,), by ``scheme``."""
    E = np.concatenate([h, Pi], axis=-1)

    def strain(points: np.ndarray) -> np.ndarray:
        return cubic_interpolation_matrix(u, points) @ E

    R, r = _accumulate(R_base, r_base, np.moveaxis(_increments(u, strain, scheme), 1, 0))
    return np.moveaxis(R, 0, 1), np.moveaxis(r, 0, 1)


def carried_pose(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray] | None:
    """The lab pose (R (n_t, 3, 3), columns e_i; r (n_t, 3)) of the first cell's midpoint that the
    solver carried with the state, or None: a run with a base frame (flows, gravity: ``base_theta``,
    ``base_r``) or a thermal run (``cell_frame``, rows e_i, and ``cell_position``, whose stored v,
    Omega are the drift at noisy states: stepping phi(t, 0) from them misses the noise)."""
    if "base_theta" in ds:
        return so3_exp(ds["base_theta"].values), ds["base_r"].values
    if "cell_frame" in ds and "cell_position" in ds:
        return np.swapaxes(ds["cell_frame"].transpose("t", "director", "xyz").values, 1, 2), ds["cell_position"].transpose("t", "xyz").values
    return None


def base_frame_pose(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    """phi(t, 0) (R (n_t, 3, 3), r (n_t, 3)) of a run that carries the first cell's midpoint pose
    (:func:`carried_pose`: flows, gravity, thermal runs): that pose moved back half a cell, by exp of
    the strain at the quarter point (second order, as the model's kernels)."""
    u = ds["u"].values
    dims = ("t", "u", "component")
    E = np.concatenate([ds["h"].transpose(*dims).values[:, :2], ds["Pi"].transpose(*dims).values[:, :2]], axis=-1)
    xi = (0.75 * E[:, 0] + 0.25 * E[:, 1]) * (0.5 * (u[1] - u[0]))
    dR, dr = se3_exp(xi)  # the half cell: phi(t, 0)^-1 phi(t, cell 0)
    Rc, rc = carried_pose(ds)
    R0 = Rc @ np.swapaxes(dR, -1, -2)
    return R0, rc - np.einsum("tij,tj->ti", R0, dr)


def anchor(R: np.ndarray, r: np.ndarray, left: str = "free", right: str = "free") -> tuple[np.ndarray, np.ndarray]:
    """R (n_t, N+1, 3, 3), r (n_t, N+1, 3) moved rigidly at each time so that the supported end
    stays where it is at the first time: the whole pose for a clamped end (phi <- phi(t_0, a)
    phi(t, a)^-1 phi), the position for a hinged one; a = u = 0 if ``left`` is not free, else
    u = L if ``right`` is not free; unchanged for a free-free rod."""
    kind, node = anchor_end(left, right)
    if kind == "free":
        return R, r
    offset = r - r[:, node, None]
    if kind == "hinged":
        return R, offset + r[0, node]
    Q = R[0, node] @ np.swapaxes(R[:, node], -1, -2)  # (n_t, 3, 3): the end's turn back to its first pose
    return np.einsum("tij,tujk->tuik", Q, R), np.einsum("tij,tuj->tui", Q, offset) + r[0, node]


def anchor_end(left: str, right: str) -> tuple[str, int]:
    """The end :func:`anchor` holds, as (its condition, its node index 0 or -1): the left end if it
    is not free, else the right one ("free" when both are)."""
    return (left, 0) if left != "free" else (right, -1)


def end_conditions(ds: xr.Dataset) -> tuple[str, str]:
    """(left, right) end conditions of a run (free, free for a dataset without its parameters)."""
    if "config_json" not in ds.attrs:
        return "free", "free"
    params = params_of(ds)
    return params.left, params.right


# ----------------------------------------------------------------------------
# Datasets
# ----------------------------------------------------------------------------


def velocity_spline(ds: xr.Dataset) -> VelocityAtBase:
    """V0(t) -> (v, Omega) at u = 0: not-a-knot cubic spline through the solver's step record
    (``t_step``, ``v_base``, ``Omega_base``: every accepted step), or, for files without it,
    through the saved frames."""
    if "t_step" in ds.coords:
        t = ds["t_step"].values
        V = np.concatenate([ds["v_base"].values, ds["Omega_base"].values], axis=-1)
    else:
        t = ds["t"].values
        V = np.concatenate([ds["v"].isel(u=0).values, ds["Omega"].isel(u=0).values], axis=-1)
    spline = CubicSpline(t, V, axis=0)

    def V0(t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value = spline(t)
        return value[..., :3], value[..., 3:]

    return V0


def reconstruct_dataset(
    ds: xr.Dataset, scheme: str = "magnus4", pose: Pose | None = None, V0: VelocityAtBase | None = None
) -> xr.Dataset:
    """``ds`` with the rod in physical space added: ``r`` (t, u, xyz) [L] and ``frames``
    (t, u, director, xyz) (frames[..., i - 1, :] = e_i), lab components.

    scheme: "magnus4" (default, 4th order in t and u) or "lie-euler" (the paper's, 1st order);
    pose: phi at the first saved time and u = 0 (default r = 0, identity frame);
    V0(t) -> (v (3,), Omega (3,)) at u = 0. By default V0 is :func:`velocity_spline`: a cubic
    spline through the solver's record of every accepted step, and the motion of u = 0 is
    stepped at those steps, so the motion between saved frames (the initial fast relaxation
    included) is resolved at the solver's own resolution. A clamped or hinged end of the run
    is held where it starts (:func:`anchor`; attribute ``reconstruction_anchor``). A run that
    carries the first cell's lab pose (:func:`carried_pose`: flows, gravity, thermal runs) is
    built along u from that pose at every frame instead, unless ``pose`` or ``V0`` is given.
    Needs at least two saved times.
    """
    if ds.sizes["t"] < 2:
        raise ParameterError("reconstruction needs at least two saved times")
    dims = ("t", "u", "component")
    if carried_pose(ds) is not None and pose is None and V0 is None:  # the solver's own lab pose
        R, r = along_u(*base_frame_pose(ds), ds["u"].values, ds["h"].transpose(*dims).values, ds["Pi"].transpose(*dims).values, scheme)
        out = _with_rod(ds, R, r)
        which = "the state's base frame (first cell)" if "base_theta" in ds else "the thermal run's carried pose (first cell)"
        out.attrs.update(reconstruction_scheme=scheme, reconstruction_V0=which, reconstruction_anchor="none")
        return out
    pose = Pose() if pose is None else pose
    R, r = integrate_phi(
        ds["t"].values,
        ds["u"].values,
        ds["h"].transpose(*dims).values,
        ds["Pi"].transpose(*dims).values,
        velocity_spline(ds) if V0 is None else V0,
        scheme,
        pose,
        t_base=ds["t_step"].values if "t_step" in ds.coords else None,
    )
    left, right = end_conditions(ds)
    R, r = anchor(R, r, left, right)
    kind, node = anchor_end(left, right)
    out = _with_rod(ds, R, r)
    out.attrs.update(
        reconstruction_scheme=scheme,
        reconstruction_V0="user" if V0 is not None else "cubic spline of saved v, Omega at u = 0",
        reconstruction_pose_R=pose.R.ravel().tolist(),
        reconstruction_pose_r=pose.r.tolist(),
        reconstruction_anchor="none" if kind == "free" else f"u = {'0' if node == 0 else 'L'} ({kind})",
    )
    return out


def _with_rod(ds: xr.Dataset, R: np.ndarray, r: np.ndarray) -> xr.Dataset:
    """ds with ``r`` (t, u, xyz) and ``frames`` (t, u, director, xyz) from R, r of :func:`along_u`."""
    return ds.assign_coords(xyz=["x", "y", "z"], director=[1, 2, 3]).assign(
        r=(("t", "u", "xyz"), r, {"long_name": "centreline r (lab components)", "units": "L"}),
        frames=(("t", "u", "director", "xyz"), np.swapaxes(R, -1, -2), {"long_name": "directors e_i (lab components)", "units": "1"}),
    )


# ----------------------------------------------------------------------------
# Observables (need ``r`` and ``frames``: see :func:`reconstruct_dataset`)
# ----------------------------------------------------------------------------


def _mass_weights(u: np.ndarray) -> np.ndarray:
    """Weights (N+1,) of the uniform mass per unit u, summing to 1 (the trapezoidal rule)."""
    w = trapezoid_weights(u)
    return w / w.sum()


def centre_of_mass(ds: xr.Dataset) -> xr.DataArray:
    """Centre of mass (t, xyz) [L]: the mass-weighted mean of r over the rod."""
    w = _mass_weights(ds["u"].values)
    return xr.DataArray(np.einsum("u,tux->tx", w, ds["r"].transpose("t", "u", "xyz").values), coords={"t": ds["t"], "xyz": ds["xyz"]})


def centre_of_mass_velocity(ds: xr.Dataset) -> xr.DataArray:
    """Centre-of-mass velocity (t, xyz) [L/T]: second-order differences over the saved times."""
    X = centre_of_mass(ds)
    return X.copy(data=np.gradient(X.values, ds["t"].values, axis=0, edge_order=2))


def end_to_end(ds: xr.Dataset) -> xr.DataArray:
    """End-to-end vector r(t, L) - r(t, 0) (t, xyz) [L]."""
    r = ds["r"]
    return r.isel(u=-1, drop=True) - r.isel(u=0, drop=True)


def _last_frames(ds: xr.Dataset) -> slice:
    """The saved frames in the last 10% of the run (at least two)."""
    start = observables.window(ds).start
    return slice(max(0, min(start, ds.sizes["t"] - 2)), None)


def rigid_motion(ds: xr.Dataset, window: slice | None = None) -> RigidMotion:
    """The rigid motion best fitting the rod over the saved times ``window`` (index slice;
    default: last 10% of the run): the mean centre-of-mass velocity, and the mean lab angular
    velocity of the rotations that best map each saved configuration onto the next (weighted
    Kabsch fit of centreline and directors, :data:`DIRECTOR_WEIGHT`). Warns when a rotation
    between frames exceeds :data:`MAX_FRAME_ROTATION` (output too sparse to resolve it)."""
    sel = ds.isel(t=_last_frames(ds) if window is None else window)
    t, u = sel["t"].values, sel["u"].values
    if t.size < 2:
        raise ParameterError("the rigid-motion fit needs at least two saved times")
    w = _mass_weights(u)
    r = sel["r"].transpose("t", "u", "xyz").values
    e = sel["frames"].transpose("t", "u", "director", "xyz").values
    c = np.einsum("u,tux->tx", w, r)
    d = r - c[:, None]
    ell2 = DIRECTOR_WEIGHT * (u[-1] - u[0]) ** 2
    H = np.einsum("u,kum,kun->kmn", w, d[:-1], d[1:]) + ell2 * np.einsum("u,kuim,kuin->kmn", w, e[:-1], e[1:])
    U, _, Vt = np.linalg.svd(H)
    flip = np.ones(U.shape[:-1])
    flip[:, -1] = np.sign(np.linalg.det(U @ Vt))
    Q = np.swapaxes(Vt, -1, -2) @ (flip[..., None] * np.swapaxes(U, -1, -2))
    dtheta = so3_log(Q)
    if np.linalg.norm(dtheta, axis=-1).max(initial=0.0) > MAX_FRAME_ROTATION:
        warnings.warn("the rod turns more than pi/2 between saved frames: the angular velocity may alias", stacklevel=2)
    duration = t[-1] - t[0]
    return RigidMotion((c[-1] - c[0]) / duration, dtheta.sum(axis=0) / duration)


def _kabsch(w: np.ndarray, x: np.ndarray, e: np.ndarray, y: np.ndarray, f: np.ndarray, ell2: float) -> np.ndarray:
    """The rotation Q (3, 3) best mapping the centred centreline x (u, 3) and directors e (u, 3, 3)
    onto y, f (weights w (u,), directors weighted by ell2)."""
    H = np.einsum("u,um,un->mn", w, x - w @ x, y - w @ y) + ell2 * np.einsum("u,uim,uin->mn", w, e, f)
    U, _, Vt = np.linalg.svd(H)
    flip = np.array([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return Vt.T @ (flip[:, None] * U.T)


def stepped_rigid_motion(ds: xr.Dataset, window: slice | None = None) -> RigidMotion:
    """The mean rigid motion over the saved times ``window`` (default: last 10% of the run) from
    the solver's step record, whatever the output schedule: the centre-of-mass velocity from
    the first and last frames (their base poses stepped at every solver step), and the mean lab
    angular velocity as the rotation of the base frame summed over the steps (exact per step:
    R_{j+1} = R_j exp(xi_j) turns the lab by R_j xi_j) plus the change of the rod's orientation
    relative to its base between the two frames (weighted Kabsch fit as in
    :func:`rigid_motion`). Needs ``r``, ``frames`` and the step record (``t_step``)."""
    sel = ds.isel(t=_last_frames(ds) if window is None else window)
    t, u = sel["t"].values, sel["u"].values
    if t.size < 2 or "t_step" not in ds.coords:
        raise ParameterError("the stepped rigid-motion fit needs two saved times and the step record (t_step)")
    t_step = ds["t_step"].values
    steps = np.union1d(t, t_step[(t_step > t[0]) & (t_step < t[-1])])
    V0 = velocity_spline(ds)
    xi = _increments(steps, lambda x: np.concatenate(V0(x), axis=-1), "magnus4")
    r = sel["r"].transpose("t", "u", "xyz").values[[0, -1]]
    e = sel["frames"].transpose("t", "u", "director", "xyz").values[[0, -1]]
    R_steps, _ = _accumulate(e[0, 0].T, r[0, 0], xi)  # directors as columns: e[..., i, :] = e_i
    turned = np.einsum("kij,kj->i", R_steps[:-1], xi[:, 3:])
    base = (e[:, 0].swapaxes(-1, -2), r[:, 0])
    body = [np.einsum("ji,uj->ui", base[0][k], r[k] - base[1][k]) for k in (0, 1)]
    frames_body = [np.einsum("ji,ukj->uki", base[0][k], e[k]) for k in (0, 1)]
    w = _mass_weights(u)
    P = _kabsch(w, body[0], frames_body[0], body[1], frames_body[1], DIRECTOR_WEIGHT * (u[-1] - u[0]) ** 2)
    turned = turned + so3_log(base[0][1] @ P @ base[0][1].T)
    c = np.einsum("u,kux->kx", w, r)
    duration = t[-1] - t[0]
    return RigidMotion((c[1] - c[0]) / duration, turned / duration)


def displacement_per_period(ds: xr.Dataset, period: float) -> np.ndarray:
    """Net centre-of-mass displacement (3,) [L] over the last ``period`` [T] of the run, for a
    periodic gait (centre of mass interpolated in t by a cubic spline)."""
    t = ds["t"].values
    if not (np.isfinite(period) and 0 < period <= t[-1] - t[0]):
        raise ParameterError(f"period={period} must be in (0, {t[-1] - t[0]}] (the run's duration)")
    X = CubicSpline(t, centre_of_mass(ds).values, axis=0)
    return X(t[-1]) - X(t[-1] - period)


def reconstruction_summary(ds: xr.Dataset, window: slice | None = None) -> dict[str, object]:
    """Rigid-motion observables over the saved times ``window`` (default: the last 10% of the
    run), reconstructing with "magnus4" if ``ds`` has no ``r``, from the step record where the
    file has one (:func:`stepped_rigid_motion`; else :func:`rigid_motion`): ``com_speed`` [L/T] and
    ``com_velocity``, ``rotation_rate`` [1/T] and ``angular_velocity`` (lab) of the best rigid
    fit, and the final ``end_to_end_distance`` [L]."""
    if "r" not in ds:
        ds = reconstruct_dataset(ds)
    motion = stepped_rigid_motion(ds, window) if "t_step" in ds.coords else rigid_motion(ds, window)
    return {
        "com_speed": float(np.linalg.norm(motion.velocity)),
        "com_velocity": motion.velocity.tolist(),
        "rotation_rate": float(np.linalg.norm(motion.angular_velocity)),
        "angular_velocity": motion.angular_velocity.tolist(),
        "end_to_end_distance": end_to_end_distance(ds),
    }


def end_to_end_distance(ds: xr.Dataset) -> float:
    """|r(L) - r(0)| [L] at the last saved time, from the shape alone (built along u from the origin
    by the file's reconstruction scheme): the difference of the lab positions ``r`` cancels
    catastrophically once the rod is far from the origin (a planar extension carries it to 1e32 L,
    where float64 resolves no length at all)."""
    dims = ("t", "u", "component")
    last = ds.isel(t=[-1])
    scheme = str(ds.attrs.get("reconstruction_scheme", "magnus4"))
    _, r = along_u(np.eye(3)[None], np.zeros((1, 3)), ds["u"].values, last["h"].transpose(*dims).values, last["Pi"].transpose(*dims).values, scheme)
    return float(np.linalg.norm(r[0, -1] - r[0, 0]))
