"""Steady shapes (issue #5): fixed points of the shape dynamics in the full model and the
filament limit, their branches, stability and bifurcations, against the time-dependent
simulations, the SM's exact and weakly nonlinear laws and independent solvers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.integrate
import typer
import xarray as xr
from typer.testing import CliRunner

import shapeflow as sf
from shapeflow.cli.steady import register
from shapeflow.io.runfile import save
from shapeflow.model import dynamics
from shapeflow.numerics import continuation
from shapeflow.solve import stability, steady, weakly_nonlinear


def speed_law(shape: steady.SteadyShape) -> float:
    """SM Eq. (S20), v = 2 alpha sin(kappa_bar / 2) / gT, for a translating planar U."""
    return 2.0 * shape.p * math.sin(shape.kappa_bar / 2.0) / shape.params.gT


@pytest.fixture(scope="module")
def u_full():
    return steady.steady_state(sf.Params(alpha=50.0), "u", "full")


@pytest.fixture(scope="module")
def u_filament():
    return steady.steady_state(sf.Params(alpha=50.0), "u", "filament")


@pytest.fixture(scope="module")
def hairpin_down():
    """The full model's hairpin branch traced down in delta from 10."""
    return steady.branch(sf.Params(delta=10.0), "hairpin", 5.0, "full")


# ----------------------------------------------------------------------------
# The U-shape
# ----------------------------------------------------------------------------


def test_u_shape_matches_simulation(u_shape_run, u_full, u_filament):
    run = sf.summary(u_shape_run)
    for shape in (u_full, u_filament):
        assert shape.speed == pytest.approx(run["speed_mean"], rel=2e-3)
        assert shape.kappa_bar == pytest.approx(run["kappa_bar"], rel=2e-3)
    # same discretisation as the simulation: the fixed point is its final state
    assert u_full.speed == pytest.approx(run["speed_mean"], rel=1e-6)
    assert abs(u_full.drift) < 1e-9 and abs(u_filament.drift) < 1e-9
    assert u_full.stable and u_filament.stable


def test_filament_u_satisfies_the_exact_speed_law(u_filament):
    assert abs(u_filament.speed - speed_law(u_filament)) / u_filament.speed < 1e-6
    assert u_filament.rotation_rate < 1e-8 * u_filament.speed  # pure translation


def test_full_u_speed_law_residual_converges_at_second_order(u_full):
    """v - 2 alpha sin(kappa_bar/2) is the full model's discretisation error: O(N^-2)."""
    shapes = {n: steady.steady_state(sf.Params(alpha=50.0), "u", "full", n=n, with_stability=False) for n in (50, 200)}
    shapes[100] = u_full
    error = {n: abs(s.speed - speed_law(s)) / s.speed for n, s in shapes.items()}
    assert error[100] < 1e-4
    for coarse, fine in ((50, 100), (100, 200)):
        assert math.log2(error[coarse] / error[fine]) == pytest.approx(2.0, abs=0.15)


@pytest.mark.slow
def test_full_u_extrapolates_to_the_filament_limit(u_filament):
    """The planar translating U does not depend on the (isotropic) stretch/shear stiffness, so
    the full model's Richardson-extrapolated speed is the filament limit's."""
    v = {n: steady.steady_state(sf.Params(alpha=50.0), "u", "full", n=n, with_stability=False).speed for n in (100, 200)}
    assert (4.0 * v[200] - v[100]) / 3.0 == pytest.approx(u_filament.speed, rel=1e-4)


def test_filament_collocation_agrees_with_solve_bvp(u_filament):
    """scipy's solve_bvp on the SM's planar translating-U equations, written independently in
    first-order form (P = Pi3; F1, F2; v1, v2; omega an unknown parameter)."""
    p = u_filament.params

    def ode(u, y, par):
        P, F1, F2, v1, v2 = y
        omega = par[0]
        return np.vstack([(p.gR * omega - F2) / p.kR_perp, p.gT * v1 + P * F2, p.gT * v2 - P * F1 + p.alpha * P, P * v2, -P * v1 + omega])

    def bc(ya, yb, par):
        return np.array([ya[0], ya[1], ya[2], yb[0], yb[1], yb[2]])

    # initial guess: the collocation solution rotated about e1 into the e1-e2 plane (Pi along e3)
    mid = np.argmax(np.linalg.norm(u_filament.Pi, axis=1))
    angle = math.atan2(u_filament.Pi[mid, 1], u_filament.Pi[mid, 2])
    c, s = math.cos(angle), math.sin(angle)

    def in_plane(a):  # (second, third) components after rotating Pi[mid] onto +e3
        return c * a[:, 1] - s * a[:, 2], s * a[:, 1] + c * a[:, 2]

    u = u_filament.u
    F = np.zeros_like(u_filament.v)  # unknown to the guess beyond its zero ends
    guess = np.vstack([in_plane(u_filament.Pi)[1], F[:, 0], in_plane(F)[1], u_filament.v[:, 0], in_plane(u_filament.v)[0]])
    sol = scipy.integrate.solve_bvp(ode, bc, u, guess, p=[0.0], tol=1e-8, max_nodes=5000)
    assert sol.success
    speed = math.hypot(sol.sol(0.0)[3], sol.sol(0.0)[4])
    assert speed == pytest.approx(u_filament.speed, rel=1e-6)
    kappa_bar = scipy.integrate.quad(lambda x: abs(sol.sol(x)[0]), 0.0, 1.0, epsabs=1e-12)[0]
    assert kappa_bar == pytest.approx(u_filament.kappa_bar, rel=1e-6)
    assert abs(sol.p[0]) < 1e-6  # no rotation


