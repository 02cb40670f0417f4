"""Reconstruction in physical space: SE(3) maps, orders of the schemes, agreement with the
shape-space velocities of simulated runs, invariance under rigid motions, the CLI command.

Analytic cases ("manufactured" rods): a helix of curvature kappa and torsion tau (the circle
is tau = 0), parametrised by s(u) (not arclength) and with its directors twisted about the
tangent by psi(u, t), carried by a rigid motion g(t) = (Rz(a) Rx(b), p). In closed form

    r(t, u) = p + Rz(a) Rx(b) r_helix(s(u)),   R(t, u) = Rz(a) Rx(b) R_helix(s(u)) Rx(psi),

whence the frame-component fields h = R^T r', hat(Pi) = R^T R', v = R^T dr/dt,
hat(Omega) = R^T dR/dt given below.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from decimal import Decimal, getcontext

import numpy as np
import pytest
import typer
import xarray as xr
from scipy.linalg import expm
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

import shapeflow as sf
from shapeflow.analysis import observables
from shapeflow.analysis.reconstruct import (
    SCHEMES,
    Pose,
    centre_of_mass,
    centre_of_mass_velocity,
    displacement_per_period,
    end_to_end,
    reconstruct_dataset,
    reconstruction_summary,
    rigid_motion,
)
from shapeflow.cli.reconstruct import register
from shapeflow.numerics import se3

EXPECTED_ORDER = {"lie-euler": 1.0, "magnus4": 4.0}
ORDER_TOLERANCE = 0.3


# ----------------------------------------------------------------------------
# Analytic rods
# ----------------------------------------------------------------------------


def rot_x(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([one, zero, zero], -1), np.stack([zero, c, -s], -1), np.stack([zero, s, c], -1)], -2)


def rot_z(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], -2)


def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", A, x)


def transpose(A: np.ndarray) -> np.ndarray:
    return np.swapaxes(A, -1, -2)


@dataclass(frozen=True)
class Motion:
    """g(t) = (Rz(a(t)) Rx(b(t)), p(t)) with its time derivatives."""

    a: Callable[[np.ndarray], np.ndarray]
    da: Callable[[np.ndarray], np.ndarray]
    b: Callable[[np.ndarray], np.ndarray]
    db: Callable[[np.ndarray], np.ndarray]
    p: Callable[[np.ndarray], np.ndarray]
    dp: Callable[[np.ndarray], np.ndarray]

    def rotation(self, t: np.ndarray) -> np.ndarray:
        return rot_z(self.a(t)) @ rot_x(self.b(t))

    def body_velocity(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """g^{-1} dg/dt: (R^T dp/dt, Omega) with hat(Omega) = R^T dR/dt = hat(da Rx(b)^T e3 + db e1)."""
        b, da = self.b(t), self.da(t)
        Omega = np.stack([self.db(t), da * np.sin(b), da * np.cos(b)], -1)
        return matvec(transpose(self.rotation(t)), self.dp(t)), Omega


@dataclass(frozen=True)
class Rod:
    """A helix (kappa, tau) of length L, parametrised by s(u) = u + c L/(2 pi) sin(2 pi u/L),
    twisted by psi(u, t) = A sin(pi u/L) (1 + sin(3 t)/2), moved by ``motion``."""

    kappa: float
    tau: float
    motion: Motion
    c: float = 0.0
    A: float = 0.0
    L: float = 1.0

    def s(self, u):
        return u + self.c * self.L / (2 * np.pi) * np.sin(2 * np.pi * u / self.L)

    def ds(self, u):
        return 1.0 + self.c * np.cos(2 * np.pi * u / self.L)

    def psi(self, t, u):
        return self.A * np.sin(np.pi * u / self.L) * (1.0 + 0.5 * np.sin(3 * t))

    def dpsi_du(self, t, u):
        return self.A * np.pi / self.L * np.cos(np.pi * u / self.L) * (1.0 + 0.5 * np.sin(3 * t))

    def dpsi_dt(self, t, u):
        return self.A * np.sin(np.pi * u / self.L) * 1.5 * np.cos(3 * t)

    @property
    def Pi0(self) -> np.ndarray:
        return np.array([self.tau, 0.0, self.kappa])

    def helix(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frenet frame (rotation by sigma about the Darboux vector) and centreline at arclength sigma."""
        w = np.hypot(self.kappa, self.tau)
        theta = w * sigma
        R = Rotation.from_rotvec(sigma.reshape(-1, 1) * self.Pi0).as_matrix().reshape(sigma.shape + (3, 3))
        r = np.stack(
            [
                self.kappa**2 * np.sin(theta) / w**3 + self.tau**2 * sigma / w**2,
                self.kappa * (1.0 - np.cos(theta)) / w**2,
                self.tau * self.kappa / w**2 * (sigma - np.sin(theta) / w),
            ],
            -1,
        )
        return R, r

    def shape(self, t: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """phi_s(t, u) = (R_helix(s) Rx(psi), r_helix(s)), (n_t, n_u, 3, 3) and (n_t, n_u, 3)."""
        R_h, r_h = self.helix(self.s(u))
        R = R_h[None] @ rot_x(self.psi(t[:, None], u[None]))
        return R, np.broadcast_to(r_h, R.shape[:-1])

    def exact(self, t: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """phi(t, u) = g(t) phi_s(t, u) in closed form."""
        R_s, r_s = self.shape(t, u)
        Rg = self.motion.rotation(t)[:, None]
        return Rg @ R_s, self.motion.p(t)[:, None] + matvec(Rg, r_s)

    def dataset(self, t: np.ndarray, u: np.ndarray) -> xr.Dataset:
        """The shape-space trajectory (frame components) in the solver's layout."""
        T, U = t[:, None], u[None]
        R_s, r_s = self.shape(t, u)
        e1 = np.array([1.0, 0.0, 0.0])
        h = self.ds(U)[..., None] * e1 * np.ones_like(T)[..., None]
        Pi = self.dpsi_du(T, U)[..., None] * e1 + self.ds(U)[..., None] * matvec(transpose(rot_x(self.psi(T, U))), self.Pi0)
        v_g, Omega_g = self.motion.body_velocity(t)
        v = matvec(transpose(R_s), v_g[:, None] + np.cross(Omega_g[:, None], r_s))
        Omega = matvec(transpose(R_s), Omega_g[:, None]) + self.dpsi_dt(T, U)[..., None] * e1
        dims = ("t", "u", "component")
        return xr.Dataset(
            {"h": (dims, h), "Pi": (dims, Pi), "v": (dims, v), "Omega": (dims, Omega), "kappa": (("t", "u"), np.hypot(Pi[..., 1], Pi[..., 2]))},
            coords={"t": t, "u": u, "component": [1, 2, 3]},
            attrs={"param_L": self.L},
        )

    def V0(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The exact velocity at u = 0 (stands in for the solver's dense output)."""
        v, Omega = self.motion.body_velocity(np.array([t]))
        return v[0], Omega[0]


SCREW = Motion(
    a=lambda t: 1.3 * t + 0.4 * np.sin(2 * t),
    da=lambda t: 1.3 + 0.8 * np.cos(2 * t),
    b=lambda t: 0.9 * np.sin(1.5 * t),
    db=lambda t: 1.35 * np.cos(1.5 * t),
    p=lambda t: np.stack([0.5 * t, np.sin(t), 0.3 * t**2], -1),
    dp=lambda t: np.stack([0.5 + 0 * t, np.cos(t), 0.6 * t], -1),
)
SPEED, PERIOD = 2.0, 0.35  # circle gliding along x with a wobble of this period
WOBBLE = 2 * np.pi / PERIOD
GLIDE = Motion(
    a=lambda t: 0.3 * np.sin(WOBBLE * t),
    da=lambda t: 0.3 * WOBBLE * np.cos(WOBBLE * t),
    b=lambda t: 0 * t,
    db=lambda t: 0 * t,
    p=lambda t: np.stack([SPEED * t, 0.1 * np.sin(WOBBLE * t), 0 * t], -1),
    dp=lambda t: np.stack([SPEED + 0 * t, 0.1 * WOBBLE * np.cos(WOBBLE * t), 0 * t], -1),
)
CASES = {
    "helix": Rod(kappa=5.0, tau=3.0, motion=SCREW, c=0.3, A=1.5),
    "circle": Rod(kappa=2 * np.pi, tau=0.0, motion=GLIDE, c=0.3, A=1.5),
}


def pose_error(R: np.ndarray, r: np.ndarray, R_ref: np.ndarray, r_ref: np.ndarray) -> float:
    return max(np.abs(R - R_ref).max(), np.abs(r - r_ref).max())


def relative_to_base(R: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """phi(t, 0)^{-1} phi(t, u): the shape, free of the time integration's error."""
    RbT = transpose(R[:, :1])
    return RbT @ R, matvec(RbT, r - r[:, :1])


def reconstructed(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    return transpose(ds["frames"].values), ds["r"].values


def observed_order(steps: list[float], errors: list[float]) -> float:
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


def times(n_steps: int, t_end: float = 1.0) -> np.ndarray:
    return np.linspace(0.0, t_end, n_steps + 1)


# ----------------------------------------------------------------------------
# SE(3)
# ----------------------------------------------------------------------------


def test_hat_is_the_cross_product():
    a, b = np.random.default_rng(0).normal(size=(2, 50, 3))
    np.testing.assert_allclose(matvec(se3.hat(a), b), np.cross(a, b), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(se3.vee(se3.hat(a)), a)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-6, 1e-3, 0.1, 0.999, 1.0, 1.001, 2.0, 3.1])
def test_se3_exp_matches_matrix_exponential_and_log_inverts_it(angle):
    rng = np.random.default_rng(1)
    axis = rng.normal(size=3)
    xi = np.concatenate([rng.normal(size=3), angle * axis / np.linalg.norm(axis)])
    M = np.zeros((4, 4))
    M[1:, 0], M[1:, 1:] = xi[:3], se3.hat(xi[3:])
    ref = expm(M)
    R, r = se3.se3_exp(xi)
    assert pose_error(R, r, ref[1:, 1:], ref[1:, 0]) < 5e-15
    np.testing.assert_allclose(se3.so3_exp(xi[3:]), R, rtol=0, atol=1e-15)
    np.testing.assert_allclose(se3.so3_log(R), xi[3:], rtol=0, atol=1e-14)


def _sin_cos(x: Decimal) -> tuple[Decimal, Decimal]:
    """sin, cos in 50-digit decimal arithmetic (Taylor series summed to convergence)."""
    s, c, term, k = Decimal(0), Decimal(0), Decimal(1), 0  # term = x^k / k!
    while term > Decimal(10) ** -60:
        signed = -term if (k // 2) % 2 else term
        if k % 2:
            s += signed
        else:
            c += signed
        k += 1
        term *= x / k
    return s, c


def test_exp_coefficients_are_accurate_near_zero_angle():
    getcontext().prec = 50
    worst = 0.0
    for theta in np.geomspace(1e-7, 3.0, 60):
        x = Decimal(float(theta))
        s, c = _sin_cos(x)
        ref = (s / x, (1 - c) / x**2, (x - s) / x**3)
        got = se3.exp_coefficients(np.array(theta))
        worst = max(worst, *(abs(float(g) / float(f) - 1.0) for g, f in zip(got, ref)))
    assert worst < 1e-15


# ----------------------------------------------------------------------------
# Orders of the schemes on analytic rods
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("scheme", SCHEMES)
def test_constant_strain_helix_is_exact(scheme):
    """h = e1, Pi = (tau, 0, kappa) constant: every exponential step is exact, r' = R h to round-off."""
    rod = Rod(kappa=5.0, tau=3.0, motion=SCREW)
    t, u = times(4), sf.Grid(8).u
    R, r = relative_to_base(*reconstructed(reconstruct_dataset(rod.dataset(t, u), scheme, V0=rod.V0)))
    assert pose_error(R, r, *rod.shape(t, u)) < 1e-13


@pytest.mark.parametrize("spacing", ["uniform", "clustered"])
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("scheme", SCHEMES)
def test_order_in_u(scheme, case, spacing):
    """r' = R h and R' = R hat(Pi) hold to the scheme's order in du (measured at 4 resolutions)."""
    rod, t = CASES[case], times(3)
    steps, errors = [], []
    for n in (16, 32, 64, 128):
        grid = sf.Grid(n, spacing=spacing)
        out = reconstruct_dataset(rod.dataset(t, grid.u), scheme, V0=rod.V0)
        steps.append(grid.dm.max())
        errors.append(pose_error(*relative_to_base(*reconstructed(out)), *rod.shape(t, grid.u)))
    assert observed_order(steps, errors) == pytest.approx(EXPECTED_ORDER[scheme], abs=ORDER_TOLERANCE), errors


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("scheme", SCHEMES)
def test_order_in_t(scheme, case):
    """phi(t, 0) converges at the scheme's order in dt, with the exact V(t, 0) (as from the
    solver's dense output) and with the default spline of the saved frames. Integrating the
    spline superconverges (~dt^5 from the interior) before its end conditions' dt^4 dominate,
    so with it the order is asserted from below."""
    rod, u = CASES[case], sf.Grid(8).u
    steps, errors = [], {"exact": [], "spline": []}
    for n in (16, 32, 64, 128):
        t = times(n)
        steps.append(t[1] - t[0])
        R_ref, r_ref = rod.exact(t, u)
        for V0, err in errors.items():
            R, r = reconstructed(reconstruct_dataset(rod.dataset(t, u), scheme, V0=rod.V0 if V0 == "exact" else None))
            err.append(pose_error(R[:, 0], r[:, 0], R_ref[:, 0], r_ref[:, 0]))
    assert observed_order(steps, errors["exact"]) == pytest.approx(EXPECTED_ORDER[scheme], abs=ORDER_TOLERANCE), errors
    assert observed_order(steps, errors["spline"]) > EXPECTED_ORDER[scheme] - ORDER_TOLERANCE, errors


def test_pose_sets_phi_at_the_first_time_and_u_zero():
    rod = CASES["helix"]
    t, u = times(32), sf.Grid(32).u
    g0 = Pose(R=rod.motion.rotation(t[:1])[0], r=rod.motion.p(t[:1])[0])
    out = reconstruct_dataset(rod.dataset(t, u), pose=g0, V0=rod.V0)
    R, r = reconstructed(out)
    assert pose_error(R[0, 0], r[0, 0], g0.R, g0.r) == 0.0
    assert pose_error(R, r, *rod.exact(t, u)) < 1e-3
    assert out.attrs["reconstruction_scheme"] == "magnus4"
    with pytest.raises(sf.ParameterError):
        Pose(R=2 * np.eye(3))
    with pytest.raises(sf.ParameterError):
        reconstruct_dataset(rod.dataset(t, u), scheme="rk4")


def mass_mean(u: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Trapezoidal mean over u of r (t, u, 3): the centre of mass of a uniform mass per unit u."""
    return np.trapezoid(r, u, axis=1) / (u[-1] - u[0])


@pytest.mark.parametrize("case", CASES)
def test_centre_of_mass_and_end_to_end(case):
    rod = CASES[case]
    t, u = times(140), sf.Grid(128).u
    out = reconstruct_dataset(rod.dataset(t, u), V0=rod.V0)
    r_ref = rod.exact(t, u)[1]
    np.testing.assert_allclose(centre_of_mass(out).values, mass_mean(u, r_ref), rtol=0, atol=1e-6)
    np.testing.assert_allclose(end_to_end(out).values, r_ref[:, -1] - r_ref[:, 0], rtol=0, atol=1e-6)


def test_displacement_per_period_of_the_gliding_circle():
    rod = CASES["circle"]
    t, u = times(140), sf.Grid(64).u
    out = reconstruct_dataset(rod.dataset(t, u), V0=rod.V0)
    com = mass_mean(u, rod.exact(np.array([t[-1] - PERIOD, t[-1]]), u)[1])
    expected = com[1] - com[0]
    np.testing.assert_allclose(displacement_per_period(out, PERIOD), expected, rtol=0, atol=1e-5 * np.linalg.norm(expected))


# ----------------------------------------------------------------------------
# Simulated runs: independent routes agree
# ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def u_shape():
    """alpha = 50 to t = 0.5 (translating U-shape from t ~ 0.1), N = 100."""
    return sf.simulate(sf.Params.preset("u-shape"), t_end=0.5, n_out=100)


@pytest.fixture(scope="module")
def hairpin():
    """delta = 10 to t = 0.12 (rigidly rotating hairpin from t ~ 0.06), N = 100; frames every
    2e-4 so the rod turns < pi/2 between them (|Omega| ~ 2e3)."""
    return sf.simulate(sf.Params.preset("hairpin"), t_end=0.12, n_out=600)


def shape_space_mean(ds: xr.Dataset, name: str) -> float:
    """Mean over the rod and the last 10% of the run of |v| or |Omega| (frame components)."""
    window = ds.isel(t=observables.window(ds))
    return float(np.linalg.norm(window[name].values, axis=-1).mean())


def lab_mean(ds: xr.Dataset, name: str) -> np.ndarray:
    """Mean over the rod and the last 10% of the run of the lab vector sum_i v_i e_i (or Omega)."""
    window = ds.isel(t=observables.window(ds))
    return np.einsum("tui,tuix->x", window[name].values, window["frames"].values) / window["frames"][..., 0, 0].size


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("run", ["u_shape", "hairpin"])
def test_frames_stay_orthonormal(run, scheme, request):
    F = reconstruct_dataset(request.getfixturevalue(run), scheme)["frames"].values
    assert np.abs(F @ transpose(F) - np.eye(3)).max() < 1e-12
    assert np.abs(np.linalg.det(F) - 1.0).max() < 1e-12


@pytest.mark.parametrize("scheme", SCHEMES)
def test_u_shape_centre_of_mass_moves_at_the_shape_space_speed(u_shape, scheme):
    out = reconstruct_dataset(u_shape, scheme)
    summary = reconstruction_summary(out)
    speed = shape_space_mean(u_shape, "v")
    assert summary["com_speed"] == pytest.approx(speed, rel=2e-3)
    assert np.linalg.norm(centre_of_mass_velocity(out).values[-1]) == pytest.approx(speed, rel=2e-3)
    assert summary["rotation_rate"] * u_shape.attrs["param_L"] < 1e-6 * speed


@pytest.mark.parametrize("scheme", SCHEMES)
def test_hairpin_rotates_at_the_shape_space_rate_about_a_fixed_centre_of_mass(hairpin, scheme):
    out = reconstruct_dataset(hairpin, scheme)
    summary = reconstruction_summary(out)
    rate = shape_space_mean(hairpin, "Omega")
    assert summary["rotation_rate"] == pytest.approx(rate, rel=2e-3)
    assert summary["com_speed"] < 1e-3 * rate * hairpin.attrs["param_L"]


@pytest.mark.parametrize(("run", "name", "key"), [("u_shape", "v", "com_velocity"), ("hairpin", "Omega", "angular_velocity")])
def test_fitted_lab_velocities_point_along_the_shape_space_ones(run, name, key, request):
    """Rigid motion: sum_i v_i e_i (U-shape) and sum_i Omega_i e_i (hairpin) are the same lab
    vector all along the rod, and equal the fit's. (Magnus only: Lie-Euler's frames are first
    order along the rod, off by ~0.5% at du = 0.01.)"""
    out = reconstruct_dataset(request.getfixturevalue(run), "magnus4")
    np.testing.assert_allclose(reconstruction_summary(out)[key], lab_mean(out, name), rtol=0, atol=2e-3 * shape_space_mean(out, name))


def test_summary_reconstructs_when_needed(u_shape):
    assert reconstruction_summary(u_shape) == reconstruction_summary(reconstruct_dataset(u_shape))


@pytest.mark.parametrize("scheme", SCHEMES)
def test_rigid_motion_of_the_pose_moves_everything_rigidly(hairpin, scheme):
    Q = Rotation.random(random_state=3).as_matrix()
    b = np.array([0.3, -1.2, 2.0])
    ref = reconstruct_dataset(hairpin, scheme)
    moved = reconstruct_dataset(hairpin, scheme, pose=Pose(R=Q, r=b))
    np.testing.assert_allclose(moved["r"].values, matvec(Q, ref["r"].values) + b, rtol=0, atol=1e-12)
    np.testing.assert_allclose(moved["frames"].values, ref["frames"].values @ Q.T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(centre_of_mass(moved).values, matvec(Q, centre_of_mass(ref).values) + b, rtol=0, atol=1e-12)
    s_ref, s_moved = reconstruction_summary(ref), reconstruction_summary(moved)
    for key in ("com_speed", "rotation_rate", "end_to_end_distance"):
        assert s_moved[key] == pytest.approx(s_ref[key], rel=1e-9)
    m_ref, m_moved = rigid_motion(ref), rigid_motion(moved)
    np.testing.assert_allclose(m_moved.angular_velocity, Q @ m_ref.angular_velocity, rtol=1e-9)
    np.testing.assert_allclose(m_moved.velocity, Q @ m_ref.velocity, rtol=0, atol=1e-9 * s_ref["rotation_rate"])


# ----------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------


@pytest.fixture()
def cli():
    app = typer.Typer()
    app.callback()(lambda: None)
    register(app)
    return lambda *args: CliRunner().invoke(app, ["reconstruct", *map(str, args)])


def test_cli_reconstruct_in_place_and_to_another_file(u_shape, tmp_path, cli):
    run = sf.save(u_shape, tmp_path / "run.nc")
    result = cli(run, "--scheme", "lie-euler")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]
    stored = sf.load(run)
    assert stored.attrs["reconstruction_scheme"] == "lie-euler"
    np.testing.assert_array_equal(stored["r"].values, reconstruct_dataset(u_shape, "lie-euler")["r"].values)

    result = cli(run, "--out", tmp_path / "other.nc")
    assert result.exit_code == 0, result.output
    assert sf.load(run).attrs["reconstruction_scheme"] == "lie-euler"
    assert sf.load(tmp_path / "other.nc").attrs["reconstruction_scheme"] == "magnus4"


def test_cli_reconstruct_refuses_bad_input(tmp_path, cli):
    assert cli(tmp_path / "missing.nc").exit_code == 2
    assert cli(tmp_path / "missing.nc", "--scheme", "rk4").exit_code == 2
    assert sorted(tmp_path.iterdir()) == []


def test_step_record_resolves_motion_between_sparse_frames():
    """The solver's per-step record of V(t, 0) makes the reconstruction independent of how often
    frames are saved: a hairpin saved 20 times (turning ~10 rad between frames) is placed where
    a run saved 2000 times places it; the frames alone (no record) could not do that."""
    params = sf.Params.preset("hairpin")
    dense = sf.simulate(params, 0.1, n_out=2000)
    sparse = sf.simulate(params, 0.1, n_out=20)
    r_dense = reconstruct_dataset(dense)["r"].sel(t=sparse["t"], method="nearest").values
    r_sparse = reconstruct_dataset(sparse)["r"].values
    assert np.max(np.abs(r_sparse - r_dense)) < 1e-3
    frames_only = reconstruct_dataset(sparse.drop_vars(["v_base", "Omega_base", "t_step"]))["r"].values
    assert np.max(np.abs(frames_only - r_dense)) > 1e-2
