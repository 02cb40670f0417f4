"""Background flows and gravity with the base frame in the state (issue 18; docs/theory.md,
"Flows and gravity"): the kernels against analytic poses, the Jacobian's kept and left-out
terms, Jeffery rotation in shear and alignment in extension, sedimentation of a tilted rod,
buckling in compressional flow (threshold, full model, simulations), bit-identity without
fields, and the flags of ``run`` in subprocesses."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import shapeflow as sf
from shapeflow.analysis.reconstruct import reconstruct_dataset
from shapeflow.io.runfile import load, params_of
from shapeflow.model import dynamics, fields, sbt
from shapeflow.model.ends import Layout, end_table
from shapeflow.model.grid import Grid
from shapeflow.model.initial import pack
from shapeflow.model.params import ParameterError, Params
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve import stability_flows
from shapeflow.solve.simulate import resume

SHEAR = (0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # u = y e_x
EXTENSION = (1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0)  # u = (x, -y, 0)
TIGHT = SolverSettings(rtol=1e-8, atol=1e-11)


def _flow(kind: tuple[float, ...], rate: float) -> tuple[float, ...]:
    return tuple(rate * g for g in kind)


def _straight_rod(params: Params, grid: Grid, phi: float) -> np.ndarray:
    """The straight rod in the x-y plane at angle phi to x, centred on the origin: its state."""
    layout = Layout.of(grid, params)
    t = np.array([np.cos(phi), np.sin(phi), 0.0])
    return layout.with_base(np.zeros(layout.n_unknowns - 6), -(0.5 * grid.L - 0.5 * grid.dm[0]) * t, [0.0, 0.0, phi])


def _angle(ds) -> np.ndarray:
    """The angle to x of the first cell's tangent, in the x-y plane, per frame."""
    e1 = Rotation.from_rotvec(ds["base_theta"].values).apply([1.0, 0.0, 0.0])
    return np.unwrap(np.arctan2(e1[:, 1], e1[:, 0]))


def _bretherton(params: Params) -> float:
    """B of the stiff rod's Jeffery equation with local drag: the translational drag's torque
    gT L^3 / 12 against the rotational drag's gR L on the strain part, B = 1 / (1 + 12 gR / (gT L^2))."""
    return 1.0 / (1.0 + 12.0 * params.gR / (params.gT * params.L**2))


# ----------------------------------------------------------------------------
# Kernels
# ----------------------------------------------------------------------------


def test_rotation_kernels_against_scipy_and_finite_differences():
    """exp_so3 is Rodrigues (scipy), on both sides of the series switch; dexp_inv is the rate of the
    rotation vector: exp(hat(theta + dt theta')) = exp(hat theta) exp(hat(w) dt) to O(dt^2)."""
    rng = np.random.default_rng(3)
    for theta in (rng.normal(size=3) * 1e-3, rng.normal(size=3), np.array([0.0, 0.0, 3.0])):
        R = np.reshape(fields.exp_so3(*theta), (3, 3))
        np.testing.assert_allclose(R, Rotation.from_rotvec(theta).as_matrix(), atol=1e-15)
        w, dt = rng.normal(size=3), 1e-6
        rate = np.array(fields.dexp_inv(*theta, *w))
        ahead = Rotation.from_rotvec(theta + dt * rate).as_matrix()
        behind = Rotation.from_rotvec(theta - dt * rate).as_matrix()
        want = (R @ Rotation.from_rotvec(dt * w).as_matrix() - R @ Rotation.from_rotvec(-dt * w).as_matrix()) / (2 * dt)
        np.testing.assert_allclose((ahead - behind) / (2 * dt), want, atol=1e-8)


def test_wrap_rotation_keeps_the_rotation():
    theta = np.array([0.0, 2.0, 3.5])
    before = Rotation.from_rotvec(theta).as_matrix()
    assert fields.wrap_rotation(theta)
    assert np.linalg.norm(theta) <= np.pi
    np.testing.assert_allclose(Rotation.from_rotvec(theta).as_matrix(), before, atol=1e-14)
    assert not fields.wrap_rotation(np.array([0.1, 0.0, 0.0]))


