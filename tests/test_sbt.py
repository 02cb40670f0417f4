"""Slender-body theory inside the integrator (docs/theory.md, "Slender-body theory in the
integrator"): rigid translation at the resistance of :func:`shapeflow.model.hydro.rigid_resistance`
(an independent discretisation), the approach to resistive-force theory with ln(1/aspect)
coefficients as aspect -> 0 (measured rate), the frame symmetry and Euclidean invariance of the
compiled mobility, the exact Jacobian-vector product, the U-shape's speed converging with N, the
command line as a user runs it, and the local drag left as it was."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import shapeflow as sf
from shapeflow.model import dynamics, sbt
from shapeflow.model.hydro import rigid_resistance, rpy_coefficients
from shapeflow.model.initial import from_fields, paper
from shapeflow.model.params import ParameterError, Params
from shapeflow.model.rod import StepRecord
from shapeflow.numerics import rodas
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.solve.integrate import _method

ASPECT = 0.01


def _viscosity(aspect: float, gT: float = 1.0) -> float:
    """mu of the model: 8 pi mu = gT (c + 1), c = ln(1/aspect^2)."""
    return gT * (sbt.log_coefficient(aspect) + 1.0) / (8.0 * math.pi)


def _bent_state(grid: sf.Grid, twist: float = 0.0) -> np.ndarray:
    """A smooth bent, twisted and slightly sheared state (free ends)."""
    u = grid.u
    h = np.zeros((grid.n + 1, 3))
    h[:, 0] = 1.0 + 1e-4 * np.sin(np.pi * u) ** 2
    h[:, 2] = 2e-4 * np.sin(2 * np.pi * u) * np.sin(np.pi * u)
    Pi = np.zeros((grid.n + 1, 3))
    Pi[:, 0] = twist * np.sin(np.pi * u) ** 2
    Pi[:, 1] = 3.0 * np.sin(np.pi * u) ** 2
    Pi[:, 2] = np.sin(2 * np.pi * u) * np.sin(np.pi * u)
    return from_fields(h, Pi, grid, None)


def _steady_axial_speed(params: Params, n: int) -> np.ndarray:
    """The axial velocity (N+1,) of the straight rod at t = 0.01 [T], started straight (the stretch relaxes in ~1e-4)."""
    grid = sf.Grid(n)
    ds = sf.simulate(params, 0.01, n_out=2, grid=grid, y0=np.zeros(grid.n_unknowns))
    v = ds["v"].values[-1]
    assert np.max(np.abs(v[:, 1:])) == 0.0  # pushed along its axis, the rod stays straight
    return v[:, 0]


@pytest.mark.parametrize("load", ["p", "tip_force"])
@pytest.mark.parametrize("n", [25, 50])
def test_spheroid_translates_at_the_rigid_resistance(load, n):
    """A spheroidal rod pushed by a uniform tangential force density p or a follower tip force f
    translates rigidly at (total force) / (mu F_par); for the spheroid the rigid rod's force density
    is constant, which both discretisations make exact at every N. Stretch so stiff (kT_par = 1e8)
    that the rod's shortening under the tip load (f / kT_par) is below the tolerance."""
    params = Params(hydro="sbt", aspect=ASPECT, radius_profile="spheroid", kT_par=1e8, **{load: 2.0})
    v = _steady_axial_speed(params, n)
    total = 2.0 if load == "p" else -2.0  # p L, or the tip force -f e1
    expected = total / (_viscosity(ASPECT) * rigid_resistance(200, ASPECT, "spheroid").translation_parallel)
    assert np.ptp(v) < 1e-9 * abs(expected)
    assert v.mean() == pytest.approx(expected, rel=1e-6)


@pytest.mark.slow
def test_uniform_rod_translation_converges_to_the_rigid_resistance():
    """The blunt uniform rod: the speed under a tangential force density converges with N (first
    order, the ends' cells) to that of the rigid resistance (N = 800, the other discretisation)."""
    expected = 2.0 / (_viscosity(ASPECT) * rigid_resistance(800, ASPECT, "uniform").translation_parallel)
    errors = [abs(_steady_axial_speed(Params(hydro="sbt", aspect=ASPECT, p=2.0), n).mean() / expected - 1.0) for n in (100, 200)]
    assert errors[0] < 0.01
    assert 1.7 < errors[0] / errors[1] < 2.3


