"""Linear stability on the slow manifold: spectra, thresholds, boundaries, exceptional point,
Hopf points, full-model linearisation, weakly nonlinear coefficients, CLI and figures.

Reference values come from independent formulas and root finds computed here (characteristic
equations, a finite-difference discretisation, a nonlinear boundary-value problem), never typed in.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg
import typer
from numpy.polynomial import Polynomial
from numpy.polynomial import legendre as leg
from scipy.integrate import solve_bvp
from scipy.optimize import brentq
from typer.testing import CliRunner

from shapeflow.cli import stability as cli_stability
from shapeflow.model.dynamics import jacobian_dense
from shapeflow.model.grid import Grid
from shapeflow.model.params import ParameterError, Params
from shapeflow.solve import stability, weakly_nonlinear


@pytest.fixture(autouse=True)
def _raise_on_float_errors():
    with np.errstate(divide="raise", over="raise", invalid="raise"):
        yield


def tan_root() -> float:
    """First nonzero root of x/2 = tan(x/2), i.e. of 2 sin(x/2) - x cos(x/2), which is > 0 at
    x = 2 pi and < 0 at x = 3 pi."""
    return brentq(lambda x: 2 * math.sin(x / 2) - x * math.cos(x / 2), 2 * math.pi, 3 * math.pi, xtol=1e-15, rtol=1e-15)


@pytest.fixture(scope="module")
def found() -> stability.Thresholds:
    return stability.thresholds()


@pytest.fixture(scope="module")
def bounds() -> stability.Boundaries:
    return stability.stability_boundaries()


# ----------------------------------------------------------------------------
# Thresholds
# ----------------------------------------------------------------------------


def test_alpha_c_is_4_pi_squared(found):
    assert found.alpha_c == pytest.approx(4 * math.pi**2, rel=1e-8)


def test_delta_c_is_first_root_of_tan(found):
    assert found.delta_c == pytest.approx(tan_root(), rel=1e-8)


def test_s_mode_alpha_is_xi_squared(found):
    assert found.alpha_S == pytest.approx(tan_root() ** 2, rel=1e-6)


def test_u_mode_alphas_are_4_pi_squared_n_squared(found):
    assert found.alpha_U == pytest.approx([4 * math.pi**2 * n**2 for n in (1, 2, 3)], rel=1e-8)


def test_characteristic_equations_vanish_at_the_spectral_thresholds(found):
    # relative to the determinants' size 1 away from the roots
    assert abs(stability.characteristic_alpha(found.alpha_c)) < 1e-9 * abs(
        stability.characteristic_alpha(found.alpha_c + 1)
    )
    assert abs(stability.characteristic_alpha(found.alpha_S)) < 1e-9 * abs(
        stability.characteristic_alpha(found.alpha_S + 1)
    )
    assert abs(stability.characteristic_delta(found.delta_c)) < 1e-9 * abs(
        stability.characteristic_delta(found.delta_c + 1)
    )
    analytic = stability.analytic_thresholds()
    assert found.alpha_S == pytest.approx(analytic.alpha_S, rel=1e-10)
    assert found.alpha_U == pytest.approx(analytic.alpha_U, rel=1e-10)


# ----------------------------------------------------------------------------
# The operator and its spectrum
# ----------------------------------------------------------------------------


def test_clamped_beam_spectrum_at_zero_activity():
    # Pi'''' = -zeta Pi clamped at both ends: zeta_n = -x_n^4 with cos x cosh x = 1, one root in
    # each (n pi, (n + 1) pi), n >= 1 (the function alternates in sign at multiples of pi).
    f = lambda x: math.cos(x) * math.cosh(x) - 1.0  # noqa: E731
    x = np.array([brentq(f, n * math.pi, (n + 1) * math.pi, xtol=1e-15, rtol=1e-15) for n in range(1, 7)])
    assert stability.spectrum(0.0, 0.0)[:6].real == pytest.approx(-(x**4), rel=1e-8)


@pytest.mark.parametrize("mu, nu", [(0.0, 73.0), (0.0, -20.0), (6.5j, 0.0), (-11.0j, 0.0)])
def test_hermitian_cases_have_real_spectra(mu, nu):
    zeta = stability.converged_spectrum(mu, nu).zeta
    assert np.all(np.abs(zeta.imag) <= 1e-10 * np.maximum(1.0, np.abs(zeta)))


def test_polar_case_is_not_hermitian():
    zeta = stability.converged_spectrum(5.0, 100.0).zeta
    assert np.max(np.abs(zeta.imag)) > 100.0


def _clamped_function(rng: np.random.Generator) -> Polynomial:
    """A random complex polynomial times u^2 (1 - u)^2: satisfies f = f' = 0 at u = 0, 1."""
    q = Polynomial(rng.normal(size=6) + 1j * rng.normal(size=6))
    return q * Polynomial([0, 0, 1]) * Polynomial([1, -1]) ** 2


