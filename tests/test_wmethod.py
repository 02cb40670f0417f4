"""The Rosenbrock-W methods: order conditions, stability with an old factorisation, fixed-step
orders with the exact and with a stale Jacobian (where the RODAS methods lose order), adaptive
runs against RODAS5, the tangent path, and the reuse counters of the run file."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import shapeflow as sf
from shapeflow.numerics import rodas
from shapeflow.solve.integrate import integrate, tangent_flow

from .test_attractors import SOFT
from .test_solver import fixed_step_orders


def classical(tab: rodas.Tableau) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(alpha, Gamma, b, b_hat) of the published form (Hairer & Wanner IV.7, Eq. 7.4), recovered from
    the transformed tableau the stepper uses: Gamma^-1 = diag(1 / gamma) - C, alpha = a Gamma."""
    s = tab.c.size
    Gamma = np.linalg.inv(np.eye(s) / tab.gamma - tab.C)
    return tab.a @ Gamma, Gamma, tab.b @ Gamma, (tab.b - tab.e) @ Gamma


def conditions(alpha: np.ndarray, Gamma: np.ndarray, w: np.ndarray) -> dict[tuple[str, int], list[float]]:
    """Residuals of the order conditions of the weights w (Butcher trees of y' = f(y) with the stage
    matrix A: ("classical", p) with A = J, trees to order 4; ("W", p) for any A, the trees with
    f-nodes and A-nodes apart, to order 3). Derived from k = h f(y + alpha k) + h A Gamma k."""
    one = np.ones(w.size)
    a1, g1, B = alpha @ one, Gamma @ one, alpha + Gamma
    return {
        ("classical", 1): [w @ one - 1],
        ("classical", 2): [w @ B @ one - 1 / 2],
        ("classical", 3): [w @ a1**2 - 1 / 3, w @ B @ B @ one - 1 / 6],
        ("classical", 4): [w @ a1**3 - 1 / 4, w @ (a1 * (alpha @ B @ one)) - 1 / 8, w @ B @ a1**2 - 1 / 12,
                           w @ B @ B @ B @ one - 1 / 24],  # fmt: skip
        ("W", 1): [w @ one - 1],
        ("W", 2): [w @ a1 - 1 / 2, w @ g1],
        ("W", 3): [w @ alpha @ a1 - 1 / 6, w @ alpha @ g1, w @ Gamma @ a1, w @ Gamma @ g1],
    }


def order_of(res: dict[tuple[str, int], list[float]], kind: str) -> int:
    """The highest p whose conditions of this kind, and all below, hold to 1e-12 (of those computed)."""
    p = 0
    while (kind, p + 1) in res and max(map(abs, res[kind, p + 1])) < 1e-12:
        p += 1
    return p


@pytest.mark.parametrize("name", list(rodas.ALL_METHODS))
def test_order_conditions_hold_to_the_declared_orders_and_fail_above(name):
    """The classical order of the new solution and of the embedded one and the W-order, from the
    coefficients as the stepper uses them; a computed order that equals the highest computed
    (4 classical, 3 W) is only a lower bound (RODAS5's classical order 5 is not checked here).
    ROS34PW3's embedded solution is of order 2, ROS34PW2 is a W-method of order 3, the RODAS
    methods satisfy the W-conditions only to order 1 (they lose order with another matrix)."""
    tab = rodas.ALL_METHODS[name]
    alpha, Gamma, b, b_hat = classical(tab)
    main, embedded = conditions(alpha, Gamma, b), conditions(alpha, Gamma, b_hat)
    assert order_of(main, "classical") == min(tab.order, 4)
    assert order_of(embedded, "classical") == tab.embedded
    assert order_of(main, "W") == min(max(tab.w_order, 1), 3)
    # the tableau's nodes are those of the published form: c = alpha 1, d = Gamma 1
    np.testing.assert_allclose(tab.c, alpha.sum(axis=1), atol=1e-9)
    np.testing.assert_allclose(tab.d, Gamma.sum(axis=1), atol=1e-9)


def stability(tab: rodas.Tableau, z: np.ndarray, sigma: float, embedded: bool = False) -> np.ndarray:
    """|R(z)| of the method on y' = lambda y, z = h lambda, with the stage matrix A = sigma J (the old
    factorisation of a step h_lu used for h = h_lu / sigma)."""
    alpha, Gamma, b, b_hat = classical(tab)
    w = b_hat if embedded else b
    k = np.zeros((w.size, z.size), complex)
    for i in range(w.size):
        k[i] = (z * (1 + alpha[i, :i] @ k[:i]) + sigma * z * (Gamma[i, :i] @ k[:i])) / (1 - tab.gamma * sigma * z)
    return np.abs(1 + w @ k)


#: The left half-plane: rays from the imaginary axis to the negative real axis, |z| to 1e10.
LEFT = np.concatenate([-r * np.exp(1j * np.linspace(-np.pi / 2, np.pi / 2, 41)) for r in np.logspace(-2, 10, 121)])


