"""Thermal fluctuations (issue 17): the calculus, the stiff stochastic stepper and the
equilibrium it must reach (docs/theory.md, "Thermal fluctuations")."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

from shapeflow.analysis.thermal import (
    equipartition,
    persistence_length,
    tangent_correlation,
)
from shapeflow.model.dynamics import (
    blocks_to_dense,
    midpoint_velocities,
    rhs_from_velocities,
)
from shapeflow.model.ends import PAPER_ENDS
from shapeflow.model.grid import Grid
from shapeflow.model.noise import (
    FIELDS,
    equilibrium_std,
    gradient_velocities,
    midpoint_drags,
    velocity_noise_std,
)
from shapeflow.model.params import ParameterError, Params
from shapeflow.numerics.stochastic import SCHEMES, jacobian_complex_step
from shapeflow.solve.brownian import brownian


def _kinematic_matrix(y: np.ndarray, grid: Grid) -> np.ndarray:
    """A(y) (6 (N-1), 6 N): dy/dt = A(y) V for midpoint velocities V."""
    A = np.zeros((grid.n_unknowns, 6 * grid.n))
    V = np.zeros((grid.n, 6))
    out = np.empty(grid.n_unknowns)
    for q in range(6 * grid.n):
        V[:] = 0.0
        V.flat[q] = 1.0
        rhs_from_velocities(y, Params().coefficients(grid.n + 1), grid.dm, grid.dn, PAPER_ENDS, V, out)
        A[:, q] = out
    return A


def _thermal_state(params: Params, grid: Grid, temperature: float, seed: int = 2) -> np.ndarray:
    coef = params.coefficients(grid.n + 1)
    return np.random.default_rng(seed).standard_normal(grid.n_unknowns) * equilibrium_std(coef, grid.dn, temperature)


def _stiffness(coef: np.ndarray, grid: Grid) -> np.ndarray:
    """Hessian of the elastic energy, diag(dn k) (6 (N-1),)."""
    return (coef[[0, 1, 1, 2, 3, 3], 1:-1].T * grid.dn[:, None]).reshape(-1)


def test_gradient_velocities_are_the_exact_gradient_flow():
    """V = -(g dm)^-1 A(y)^T grad U at a thermal state (clustered grid); on a uniform grid the
    deterministic velocities in the linear limit (there the two discretisations differ only in
    the nonlinear terms; on a clustered one also by O(du^2) in the linear h x F)."""
    params, grid = Params(alpha=0.0), Grid(12, spacing="clustered")
    coef = params.coefficients(grid.n + 1)
    y = _thermal_state(params, grid, 0.5)
    A = _kinematic_matrix(y, grid)
    expected = -(A.T @ (_stiffness(coef, grid) * y)).reshape(grid.n, 6) / (midpoint_drags(coef) * grid.dm[:, None])
    V = np.empty((grid.n, 6))
    gradient_velocities(y, coef, grid.dm, grid.dn, V)
    assert np.max(np.abs(V - expected)) < 1e-12 * np.max(np.abs(expected))
    grid = Grid(12)
    y = _thermal_state(params, grid, 0.5)
    V_det = np.empty((grid.n, 6))
    gradient_velocities(y, coef, grid.dm, grid.dn, V)
    midpoint_velocities(y, coef, grid.dm, PAPER_ENDS, V_det)
    assert np.max(np.abs(V - V_det)) > 1e-3 * np.max(np.abs(V))  # nonlinear terms differ at a thermal state
    small = 1e-7 * y
    gradient_velocities(small, coef, grid.dm, grid.dn, V)
    midpoint_velocities(small, coef, grid.dm, PAPER_ENDS, V_det)
    assert np.max(np.abs(V - V_det)) < 1e-6 * np.max(np.abs(V_det))


def test_gradient_velocities_take_each_components_drag():
    """An anisotropic drag (g_par = drag_ratio gT along the tangent, rot_drag_ratio gR about it):
    V = -(g_c dm)^-1 A(y)^T grad U with g_c = (0.5 gT, gT, gT, 3 gR, gR, gR) written out here."""
    params, grid = Params(alpha=0.0, drag_ratio=0.5, rot_drag_ratio=3.0, gT=2.0, gR=3e-4), Grid(12, spacing="clustered")
    coef = params.coefficients(grid.n + 1)
    y = _thermal_state(params, grid, 0.5)
    drags = np.array([0.5 * 2.0, 2.0, 2.0, 3.0 * 3e-4, 3e-4, 3e-4])
    expected = -(_kinematic_matrix(y, grid).T @ (_stiffness(coef, grid) * y)).reshape(grid.n, 6) / (drags * grid.dm[:, None])
    V = np.empty((grid.n, 6))
    gradient_velocities(y, coef, grid.dm, grid.dn, V)
    assert np.max(np.abs(V - expected)) < 1e-12 * np.max(np.abs(expected))
    std = velocity_noise_std(coef, grid.dm, 0.3, 1e-4)
    assert np.allclose(std**2 * drags * grid.dm[:, None] * 1e-4, 2 * 0.3)


def test_noise_fields_are_divergence_free():
    """sum_i d(A(y) e_k)_i / dy_i = 0 for every noise direction e_k: Stratonovich needs no drift
    correction for the Boltzmann density (docs/theory.md); A(y) e_k is affine in y."""
    grid = Grid(10)
    y = _thermal_state(Params(), grid, 1.0)
    A0 = _kinematic_matrix(y, grid)
    div = np.zeros(6 * grid.n)
    for i in range(grid.n_unknowns):
        e = np.zeros(grid.n_unknowns)
        e[i] = 1.0
        div += _kinematic_matrix(y + e, grid)[i] - A0[i]
    assert np.max(np.abs(div)) < 1e-12
    assert np.max(np.abs(A0)) > 1.0  # the test sees the multiplicative part


def test_noise_variance_is_fluctuation_dissipation_on_the_midpoints():
    params, grid = Params(gT=2.0, gR=3e-4), Grid(10, spacing="clustered")
    coef = params.coefficients(grid.n + 1)
    std = velocity_noise_std(coef, grid.dm, 0.3, 1e-4)
    assert np.allclose(std[:, 0] ** 2 * 2.0 * grid.dm * 1e-4, 2 * 0.3)
    assert np.allclose(std[:, 4] ** 2 * 3e-4 * grid.dm * 1e-4, 2 * 0.3)


@pytest.mark.parametrize("dt", [1e-5, 1e-3])
@pytest.mark.parametrize("ratios", [(1.0, 1.0), (0.5, 3.0)])
def test_linear_stationary_covariance_of_each_scheme(dt, ratios):
    """Discrete Lyapunov equation of the linearised step about the straight rod: the shifted
    Euler and midpoint schemes give kB T H^-1 exactly, drift-implicit Euler damps the stiff modes;
    with an anisotropic drag too (its noise's covariance and its mobility must be the same g)."""
    params, grid, T = Params(drag_ratio=ratios[0], rot_drag_ratio=ratios[1]), Grid(12), 1.0
    coef = params.coefficients(grid.n + 1)
    m = grid.n_unknowns
    A = _kinematic_matrix(np.zeros(m), grid)
    B = dt * A * velocity_noise_std(coef, grid.dm, T, dt).reshape(-1)[None, :]
    H = _stiffness(coef, grid)
    target = T / H
    cw = (np.empty((grid.n, 6), dtype=complex), *(np.empty(m, dtype=complex) for _ in range(3)))
    ratio = {}
    for name, (theta, c) in SCHEMES.items():
        blocks = [np.zeros((grid.n - 1, 6, 6)) for _ in range(3)]
        zero = np.zeros(m)
        jacobian_complex_step(zero, zero, zero, np.zeros((grid.n, 6)), coef, grid.dm, grid.dn, dt, theta, c, cw, *blocks)
        K = blocks_to_dense(*blocks)  # d(increment)/dy1 = dt J (theta + 1/2 for the kinematics part)
        J = K / (dt * theta)  # the model's Jacobian (the noise-free kinematics part is linear in V only)
        Mi = np.linalg.inv(np.eye(m) - theta * dt * J)
        R = Mi @ (np.eye(m) + (1 - theta) * dt * J)
        Q = Mi @ (B @ B.T + (c * dt) ** 2 * J @ np.diag(target) @ J.T) @ Mi.T
        C = scipy.linalg.solve_discrete_lyapunov(R, Q)
        ratio[name] = np.diag(C) / target
    assert np.max(np.abs(ratio["shifted-euler"] - 1)) < 1e-6
    assert np.max(np.abs(ratio["midpoint"] - 1)) < 1e-6
    assert np.min(ratio["euler"]) < 1e-2  # stiff modes: 1 / (1 + lambda dt / 2)


@pytest.mark.parametrize(("dt", "t_end"), [(1e-5, 0.03), (1e-4, 0.2), (1e-3, 1.0)])
@pytest.mark.parametrize("ratios", [(1.0, 1.0), (0.5, 3.0)])
def test_equipartition_per_field_over_a_decade_of_steps(dt, t_end, ratios):
    """Mean elastic energy of bending, twist, stretch and shear = (dof) kB T / 2 within 3%
    (block-mean error well below that), at steps 1e3-1e8 times the stiff relaxation times, with
    isotropic and anisotropic drags (drag_ratio, rot_drag_ratio)."""
    grid = Grid(40)
    run = brownian(Params(drag_ratio=ratios[0], rot_drag_ratio=ratios[1]), t_end, dt, temperature=0.2, seed=11, grid=grid)
    ratios = equipartition(run.mean_energy(), grid, run.temperature)
    for field in FIELDS:
        mean, err = ratios[field]
        assert abs(mean - 1.0) < 0.03, (field, mean, err)
        assert 3 * err < 0.03, (field, err)


def test_euler_and_midpoint_get_the_stiff_variances_wrong():
    """At dt = 1e-4 from the straight rod: drift-implicit Euler damps stretch, shear and twist
    to a few percent of equipartition; the midpoint rule's stiff modes never leave the start."""
    grid = Grid(40)
    for scheme in ("euler", "midpoint"):
        ratios = equipartition(brownian(Params(), 0.05, 1e-4, 0.2, seed=5, grid=grid, scheme=scheme).mean_energy(), grid, 0.2)
        assert ratios["twist"][0] < 0.05, scheme
        if scheme == "euler":
            assert max(ratios["stretch"][0], ratios["shear"][0]) < 0.1


def test_same_seed_same_run_and_resume_is_exact():
    grid = Grid(16)
    a = brownian(Params(), 0.01, 1e-4, 0.5, seed=7, grid=grid, n_out=4)
    b = brownian(Params(), 0.01, 1e-4, 0.5, seed=7, grid=grid, n_out=4)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.energies, b.energies)
    c = brownian(Params(), 0.01, 1e-4, 0.5, seed=8, grid=grid, n_out=4)
    assert not np.array_equal(a.states[-1], c.states[-1])
    half = brownian(Params(), 0.005, 1e-4, 0.5, seed=7, grid=grid, n_out=2)
    rest = brownian(Params(), 0.01, 1e-4, 0.5, seed=7, grid=grid, n_out=4,
                    resume=(half.states[-1], half.rng_state, len(half.energies), half.poses[-1]))  # fmt: skip
    assert np.array_equal(rest.states[-1], a.states[-1])
    assert np.array_equal(rest.poses[-1], a.poses[-1])


