"""The time-dependent solver against analytic limits, the linear theory and the paper's numbers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

import shapeflow as sf
from shapeflow.model import initial
from shapeflow.numerics import rodas
from shapeflow.numerics.stepping import output_times
from shapeflow.solve.integrate import integrate

from .test_dynamics import mirror, rotate_about_e1

ALPHA_C = 4 * np.pi**2
#: The SM's weakly nonlinear speed constant, from its formula 4 pi^2 / sqrt(35/8 + pi^2/3) = 14.2595.
C_FORMULA = 4 * np.pi**2 / np.sqrt(35 / 8 + np.pi**2 / 3)
#: The value the paper quotes for the same constant (main text and SM). It does not equal the formula;
#: the simulations below side with the formula. The issue's acceptance check uses the quoted value.
C_QUOTED = 14.676


def clamped_eigenvalue(alpha: float) -> float:
    """Leading eigenvalue zeta < 0 of -d4 - alpha d2 with Pi = Pi' = 0 at u = 0, 1, from the
    characteristic determinant of Pi'''' + alpha Pi'' + zeta Pi = 0 (independent of the solver)."""

    def det(zeta: float) -> float:
        root = np.sqrt(alpha**2 - 4 * zeta)
        a, b = np.sqrt((root - alpha) / 2), np.sqrt((root + alpha) / 2)
        ch, sh, c, s = np.cosh(a), np.sinh(a), np.cos(b), np.sin(b)
        M = np.array(
            [
                [1, 0, 1, 0],
                [0, a, 0, b],
                [ch, sh, c, s],
                [a * sh, a * ch, -b * s, b * c],
            ]
        )
        return np.linalg.det(M) / np.cosh(a)

    zetas = -np.logspace(-3, 3.5, 4000)
    values = np.array([det(z) for z in zetas])
    i = int(np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0])
    return brentq(det, zetas[i + 1], zetas[i], xtol=1e-13)


def test_straight_rod_stays_straight_with_all_activities():
    params = sf.Params(alpha=50.0, beta=5.0, delta=10.0, eps=3.0)
    grid = sf.Grid(100)
    traj = integrate(params, grid, np.zeros(grid.n_unknowns), output_times(1.0, 10))
    assert np.max(np.abs(traj.Y)) < 1e-300


def test_decay_rate_below_threshold_matches_slow_manifold_eigenvalue():
    params = sf.Params(alpha=30.0)
    grid = sf.Grid(100)
    settings = sf.SolverSettings(rtol=1e-9, atol=1e-15)
    ds = sf.simulate(params, 0.05, n_out=50, grid=grid, settings=settings, y0="random", seed=4)
    amplitude = np.sqrt(grid.integrate((ds["Pi"].values[..., 1:] ** 2).sum(-1), axis=-1))
    late = ds["t"].values >= 0.02
    rate = np.polyfit(ds["t"].values[late], np.log(amplitude[late]), 1)[0]
    zeta = clamped_eigenvalue(30.0)
    assert zeta < 0
    assert rate == pytest.approx(zeta, rel=0.02)


def test_u_shape_translates_rigidly_with_the_exact_speed_law(u_shape_run):
    s = sf.summary(u_shape_run)
    assert s["speed_spread"] < 1e-4  # |v| uniform along the rod
    assert s["angular_speed_mean"] < 1e-6 * s["speed_mean"]  # pure translation
    assert s["speed_mean"] == pytest.approx(2 * 50.0 * np.sin(s["kappa_bar"] / 2), rel=1e-3)


def test_speed_near_onset_within_two_percent_of_the_quoted_law():
    ds = sf.simulate(sf.Params(alpha=42.0), 1.5, n_out=30)
    speed = sf.summary(ds)["speed_mean"]
    assert speed == pytest.approx(C_QUOTED * np.sqrt(42.0 - ALPHA_C), rel=0.02)


def test_onset_and_speed_constant_fitted_from_simulations():
    """v^2 is quadratic in alpha near onset: its root is the threshold alpha_c and its slope there
    is C^2. Both agree with the SM's formulas (alpha_c = 4 pi^2, C = 4 pi^2 / sqrt(35/8 + pi^2/3))."""
    alphas = np.array([40.5, 41.5, 43.0])
    speeds = np.array([sf.summary(sf.simulate(sf.Params(alpha=a), 2.5, n_out=5))["speed_mean"] for a in alphas])
    fit = np.polyfit(alphas, speeds**2, 2)
    alpha_0 = brentq(lambda a: np.polyval(fit, a), 38.0, 40.4)
    C_fit = np.sqrt(np.polyval(np.polyder(fit), alpha_0))
    assert alpha_0 == pytest.approx(ALPHA_C, rel=2e-3)
    assert C_fit == pytest.approx(C_FORMULA, rel=2e-3)
    assert abs(C_fit / C_QUOTED - 1) > 0.02  # the quoted 14.676 is not the onset constant


def u_speed(n: int, rtol: float = 1e-6, method: str = "rodas5") -> float:
    settings = sf.SolverSettings(rtol=rtol, atol=rtol * 1e-3, method=method)
    ds = sf.simulate(sf.Params(alpha=50.0), 1.0, n_out=5, grid=sf.Grid(n), settings=settings)
    return sf.summary(ds)["speed_mean"]


def test_u_shape_speed_converges_at_second_order_in_space_and_is_tolerance_converged():
    s50, s100, s200 = (u_speed(n) for n in (50, 100, 200))
    order = np.log2(abs(s50 - s100) / abs(s100 - s200))
    assert order == pytest.approx(2.0, abs=0.15)
    assert abs(u_speed(100, rtol=5e-7) - s100) < 0.1 * abs(s100 - s200)


def test_rotated_perturbation_gives_the_same_motion():
    grid = sf.Grid(60)
    y0 = initial.random(grid, seed=7)
    params = sf.Params(alpha=50.0)
    s0 = sf.summary(sf.simulate(params, 0.8, n_out=4, grid=grid, y0=y0))
    s1 = sf.summary(sf.simulate(params, 0.8, n_out=4, grid=grid, y0=rotate_about_e1(y0, 1.1)))
    assert s1["speed_mean"] == pytest.approx(s0["speed_mean"], rel=1e-6)
    assert s1["kappa_bar"] == pytest.approx(s0["kappa_bar"], rel=1e-6)


@pytest.mark.parametrize("params", [sf.Params(delta=10.0), sf.Params(alpha=50.0, eps=3.0)], ids=["delta", "eps"])
def test_flipping_the_chiral_activity_mirrors_the_motion(params):
    grid = sf.Grid(60)
    y0 = initial.random(grid, seed=5)
    flipped = params.replace(delta=-params.delta, eps=-params.eps)
    a = integrate(params, grid, y0, output_times(0.5, 5))
    b = integrate(flipped, grid, mirror(y0), output_times(0.5, 5))
    scale = np.abs(a.Y[-1]).max()
    np.testing.assert_allclose(mirror(b.Y[-1]), a.Y[-1], rtol=0, atol=1e-6 * scale)
    assert not np.allclose(b.Y[-1], a.Y[-1], atol=1e-3 * scale)  # the motion really is chiral


def test_solver_failure_keeps_the_partial_trajectory_and_says_why():
    with pytest.raises(sf.SolverFailure) as info:
        sf.simulate(sf.Params.preset("limit-cycle"), 0.5, n_out=50, settings=sf.SolverSettings(max_steps=300))
    ds = info.value.dataset
    assert "max_steps" in str(info.value) and "t=" in str(info.value)
    assert ds.attrs["complete"] == 0
    assert 1 < ds.sizes["t"] < 51
    assert np.all(np.isfinite(ds["Pi"].values))


def test_initial_condition_as_callables_equals_arrays_and_the_paper_default():
    grid = sf.Grid(40)

    def bump(u):
        return initial.EPS0 * np.outer(np.sin(2 * np.pi * u), [0.0, 1.0, 1.0])

    from_callables = sf.simulate(sf.Params(alpha=50.0), 0.05, n_out=5, grid=grid, y0=(lambda u: bump(u) + [1.0, 0.0, 0.0], bump))
    from_arrays = sf.simulate(sf.Params(alpha=50.0), 0.05, n_out=5, grid=grid, y0=(bump(grid.u) + [1.0, 0.0, 0.0], bump(grid.u)))
    default = sf.simulate(sf.Params(alpha=50.0), 0.05, n_out=5, grid=grid)
    np.testing.assert_array_equal(from_callables["Pi"].values, from_arrays["Pi"].values)
    np.testing.assert_array_equal(from_callables["Pi"].values, default["Pi"].values)


def fixed_step_orders(method: str, steps: tuple[int, ...] = (256, 512, 1024), reuse: rodas.Reuse | None = None) -> np.ndarray:
    """Observed orders from the errors at t = 0.5 after each number of fixed steps (the error test
    switched off by loose tolerances) on a rod with O(1) stiffnesses and drags, all activities
    on, against a tight adaptive RODAS5 reference; reuse: the Jacobian policy (default: the method's)."""
    params = sf.Params(kT_par=1, kT_perp=1, kR_par=1, kR_perp=1, gT=1, gR=1, alpha=3, beta=1, delta=2, eps=0.5)
    grid = sf.Grid(8)
    y0 = 0.2 * np.random.default_rng(0).standard_normal(grid.n_unknowns)
    t_out = np.array([0.0, 0.5])
    reference = integrate(params, grid, y0, t_out, sf.SolverSettings(rtol=1e-13, atol=1e-15)).Y[-1]
    errors = []
    for n in steps:
        h = 0.5 / n
        loose = sf.SolverSettings(rtol=0.1, atol=1.0, h0=0.999 * h, h_max=h, h_min=1e-16, method=method)
        traj = integrate(params, grid, y0, t_out, loose, reuse=reuse)
        assert (traj.stats["n_steps"], traj.stats["n_rejected"]) == (n, 0)
        errors.append(np.abs(traj.Y[-1] - reference).max())
    return np.log2(np.array(errors[:-1]) / np.array(errors[1:]))


@pytest.mark.parametrize("method, order", [(name, tableau.order) for name, tableau in rodas.METHODS.items()])
def test_time_stepper_converges_at_its_design_order(method, order):
    """Fixed steps (:func:`fixed_step_orders`): the error falls like h^order (RODAS4 still
    approaches 4 from above at these steps)."""
    observed = fixed_step_orders(method)
    assert np.all((observed > order - 0.3) & (observed < order + 0.6)), observed


def test_both_methods_agree_on_the_u_shape_speed():
    speeds = [u_speed(50, method=m) for m in ("rodas4", "rodas5")]
    assert speeds[0] == pytest.approx(speeds[1], rel=1e-6)