def _apply(mu: complex, nu: complex, g: Polynomial) -> Polynomial:
    return -g.deriv(4) - mu * g.deriv(3) - nu * g.deriv(2)


def test_adjoint_identity():
    rng = np.random.default_rng(3)
    mu, nu = 2.5 - 1.5j, 40.0 + 7.0j
    x, w = leg.leggauss(20)
    u, w = 0.5 * (x + 1), 0.5 * w
    for _ in range(3):
        f, g = _clamped_function(rng), _clamped_function(rng)
        lhs = w @ (np.conj(f(u)) * _apply(mu, nu, g)(u))  # (f, L g)
        rhs = w @ (np.conj(_apply(-np.conj(mu), np.conj(nu), f)(u)) * g(u))  # (L^dagger f, g)
        assert lhs == pytest.approx(rhs, rel=1e-12)
    # the Galerkin matrices inherit it: A(L^dagger) = A(L)^H
    A, _ = stability.operator_matrices(mu, nu, 24)
    A_adj, _ = stability.operator_matrices(-np.conj(mu), np.conj(nu), 24)
    assert np.max(np.abs(A_adj - A.conj().T)) < 1e-12 * np.max(np.abs(A))


def test_galerkin_matrices_match_the_operator_on_basis_functions():
    basis = stability.galerkin_basis(12)
    mu, nu = 1.0 + 2.0j, 30.0 - 5.0j
    A, M = stability.operator_matrices(mu, nu, 12)
    x, w = leg.leggauss(30)
    u, w = 0.5 * (x + 1), 0.5 * w
    phi = [basis.evaluate(np.eye(12), u, m) for m in range(5)]
    ends = np.array([0.0, 1.0])
    assert np.allclose(basis.evaluate(np.eye(12), ends), 0.0, atol=1e-13)
    assert np.allclose(basis.evaluate(np.eye(12), ends, 1), 0.0, atol=1e-12)
    L_phi = -phi[4] - mu * phi[3] - nu * phi[2]
    assert np.allclose(phi[0].T @ (w[:, None] * L_phi), A, rtol=0, atol=1e-10 * np.max(np.abs(A)))
    assert np.allclose(phi[0].T @ (w[:, None] * phi[0]), M, rtol=0, atol=1e-14)


def test_left_and_right_eigenfunctions_are_biorthogonal():
    mu, nu = 3.0 + 2.0j, 50.0 - 10.0j
    right = stability.modes(mu, nu, k=6)
    left = stability.left_modes(mu, nu, k=6)
    basis = right.basis
    gram = np.array([[basis.inner(left.coeffs[:, m], right.coeffs[:, n]) for n in range(6)] for m in range(6)])
    assert np.allclose(gram, np.eye(6), atol=1e-9)
    # L^dagger psi = conj(zeta) psi, in weak form
    A_adj, M = stability.operator_matrices(-np.conj(mu), np.conj(nu))
    residual = A_adj @ left.coeffs - M @ left.coeffs * np.conj(left.zeta)
    assert np.max(np.abs(residual)) < 1e-10 * np.max(np.abs(left.zeta)) * np.max(np.abs(left.coeffs))