def test_u_branch_is_a_square_root_pitchfork_with_the_weakly_nonlinear_constant():
    model = steady.make_model(sf.Params(), "alpha", "filament")
    problem, branch, alpha_c = steady.trace_from_threshold(model, ds=0.02, ds_max=0.2, max_points=14, with_stability=False)
    assert alpha_c == pytest.approx(stability.alpha_threshold(1), rel=1e-10)
    shapes = [problem.shape(q.x, q.p) for q in branch.points[1:]]
    excess = np.array([s.p for s in shapes]) - alpha_c
    v = np.array([s.speed for s in shapes])
    assert excess.min() > 0.0 and excess.max() < 1.5  # supercritical, near onset
    exponent = np.polyfit(np.log(excess), np.log(v), 1)[0]
    assert exponent == pytest.approx(0.5, abs=0.02)
    C = math.sqrt(np.polyfit(excess, v**2, 2)[1])  # v^2 = C^2 (alpha - alpha_c) + O(^2)
    assert C == pytest.approx(weakly_nonlinear.amplitude_equation().speed_constant, rel=1e-3)


def test_u_branch_stable_from_onset_to_100():
    result = steady.branch(sf.Params(alpha=45.0), "u", 100.0, "full")
    assert result.end == "reached p = 100"
    assert result.stable.all() and not result.events
    assert np.all(np.diff([s.speed for s in result.shapes]) > 0)


# ----------------------------------------------------------------------------
# The hairpin
# ----------------------------------------------------------------------------


def test_hairpin_matches_simulation(hairpin_run, hairpin_down):
    run = sf.summary(hairpin_run)
    at10 = hairpin_down.shapes[0]
    assert at10.p == 10.0 and at10.stable
    assert at10.rotation_rate == pytest.approx(run["angular_speed_mean"], rel=2e-3)
    assert at10.kappa_bar == pytest.approx(run["kappa_bar"], rel=2e-3)
    omega = np.linalg.norm(at10.Omega, axis=1)
    assert np.ptp(omega) / omega.mean() < 2e-3  # rigid rotation: |Omega| constant along the rod


def test_hairpin_branch_explains_the_jump(hairpin_down):
    """Down from delta = 10 the stable hairpin turns at a fold delta_f < delta_c; the unstable
    branch beyond it ends on the straight rod exactly at its threshold delta_c (a subcritical
    pitchfork). So past delta_c no stable small-amplitude shape exists: the rod jumps."""
    model = steady.make_model(sf.Params(), "delta", "full")
    delta_c, _ = steady.threshold(model)
    folds = [e for e in hairpin_down.events if e.kind == "fold"]
    ends = [e for e in hairpin_down.events if e.kind == "straight rod"]
    assert len(folds) == 1 and len(ends) == 1
    delta_f = folds[0].p
    assert delta_f < delta_c - 0.5
    assert ends[0].p == pytest.approx(delta_c, abs=1e-6)
    i = folds[0].index
    assert hairpin_down.stable[: i + 1].all()
    assert not hairpin_down.stable[i + 1 :].any()
    assert all(s.eigenvalues.real[0] > 0 > s.eigenvalues.real[1] for s in hairpin_down.shapes[i + 1 :])
    # the straight rod loses stability at delta_c
    straight = model.straight()
    for delta, sign in ((delta_c - 0.05, -1.0), (delta_c + 0.05, 1.0)):
        assert sign * model.eigenpairs(straight, delta)[0][0].real > 0
    # the stable branch rotates fast at delta_c: a finite jump from the straight rod's zero
    upper = hairpin_down.shapes[: i + 1]  # delta decreasing
    jump = np.interp(delta_c, [s.p for s in upper][::-1], [s.rotation_rate for s in upper][::-1])
    assert jump > 0.5 * upper[0].rotation_rate