@pytest.mark.parametrize(("arg", "value"), [("temperature", -0.1), ("seed", -1), ("dt", 0.0), ("scheme", "rk4")])
def test_bad_thermal_arguments_are_refused_by_name(arg, value):
    kwargs = {"temperature": 0.1, "seed": 0, "dt": 1e-4, "scheme": "shifted-euler", arg: value}
    with pytest.raises(ParameterError, match=arg):
        brownian(Params(), 0.001, kwargs["dt"], kwargs["temperature"], seed=kwargs["seed"], grid=Grid(10),
                 scheme=kwargs["scheme"])  # fmt: skip


def test_the_redraw_with_an_anisotropic_drag_is_refused_and_other_models_by_name():
    """midpoint-redraw's pose correction is the isotropic drag's: refused with drag ratios != 1;
    the thermal model refuses what it does not cover (a tangential force p), naming it."""
    with pytest.raises(ParameterError, match="isotropic drag"):
        brownian(Params(drag_ratio=0.5), 0.001, 1e-4, 0.1, grid=Grid(10), scheme="midpoint-redraw")
    with pytest.raises(ParameterError, match="p=2.0"):
        Params(p=2.0, temperature=0.1)
    assert Params(drag_ratio=0.5, rot_drag_ratio=2.0, temperature=0.1).temperature == 0.1