def test_eigenfunctions_satisfy_boundary_conditions_and_equation():
    mu, nu = 2.0 + 1.0j, 60.0 - 4.0j
    m = stability.modes(mu, nu, k=3)
    ends = np.array([0.0, 1.0])
    assert np.max(np.abs(m.Pi(ends))) < 1e-12 and np.max(np.abs(m.Pi(ends, 1))) < 1e-10
    u = np.linspace(0.05, 0.95, 19)
    residual = -m.Pi(u, 4) - mu * m.Pi(u, 3) - nu * m.Pi(u, 2) - m.zeta * m.Pi(u)
    assert np.max(np.abs(residual)) < 1e-7 * np.max(np.abs(m.zeta * m.Pi(u)))


def test_spectral_convergence_with_resolution():
    mu, nu = 6.0 + 4.0j, 120.0 - 30.0j
    sizes = (8, 12, 16, 20, 24, 32, 64)
    errors = stability.convergence_table(mu, nu, sizes, k=4).max(axis=1)
    assert errors[0] > 1e-5  # visibly unresolved at size 8 ...
    assert errors[4] < 1e-11  # ... resolved to round-off by 24: faster than any power of the size
    assert errors[1] / errors[0] < 1e-2 and errors[2] / errors[1] < 1e-2


def test_unresolved_modes_are_rejected_by_the_second_resolution():
    mu, nu = 5.0 + 3.0j, 150.0 - 20.0j
    coarse = stability.converged_spectrum(mu, nu, size=16)
    reference = stability.spectrum(mu, nu, 80)
    kept = len(coarse.zeta)
    assert 0 < kept < 16 and coarse.rejected == 16 - kept
    assert all(np.min(np.abs(reference - z)) <= 1e-8 * max(1.0, abs(z)) for z in coarse.zeta)
    first_rejected = stability.spectrum(mu, nu, 16)[kept]
    assert np.min(np.abs(reference - first_rejected)) > 1e-8 * abs(first_rejected)


def _finite_difference_operator(mu: complex, nu: complex, n: int) -> scipy.sparse.csc_matrix:
    """Second-order central differences of L on n intervals; Pi = 0 at the ends, Pi' = 0 through
    mirror ghosts Pi_{-1} = Pi_1, Pi_{n+1} = Pi_{n-1}. Unknowns Pi_1 .. Pi_{n-1}."""
    h, m = 1.0 / n, n - 1

    def band(stencil: list[float], offsets: list[int], scale: float) -> scipy.sparse.lil_matrix:
        return scipy.sparse.diags(stencil, offsets, shape=(m, m), format="lil", dtype=float) / scale

    d4 = band([1, -4, 6, -4, 1], [-2, -1, 0, 1, 2], h**4)
    d3 = band([-1, 2, -2, 1], [-2, -1, 1, 2], 2 * h**3)
    d2 = band([1, -2, 1], [-1, 0, 1], h**2)
    d4[0, 0] += 1 / h**4  # ghosts fold onto Pi_1 and Pi_{n-1}
    d4[m - 1, m - 1] += 1 / h**4
    d3[0, 0] += -1 / (2 * h**3)
    d3[m - 1, m - 1] += 1 / (2 * h**3)
    return (-d4 - mu * d3 - nu * d2).tocsc()


def test_agrees_with_finite_differences_for_complex_mu_nu():
    mu, nu = 4.0 + 3.0j, 60.0 - 20.0j
    spectral = stability.spectrum(mu, nu)[:3]
    fd = {}
    for n in (400, 800):
        z = scipy.sparse.linalg.eigs(_finite_difference_operator(mu, nu, n), k=6, sigma=0.0, return_eigenvectors=False)
        fd[n] = np.array([z[np.argmin(np.abs(z - s))] for s in spectral])
    assert np.all(np.abs(fd[800] - spectral) / np.abs(spectral) < 1e-4)  # plain second order
    richardson = (4 * fd[800] - fd[400]) / 3
    assert np.all(np.abs(richardson - spectral) / np.abs(spectral) < 1e-7)


# ----------------------------------------------------------------------------
# (alpha, beta) plane: exceptional point, boundaries, Hopf
# ----------------------------------------------------------------------------