def test_no_hairpin_below_the_fold():
    with pytest.raises(steady.NoSteadyShape, match="turns at delta"):
        steady.steady_state(sf.Params(delta=7.0), "hairpin", "full", with_stability=False)


@pytest.mark.slow
def test_filament_hairpin_branch_has_the_same_structure():
    result = steady.branch(sf.Params(delta=10.0), "hairpin", 5.0, "filament")
    kinds = [e.kind for e in result.events]
    assert kinds.count("fold") == 1 and kinds[-1] == "straight rod"
    delta_c, _ = steady.threshold(steady.make_model(sf.Params(), "delta", "filament"))
    assert result.events[-1].p == pytest.approx(delta_c, abs=1e-6)
    omega = np.linalg.norm(result.shapes[0].Omega, axis=1)
    assert np.ptp(omega) / omega.mean() < 1e-6  # D Omega = 0 is collocated: rigid to the BVP accuracy


# ----------------------------------------------------------------------------
# Continuation and spectra
# ----------------------------------------------------------------------------


def test_continuation_is_reversible():
    problem, x0, _ = steady.solve(sf.Params(alpha=50.0), "u", "full")
    kwargs = {"weights": problem.arclength_weights, "ds": 0.3}
    there = continuation.trace(problem, x0, 50.0, direction=1.0, p_stop=60.0, **kwargs)
    back = continuation.trace(problem, there.points[-1].x, 60.0, direction=-1.0, p_stop=50.0, **kwargs)
    assert back.p[-1] == 50.0 and len(there.points) > 3
    assert np.max(np.abs(back.points[-1].x - x0)) < 1e-8


class _Circle:
    """F(x, p) = x^2 + p^2 - 1: folds at p = +-1."""

    def residual(self, x, p):
        return np.array([x[0] ** 2 + p**2 - 1.0])

    def jacobian(self, x, p):
        return np.array([[2 * x[0]]])

    def residual_p(self, x, p):
        return np.array([2 * p])


class _Normal:
    """F(x, p) = (x1 (p - x1^2) - x2 (1 + q), x2 (p - 1) + q x1): steady branch x = 0 of a
    system whose linearisation there has eigenvalues with real parts crossing zero at p = 0
    (pitchfork, q = 0) or p = 1/2 (Hopf pair, q = 1)."""

    def __init__(self, q: float) -> None:
        self.q = q

    def residual(self, x, p):
        return np.array([x[0] * (p - x[0] ** 2) - self.q * x[1], self.q * x[0] + x[1] * (p - 1.0)])

    def jacobian(self, x, p):
        return np.array([[p - 3 * x[0] ** 2, -self.q], [self.q, p - 1.0]])

    def residual_p(self, x, p):
        return np.array([x[0], x[1]])

    def spectrum(self, x, p):
        return np.linalg.eigvals(self.jacobian(x, p)).astype(complex)


def test_continuation_detects_fold_branch_point_and_hopf():
    circle = continuation.trace(_Circle(), np.array([math.sqrt(0.75)]), 0.5, ds=0.2, p_bounds=(-0.5, 2.0))
    assert [e.kind for e in circle.events] == ["fold"]
    assert circle.events[0].p == pytest.approx(1.0, abs=1e-10)
    trivial = continuation.trace(_Normal(0.0), np.zeros(2), -1.0, ds=0.3, p_stop=0.8, spectrum=_Normal(0.0).spectrum)
    kinds = {e.kind: e for e in trivial.events}
    assert set(kinds) == {"branch point", "real crossing"}
    assert kinds["real crossing"].p == pytest.approx(0.0, abs=1e-12)
    hopf = continuation.trace(_Normal(1.0), np.zeros(2), -1.0, ds=0.3, p_stop=1.0, spectrum=_Normal(1.0).spectrum)
    assert [e.kind for e in hopf.events] == ["hopf"]
    assert hopf.events[0].p == pytest.approx(0.5, abs=1e-12)
    assert abs(hopf.events[0].eigenvalue.imag) > 0.5


def test_shift_invert_spectrum_finds_the_rightmost_eigenvalues():
    """Against all eigenvalues of the dense Jacobian (N = 40): the unstable hairpin at delta = 12."""
    problem, x, _ = steady.solve(sf.Params(delta=12.0), "hairpin", "full", n=40)
    dense = np.linalg.eigvals(dynamics.jacobian_dense(sf.Params(delta=12.0), problem.grid, x[:-1]))
    dense = dense[np.argsort(-dense.real)]
    assert abs(dense[1]) < 1e-6 * abs(dense[0])  # the neutral rotation mode, second rightmost
    rightmost = np.delete(dense, 1)[:4]
    assert np.allclose(problem.spectrum(x, 12.0)[:4], rightmost, rtol=1e-8)
    assert rightmost[0].real > 0  # the hairpin has lost stability by delta = 12