def test_small_aspect_ratio_tends_to_resistive_force_theory():
    """SBT's velocities approach those of the local drag with SBT's ln coefficients (perpendicular gT,
    parallel gT (c + 1) / (2 c - 2)) as aspect -> 0, the difference falling as 1/c, c = ln(1/aspect^2):
    measured d ln(difference) / d ln c between successive aspect ratios."""
    grid = sf.Grid(100)
    y = _bent_state(grid)
    c, diff = [], []
    for aspect in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6):
        params = Params(alpha=50.0, hydro="sbt", aspect=aspect)
        local = Params(alpha=50.0, drag_ratio=sbt.local_drag_ratio(aspect))
        v, _ = sbt.node_velocities(y, params.coefficients(grid.n + 1), grid, params)
        vl, _ = dynamics.node_velocities(y, local.coefficients(grid.n + 1), grid)
        c.append(sbt.log_coefficient(aspect))
        diff.append(np.linalg.norm(v - vl) / np.linalg.norm(vl))
    rate = np.diff(np.log(diff)) / np.diff(np.log(c))
    assert np.all((-1.05 < rate) & (rate < -0.85))
    assert abs(rate[-1] + 1.0) < abs(rate[0] + 1.0)  # tending to -1
    assert diff[-1] < 0.12


def _rotated_about_e1(y: np.ndarray, angle: float) -> np.ndarray:
    """The state in directors turned by ``angle`` about e1 at every node (the base frame's choice of e2, e3)."""
    R = Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix()
    blocks = y.reshape(-1, 2, 3)
    return np.einsum("ij,nkj->nki", R.T, blocks).reshape(-1)


def test_turning_the_base_frame_changes_nothing():
    """Frame components of the whole rod turned about e1 (another choice of e2, e3 at the base): the
    rates turn the same way (the active densities and both drags are isotropic about e1)."""
    grid = sf.Grid(40)
    params = Params(alpha=50.0, beta=2.0, delta=3.0, eps=1.0, hydro="sbt", aspect=ASPECT, radius_profile="spheroid")
    y = _bent_state(grid, twist=0.5)
    for angle in (0.3, 2.0):
        turned = sbt.evaluate(_rotated_about_e1(y, angle), params, grid)
        np.testing.assert_allclose(turned, _rotated_about_e1(sbt.evaluate(y, params, grid), angle), rtol=0, atol=1e-9 * np.abs(turned).max())


def test_compiled_mobility_is_euclidean_invariant_and_matches_hydro():
    """mobility_apply against a numpy evaluation with hydro.rpy_coefficients, on the midpoints of a
    bent rod moved by a random rotation and translation: the velocities are the moved ones."""
    grid = sf.Grid(30)
    params = Params(hydro="sbt", aspect=ASPECT)
    m = sbt.model_of(params, grid)
    y = _bent_state(grid, twist=0.5)
    n = grid.n
    Q, X, T = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3))
    sbt.midpoint_frames(y, m.cf, m.rod.dm, m.rod.ends, Q, X, T)
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", Q, Q), np.broadcast_to(np.eye(3), Q.shape), atol=1e-13)
    G = np.random.default_rng(1).standard_normal((n, 3))
    delta = m.par[0]

    def reference(X, T, G):
        R = X[:, None, :] - X[None, :, :]
        d = np.linalg.norm(R, axis=2)
        unit = R / np.where(d > 0, d, 1.0)[..., None]
        ci, crr = rpy_coefficients(d, delta)
        K = ci[..., None, None] * np.eye(3) + crr[..., None, None] * unit[..., :, None] * unit[..., None, :]
        U = np.einsum("kjab,j,jb->ka", K, m.wq, G)
        return U + m.corr[0][:, None] * G + m.corr[1][:, None] * np.einsum("ka,ka->k", T, G)[:, None] * T

    U = np.empty((n, 3))
    sbt.mobility_apply(X, T, G, m.corr, m.wq, delta, U)
    np.testing.assert_allclose(U, reference(X, T, G), rtol=1e-12, atol=1e-12 * np.abs(U).max())
    rot = Rotation.random(random_state=3).as_matrix()
    Xm, Tm, Gm = X @ rot.T + np.array([0.3, -2.0, 5.0]), T @ rot.T, G @ rot.T
    sbt.mobility_apply(Xm, Tm, Gm, m.corr, m.wq, delta, U)
    np.testing.assert_allclose(U @ rot, reference(X, T, G), rtol=1e-11, atol=1e-11 * np.abs(U).max())


