"""The spectral (Chebyshev) discretisation in u (shapeflow.model.spectral): the conservative identity,
the linearisation about the straight rod against the stability code's threshold, the measured
(geometric) convergence of the U-shape speed and its agreement with the finite volumes'
Richardson extrapolation, the dense block solver, the refused combinations, the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.optimize
from typer.testing import CliRunner

import shapeflow as sf
from shapeflow.analysis.summary import summary
from shapeflow.cli.main import app
from shapeflow.io.runfile import load
from shapeflow.model import spectral
from shapeflow.model.chebyshev import Chebyshev
from shapeflow.model.coefficients import CoefficientTable
from shapeflow.model.grid import Grid
from shapeflow.model.params import ParameterError, Params
from shapeflow.numerics import linalg
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve import stability
from shapeflow.solve.integrate import tangent_flow
from shapeflow.solve.simulate import resume

ALPHA_C = 4.0 * np.pi**2
#: Tight enough that the time-integration error of the U-shape speed (3e-16 relative at N = 16,
#: measured against rtol 1e-11) stays far below the spatial errors compared.
TIGHT = SolverSettings(rtol=1e-10, atol=1e-13)


def speed(grid: Grid, t_end: float = 0.3) -> float:
    """The U-shape's (alpha = 50) speed at t_end, past its transient (the summary's mean |v|)."""
    ds = sf.simulate(Params(alpha=50.0), t_end=t_end, n_out=10, grid=grid, settings=TIGHT)
    assert summary(ds)["classification"] == "fixed_point"
    return summary(ds)["speed_mean"]


@pytest.mark.parametrize("n", [8, 13, 32])
def test_clenshaw_curtis_sum_of_the_derivative_is_the_end_difference(n):
    """sum_j w_j (D v)_j = v_N - v_0 for any node values (D v is the derivative of the degree-N
    interpolant, a polynomial of degree N - 1 that the (N+1)-point rule integrates exactly)."""
    grid = Grid(n, discretisation="spectral")
    D = spectral.differentiation(grid)
    v = np.random.default_rng(n).standard_normal((n + 1, 6))
    lhs = grid.weights @ (D @ v)
    # round-off: |D| ~ N^2, so the sum carries ~ N^2 eps |v| (measured 3e-14 at N = 32)
    assert np.abs(lhs - (v[-1] - v[0])).max() < 1e-15 * n**2 * np.abs(v).max() * 10
    assert np.array_equal(D, Chebyshev(n).D)  # the steady BVP's matrix, L = 1


def test_jacobian_and_jvp_are_the_derivative_of_the_rhs():
    """The analytic Jacobian against the complex-step jvp (exact to round-off: an independent route
    through the compiled rhs) and against central differences, at a curved state with all activities."""
    grid, params = Grid(16, discretisation="spectral"), Params(alpha=50.0, beta=3.0, delta=2.0, eps=1.0)
    y = 0.1 * np.random.default_rng(1).standard_normal(6 * (grid.n - 1))
    coef = params.coefficients(grid.n + 1)
    J = spectral.jacobian_dense(params, grid, y)
    model = spectral.spectral(CoefficientTable(coef), grid, 0.0, params)
    for seed in range(3):
        w = np.random.default_rng(2 + seed).standard_normal(y.size)
        jvp = np.empty(y.size)
        spectral.jvp(model, y, w, jvp)
        # round-off of the sums in J w (|J| ~ 1e9 from the stiff modes): measured 4e-16 of max |J w|
        assert np.abs(J @ w - jvp).max() < 1e-13 * np.abs(jvp).max()
    e = 1e-6
    fd = (spectral.evaluate(y + e * w, coef, grid) - spectral.evaluate(y - e * w, coef, grid)) / (2 * e)
    # central differences: O(e^2 f''') + round-off eps |f| / e, measured 1e-11 of |fd|
    assert np.abs(J @ w - fd).max() < 1e-8 * np.abs(fd).max()


def test_straight_rod_threshold_is_the_stability_codes_alpha_c():
    """The leading eigenvalue of the linearisation crosses zero at the slow-manifold threshold
    4 pi^2 (solve/stability.py), to the root finder's accuracy, for N = 16 and 24; below it the
    whole spectrum is stable (no spurious positive eigenvalue of the collocation)."""
    reference = stability.alpha_threshold()
    assert abs(reference - ALPHA_C) < 1e-9 * ALPHA_C

    def leading(alpha: float, n: int) -> float:
        ev = np.linalg.eigvals(spectral.jacobian_dense(Params(alpha=alpha), Grid(n, discretisation="spectral")))
        return float(ev.real.max())

    for n in (16, 24):
        root = scipy.optimize.brentq(lambda a: leading(a, n), ALPHA_C - 2.0, ALPHA_C + 2.0, xtol=1e-12)
        # measured |root - 4 pi^2| / 4 pi^2 = 2e-12 (N = 16), 2e-11 (N = 24): the round-off of an
        # eigenvalue near 0 of a matrix with |J| ~ 1e8 (the stiff stretch modes)
        assert abs(root - reference) < 1e-9 * reference
        assert leading(ALPHA_C - 1.0, n) < 0.0 < leading(ALPHA_C + 1.0, n)


def test_finite_volumes_converge_at_second_order_to_the_spectral_zero_eigenvalue():
    """At alpha = 4 pi^2 the FV model's leading eigenvalue tends to the spectral one (0 to 1e-8)
    at second order: N = 100, 200 halve the spacing and quarter the error."""
    spectral_zeta = np.linalg.eigvals(spectral.jacobian_dense(Params(alpha=ALPHA_C), Grid(24, discretisation="spectral")))
    zeta0 = spectral_zeta.real.max()
    fv = [stability.full_model_slow_eigenvalues(Params(alpha=ALPHA_C), Grid(n), k=4)[0].real for n in (100, 200)]
    ratio = (fv[0] - zeta0) / (fv[1] - zeta0)
    assert abs(zeta0) < 1e-7  # measured 3e-9: a double eigenvalue at round-off
    assert 3.9 < ratio < 4.1  # measured 4.0006: second order
    richardson = (4.0 * fv[1] - fv[0]) / 3.0
    assert abs(richardson - zeta0) < 1e-2 * abs(fv[1])  # measured 3e-4 of the N = 200 error


def test_u_shape_speed_converges_geometrically():
    """N = 12, 14, 16 against N = 20: the error falls geometrically, by a factor < 0.1 per two
    intervals (measured relative errors 6.9e-6, 5.0e-7, 3.5e-8, of alternating sign; N = 20's own
    is 5.5e-10), and the fit of log error against N has a slope < -1.2 (measured -1.33)."""
    best = speed(Grid(20, discretisation="spectral"))
    ns = np.array([12, 14, 16])
    err = np.array([abs(speed(Grid(int(n), discretisation="spectral")) - best) / best for n in ns])
    assert np.all(err[1:] < 0.1 * err[:-1])
    assert np.polyfit(ns, np.log(err), 1)[0] < -1.2
    assert err[-1] < 1e-7


@pytest.mark.slow
def test_u_shape_speed_converged_and_agrees_with_finite_volume_richardson():
    """N = 12 .. 24 against N = 32 (geometric, the error at N = 24 below 1e-10 relative; measured
    7.8e-12), and the spectral speed against the FV speeds at N = 200, 400 extrapolated at second
    order, to that extrapolation's accuracy (estimated by the (100, 200) extrapolation's distance)."""
    best = speed(Grid(32, discretisation="spectral"))
    ns = np.array([12, 16, 20, 24])
    err = np.array([abs(speed(Grid(int(n), discretisation="spectral")) - best) / best for n in ns])
    assert np.all(np.diff(np.log(err)) < -3.0)  # each 4 intervals: a factor > 20 (measured 60..200)
    assert err[-1] < 1e-10
    fv = {n: speed(Grid(n)) for n in (100, 200, 400)}
    fine, coarse = (4.0 * fv[400] - fv[200]) / 3.0, (4.0 * fv[200] - fv[100]) / 3.0
    assert abs(fine - best) < abs(fine - coarse)
    assert abs(fv[400] - best) > 10 * abs(fine - best)  # the extrapolation is what agrees


def test_dense_block_solver_is_lu_with_partial_pivoting():
    """One block of size 60 (a dense LU), and 5 blocks of 7, against LAPACK, on matrices that need
    pivoting (zero leading entries)."""
    rng = np.random.default_rng(4)
    for nb, b in ((1, 60), (5, 7)):
        lower, diag, upper = (rng.standard_normal((nb, b, b)) for _ in range(3))
        diag[:, 0, 0] = 0.0
        A = np.zeros((nb * b, nb * b))
        for i in range(nb):
            A[i * b : (i + 1) * b, i * b : (i + 1) * b] = diag[i]
            if i > 0:
                A[i * b : (i + 1) * b, (i - 1) * b : i * b] = lower[i]
            if i < nb - 1:
                A[i * b : (i + 1) * b, (i + 1) * b : (i + 2) * b] = upper[i]
        Dinv, Lc, Uc = (np.empty((nb, b, b)) for _ in range(3))
        assert linalg.bt_factor(lower, diag, upper, Dinv, Lc, Uc, np.empty((b, b)), np.empty(b, np.int64))
        rhs = rng.standard_normal(nb * b)
        x = rhs.copy()
        linalg.bt_solve(Dinv, Lc, Uc, x)
        exact = np.linalg.solve(A, rhs)
        assert np.abs(x - exact).max() < 1e-13 * np.linalg.cond(A) * np.abs(exact).max()
    singular = np.zeros((1, 9, 9))
    assert not linalg.bt_factor(singular, singular, singular, *(np.empty((1, 9, 9)) for _ in range(3)), np.empty((9, 9)), np.empty(9, np.int64))


def test_default_grid_is_unchanged():
    """The default discretisation is the finite volumes, with the same nodes and run-file entries as before."""
    assert Grid(100) == Grid(100, discretisation="finite-volume")
    assert np.array_equal(Grid(100).u, np.linspace(0.0, 1.0, 101))
    assert "discretisation" not in Grid(100).as_dict()
    assert Grid(**Grid(20, discretisation="spectral").as_dict()).spectral


@pytest.mark.parametrize(
    "changes, name",
    [
        ({"left": "clamped"}, "left"),
        ({"right": "hinged"}, "right"),
        ({"tip_force": 1.0}, "tip_force"),
        ({"temperature": 1e-3}, "temperature"),
        ({"gravity": (0.0, 1.0, 0.0)}, "flow"),
        ({"hydro": "sbt"}, "hydro"),
    ],
)
def test_unsupported_combinations_are_refused_by_name(changes, name):
    with pytest.raises(ParameterError, match=f"spectral.*{name}"):
        sf.simulate(Params(alpha=50.0, **changes), t_end=0.01, grid=Grid(12, discretisation="spectral"))


def test_unsupported_grids_profiles_and_tangents_are_refused():
    with pytest.raises(ParameterError, match="spacing"):
        Grid(12, spacing="clustered", discretisation="spectral")
    with pytest.raises(ParameterError, match="intervals n=300"):
        Grid(300, discretisation="spectral")
    with pytest.raises(ParameterError, match="discretisation='fd'"):
        Grid(12, discretisation="fd")
    grid = Grid(12, discretisation="spectral")
    with pytest.raises(ParameterError, match="profiles"):
        sf.simulate(Params(alpha=50.0), t_end=0.01, grid=grid, profiles={"alpha": "50 + u"})
    y = np.zeros(6 * (grid.n - 1))
    with pytest.raises(ParameterError, match="tangent vectors"):
        next(tangent_flow(Params(alpha=50.0), grid, y, np.array([0.0, 0.1]), np.ones((1, y.size))))


def test_cli_run_and_summary(tmp_path):
    """`shapeflow run --discretisation spectral` writes a run file that records the discretisation and
    whose summary is that of the same run made in process; a clamped end is refused (exit 2)."""
    out = tmp_path / "s.nc"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "shapeflow"]
    subprocess.run([*cmd, "run", "--preset", "u-shape", "--n", "16", "--discretisation", "spectral", "--t-end", "0.3",
                    "--n-out", "10", "--out", str(out), "--quiet"], check=True, env=env)  # fmt: skip
    done = subprocess.run([*cmd, "summary", str(out), "--json"], check=True, env=env, capture_output=True, text=True)
    result = json.loads(done.stdout)
    assert json.loads(load(out).attrs["config_json"])["grid"]["discretisation"] == "spectral"
    ds = sf.simulate(Params.preset("u-shape"), t_end=0.3, n_out=10, grid=Grid(16, discretisation="spectral"))
    assert result["classification"] == summary(ds)["classification"] == "fixed_point"
    assert result["speed_mean"] == pytest.approx(summary(ds)["speed_mean"], rel=1e-12)  # the same run: round-off
    bad = CliRunner().invoke(app, ["run", "--n", "16", "--discretisation", "spectral", "--left", "clamped", "--out", str(tmp_path / "x.nc")])
    assert bad.exit_code == 2 and "left" in bad.output


def test_interrupted_spectral_run_resumes_exactly():
    """A stop request at an output, then resume from the run file's Dataset: the same frames as the
    uninterrupted run, bit for bit (the grid, discretisation included, comes back from the file)."""
    grid, params = Grid(12, discretisation="spectral"), Params(alpha=50.0)
    full = sf.simulate(params, 0.05, n_out=10, grid=grid)
    outputs = []

    def should_stop() -> str | None:
        outputs.append(None)
        return "enough" if len(outputs) > 5 else None

    with pytest.raises(sf.SolverFailure, match="enough") as info:
        sf.simulate(params, 0.05, n_out=10, grid=grid, should_stop=should_stop)
    partial = info.value.dataset
    assert partial.attrs["status"] == "interrupted"
    resumed = resume(partial)
    np.testing.assert_array_equal(resumed["Pi"].values, full["Pi"].values)
    np.testing.assert_array_equal(resumed["u"].values, grid.u)