def test_filament_spectrum_at_the_straight_rod_is_the_slow_manifold_operators():
    """With rotational drag -> 0 the filament model's linearisation is L = -d4 - mu d3 - nu d2."""
    params = sf.Params(alpha=30.0, delta=4.0, gR=1e-10)
    model = steady.FilamentModel(params, "alpha")
    zeta = model.eigenpairs(model.straight(), 30.0, k=6)[0]
    mu, nu = stability.complex_activities(alpha=30.0, delta=4.0)
    expected = stability.real_representation_spectrum(mu, nu)[:6]
    assert np.allclose(np.sort_complex(zeta), np.sort_complex(expected), rtol=1e-7)


# ----------------------------------------------------------------------------
# Failures and the command line
# ----------------------------------------------------------------------------


def test_bad_starts_fail_clearly(hairpin_run):
    with pytest.raises(steady.NoSteadyShape, match="straight rod"):  # from the initial condition
        steady.steady_state(sf.Params(delta=10.0), "hairpin", "full", start=hairpin_run.isel(t=slice(0, 1)))
    with pytest.raises(continuation.ConvergenceError, match="Hint: start closer") as failure:
        steady.steady_state(sf.Params(alpha=50.0), "u", "full", start=hairpin_run)  # another regime
    assert math.isfinite(failure.value.residual) and failure.value.residual > 1.0
    with pytest.raises(steady.NoSteadyShape, match="did not reach"):
        steady.steady_state(sf.Params(alpha=30.0), "u", "full")  # below alpha_c


@pytest.fixture(scope="module")
def cli():
    app = typer.Typer()
    register(app)
    return app


def test_cli_steady_json(cli, u_full):
    runner = CliRunner()
    u = runner.invoke(cli, ["steady", "--shape", "u", "--alpha", "50", "--json"])
    assert u.exit_code == 0, u.output
    data = json.loads(u.stdout)
    assert data["speed"] == pytest.approx(u_full.speed, rel=1e-10)
    assert data["kappa_bar"] == pytest.approx(u_full.kappa_bar, rel=1e-10)
    assert {"kappa_max", "stable"} <= set(data)
    h = runner.invoke(cli, ["steady", "--shape", "hairpin", "--delta", "10", "--json", "--no-stability"])
    assert h.exit_code == 0, h.output
    assert {"rotation_rate", "kappa_bar", "kappa_max"} <= set(json.loads(h.stdout))


def test_cli_continue_writes_the_branch(cli, tmp_path):
    out, fig = tmp_path / "branch.nc", tmp_path / "fig.png"
    result = CliRunner().invoke(cli, ["continue", "--shape", "u", "--alpha", "45:50", "--out", str(out), "--plot", str(fig), "--sim-points", "1"])
    assert result.exit_code == 0, result.output
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert float(ds["alpha"][0]) == 45.0 and float(ds["alpha"][-1]) == 50.0
        assert {"speed", "stable", "h", "Pi", "eigenvalue_real"} <= set(ds.variables)
        assert ds.attrs["shape"] == "u" and json.loads(ds.attrs["events_json"]) == []
    assert fig.stat().st_size > 0


def test_cli_failures_exit_cleanly(cli, tmp_path, hairpin_run):
    runner = CliRunner()
    early = save(hairpin_run.isel(t=slice(0, 1)), tmp_path / "early.nc")
    bad = runner.invoke(cli, ["steady", "--shape", "hairpin", "--delta", "10", "--start", str(early)])
    assert bad.exit_code == 3 and "straight rod" in bad.stderr and "Traceback" not in bad.output
    none = runner.invoke(cli, ["steady", "--shape", "hairpin", "--delta", "7"])
    assert none.exit_code == 3 and "turns at delta" in none.stderr
    refused = runner.invoke(cli, ["continue", "--shape", "u", "--alpha", "40-100"])
    assert refused.exit_code == 2 and "START:END" in refused.stderr


def test_cli_is_wired_into_the_main_app():
    from shapeflow.cli.main import app

    names = {c.name for c in app.registered_commands} | {g.name for g in app.registered_groups}
    assert "continue" in names
    assert "steady" in names


@pytest.mark.slow
def test_figures(tmp_path):
    from shapeflow.paper.panels import steady_figures

    paths = steady_figures(tmp_path, sim_points=2)
    assert len(paths) == 3 and all(p.stat().st_size > 0 for p in paths)