def test_jvp_is_the_derivative_of_the_rhs():
    """The complex-step J w of the SBT model against a centred difference of its right-hand side."""
    grid = sf.Grid(30)
    params = Params(alpha=50.0, beta=1.0, hydro="sbt", aspect=ASPECT)
    m = sbt.model_of(params, grid)
    y = _bent_state(grid, twist=0.2)
    w = np.random.default_rng(0).standard_normal(y.size) * 1e-2
    J = sbt.jacobian_dense(params, grid, y)
    e = 1e-6
    fd = (sbt.rate(m, y + e * w) - sbt.rate(m, y - e * w)) / (2 * e)
    np.testing.assert_allclose(J @ w, fd, rtol=0, atol=1e-6 * np.abs(fd).max())


def test_analytic_jacobian_is_the_exact_one():
    """The runs' O(N^2) Jacobian (sbt.dense_jacobian_into: the rod's banded terms, the mobility times
    the force density's derivative, the tangents of the local correction and the rigid motions of the
    midpoints after each node) equals the complex-step one at a bent, twisted state: measured 9e-17 of
    its norm. The mobility's shape derivative alone, which a Jacobian with the mobility frozen at the
    shape leaves out, is 1.4e-9 of the norm at the U-shape (N = 30) and moves its slow eigenvalues by up
    to 76 / T (0 -> -29, -217 -> -293): such a Jacobian fails both checks; and the steppers' Jacobian
    in a one-block workspace is this one."""
    grid = sf.Grid(30)
    params = Params(alpha=50.0, beta=1.0, hydro="sbt", aspect=ASPECT)
    m = sbt.model_of(params, grid)
    y = _bent_state(grid, twist=0.2)
    exact, analytic = sbt.jacobian_dense(params, grid, y), sbt.timed_jacobian(m)(0.0, y)
    assert np.linalg.norm(analytic - exact) < 1e-13 * np.linalg.norm(exact)
    slow = [np.sort_complex(np.linalg.eigvals(J))[-6:] for J in (exact, analytic)]  # the largest real parts
    np.testing.assert_allclose(slow[1], slow[0], rtol=1e-8, atol=1e-6)
    lin = rodas.workspace(y.size, y.size)[0]
    sbt._analytic_jacobian_of(m, y, lin[1, 0])
    np.testing.assert_array_equal(lin[1, 0], analytic)


def test_compiled_steppers_run_the_dense_jacobian_to_the_reference():
    """RODAS5 (which needs the exact Jacobian) and the W-method ROS34PW2 in the compiled stepper with the
    model's dense Jacobian (one block, LAPACK-inverted; the strategies of benchmarks/bench_sbt.py) and the
    package's BDF path: the U-shape at N = 20 to t = 0.02 at rtol 1e-6 ends within 1e-5 of BDF at rtol
    1e-10 (measured max |Pi - Pi_ref| / max |Pi_ref| = 1.5e-7, 2.1e-6 and 3.5e-6), and RODAS5 takes at
    most 1.5 times the steps of the local drag's run (81; with the local block Jacobian, strategy (a),
    its steps collapse)."""
    grid, t_end = sf.Grid(20), 0.02
    params = Params.preset("u-shape", hydro="sbt", aspect=ASPECT)

    def error(y, ref):
        return np.abs(y.reshape(-1, 6)[:, 4:] - ref.reshape(-1, 6)[:, 4:]).max() / np.abs(ref.reshape(-1, 6)[:, 4:]).max()

    def bdf(rtol, atol):
        return sf.simulate(params, t_end, n_out=1, grid=grid, settings=SolverSettings(rtol=rtol, atol=atol))["state"].values

    ref = bdf(1e-10, 1e-13)
    assert error(bdf(1e-6, 1e-9), ref) < 1e-5
    for tableau in (rodas.RODAS5, rodas.ROS34PW2):
        m, y = sbt.model_of(params, grid), paper(grid, 1e-3, None)
        f, stats = sbt.rate(m, y), np.zeros(rodas.N_STATS, dtype=np.int64)
        status, t, _ = rodas.advance(
            m, y, f, 0.0, 1e-7, t_end, t_end, 1e-6, 1e-9, math.inf, 1e-14, 100_000, stats, np.zeros(2), *StepRecord(0).buffers(),
            np.empty((0, y.size)), False, 0, *_method(tableau, rodas.default_reuse(tableau)), *rodas.workspace(y.size, y.size),
        )  # fmt: skip
        assert status == rodas.OK and t == t_end
        assert error(y, ref) < 1e-5, tableau.name
        if tableau is rodas.RODAS5:
            local = sf.simulate(Params.preset("u-shape"), t_end, n_out=1, grid=grid)
            assert stats[rodas.S_STEPS] <= 1.5 * local.attrs["stat_n_steps"]