@pytest.mark.parametrize("name", list(rodas.W_METHODS))
def test_an_old_factorisation_inside_the_band_keeps_the_method_and_its_estimate_a_stable(name):
    """Inside the policy's band of h / h_lu the W-method with A = (h_lu / h) J and its embedded
    method are A-stable (|R| <= 1 + 1e-3 on the left half-plane); far above the band they are not,
    so the band's upper end matters."""
    tab, reuse = rodas.ALL_METHODS[name], rodas.W_REUSE[rodas.ALL_METHODS[name].name]
    for ratio in np.linspace(reuse.ratio_lo, reuse.ratio_hi, 9):
        for embedded in (False, True):
            assert stability(tab, LEFT, 1 / ratio, embedded).max() <= 1 + 1e-3, (ratio, embedded)
    assert stability(tab, LEFT, 1 / 2.5).max() > 2


#: Fixed-step counts for the orders below (ROS34PW3 approaches its orders from below: 3.5 and 2.4
#: at 256 steps).
STEPS = (1024, 2048, 4096)


#: The Jacobian and factorisation of the first step kept for the whole run: A = J(y0), O(1) away
#: from J(y) by t = 0.5.
FIRST_ONLY = rodas.Reuse(10**9, 0.5, 1.4)


@pytest.mark.parametrize("name", list(rodas.W_METHODS))
def test_w_methods_converge_at_their_order_with_the_exact_and_at_their_w_order_with_a_stale_jacobian(name):
    tab = rodas.ALL_METHODS[name]
    exact = fixed_step_orders(name, STEPS, rodas.EVERY_STEP)
    assert np.all((exact > tab.order - 0.3) & (exact < tab.order + 0.6)), exact
    stale = fixed_step_orders(name, STEPS, FIRST_ONLY)
    assert np.all((stale > tab.w_order - 0.3) & (stale < tab.w_order + 0.6)), stale


@pytest.mark.parametrize("name", list(rodas.METHODS))
def test_rodas_methods_lose_their_order_with_a_stale_jacobian(name):
    """The same fixed steps with the first step's Jacobian: a RODAS method is a W-method of order 1
    only (its W-conditions of order 2 fail), and converges at order 1."""
    stale = fixed_step_orders(name, STEPS, FIRST_ONLY)
    assert np.all(stale < 1.5), stale


@pytest.mark.parametrize("name", list(rodas.W_METHODS))
def test_adaptive_w_method_runs_agree_with_rodas5_to_the_tolerance_and_reuse_the_jacobian(name):
    params = sf.Params(**SOFT)
    grid = sf.Grid(12)
    y0 = 0.2 * np.random.default_rng(1).standard_normal(grid.n_unknowns)
    t_out = np.linspace(0.0, 0.5, 6)
    reference = integrate(params, grid, y0, t_out, sf.SolverSettings(rtol=1e-11, atol=1e-13)).Y
    traj = integrate(params, grid, y0, t_out, sf.SolverSettings(rtol=1e-6, atol=1e-9, method=name))
    scale = np.abs(reference).max()
    assert np.abs(traj.Y - reference).max() < 3e-5 * scale
    st = traj.stats
    assert st["n_jac_evals"] < st["n_steps"] and st["n_factor_reused"] > 0 and st["n_lu"] < st["n_steps"] + st["n_rejected"]
    assert "Rosenbrock-W" in st["method"] and "kept up to" in st["jacobian_reuse"]


def test_the_tangent_path_runs_with_a_w_method_and_agrees_with_rodas5():
    """tangent_flow with ros34pw2 (the augmented Jacobian kept like J) gives the tangent vector of
    RODAS5 to the tolerance."""
    params = sf.Params(**SOFT)
    grid = sf.Grid(12)
    y0 = 0.2 * np.random.default_rng(2).standard_normal(grid.n_unknowns)
    times = np.linspace(0.0, 0.3, 4)
    out = {}
    for method, rtol in (("rodas5", 1e-11), ("ros34pw2", 1e-7)):
        W = np.ascontiguousarray(np.random.default_rng(3).standard_normal((1, grid.n_unknowns)))
        settings = sf.SolverSettings(rtol=rtol, atol=1e-3 * rtol, method=method)
        for _, y, W in tangent_flow(params, grid, y0, times, W, settings, tangent_error=True):
            pass
        out[method] = np.concatenate([y, W[0]])
    assert np.abs(out["ros34pw2"] - out["rodas5"]).max() < 1e-4 * np.abs(out["rodas5"]).max()


def test_run_with_a_w_method_writes_its_reuse_counters_and_a_bad_name_exits_2(tmp_path):
    path = tmp_path / "w.nc"
    cmd = [sys.executable, "-m", "shapeflow", "run", "--preset", "u-shape", "--n", "20", "--t-end", "0.02", "--method"]
    done = subprocess.run([*cmd, "ros34pw2", "--out", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    ds = sf.load(path)
    steps, jac, lu = (int(ds.attrs[f"stat_{k}"]) for k in ("n_steps", "n_jac_evals", "n_lu"))
    assert jac < steps and lu <= steps + int(ds.attrs["stat_n_rejected"]) and int(ds.attrs["stat_n_factor_reused"]) > 0
    assert ds.attrs["solver_method"] == "ros34pw2"
    bad = subprocess.run([*cmd, "ros99", "--out", str(tmp_path / "bad.nc")], capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "method='ros99'" in bad.stderr + bad.stdout and "ros34pw2" in bad.stderr + bad.stdout
    assert not (tmp_path / "bad.nc").exists()