def test_exceptional_point_two_leading_eigenvalues_vanish_together(bounds):
    ep = bounds.ep
    z1, z2 = stability.leading_pair(ep.alpha, ep.beta)
    scale = abs(stability.spectrum(ep.beta, ep.alpha)[2])  # the next eigenvalue, O(1e3)
    assert abs(z1) < 1e-5 * scale and abs(z2) < 1e-5 * scale and abs(z1 - z2) < 1e-5 * scale
    assert max(abs(o) for o in ep.offset) < 1e-6  # Newton estimate of the location error
    # a defective zero: 0.01 away in alpha the pair splits by ~sqrt(0.01), far more than 0.01
    y1, y2 = stability.leading_pair(ep.alpha + 1e-2, ep.beta)
    assert abs(y1 - y2) > 100 * abs(z1 - z2)
    # zero is an eigenvalue there by the analytic characteristic determinant too
    d0 = abs(stability.zero_mode_determinant(ep.beta, ep.alpha))
    assert d0 < 1e-8 * abs(stability.zero_mode_determinant(ep.beta, ep.alpha + 1.0))


def test_exceptional_point_converged_in_size(bounds):
    other = stability.exceptional_point(size=32)
    assert other.alpha == pytest.approx(bounds.ep.alpha, abs=1e-8)
    assert other.beta == pytest.approx(bounds.ep.beta, abs=1e-8)


def test_zero_curves_start_and_end_at_the_thresholds(bounds):
    first, second = bounds.first_zero, bounds.second_zero
    assert first[0] == pytest.approx([4 * math.pi**2, 0.0], abs=1e-8)
    assert second[-1] == pytest.approx([tan_root() ** 2, 0.0], abs=1e-7)
    e = [bounds.ep.alpha, bounds.ep.beta]
    for curve in (
        first[-1],
        second[0],
        bounds.collision[np.argmin(np.abs(bounds.collision[:, 1] - e[1]))],
        bounds.hopf[0, :2],
    ):
        assert curve == pytest.approx(e, abs=1e-6)
    assert first[:, 1].max() > bounds.ep.beta + 0.5  # the fold of the first curve: reentrance


def test_boundary_points_satisfy_their_conditions(bounds):
    for alpha, beta in bounds.first_zero[1:-1:5]:
        z1, z2 = stability.leading_pair(alpha, beta)
        assert abs(z1) < 1e-6 and z1.imag == 0 and z2.real < 0  # 1e-11 far from the EP, 1e-7 next to it
        assert abs(stability.zero_mode_determinant(beta, alpha)) < 1e-8 * abs(
            stability.zero_mode_determinant(beta, alpha + 1.0)
        )
    for alpha, beta in bounds.second_zero[1:-1:5]:
        z1, z2 = stability.leading_pair(alpha, beta)
        assert abs(z2) < 1e-6 and z2.imag == 0 and z1.real > 0
    for alpha, beta in bounds.collision[5:-5:10]:
        z1, z2 = stability.leading_pair(alpha, beta)
        # at a collision zeta_1 - zeta_2 ~ sqrt(disc error): small against the pair's spread nearby
        assert abs(z1 - z2) < 1e-3 * abs(z1 - stability.leading_pair(alpha + 1.0, beta)[1])
    for alpha, beta, omega in bounds.hopf[1::10]:
        z1, _ = stability.leading_pair(alpha, beta)
        assert abs(z1.real) < 1e-7 and z1.imag == pytest.approx(omega, rel=1e-9)


def test_hopf_point_at_beta_5_is_a_complex_crossing(bounds):
    h = stability.hopf_point(5.0)
    z1, z2 = stability.leading_pair(h.alpha, 5.0)
    assert abs(z1.real) < 1e-8 and z1.imag == pytest.approx(h.omega, rel=1e-12) and z2 == pytest.approx(np.conj(z1))
    assert stability.leading_pair(h.alpha - 0.5, 5.0)[0].real < 0 < stability.leading_pair(h.alpha + 0.5, 5.0)[0].real
    # stable below: the straight rod loses stability at this Hopf point
    assert all(stability.leading_pair(a, 5.0)[0].real < 0 for a in np.linspace(0.0, h.alpha - 0.5, 40))
    on_line = bounds.hopf[np.argsort(bounds.hopf[:, 1])]
    assert np.interp(5.0, on_line[:, 1], on_line[:, 0]) == pytest.approx(h.alpha, abs=1e-2)