def test_u_shape_speed_converges_with_n():
    """The U-shape (alpha = 50) with SBT at aspect 0.03: the speed at t = 0.5 on N = 30, 60, 120
    converges (successive differences shrinking by more than 2). At this aspect ratio the RPY width
    (1.1 e^{3/2} aspect / 4 = 0.037) exceeds the node spacing on all three grids, so they discretise
    the same regularised operator (at aspect 0.01 that takes N >= 82: below, delta = h)."""
    speeds = []
    for n in (30, 60, 120):
        ds = sf.simulate(Params.preset("u-shape", hydro="sbt", aspect=0.03), 0.5, n_out=5, grid=sf.Grid(n))
        summary = sf.summary(ds)
        assert summary["classification"] == "fixed_point"
        speeds.append(summary["speed_mean"])
    d1, d2 = abs(speeds[1] - speeds[0]), abs(speeds[2] - speeds[1])
    assert d2 < d1 / 2.0
    assert d2 < 0.01 * speeds[-1]


def _run(*args: str, cwd) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "shapeflow", *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=600, check=False)


def test_cli_runs_sbt(tmp_path):
    """`run --hydro sbt --aspect 0.01 --radius-profile spheroid` writes a run whose parameters say so,
    and whose summary is that of the same simulation in Python."""
    out = tmp_path / "sbt.nc"
    done = _run("run", "--alpha", "50", "--hydro", "sbt", "--aspect", "0.01", "--radius-profile", "spheroid",
                "--n", "30", "--t-end", "0.05", "--n-out", "5", "--out", str(out), "--quiet", cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(_run("summary", str(out), "--json", cwd=tmp_path).stdout)
    assert {k: summary["params"][k] for k in ("hydro", "aspect", "radius_profile")} == {
        "hydro": "sbt", "aspect": 0.01, "radius_profile": "spheroid"}  # fmt: skip
    ds = sf.simulate(Params(alpha=50.0, hydro="sbt", aspect=0.01, radius_profile="spheroid"), 0.05, n_out=5, grid=sf.Grid(30))
    assert summary["speed_mean"] == pytest.approx(sf.summary(ds)["speed_mean"], rel=1e-12)


@pytest.mark.parametrize(
    "args, words",
    [
        (["--hydro", "sbt", "--aspect", "0.5"], ["aspect", "[1e-06, 0.1]"]),
        (["--hydro", "sbt", "--temperature", "0.1"], ["temperature", "thermal noise"]),
        (["--hydro", "sbt", "--left", "clamped"], ["left='clamped'", "free ends"]),
        (["--hydro", "sbt", "--drag-ratio", "0.5"], ["drag_ratio"]),
        (["--aspect", "0.02"], ["hydro='sbt'"]),
        (["--hydro", "stokes"], ["hydro", "local, sbt"]),
        (["--radius-profile", "cone", "--hydro", "sbt"], ["radius_profile", "uniform, spheroid"]),
    ],
)
def test_cli_refuses_invalid_sbt_input(tmp_path, args, words):
    """Bad drag-law input: exit 2, a message naming the parameter, no traceback, no file."""
    out = tmp_path / "bad.nc"
    done = _run("run", *args, "--n", "20", "--t-end", "0.01", "--out", str(out), "--quiet", cwd=tmp_path)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    for word in words:
        assert word in done.stderr
    assert not out.exists()


def test_local_drag_is_left_as_it_was():
    """The defaults: local drag, no drag-law keys in as_dict (run files and sweep digests unchanged),
    the paper's rod; the local kernels are untouched (the golden data of tests/test_ends.py)."""
    params = Params.preset("u-shape")
    assert params.hydro == "local" and params.is_paper_rod
    assert not {"hydro", "aspect", "radius_profile"} & set(params.as_dict())
    sbt_params = params.replace(hydro="sbt")
    assert sbt_params.as_dict()["hydro"] == "sbt" and not sbt_params.is_paper_rod
    with pytest.raises(ParameterError, match="tangent vectors need hydro='local'"):
        next(sf.solve.integrate.tangent_flow(sbt_params, sf.Grid(20), np.zeros(6 * 19), np.array([0.0, 0.01]), np.zeros((1, 6 * 19))))
