"""Slender-body theory in background flows and under gravity (issue 18; docs/theory.md, "Slender-body
theory in the integrator" and "Flows and gravity"): sedimentation of a tilted stiff rod at the rigid
rod's mobilities, the Jeffery period of a stiff rod in shear from its resistances, the base frame in
the SBT run path, and the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import shapeflow as sf
from shapeflow.io.runfile import load, params_of
from shapeflow.model import dynamics, sbt
from shapeflow.model.ends import Layout, end_table
from shapeflow.model.hydro import rigid_resistance
from shapeflow.model.params import Params
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve.integrate import SBT_METHOD
from shapeflow.solve.simulate import resume
from tests.test_flows import SHEAR, TIGHT, _angle, _flow, _straight_rod, shapeflow
from tests.test_sbt import _bent_state

#: Stiff enough that the rods stay straight: bending kR_perp, kR_par = 1e3, stretch and shear 1e6.
STIFF = {"kR_perp": 1e3, "kR_par": 1e3, "kT_perp": 1e6, "kT_par": 1e6}
#: The aspect ratio of the rods: the RPY width (0.037) is set by the radius on N >= 30, so both
#: discretisations (midpoints here, nodes in rigid_resistance) converge regularly.
ASPECT = 0.03
#: Grid intervals of the rigid rod's resistances (rigid_resistance; converged to < 1e-5 there).
N_DRAG = 200


def _mu(params: Params) -> float:
    """The viscosity of the model: 8 pi mu = gT (c + 1)."""
    return params.gT * (sbt.log_coefficient(params.aspect) + 1.0) / (8.0 * math.pi)


def _sbt(profile: str, **fields: object) -> Params:
    return Params(hydro="sbt", aspect=ASPECT, radius_profile=profile, **STIFF, **fields)


# ----------------------------------------------------------------------------
# The kernels
# ----------------------------------------------------------------------------

GRADIENT = (0.3, 1.0, 0.2, -0.4, 0.1, 0.5, 0.7, -0.2, -0.4)  # a general trace-free velocity gradient


def test_stress_free_rod_moves_with_the_flow_as_with_local_drag():
    """A straight rod without activity in a flow exerts no force (b = 0): its SBT midpoint velocities
    are the flow at the cells and the fluid's rotation, the local model's to round-off (the same lab
    poses from the base frame, turned and moved)."""
    grid = sf.Grid(20)
    params = _sbt("uniform", flow=GRADIENT)
    layout = Layout.of(grid, params)
    y = layout.with_base(np.zeros(layout.n_unknowns - 6), [0.2, -0.1, 0.3], [0.3, -0.5, 1.1])
    m = sbt.model_of(params, grid)
    sbt.rate(m, y)
    local, plain = np.empty((grid.n, 6)), Params(flow=GRADIENT, **STIFF)
    dynamics.midpoint_velocities(y, plain.coefficients(grid.n + 1), grid.dm, end_table(plain), local)
    np.testing.assert_allclose(m.rod.V, local, rtol=0, atol=1e-14 * np.abs(local).max())
    assert np.abs(local[:, :3]).max() > 0.1  # the flow at the cells


def test_jvp_with_fields_is_the_derivative_of_the_rhs():
    """A bent rod in a flow and under gravity: the complex-step J w (through the cells' lab poses and
    the base frame's block) equals a centred difference of the right-hand side (measured 9e-10 of the
    largest rate: the difference's O(e^2)), and the runs' analytic Jacobian equals the exact one but for
    the fields' dependence of the cells on the pose, which it leaves out as the local drag's does
    (measured 5.4e-11 relative; without fields it is exact, tests/test_sbt.py). Tolerances as
    tests/test_sbt.py's for the rod without fields."""
    grid = sf.Grid(20)
    params = Params(alpha=50.0, hydro="sbt", aspect=ASPECT, flow=GRADIENT, gravity=(0.5, -1.0, 2.0))
    layout = Layout.of(grid, params)
    y = layout.with_base(_bent_state(grid, twist=0.2), [0.2, -0.1, 0.3], [0.3, -0.5, 1.1])
    m = sbt.model_of(params, grid)
    w = np.random.default_rng(0).standard_normal(y.size) * 1e-2
    J = sbt.jacobian_dense(params, grid, y)
    e = 1e-6
    fd = (sbt.rate(m, y + e * w) - sbt.rate(m, y - e * w)) / (2 * e)
    np.testing.assert_allclose(J @ w, fd, rtol=0, atol=1e-6 * np.abs(fd).max())
    assert np.abs(J[:6, :3]).max() > 0.5  # the base's rate feels its position: the flow at the cells (|G| = 1)
    analytic = sbt.timed_jacobian(m)(0.0, y)
    assert np.linalg.norm(analytic - J) < 1e-9 * np.linalg.norm(J)


# ----------------------------------------------------------------------------
# Sedimentation
# ----------------------------------------------------------------------------


def _sedimentation_drift(params: Params, n: int, phi: float) -> np.ndarray:
    """The velocity (3,) of the base frame between the last two of five frames to t = 0.2 of the straight
    rod at angle phi to x in the x-y plane under ``params.gravity``."""
    grid = sf.Grid(n)
    ds = sf.simulate(params, 0.2, n_out=4, grid=grid, y0=_straight_rod(params, grid, phi), settings=TIGHT)
    drift = np.diff(ds["base_r"].values, axis=0) / np.diff(ds["t"].values)[:, None]
    return drift[-1], _angle(ds) - phi


def _mobility_drift(params: Params, phi: float) -> np.ndarray:
    """U = F [t (t.e) / R_par + (e - t (t.e)) / R_perp], F = |g| L, with the rigid rod's translation
    resistances mu R of ``shapeflow drag --hydro sbt`` (an independent discretisation: nodes)."""
    R = rigid_resistance(N_DRAG, params.aspect, params.radius_profile)
    g = np.array(params.gravity)
    F, e, t = np.linalg.norm(g) * params.L, g / np.linalg.norm(g), np.array([np.cos(phi), np.sin(phi), 0.0])
    mu = _mu(params)
    return F * (t * (t @ e) / (mu * R.translation_parallel) + (e - t * (t @ e)) / (mu * R.translation_perpendicular))


def test_tilted_spheroid_sediments_at_the_rigid_mobilities_without_turning():
    """The spheroid's rigid force density is constant, which both discretisations make exact: the drift,
    sideways included, equals the mobility's to the time stepping (measured 1e-15 relative at N = 20, rtol
    1e-8: the rod is straight and the drift uniform) and the rod does not turn (fore-aft symmetric)."""
    params, phi = _sbt("spheroid", gravity=(0.0, -3.0, 0.0)), -np.pi / 2 + 0.3
    drift, turn = _sedimentation_drift(params, 20, phi)
    U = _mobility_drift(params, phi)
    np.testing.assert_allclose(drift, U, rtol=0, atol=1e-10 * np.abs(U).max())
    assert U[0] > 0.05 * abs(U[1])  # the sideways drift (0.33 against 3.6) is resolved
    assert np.abs(turn).max() < 1e-12


def test_tilted_uniform_rod_sediments_at_the_rigid_mobilities_at_first_order():
    """The blunt uniform rod: the midpoint discretisation converges at first order (its end cells: 2.1 %,
    1.05 % at N = 30, 60, measured), and the Richardson extrapolation 2 U_60 - U_30 equals the rigid
    rod's mobility drift to 1e-4 relative (measured 5.8e-5; the time stepping's part 3e-9); its first cell's frame turns by the rod's
    bending under its weight only (measured 4.8e-6 rad at kR_perp = 1e3, 4.8e-7 at 1e4)."""
    params, phi = _sbt("uniform", gravity=(0.0, -3.0, 0.0)), -np.pi / 2 + 0.3
    U = _mobility_drift(params, phi)
    (coarse, turn), (fine, _) = (_sedimentation_drift(params, n, phi) for n in (30, 60))
    errors = [np.abs(d - U).max() / np.abs(U).max() for d in (coarse, fine)]
    assert 1.7 < errors[0] / errors[1] < 2.3 and errors[1] < 0.015
    np.testing.assert_allclose(2 * fine - coarse, U, rtol=0, atol=1e-4 * np.abs(U).max())
    assert np.abs(turn).max() < 1e-5


# ----------------------------------------------------------------------------
# Jeffery orbits
# ----------------------------------------------------------------------------


def _bretherton(params: Params) -> float:
    """B of the straight rigid rod: its SBT resistance to rotation (rigid_resistance) against that plus
    the local rotational drag's gR L, B = mu R_rot / (mu R_rot + gR L) (docs/theory.md)."""
    rotation = _mu(params) * rigid_resistance(N_DRAG, params.aspect, params.radius_profile).rotation_perpendicular
    return rotation / (rotation + params.gR * params.L)


def _jeffery_period(B: float, rate: float) -> float:
    """2 pi / rate (r_e + 1 / r_e), r_e = sqrt((1 + B) / (1 - B)): the effective aspect ratio."""
    r_e = math.sqrt((1.0 + B) / (1.0 - B))
    return 2.0 * math.pi / rate * (r_e + 1.0 / r_e)


def _measured_period(params: Params, n: int, rate: float, t_end: float) -> float:
    """The time of the stiff rod's first full turn in shear, started along the gradient y (phi = pi/2):
    the root of phi(t) = pi/2 - 2 pi of a cubic spline through 200 frames."""
    grid = sf.Grid(n)
    ds = sf.simulate(params, t_end, n_out=200, grid=grid, y0=_straight_rod(params, grid, np.pi / 2), settings=TIGHT)
    assert np.linalg.norm(ds["base_theta"].values, axis=1).max() <= np.pi  # wrapped at the outputs, BDF restarted
    roots = CubicSpline(ds["t"].values, _angle(ds) - (np.pi / 2 - 2 * np.pi)).roots(extrapolate=False)
    assert roots.size == 1
    return float(roots[0])


def test_stiff_spheroid_in_shear_tumbles_with_the_period_of_its_resistances():
    """Simple shear u = RATE y e_x: the stiff spheroid's period from the simulation equals Jeffery's
    2 pi / RATE (r_e + 1/r_e) with B from the rigid rod's rotational resistance and gR (r_e = 4.8 with
    gR = 0.01), converging with N: measured -4.1e-4 at N = 30, -1.2e-4 at N = 60 (the discretisations;
    the time stepping's part 6e-8: rtol 1e-10 against 1e-8)."""
    rate, params = 16.0, _sbt("spheroid", flow=_flow(SHEAR, 16.0), gR=0.01)
    want = _jeffery_period(_bretherton(params), rate)
    errors = [abs(_measured_period(params, n, rate, 1.05 * want) / want - 1.0) for n in (30, 60)]
    assert errors[0] < 6e-4 and errors[1] < 2e-4 and errors[1] < 0.5 * errors[0]


def test_stiff_rod_without_rotational_drag_has_b_one():
    """With gR -> 0 the stokeslet line alone gives B = 1 (the strain's velocity along the straight rod is
    that of a rigid rotation): cot(phi) = cot(phi0) + RATE t, whatever the radius profile. Tolerance:
    measured 4e-8 rad (uniform) and 6e-8 rad (spheroid) at rtol 1e-8, 3e-8 and 4e-8 at rtol 1e-10, the
    departure of B = 1 - 7e-8 from 1 (up to 1e-7 rad over the run) included."""
    rate, phi0, grid = 2.0, 1.0, sf.Grid(20)
    for profile in ("uniform", "spheroid"):
        params = _sbt(profile, flow=_flow(SHEAR, rate), gR=1e-8)
        ds = sf.simulate(params, 1.5, n_out=15, grid=grid, y0=_straight_rod(params, grid, phi0), settings=TIGHT)
        t = ds["t"].values
        np.testing.assert_allclose(_angle(ds), np.arctan2(1.0, 1.0 / np.tan(phi0) + rate * t), atol=2e-7)


def test_stiff_uniform_rod_in_shear_tumbles_with_the_period_of_its_resistances():
    """The blunt uniform rod: first order in N (measured -3.69 %, -1.86 % at N = 30, 60), and the
    Richardson extrapolation equals the period of its resistances to 5e-4 (measured 1.7e-4)."""
    rate, params = 16.0, _sbt("uniform", flow=_flow(SHEAR, 16.0), gR=0.01)
    want = _jeffery_period(_bretherton(params), rate)
    coarse, fine = (_measured_period(params, n, rate, 1.05 * want) for n in (30, 60))
    assert 1.7 < (want - coarse) / (want - fine) < 2.3
    assert 2 * fine - coarse == pytest.approx(want, rel=5e-4)


# ----------------------------------------------------------------------------
# The run file and the command line
# ----------------------------------------------------------------------------


def test_cli_runs_sbt_in_shear(tmp_path):
    """`run --hydro sbt --aspect 0.01 --flow shear:RATE --gravity` writes the base frame (the rod sinks),
    reports the method that ran (BDF) in the attributes and the summary, and `summary` exits 0."""
    out = tmp_path / "sbt_shear.nc"
    done = shapeflow("run", "--hydro", "sbt", "--aspect", 0.01, "--flow", "shear:5", "--gravity", "0 -1 0", "--n", 20,
                     "--t-end", 0.05, "--n-out", 5, "--out", out, "--quiet")  # fmt: skip
    assert done.returncode == 0, done.stderr
    ds = load(out)
    assert params_of(ds).flow == _flow(SHEAR, 5.0) and params_of(ds).hydro == "sbt"
    assert ds["base_r"].shape == (6, 3) and ds["base_r"].values[-1, 1] < 0
    assert ds.attrs["solver_method"] == ds.attrs["stat_method"] == SBT_METHOD
    summary = shapeflow("summary", out, "--json")
    assert summary.returncode == 0, summary.stderr
    assert json.loads(summary.stdout)["method"] == SBT_METHOD


def test_sbt_fields_run_resumes():
    """An interrupted SBT run in a flow and under gravity resumes from its last frame with the base
    frame (BDF restarted there) to the same frames within the time stepping's error (measured 1.0e-7
    at rtol 1e-8: BDF's global error, of order 10 rtol, restarted from another point)."""
    grid, params = sf.Grid(20), _sbt("spheroid", flow=_flow(SHEAR, 2.0), gravity=(0.0, -1.0, 0.0))
    y0, settings = _straight_rod(params, grid, 1.0), SolverSettings(rtol=1e-8, atol=1e-11)
    full = sf.simulate(params, 0.2, n_out=10, grid=grid, y0=y0, settings=settings)
    calls = iter(range(10**6))
    with pytest.raises(sf.SolverFailure) as info:
        sf.simulate(params, 0.2, n_out=10, grid=grid, y0=y0, settings=settings, should_stop=lambda: "test" if next(calls) == 4 else None)
    resumed = resume(info.value.dataset)
    np.testing.assert_allclose(resumed["base_r"].values, full["base_r"].values, atol=5e-7)
    np.testing.assert_allclose(resumed["base_theta"].values, full["base_theta"].values, atol=5e-7)