def test_no_hopf_point_below_the_exceptional_point():
    with pytest.raises(ParameterError, match="beta"):
        stability.hopf_point(1.0, alpha_max=200.0)


# ----------------------------------------------------------------------------
# Full six-field model linearised about the straight rod
# ----------------------------------------------------------------------------


def test_sparse_jacobian_is_the_solvers_jacobian():
    params, grid = Params(alpha=20.0, beta=1.0, delta=2.0, eps=3.0), Grid(20, spacing="clustered")
    assert np.array_equal(stability.full_model_jacobian(params, grid).toarray(), jacobian_dense(params, grid))


def test_full_model_slow_eigenvalues_approach_the_slow_manifold():
    params = Params(alpha=20.0, beta=1.0, delta=2.0, eps=3.0)  # complex mu and nu
    diff = []
    for ratio in (1e4, 1e5, 1e6):
        c = stability.compare_with_full_model(stability.stiffness_scaled(params, ratio), count=4)
        assert np.all(c.discretisation_error < 0.05 * c.relative_difference)
        diff.append(c.relative_difference)
    diff = np.array(diff)
    assert np.all(diff[0] < 3e-2) and np.all(diff[0, :2] < 1e-2)  # a fraction of a percent at 1e4
    decade = diff[:-1] / diff[1:]
    assert np.all((decade > 8.0) & (decade < 12.5))  # ~10x per decade of stiffness ratio


# ----------------------------------------------------------------------------
# Weakly nonlinear analysis
# ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def amplitude() -> weakly_nonlinear.AmplitudeEquation:
    return weakly_nonlinear.amplitude_equation()


def test_cubic_amplitude_coefficient(amplitude):
    assert amplitude.cubic == pytest.approx(35 * math.pi / 8 + math.pi**3 / 3, rel=1e-8)
    assert amplitude.linear == pytest.approx(math.pi, rel=1e-10)


def test_speed_constant_matches_the_formula(amplitude):
    # The SM's formula; it evaluates to 14.2596, not the 14.676 quoted in the paper (see next test).
    assert amplitude.speed_constant == pytest.approx(4 * math.pi**2 / math.sqrt(35 / 8 + math.pi**2 / 3), rel=1e-8)
    assert amplitude.amplitude(amplitude.alpha_c + 2.0) == pytest.approx(math.sqrt(2.0 / (35 / 8 + math.pi**2 / 3)))
    alpha = amplitude.alpha_c + np.array([-1.0, 0.0, 0.04, 1.0])
    assert amplitude.speed(alpha) == pytest.approx(
        amplitude.speed_constant * np.sqrt(np.maximum(alpha - amplitude.alpha_c, 0))
    )


def test_speed_constant_matches_the_steady_u_shape(amplitude):
    """Independent check: the planar steady translating filament (tangent angle theta, tension T,
    speed V along y): T' = V sin(theta) - theta' theta'', theta''' = (T - alpha) theta' - V cos(theta),
    T = theta' = theta'' = 0 at the ends; solved on [0, 1/2] by symmetry for a small end angle."""
    a = 2e-3

    def rhs(u, y, p):
        th, k, dk, T = y
        V, alpha = p
        return np.vstack([k, dk, (T - alpha) * k - V * np.cos(th), V * np.sin(th) - k * dk])

    def bc(y0, yh, p):
        return np.array([y0[1], y0[2], y0[3], yh[0], yh[2], y0[0] + a])

    u = np.linspace(0.0, 0.5, 100)
    A = 2 * a  # linear U-mode theta' = A (1 - cos 2 pi u), theta(1/2) = 0
    guess = np.vstack(
        [
            A * (u - np.sin(2 * np.pi * u) / (2 * np.pi)) - a,
            A * (1 - np.cos(2 * np.pi * u)),
            A * 2 * np.pi * np.sin(2 * np.pi * u),
            0 * u,
        ]
    )
    with np.errstate(all="ignore"):
        sol = solve_bvp(rhs, bc, u, guess, p=[-4 * math.pi**2 * A / 2, 4 * math.pi**2], tol=1e-10)
    assert sol.status == 0
    V, alpha = sol.p
    assert abs(V) / math.sqrt(alpha - amplitude.alpha_c) == pytest.approx(amplitude.speed_constant, rel=1e-4)