@pytest.mark.slow
@pytest.mark.parametrize("temperature", [1.0, 0.2, 0.02])
def test_tangent_correlation_decays_with_the_persistence_length(temperature):
    """<t(0) . t(s)> = exp(-s / l_p), l_p = kR_perp / kB T: the fitted l_p within 3% at l_p = L, 5 L, 50 L
    with the scheme for passive rods, ``midpoint-redraw`` (the default's l_p is 14-34% short at L, 5 L).
    40 T: the fit's spread over seeds is 4.7% for 2 T at l_p = L (the slowest bending mode relaxes
    in 1/500 T), 1% for 40 T."""
    grid = Grid(50)
    run = brownian(Params(), 40.0, 1e-3, temperature, seed=21, grid=grid, n_out=4000, scheme="midpoint-redraw")
    l_p = persistence_length(tangent_correlation(run.states[800:], grid, 25), grid.dm[0])
    assert abs(l_p * temperature - 1.0) < 0.03, l_p


@pytest.mark.slow
def test_redrawn_midpoint_is_closer_to_boltzmann_than_the_shifted_scheme():
    """l_p = L, N = 10, dt = 1e-4, 1 T: ``midpoint-redraw``'s fitted l_p and rod-summed curvature
    variance (over Boltzmann's kB T sum dn) are closer to 1 than the shifted scheme's, which is off
    by more than 5% in both (docs/theory.md: midpoint-redraw converges to a biased measure as dt -> 0; at dt = 1e-3 the two
    differ by less than one run's scatter, 5%)."""
    grid, temperature, dt = Grid(10), 1.0, 1e-4
    errors = {}
    for scheme in ("midpoint-redraw", "shifted-euler"):
        states = brownian(Params(), 1.0, dt, temperature, seed=40, grid=grid, n_out=1000, scheme=scheme).states[200:]
        l_p = persistence_length(tangent_correlation(states, grid, 5), grid.dm[0]) * temperature
        summed = np.einsum("tia,i->ta", states.reshape(len(states), grid.n_interior, 6)[:, :, 4:], grid.dn)
        errors[scheme] = np.abs([l_p - 1.0, summed.var(axis=0).mean() / (temperature * grid.dn.sum()) - 1.0])
    assert np.all(errors["midpoint-redraw"] < errors["shifted-euler"]), errors
    assert np.all(errors["shifted-euler"] > 0.05), errors