def _field_velocities(params: Params, grid: Grid, y: np.ndarray) -> np.ndarray:
    """The fields' part of the lab midpoint velocities (N, 6): with the fields minus without."""
    coef, V, V0 = params.coefficients(grid.n + 1), np.empty((grid.n, 6)), np.empty((grid.n, 6))
    dynamics.midpoint_velocities(y, coef, grid.dm, end_table(params), V, True)
    dynamics.midpoint_velocities(Layout.of(grid, params).shape_part(y), coef, grid.dm, end_table(params)[:2].copy(), V0)
    return V - V0


def test_cell_poses_of_a_circular_arc_give_the_flow_and_gravity_exactly():
    """A circular arc (Pi = kappa e3, h = e1) with the base frame at its first cell's exact pose: the
    kernels' cell poses are the arc's at every midpoint to second order in du (chords), so the
    fields' velocities R^T (G x) + R^T g / g and rotations R^T w converge at order 2."""
    G = np.array([[0.3, 1.0, 0.2], [-0.4, 0.1, 0.5], [0.7, -0.2, -0.4]])
    g, kappa = np.array([0.5, -1.0, 2.0]), 2.0
    errors = []
    for n in (20, 40, 80):
        grid = Grid(n)
        params = Params(flow=tuple(G.ravel()), gravity=tuple(g), drag_ratio=0.5)
        Pi = np.zeros((n + 1, 3))
        Pi[:, 2] = kappa
        y = pack(np.tile([1.0, 0.0, 0.0], (n + 1, 1)), Pi, grid, params)
        y = Layout.of(grid, params).with_base(
            Layout.of(grid, params).shape_part(y),
            [np.sin(kappa * grid.dm[0] / 2) / kappa, (1 - np.cos(kappa * grid.dm[0] / 2)) / kappa, 0.0],
            [0.0, 0.0, kappa * grid.dm[0] / 2],
        )
        s = 0.5 * (grid.u[1:] + grid.u[:-1])
        R = Rotation.from_rotvec(np.outer(kappa * s, [0, 0, 1])).as_matrix()
        x = np.stack([np.sin(kappa * s) / kappa, (1 - np.cos(kappa * s)) / kappa, 0 * s], axis=1)
        drag = np.array([params.gT_par, params.gT, params.gT])
        U = np.einsum("kji,kj->ki", R, x @ G.T) + np.einsum("kji,j->ki", R, g) / drag
        w = 0.5 * np.array([G[2, 1] - G[1, 2], G[0, 2] - G[2, 0], G[1, 0] - G[0, 1]])
        want = np.concatenate([U, np.einsum("kji,j->ki", R, w)], axis=1)
        errors.append(np.abs(_field_velocities(params, grid, y) - want).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-3
    assert np.all(orders > 1.9), (errors, orders)


def test_band_jacobian_is_exact_but_for_the_fields_pose_terms():
    """The stepper's block-tridiagonal Jacobian against the complex-step one (all of the fields'
    nonlocal terms): within the band exact to round-off when the fields are tiny (the base frame's
    rows included), and the left-out terms scale with the fields (O(|G| + |g|), against ~1e11)."""
    grid = Grid(20)
    rng = np.random.default_rng(1)
    for scale in (1e-7, 1.0):
        params = Params(alpha=10.0, flow=_flow(SHEAR, scale), gravity=(0.0, 0.0, -scale))
        y = _straight_rod(params, grid, 0.4) + 1e-2 * rng.normal(size=Layout.of(grid, params).n_unknowns)
        J = dynamics.jacobian_dense(params, grid, y)
        exact = stability_flows.exact_jacobian(params, grid, y)
        band = dynamics.jacobian_sparsity(y.size // 6)
        left_out = np.abs(J - exact)
        roundoff = 1e-15 * np.abs(exact).max()
        assert left_out[band].max() < roundoff + 10 * scale
        if scale == 1.0:
            assert 0.01 < left_out.max() < 10.0


# ----------------------------------------------------------------------------
# Rigid rods in flows and under gravity
# ----------------------------------------------------------------------------


def test_stiff_rod_in_shear_follows_jeffery():
    """Simple shear u = RATE y e_x, local drag, a straight rod at phi0 in the shear plane: with the
    rotational drag negligible (B = 1) cot(phi) = cot(phi0) + RATE t; with the paper's gR the exact
    solution of phi' = -(RATE/2)(1 - B cos 2 phi), B = 1 / (1 + 12 gR / (gT L^2)):
    tan(phi) = c tan(psi0 - (RATE/2) sqrt(1 - B^2) t), c = sqrt((1 - B)/(1 + B)), whose departure
    from the B = 1 law the model reproduces. Tolerance: the time-stepping error at rtol 1e-8
    (measured 3e-5 rad, 1e-6 at rtol 1e-9: the banded Jacobian leaves out the fields' pose terms;
    docs/theory.md, "Flows and gravity")."""
    rate, phi0, grid, t_end = 2.0, 1.0, Grid(20), 1.5
    for gR in (1e-8, 1e-4):
        params = Params(flow=_flow(SHEAR, rate), gR=gR)
        ds = sf.simulate(params, t_end, n_out=15, grid=grid, y0=_straight_rod(params, grid, phi0), settings=TIGHT)
        phi, t = _angle(ds), ds["t"].values
        cot_law = np.arctan2(1.0, 1.0 / np.tan(phi0) + rate * t)
        if gR == 1e-8:
            np.testing.assert_allclose(phi, cot_law, atol=5e-5)
            continue
        B = _bretherton(params)
        c = np.sqrt((1 - B) / (1 + B))
        psi = np.arctan(np.tan(phi0) / c) - 0.5 * rate * np.sqrt(1 - B * B) * t
        np.testing.assert_allclose(phi, np.arctan(c * np.tan(psi)), atol=5e-5)
        assert np.abs(phi - cot_law).max() > 2.5e-4  # the rotational drag's term shows (5.5e-4), beyond the tolerance


def test_a_run_with_a_field_defaults_to_the_w_method_and_follows_jeffery_at_the_default_rtol():
    """Without settings a run with a flow uses ROS34PW2 (stepping.FIELDS_METHOD), which keeps its
    order with the stepper's Jacobian (the fields' pose terms left out): the B = 1 Jeffery case of
    the test above at the default rtol 1e-6, atol 1e-9. Tolerance 2e-6 rad: measured 8.7e-7 in
    154 steps (benchmarks/results/flows.json; 1.6e-5 at rtol 1e-5, so the tolerance resolves one
    decade of rtol), 2.3x for the step sequence; RODAS5, chosen explicitly, still runs and misses
    it by two orders (measured 3.0e-4 rad; it needs rtol 1e-9, 93859 steps, for 1.0e-6)."""
    rate, phi0, grid = 2.0, 1.0, Grid(20)
    params = Params(flow=_flow(SHEAR, rate), gR=1e-8)
    errors = {}
    for settings in (None, SolverSettings(method="rodas5")):
        ds = sf.simulate(params, 1.5, n_out=15, grid=grid, y0=_straight_rod(params, grid, phi0), settings=settings)
        method = ds.attrs["solver_method"]
        errors[method] = np.abs(_angle(ds) - np.arctan2(1.0, 1.0 / np.tan(phi0) + rate * ds["t"].values)).max()
    assert list(errors) == ["ros34pw2", "rodas5"] and ds.attrs["stat_method"].startswith("RODAS5")
    assert errors["ros34pw2"] < 2e-6
    assert errors["rodas5"] > 1e-4  # the default matters: RODAS5's order is lost (3.0e-4 measured)


def test_stiff_rod_aligns_with_the_stretching_axis():
    """Planar extension u = E (x, -y, 0): tan(phi) = tan(phi0) exp(-2 B E t), the rod turns to the
    stretching axis x at the analytic rate 2 B E; its centre stays at the stagnation point."""
    rate, phi0, grid = 1.0, 1.2, Grid(20)
    params = Params(flow=_flow(EXTENSION, rate))
    ds = sf.simulate(params, 1.0, n_out=10, grid=grid, y0=_straight_rod(params, grid, phi0), settings=TIGHT)
    B, t = _bretherton(params), ds["t"].values
    np.testing.assert_allclose(np.tan(_angle(ds)), np.tan(phi0) * np.exp(-2 * B * rate * t), rtol=2e-5)
    centre = reconstruct_dataset(ds)["r"].values.mean(axis=1)
    assert np.abs(centre).max() < 1e-5  # the time-stepping error (1.3e-6; unstable along x at rate E)


@pytest.mark.parametrize("theta", [0.3, 1.0])
def test_tilted_rod_sediments_with_the_mobility_drift(theta):
    """Gravity g (force per length) on a straight rod at angle theta to it, local anisotropic drag
    (g_par = g_perp / 2): U = |g| [t (t.e) / g_par + (e - t (t.e)) / g_perp] for the unit e along
    g, sideways drift included; no rotation."""
    grid = Grid(20)
    params = Params(gravity=(0.0, -3.0, 0.0), drag_ratio=0.5)
    phi = -np.pi / 2 + theta  # the tangent at angle theta to -y
    ds = sf.simulate(params, 0.2, n_out=4, grid=grid, y0=_straight_rod(params, grid, phi), settings=TIGHT)
    t, e = np.array([np.cos(phi), np.sin(phi), 0.0]), np.array([0.0, -1.0, 0.0])
    U = 3.0 * (t * (t @ e) / params.gT_par + (e - t * (t @ e)) / params.gT)
    drift = np.diff(ds["base_r"].values, axis=0) / np.diff(ds["t"].values)[:, None]
    np.testing.assert_allclose(drift, np.tile(U, (4, 1)), atol=1e-8)
    assert abs(U[0]) > 0.1  # sideways
    np.testing.assert_allclose(_angle(ds), phi, atol=1e-10)


# ----------------------------------------------------------------------------
# Buckling in compressional flow
# ----------------------------------------------------------------------------


def test_buckling_threshold_converges_and_matches_the_local_sbt_literature():
    """eta_c = g_perp E L^4 / kR_perp of the in-plane mode for local drag: converged in the tau size;
    with resistive-force drag (g_par = g_perp / 2) it is Young & Shelley's first threshold
    mu_bar ~ 153.2 (their mu_bar = 8 pi mu E L^4 / (c E_b), c = -ln(eps^2 e), is ours with
    g_perp = 8 pi mu / c); out-of-plane buckling needs more flow; eta = 0 gives the free beam."""
    values = [stability_flows.buckling_threshold(0.5, size=n) for n in (20, 24)]
    assert values[0] == pytest.approx(values[1], rel=1e-6)
    assert values[1] == pytest.approx(153.2, abs=0.05)
    assert stability_flows.buckling_threshold(0.5, "out-of-plane") > 1.4 * values[1]
    assert stability_flows.buckling_threshold(1.0) < values[1]  # more axial drag, more compression
    free = -stability_flows.curvature_spectrum(0.0)[:2].real  # free-free beam: cosh b cos b = 1
    np.testing.assert_allclose(free, np.array([4.7300407449, 7.8532046241]) ** 4, rtol=1e-6)


def test_displacement_operator_with_local_drag_converges_to_the_tau_threshold_at_second_order():
    """The grid discretisation of the displacement form (any drag law) with resistive-force drag
    (g_par = g_perp / 2) against the Chebyshev tau threshold of the curvature form (converged to
    1e-6): the error falls 4 times per halving of the spacing (measured 4.005, 4.001)."""
    exact = stability_flows.buckling_threshold(0.5)
    mobility = stability_flows.local_mobility(0.5)
    errors = [exact - stability_flows.displacement_threshold(stability_flows.displacement_operator(mobility, n)) for n in (25, 50, 100)]
    assert errors[0] > errors[1] > errors[2] > 0.0
    np.testing.assert_allclose(np.array(errors[:-1]) / errors[1:], 4.0, rtol=0.05)


@pytest.mark.slow  # 10-25 s: runs in CI's slow stage
def test_sbt_displacement_operator_keeps_the_rigid_motions_and_matches_the_full_sbt_model():
    """SBT drag (spheroid, aspect 0.01), N = 100. The mobility's change with the shape is right only
    if the rigid motions stay exact eigenvectors: translation across the axis grows at E, a rotation
    at 2E (a line without rotational drag: B = 1). At eta = 0 the shape rates are the SBT rod's
    bending relaxation, an independent route to which is the full six-field SBT model's exact
    Jacobian about the straight rod in its stiff limit (kT = 1e6, gR = 1e-8; with the paper's 1e4 the
    shear compliance shifts mode 3 by 1%): the first three agree to 0.6% (measured 0.11, 0.23, 0.40%,
    the displacement grid's error: 0.05, 0.12, 0.20% at N = 200)."""
    op = stability_flows.displacement_operator(stability_flows.sbt_mobility(0.01, "spheroid"), 100)
    eta = 100.0
    L = op.L0 + eta * op.L1
    np.testing.assert_allclose(L @ np.ones_like(op.s), eta, atol=1e-6 * eta)
    np.testing.assert_allclose(L @ op.s, 2.0 * eta * op.s, atol=1e-6 * eta)
    shape = stability_flows.displacement_spectrum(op, 0.0)[:3].real
    params = Params(hydro="sbt", aspect=0.01, radius_profile="spheroid", gR=1e-8, kT_par=1e6, kT_perp=1e6)
    full = np.sort(np.linalg.eigvals(sbt.jacobian_dense(params, Grid(100))).real)[::-1][:6:2]  # bending pairs
    np.testing.assert_allclose(shape, full, rtol=6e-3)


def test_full_sbt_model_buckles_at_the_slender_body_threshold():
    """Independent route for the SBT threshold: the full six-field model with SBT drag in the flow
    (base frame in the state, exact complex-step Jacobian about the compressed straight rod;
    spheroid, aspect 0.01, N = 50). Its leading shape eigenvalue crosses zero at the displacement
    operator's eta_c = 110.408 (N = 200) to the model's stiffness and rotational-drag corrections:
    -0.31 there against +-35 at 0.9 and 1.1 eta_c (so the full model's threshold is 0.1% higher),
    and at 1.1 eta_c it is the displacement operator's growth (N = 100) to 1.8% (tolerance 4%)."""
    eta_c = 110.408
    growth = {f: stability_flows.full_model_growth(Params(hydro="sbt", aspect=0.01, radius_profile="spheroid", flow=_flow(EXTENSION, f * eta_c)), Grid(50))[0] for f in (0.9, 1.0, 1.1)}
    assert growth[0.9] < 0.0 < growth[1.1] and abs(growth[1.0]) < 0.02 * growth[1.1]
    op = stability_flows.displacement_operator(stability_flows.sbt_mobility(0.01, "spheroid"), 100)
    assert growth[1.1] == pytest.approx(stability_flows.displacement_spectrum(op, 1.1 * eta_c)[0].real, rel=0.04)


def test_sbt_buckling_threshold_tends_to_resistive_force_theory_as_one_over_c():
    """Slender limit: as the aspect ratio falls, SBT's nonlocal part is O(1/c) against its local
    term, c = ln(1/aspect^2), and the threshold rises towards the resistive-force (g_par = g_perp/2)
    one, the gap falling as 1/c: fitted slope of log gap against log c -0.93 (N = 50, aspect 1e-2,
    1e-4, 1e-9; the O(1/c^2) corrections keep it off -1 at c = 9-41)."""
    local = stability_flows.displacement_threshold(stability_flows.displacement_operator(stability_flows.local_mobility(0.5), 50))
    aspects = np.array([1e-2, 1e-4, 1e-9])
    eta_c = np.array([stability_flows.sbt_buckling_threshold(a, "spheroid", n=50) for a in aspects])
    assert np.all(np.diff(eta_c) > 0) and eta_c[-1] < local
    slope = np.polyfit(np.log(-2.0 * np.log(aspects)), np.log(local - eta_c), 1)[0]
    assert -1.1 < slope < -0.85


def test_full_model_spectrum_and_simulations_at_the_threshold():
    """The full six-field model about the compressed straight rod (exact Jacobian with the base
    frame): its leading shape eigenvalue crosses zero at the filament threshold (to the
    discretisation, shrinking with N), and at 0.9 and 1.1 eta_c equals the filament one to the
    discretisation (measured at 1.1 eta_c: 2.5% at N = 50, 1.3% at N = 100); simulations started on
    that eigenvector decay / grow at its rate (to 2%; measured 0.3-0.8%)."""
    eta_c = stability_flows.buckling_threshold(0.5)
    at = [stability_flows.full_model_growth(Params(flow=_flow(EXTENSION, eta_c), drag_ratio=0.5), Grid(n))[0] for n in (25, 50)]
    assert abs(at[1]) < 0.5 * abs(at[0]) and abs(at[1]) < 1.0
    grid = Grid(50)
    for factor in (0.9, 1.1):
        params = Params(flow=_flow(EXTENSION, factor * eta_c), drag_ratio=0.5)
        sigma, vector, y = stability_flows.full_model_growth(params, grid)
        assert sigma == pytest.approx(stability_flows.leading_growth(factor * eta_c, 0.5), rel=0.03)
        y0 = y + 1e-4 * vector / np.abs(vector[6:]).max()
        # The rod on the compressional axis is unstable to rotation (2BE ~ 275, a factor 1.5e7 over the
        # run): at the default rtol the time-stepping error seeds it enough to dominate the decaying
        # mode by t = 0.05 (measured: the amplitude turns up at 0.045); rtol 1e-8 keeps it below.
        ds = sf.simulate(params, 0.06, n_out=12, grid=grid, y0=y0, settings=SolverSettings(rtol=1e-8, atol=1e-11, method="ros34pw2"))
        amplitude = np.sqrt((ds["Pi"].values[:, :, 1:] ** 2).sum(axis=(1, 2)))
        rate = np.polyfit(ds["t"].values[2:], np.log(amplitude[2:]), 1)[0]
        assert rate == pytest.approx(sigma, rel=0.02)


# ----------------------------------------------------------------------------
# Bit-identity, parameters, the command line
# ----------------------------------------------------------------------------


def test_zero_fields_are_the_paper_rod_bit_for_bit():
    """flow = 0 and gravity = 0 given explicitly: the same Params (as_dict without them, the (2, 3)
    end table, no base block) and the same run, bit for bit (the golden data of the paper's rod are
    checked in tests/test_ends.py)."""
    grid = Grid(20)
    zero = Params(alpha=50.0, beta=1.0, flow=(0.0,) * 9, gravity=[0, 0, 0])
    assert zero == Params(alpha=50.0, beta=1.0) and zero.as_dict() == Params(alpha=50.0, beta=1.0).as_dict()
    assert end_table(zero).shape == (2, 3) and Layout.of(grid, zero).base == 0
    a, b = (sf.simulate(p, 0.01, n_out=2, grid=grid) for p in (zero, Params(alpha=50.0, beta=1.0)))
    assert a.attrs["solver_method"] == b.attrs["solver_method"] == "rodas5"  # no field: today's default method
    for name in ("state", "h", "v", "Omega", "t_step", "v_base"):
        assert np.array_equal(a[name].values, b[name].values), name


def test_bad_field_parameters_are_refused_by_name():
    with pytest.raises(ParameterError, match="flow"):
        Params(flow=(1.0, 2.0))
    with pytest.raises(ParameterError, match="trace"):
        Params(flow=(1.0,) + (0.0,) * 8)
    with pytest.raises(ParameterError, match="gravity"):
        Params(gravity=(0.0, float("nan"), 0.0))
    with pytest.raises(ParameterError, match="hinged"):
        Params(flow=SHEAR, left="hinged")
    with pytest.raises(ParameterError, match="temperature"):
        Params(gravity=(0.0, -1.0, 0.0), temperature=0.1)
    Params(flow=SHEAR, left="clamped")  # a clamped base in a flow: the clamp is the base frame


def shapeflow(*args: object) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shapeflow", *map(str, args)], capture_output=True, text=True, timeout=600)


def test_run_flags_in_a_subprocess(tmp_path):
    """--flow shear:RATE and --gravity run, record the base frame, and the file reloads with the
    flow and gravity; reconstruct puts the rod in the lab from the state's base frame; bad values
    exit 2 naming the option, without a traceback or a file."""
    out = tmp_path / "shear.nc"
    done = shapeflow("run", "--flow", "shear:5", "--gravity", "0 -1 0", "--n", 20, "--t-end", 0.05, "--n-out", 5, "--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    ds = load(out)
    params = params_of(ds)
    assert params.flow == _flow(SHEAR, 5.0) and params.gravity == (0.0, -1.0, 0.0)
    assert ds.attrs["solver_method"] == "ros34pw2"  # no --method: the W-method with a field
    assert ds["base_r"].shape == (6, 3) and ds["base_r"].values[-1, 1] < 0  # it sinks
    assert shapeflow("reconstruct", out).returncode == 0
    r = load(out)["r"].values
    np.testing.assert_allclose(r[:, 0], ds["base_r"].values - 0.5 * (1 / 20) * load(out)["frames"].values[:, 0, 0], atol=1e-4)
    ext = shapeflow("run", "--flow", "extension:2", "--method", "rodas5", "--n", 20, "--t-end", 0.01, "--n-out", 2,
                    "--out", tmp_path / "e.nc", "--quiet")  # fmt: skip
    assert ext.returncode == 0, ext.stderr
    assert params_of(load(tmp_path / "e.nc")).flow == _flow(EXTENSION, 2.0)
    assert load(tmp_path / "e.nc").attrs["solver_method"] == "rodas5"  # an explicit --method wins
    for flags, name in ((("--flow", "shear:x"), "--flow"), (("--flow", "1 2 3"), "--flow"), (("--gravity", "0 1"), "--gravity"),
                        (("--flow", "vortex:1"), "--flow")):  # fmt: skip
        bad = shapeflow("run", *flags, "--t-end", 0.01, "--out", tmp_path / "bad.nc")
        assert bad.returncode == 2 and name in bad.stderr and "Traceback" not in bad.stderr
        assert not (tmp_path / "bad.nc").exists()
    assert "u = RATE y e_x" in " ".join(shapeflow("run", "--help").stdout.split())


def test_solid_body_rotation_wraps_the_base_rotation_and_resumes_exactly():
    """In a solid-body rotation at rate w the rod turns with the fluid, phi = w t, for 2.5 turns: the
    base rotation vector is rewritten to |theta| <= pi at the outputs (no singularity of J_r^-1), and
    an interrupted run resumes bit for bit."""
    grid, w = Grid(20), 40.0
    params = Params(flow=(0.0, -w, 0.0, w, 0.0, 0.0, 0.0, 0.0, 0.0))
    y0 = _straight_rod(params, grid, 0.0)
    full = sf.simulate(params, 0.4, n_out=40, grid=grid, y0=y0)
    theta = full["base_theta"].values
    assert np.linalg.norm(theta, axis=1).max() <= np.pi
    np.testing.assert_allclose(_angle(full), w * full["t"].values, atol=1e-6)
    calls = iter(range(10**6))
    with pytest.raises(sf.SolverFailure) as info:
        sf.simulate(params, 0.4, n_out=40, grid=grid, y0=y0, should_stop=lambda: "test" if next(calls) == 17 else None)
    resumed = resume(info.value.dataset)
    for name in ("state", "base_theta", "base_r", "Pi"):
        np.testing.assert_array_equal(resumed[name].values, full[name].values)


def test_clamped_cantilever_sags_under_its_weight_as_timoshenko():
    """A rod clamped at u = 0 (the clamp is the base frame: origin, identity), gravity w per length
    across it: the steady tip deflection of a Timoshenko cantilever, w L^4 / (8 kR_perp) bending
    plus w L^2 / (2 kT_perp) shear (small load: linear)."""
    w = 0.01
    params = Params(left="clamped", gravity=(0.0, 0.0, -w))
    ds = sf.simulate(params, 1.5, n_out=3, grid=Grid(20))  # slowest rate 12.4: relaxed to e^-18
    tip = reconstruct_dataset(ds)["r"].values[-1, -1]
    assert tip[2] == pytest.approx(-(w / (8 * params.kR_perp) + w / (2 * params.kT_perp)), rel=1e-5)
    assert abs(tip[1]) < 1e-10