# ----------------------------------------------------------------------------
# Command line and figures
# ----------------------------------------------------------------------------

runner = CliRunner()


def _json(args: list[str]) -> dict:
    result = runner.invoke(cli_stability.app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_cli_spectrum_json_is_the_library_spectrum():
    out = _json(["spectrum", "--alpha", "50", "--beta", "1", "--delta", "2", "--eps", "3", "--k", "4"])
    expected = stability.spectrum(1.0 + 2.0j, 50.0 - 3.0j)[:4]
    assert np.array(out["eigenvalues"]) == pytest.approx(np.column_stack([expected.real, expected.imag]))


def test_cli_thresholds_ep_and_hopf(found, bounds):
    th = _json(["thresholds"])
    assert (th["alpha_c"], th["alpha_S"], th["delta_c"]) == pytest.approx((found.alpha_c, found.alpha_S, found.delta_c))
    ep = _json(["exceptional-point"])
    assert (ep["alpha"], ep["beta"]) == pytest.approx((bounds.ep.alpha, bounds.ep.beta), abs=1e-9)
    hopf = _json(["hopf", "--beta", "5"])
    assert (hopf["alpha"], hopf["omega"]) == pytest.approx(
        (stability.hopf_point(5.0).alpha, stability.hopf_point(5.0).omega)
    )


def test_cli_boundaries_writes_a_figure_and_json(tmp_path):
    out = _json(["boundaries", "--out", str(tmp_path / "fig.png"), "--alpha-max", "120", "--beta-max", "5"])
    assert (tmp_path / "fig.png").stat().st_size > 10_000
    assert {"first_zero", "second_zero", "collision", "hopf", "exceptional_point"} <= out.keys()
    assert max(p[1] for p in out["hopf"]) == pytest.approx(5.0)  # landed on the box's top edge


def test_cli_table_output():
    result = runner.invoke(cli_stability.app, ["thresholds"])
    assert result.exit_code == 0 and "alpha_c" in result.output and "{" not in result.output


@pytest.mark.parametrize(
    "args, name",
    [
        (["spectrum", "--alpha", "nan"], "alpha"),
        (["spectrum", "--k", "0"], "k"),
        (["spectrum", "--k", "1000"], "k"),
        (["spectrum", "--size", "4"], "size"),
        (["hopf", "--beta", "inf"], "beta"),
        (["boundaries", "--beta-max", "-2"], "beta_max"),
    ],
)
def test_cli_bad_input_exits_2_with_a_clear_message(args, name):
    result = runner.invoke(cli_stability.app, args)
    assert result.exit_code == 2
    assert f"parameter {name}=" in result.output and "Traceback" not in result.output
    assert not isinstance(result.exception, ParameterError)  # handled, not propagated


def _spectrum_via(app: typer.Typer) -> None:
    result = runner.invoke(app, ["stability", "spectrum", "--k", "2", "--json"])
    assert result.exit_code == 0, result.output
    assert np.array(json.loads(result.output)["eigenvalues"])[:, 0] == pytest.approx(
        stability.spectrum(0.0, 0.0)[:2].real
    )
    assert runner.invoke(app, ["stability", "spectrum", "--k", "0"]).exit_code == 2


def test_cli_as_a_sub_command_group():
    parent = typer.Typer()
    parent.add_typer(cli_stability.app, name="stability")
    _spectrum_via(parent)


def test_cli_through_the_main_app():
    from shapeflow.cli import main as cli

    assert "stability" in {group.name for group in cli.app.registered_groups}
    _spectrum_via(cli.app)


def test_cli_figures_writes_the_four_stability_figures(tmp_path):
    paths = _json(["figures", "--out", str(tmp_path / "figs")])["figures"]
    assert len(paths) == 4
    for path in paths:
        assert path.startswith(str(tmp_path / "figs")) and path.endswith(".png")
        with open(path, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