def test_summary_of_a_thermal_run_reports_equipartition_not_drift_speeds(tmp_path):
    """Through the CLI: a thermal run's stored v, Omega are the drift at noisy states, so summary
    leaves every speed, rate, period and exponent None (with a note) and reports the energy per
    field over its equipartition value (the 3% physics test is test_equipartition_* above; here
    the keys, on a short run)."""
    out = tmp_path / "th.nc"
    run = [sys.executable, "-m", "shapeflow", "run", "--temperature", "0.2", "--seed", "3", "--n", "20",
           "--t-end", "0.02", "--n-out", "100", "--out", str(out), "--quiet"]  # fmt: skip
    assert subprocess.run(run, capture_output=True, text=True).returncode == 0
    done = subprocess.run([sys.executable, "-m", "shapeflow", "summary", str(out), "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    s = json.loads(done.stdout)
    assert s["temperature"] == 0.2 and "thermal run" in s["thermal_note"]
    assert all(s[key] is None for key in ("speed_mean", "angular_speed_mean", "dkappa_dt_mean", "com_speed", "period"))
    assert set(s["equipartition"]) == {"bending", "twist", "stretch", "shear"}
    for ratio, error in s["equipartition"].values():
        assert error > 0 and abs(ratio - 1) < 5 * error + 0.05


def test_thermal_run_stops_on_request_and_resumes_to_the_bit():
    """A stop request ends a thermal run at an output with a valid interrupted Dataset (generator
    state stored); resuming it, from the saved file or from a checkpoint, gives the uninterrupted
    run's frames, energies and final state bit for bit."""
    import shapeflow as sf
    from shapeflow.solve.simulate import resume, simulate

    params, grid = Params(temperature=0.2), Grid(20)
    full = simulate(params, 0.01, n_out=10, grid=grid, seed=3)
    polls = iter(range(10**6))
    with pytest.raises(sf.SolverFailure) as info:
        simulate(params, 0.01, n_out=10, grid=grid, seed=3, should_stop=lambda: "test" if next(polls) == 3 else None)
    partial = info.value.dataset
    assert partial.attrs["status"] == "interrupted" and partial.sizes["t"] == 5
    checkpoints = []
    simulate(params, 0.01, n_out=10, grid=grid, seed=3, checkpoint=checkpoints.append, checkpoint_every=0.004)
    assert [c.sizes["t"] for c in checkpoints] == [5, 9]
    for start in (partial, checkpoints[-1]):
        done = resume(start)
        assert done.attrs["status"] == "complete"
        for name in ("h", "Pi", "energy", "state"):
            np.testing.assert_array_equal(done[name].values, full[name].values)
        assert done.attrs["thermal_newton"] == full.attrs["thermal_newton"]


def test_thermal_cli_run_honours_a_signal_and_resumes(tmp_path):
    """SIGINT stops `run --temperature` between outputs with an interrupted file and exit 130;
    `run --resume` completes it as the uninterrupted run (Pi bit for bit)."""
    import signal
    import time

    import shapeflow as sf

    args = ["run", "--temperature", "0.2", "--n", "40", "--t-end", "1.0", "--n-out", "500", "--seed", "5", "--quiet"]
    reference, out = tmp_path / "ref.nc", tmp_path / "run.nc"
    assert subprocess.run([sys.executable, "-m", "shapeflow", *args, "--out", str(reference)], capture_output=True).returncode == 0
    process = subprocess.Popen([sys.executable, "-m", "shapeflow", *args, "--checkpoint-every", "0.02", "--out", str(out)],
                               stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while not out.exists():
        assert process.poll() is None, process.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr
    stopped = sf.load(out)
    assert stopped.attrs["status"] == "interrupted" and stopped.sizes["t"] < 501
    done = subprocess.run([sys.executable, "-m", "shapeflow", "run", "--resume", str(out), "--quiet"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    np.testing.assert_array_equal(sf.load(out)["Pi"].values, sf.load(reference)["Pi"].values)


@pytest.mark.slow
@pytest.mark.parametrize("ratio", [1.0, 0.5])
def test_stiff_rod_diffuses_as_a_rigid_body(ratio):
    """A nearly straight rod (l_p = 100 L) diffuses as a rigid rod: its centre of mass with
    D_par = kB T / (g_par L) along its axis (g_par = ratio gT; 0.5: resistive-force theory) and
    D_perp = kB T / (gT L) across it, D = (D_par + 2 D_perp) / 3 in all, its axis with
    D_r = 12 kB T / (gT L^3), each within 5%, from the first cell's pose that the stepper carries
    along. D and D_r at 3 standard errors inside the 5%; the split along one axis and across two has
    1.8% and 0.8% errors (80 T), so D_par at 2. The translations at lag 0.005 T, the rotation at
    0.02 T (at shorter lags the fast bending jitter of the end-to-end direction adds to its
    decorrelation: +4% at 0.005 T; at longer ones the axis turns within the lag, mixing the split:
    D_par -2.5% at 0.02 T; measured at both ratios)."""
    from shapeflow.analysis.thermal import rigid_diffusion
    from shapeflow.numerics.stepping import SolverSettings, output_times
    from shapeflow.solve.brownian import thermal_dataset

    temperature, grid = 0.01, Grid(10)
    params = Params(temperature=temperature, drag_ratio=ratio, rot_drag_ratio=1.0 / ratio)
    ds = thermal_dataset(params, grid, output_times(80.0, 16000), np.zeros(grid.n_unknowns), 2, SolverSettings(), dt_max=1e-3)
    D = temperature / (params.gT * params.L)
    translation, rotation = rigid_diffusion(ds, lag=0.005), rigid_diffusion(ds, lag=0.02)
    expected = {"translation": (translation, D * (1.0 / ratio + 2.0) / 3.0, 3), "translation_parallel": (translation, D / ratio, 2),
                "translation_perpendicular": (translation, D, 3), "rotation": (rotation, 12 * D / params.L**2, 3)}  # fmt: skip
    for name, (found, value_expected, errors) in expected.items():
        value, error = found[name]
        assert value == pytest.approx(value_expected, rel=0.05), (name, value, error)
        assert errors * error < 0.05 * value_expected, (name, error)


def test_cli_thermal_scheme_picks_the_stepper_and_refuses_bad_values(tmp_path):
    """`run --thermal-scheme midpoint-redraw` runs that scheme (the same bits as the Python
    thermal_dataset with it, and different ones from the default); a bad name, or the option
    without a temperature, exits 2 naming the option and writes no file."""
    import shapeflow as sf
    from shapeflow.numerics.stepping import SolverSettings, output_times
    from shapeflow.solve.brownian import DEFAULT_SCHEME, thermal_dataset
    from shapeflow.solve.simulate import initial_state

    args = ["run", "--temperature", "0.5", "--n", "12", "--t-end", "0.02", "--n-out", "20", "--seed", "3", "--quiet"]
    files = {}
    for scheme in ("midpoint-redraw", None):
        files[scheme] = tmp_path / f"{scheme}.nc"
        extra = [] if scheme is None else ["--thermal-scheme", scheme]
        done = subprocess.run([sys.executable, "-m", "shapeflow", *args, *extra, "--out", str(files[scheme])], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    redrawn, default = sf.load(files["midpoint-redraw"]), sf.load(files[None])
    assert redrawn.attrs["thermal_scheme"] == "midpoint-redraw" and default.attrs["thermal_scheme"] == DEFAULT_SCHEME
    grid = Grid(12)
    y0 = initial_state(grid, "paper", 3, params=Params(temperature=0.5))
    api = thermal_dataset(Params(temperature=0.5), grid, output_times(0.02, 20), y0, 3, SolverSettings(), scheme="midpoint-redraw")
    np.testing.assert_array_equal(redrawn["state"].values, api["state"].values)
    assert not np.array_equal(redrawn["state"].values, default["state"].values)
    for bad, word in ((["--thermal-scheme", "heun"], "heun"), (["--thermal-scheme", "midpoint-redraw", "--temperature", "0"], "--temperature"),
                      (["--thermal-scheme", "midpoint-redraw", "--drag-ratio", "0.5"], "isotropic drag (--drag-ratio 0.5)")):  # fmt: skip
        out = tmp_path / "bad.nc"
        refused = subprocess.run([sys.executable, "-m", "shapeflow", *args, *bad, "--out", str(out)], capture_output=True, text=True)
        assert refused.returncode == 2 and "--thermal-scheme" in refused.stderr and word in refused.stderr, refused.stderr
        assert "Traceback" not in refused.stderr and not out.exists()
