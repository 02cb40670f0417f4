"""Weak order of the thermal stepper's stationary moments under step refinement (issue 17;
docs/theory.md, "Weak order under step refinement"; the study: benchmarks/thermal_weak_order.py).

The system is the study's tiny resolvable rod: N = 8, kT_par = kT_perp = 30, kR_par = 1,
gR = 0.03 (linear relaxation rates 189-8356 / T), kB T = 1 (l_p = L), started from an exact
Boltzmann draw; its Boltzmann distribution is a product of Gaussians, so each energy's
equipartition ratio is exactly 1."""

from __future__ import annotations

import numpy as np
import pytest

from shapeflow.analysis.thermal import field_energy_ratios, weak_order_fit
from shapeflow.model.grid import Grid
from shapeflow.model.noise import equilibrium_std, kinematic_matrix, midpoint_drags
from shapeflow.model.params import ParameterError, Params
from shapeflow.numerics.stochastic import linear_variance_ratio
from shapeflow.solve.brownian import brownian, refinement_levels

PARAMS, GRID, TEMPERATURE = Params(kT_par=30.0, kT_perp=30.0, kR_par=1.0, gR=0.03), Grid(8), 1.0
COEF = PARAMS.coefficients(GRID.n + 1)


def _boltzmann_state(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal(GRID.n_unknowns) * equilibrium_std(COEF, GRID.dn, TEMPERATURE)


def _block_mean(x: np.ndarray, blocks: int = 20) -> tuple[float, float]:
    b = x[: len(x) // blocks * blocks].reshape(blocks, -1).mean(axis=1)
    return float(b.mean()), float(b.std(ddof=1) / np.sqrt(blocks))


def _field(states: np.ndarray, field: str) -> np.ndarray:
    """Equipartition ratio per state of ``strain`` (stretch + shear, 3 dof a node) or ``bending``."""
    r = field_energy_ratios(states, COEF, GRID, TEMPERATURE)
    return (r[:, 2] + 2.0 * r[:, 3]) / 3.0 if field == "strain" else r[:, 0]


def test_refinement_levels_finest_level_is_the_brownian_run():
    """The finest level is brownian()'s run with the same seed, to the bit; one level is the run
    at dt_max; the coarse levels see the same path (they stay close to the fine one)."""
    y0 = _boltzmann_state(3)
    levels = refinement_levels(PARAMS, 4e-3, 2e-4, 3, TEMPERATURE, 5, GRID, y0, "shifted-euler")
    fine = brownian(PARAMS, 4e-3, 5e-5, TEMPERATURE, 5, GRID, n_out=80, y0=y0, scheme="shifted-euler")
    assert np.array_equal(levels[2], fine.states[4::4])
    (one,) = refinement_levels(PARAMS, 4e-3, 2e-4, 1, TEMPERATURE, 5, GRID, y0, "shifted-euler")
    assert np.array_equal(one, brownian(PARAMS, 4e-3, 2e-4, TEMPERATURE, 5, GRID, n_out=20, y0=y0, scheme="shifted-euler").states[1:])
    other = brownian(PARAMS, 4e-3, 2e-4, TEMPERATURE, 6, GRID, n_out=20, y0=y0, scheme="shifted-euler").states[1:]
    # coupled: the levels differ by the scheme's strong error, an independent path by the thermal scale
    assert np.abs(levels[0] - levels[2]).mean() < 0.5 * np.abs(other - levels[2]).mean()
    with pytest.raises(ParameterError, match="levels"):
        refinement_levels(PARAMS, 4e-3, 2e-4, 0, TEMPERATURE, 5, GRID, y0)


def test_weak_order_fit_recovers_a_power_law():
    """Changes m(dt) - m(dt / 2) of m(dt) = 1 + C dt^p give back p and C (exact data)."""
    dt = 1e-3 / 2.0 ** np.arange(4)
    changes = 0.3 * dt**1.5 * (1.0 - 2.0**-1.5)
    p, p_err, c = weak_order_fit(dt, changes, 0.01 * np.abs(changes))
    assert p == pytest.approx(1.5, abs=1e-12) and c == pytest.approx(0.3, rel=1e-10)
    assert p_err == pytest.approx(0.01 / np.sqrt(np.sum((np.log(dt) - np.log(dt).mean()) ** 2)), rel=1e-10)
    with pytest.raises(ParameterError, match="one sign"):
        weak_order_fit(dt, np.array([1.0, -1.0, 1.0, 1.0]), np.ones(4))


def test_linear_euler_variance_is_one_over_one_plus_half_lambda_dt():
    """The linearised drift-implicit Euler step damps each mode's variance by 1 / (1 + lambda dt / 2):
    the mean of the variance ratios over the unknowns is that factor's mean over the modes of
    H^1/2 M H^1/2 (a trace); the shifted Euler and midpoint steps are exact."""
    dt = 1e-4
    A = kinematic_matrix(np.zeros(GRID.n_unknowns), COEF, GRID.dm, GRID.dn)
    h = equilibrium_std(COEF, GRID.dn, 1.0) ** -1  # H^1/2
    M = (A / (midpoint_drags(COEF) * GRID.dm[:, None]).reshape(-1)) @ A.T
    lam = np.linalg.eigvalsh(h[:, None] * M * h[None, :])
    assert np.mean(linear_variance_ratio(COEF, GRID.dm, GRID.dn, dt, "euler")) == pytest.approx(np.mean(1.0 / (1.0 + lam * dt / 2.0)), rel=1e-9)
    for scheme in ("shifted-euler", "midpoint"):
        assert np.max(np.abs(linear_variance_ratio(COEF, GRID.dm, GRID.dn, dt, scheme) - 1.0)) < 1e-9


@pytest.mark.slow
def test_euler_stationary_strain_energy_has_a_measured_weak_order():
    """Drift-implicit Euler ("euler"), dt = 1e-4 .. 1.25e-5 on one Brownian path (lambda_max dt =
    0.84 .. 0.10), 0.5 T: the stationary strain energy's bias falls at a fitted weak order p resolved
    to < 0.05, within 0.1 of the linearised scheme's over the same steps (0.81, by the discrete
    Lyapunov equation; it tends to 1 as dt -> 0), and the bias at the coarsest step is the linear
    one within 3 standard errors. Measured (benchmarks/thermal_weak_order.py, 2 T): p = 0.766 +- 0.013,
    the changes 3-8% above the linear ones (the nonlinear part at l_p = L): hence 0.1."""
    dt = 1e-4 / 2.0 ** np.arange(4)
    levels = refinement_levels(PARAMS, 0.5, dt[0], 4, TEMPERATURE, 1, GRID, _boltzmann_state(1), "euler")
    strain = [_field(states, "strain") for states in levels]
    changes = np.array([_block_mean(strain[j] - strain[j + 1]) for j in range(3)])
    assert np.all(np.abs(changes[:, 0]) > 5 * changes[:, 1]), changes  # each change resolved
    p, p_err, c = weak_order_fit(dt[:-1], changes[:, 0], changes[:, 1])
    linear = np.array([np.mean(linear_variance_ratio(COEF, GRID.dm, GRID.dn, h, "euler").reshape(-1, 6)[:, :3]) for h in dt])
    p_linear, _, _ = weak_order_fit(dt[:-1], linear[:-1] - linear[1:], np.abs(linear[:-1] - linear[1:]))
    assert p_err < 0.05 and abs(p - p_linear) < 0.1, (p, p_err, p_linear)
    tiny = np.array([1e-7, 5e-8])  # the linear scheme's order as dt -> 0: 1
    ratios = [np.mean(linear_variance_ratio(COEF, GRID.dm, GRID.dn, h, "euler")) for h in (*tiny, 2.5e-8)]
    assert weak_order_fit(tiny, -np.diff(ratios), np.ones(2) * 1e-12)[0] == pytest.approx(1.0, abs=0.01)
    bias, error = _block_mean(strain[0])
    assert abs(bias - linear[0]) < 3 * error, (bias, linear[0], error)


@pytest.mark.slow
def test_midpoint_converges_and_midpoint_redraw_does_not():
    """dt = 2e-4 .. 2.5e-5 on one path, 1 T: the full model's Stratonovich midpoint ("midpoint")
    has its bending energy at equipartition within 3 standard errors at every step, while
    "midpoint-redraw" is 7% low at 2.5e-5, where it redraws no bending mode (all resolved; only the
    stiff fields are reset to 0 before each step and redrawn after it), and lower there than at 2e-4
    (6 bending modes redrawn): it converges to another measure (docs/theory.md). Measured (2 T):
    midpoint -0.1 +- 1%; redraw -4.9, -6.3, -6.9, -7.1% (+- 0.6%), change 2e-4 -> 2.5e-5 +2.2 +- 0.5%.
    The redraw's half pins the documented defect: a fix turns it around."""
    y0 = _boltzmann_state(1)
    mid = refinement_levels(PARAMS, 1.0, 2e-4, 4, TEMPERATURE, 1, GRID, y0, "midpoint")
    red = refinement_levels(PARAMS, 1.0, 2e-4, 4, TEMPERATURE, 1, GRID, y0, "midpoint-redraw")
    for states in mid:
        mean, error = _block_mean(_field(states, "bending"))
        assert abs(mean - 1.0) < 3 * error, (mean, error)
    mean, error = _block_mean(_field(red[3], "bending"))
    assert mean - 1.0 < -0.04 and mean - 1.0 < -5 * error, (mean, error)
    change, change_error = _block_mean(_field(red[0], "bending") - _field(red[3], "bending"))
    assert change > 3 * change_error, (change, change_error)
