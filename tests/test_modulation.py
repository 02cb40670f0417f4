"""Activity that varies along the rod and in time (issue #9): profiles against the constant case,
the generalised slow-manifold spectrum against the constant one and the full model, expression
refusals, and the worked examples of :mod:`shapeflow.paper.examples`.

Reference values are computed here (the constant-coefficient spectrum, the full model's
Jacobian, simulations), never typed in.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg
import typer
from typer.testing import CliRunner

from shapeflow.cli import profiles as cli_profiles
from shapeflow.model import dynamics
from shapeflow.model.coefficients import Expression, ExpressionError, Profiles
from shapeflow.model.ends import PAPER_ENDS
from shapeflow.model.grid import Grid
from shapeflow.model.params import ParameterError, Params
from shapeflow.numerics.stepping import SolverSettings
from shapeflow.paper import examples
from shapeflow.solve import stability
from shapeflow.solve.simulate import simulate
from shapeflow.solve.stability_profiles import (
    profile_modes,
    profile_spectrum,
    profile_threshold,
)


def caret_column(message: str) -> int:
    """Column of the caret under the quoted expression (both lines indented by two spaces)."""
    return message.splitlines()[-1].index("^") - 2


# ----------------------------------------------------------------------------
# Profiles in the simulation
# ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "spec",
    [lambda n: np.full(n + 1, 50.0), lambda n: lambda u, t: np.full_like(u, 50.0), lambda n: "50"],
    ids=["uniform array", "constant callable", "constant expression"],
)
def test_uniform_profiles_give_the_constant_run_bitwise(spec):
    grid = Grid(40)
    constant = simulate(Params(alpha=50.0), 0.05, n_out=5, grid=grid)
    profiled = simulate(Params(), 0.05, n_out=5, grid=grid, profiles={"alpha": spec(grid.n)})
    for name in ("h", "Pi", "v", "Omega"):
        assert np.array_equal(profiled[name].values, constant[name].values)


# ----------------------------------------------------------------------------
# Expressions: refusals point at the offending text
# ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, offending",
    [
        ("50 + foo*u", "foo"),  # unknown name
        ("2*bar(u)", "bar(u)"),  # unknown function
        ("50 +* u", "* u"),  # malformed
        ("sin(u", "(u"),  # unclosed parenthesis
        ("u**2 + u.real", "u.real"),  # not allowed
        ("3 + 'a'", "'a'"),  # not a number
    ],
)
def test_bad_expressions_are_refused_with_a_caret_at_the_offending_text(text, offending):
    with pytest.raises(ExpressionError) as info:
        Expression.parse(text)
    assert text in str(info.value)
    assert caret_column(str(info.value)) == text.index(offending)


def test_an_expression_ending_early_is_pointed_at_its_end():
    text = "50 + 2*"
    with pytest.raises(ExpressionError) as info:
        Expression.parse(text)
    assert caret_column(str(info.value)) == len(text)


@pytest.mark.parametrize(
    "text, offending", [("50 + log(u - 2)", "log"), ("50 + 1/(u - u)", "1/"), ("sqrt(u - 0.5) + 3", "sqrt")]
)
def test_expressions_that_are_not_finite_are_refused(text, offending):
    with pytest.raises(ParameterError) as info:
        simulate(Params(), 0.01, n_out=1, grid=Grid(20), profiles={"alpha": text})
    assert text in str(info.value) and "not finite" in str(info.value) and "profile for alpha" in str(info.value)
    with pytest.raises(ParameterError, match="not finite"):
        profile_spectrum({"alpha": text})


@pytest.mark.parametrize(
    "text, offending", [("50 + log(u - 2)", "log"), ("50 + 1/(u - u)", "1/"), ("sqrt(u - 0.5) + 3", "sqrt")]
)
def test_not_finite_expressions_are_pointed_at(text, offending):
    with pytest.raises(ParameterError) as info:
        simulate(Params(), 0.01, n_out=1, grid=Grid(20), profiles={"alpha": text})
    assert caret_column(str(info.value)) == text.index(offending)


# ----------------------------------------------------------------------------
# The generalised slow-manifold spectrum
# ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "activities",
    [
        {"alpha": 50.0},
        {"alpha": 30.0, "beta": 2.0, "delta": 4.0, "eps": 5.0},
        {"beta": 6.0, "delta": 1.5},
        {"eps": 40.0, "alpha": 100.0},
    ],
)
def test_constant_profiles_give_the_constant_coefficient_spectrum(activities):
    mu, nu = stability.complex_activities(**activities)
    reference = stability.spectrum(mu, nu, 40)[:6]
    as_expressions = {name: f"{value!r} + 0*u" for name, value in activities.items()}
    as_arrays = {name: np.full(51, value) for name, value in activities.items()}
    for profiles in (activities, as_expressions, as_arrays):
        zeta = profile_spectrum(profiles, size=40, k=6)
        assert np.max(np.abs(zeta - reference) / np.abs(reference)) < 1e-10


def test_constant_stiffness_drag_and_length_scale_the_spectrum():
    """zeta = kR / (gT L^4) zeta_nd(mu L / kR, nu L^2 / kR): the paper's nondimensionalisation."""
    kR, gT, L, alpha, beta = 2.0, 3.0, 1.5, 70.0, 4.0
    zeta = profile_spectrum({"kR_perp": kR, "gT": gT}, Params(L=L, alpha=alpha, beta=beta), size=40, k=4)
    reference = kR / (gT * L**4) * stability.spectrum(beta * L / kR, alpha * L**2 / kR, 40)[:4]
    assert np.max(np.abs(zeta - reference) / np.abs(reference)) < 1e-10


def full_model_eigenvalues(profiles: dict, params: Params, n: int, k: int = 4) -> np.ndarray:
    """The k eigenvalues nearest 0 of the discretised six-field model linearised about the straight
    rod, with the profiles' coefficient table (from the solver's analytic Jacobian blocks)."""
    grid = Grid(n)
    coef = Profiles(profiles).table(params, grid, 1.0).base
    lower, diag, upper = dynamics.jacobian_blocks(dynamics.straight_state(grid), coef, grid.dm, grid.dn, PAPER_ENDS)
    m = diag.shape[0]
    blocks = [[None] * m for _ in range(m)]
    for i in range(m):
        blocks[i][i] = diag[i]
        if i > 0:
            blocks[i][i - 1] = lower[i]
        if i < m - 1:
            blocks[i][i + 1] = upper[i]
    J = scipy.sparse.bmat(blocks, format="csc")
    return scipy.sparse.linalg.eigs(J, k=k, sigma=0.0, return_eigenvectors=False)


def test_varying_coefficients_match_the_full_model():
    """All six coefficients varying smoothly along the rod: the slow-manifold eigenvalue against the
    full model's (stiff rod, ratio 1e6, grids of 100 and 200 intervals Richardson-extrapolated); its
    conjugate also belongs to the full model's real spectrum."""
    profiles = {
        "kR_perp": "1 + 0.5*sin(2*u)", "gT": "1.2 + 0.3*cos(3*u)", "alpha": "60*exp(-u)",
        "beta": "2 + u", "delta": "3*u", "eps": "2*u",
    }  # fmt: skip
    params = stability.stiffness_scaled(Params(), 1e6)
    zeta = profile_spectrum(profiles, size=48, k=1)[0]
    z1, z2 = (full_model_eigenvalues(profiles, params, n) for n in (100, 200))
    z1, z2 = (z[np.argmin(np.abs(z - zeta))] for z in (z1, z2))
    extrapolated, fine = abs((4 * z2 - z1) / 3 - zeta) / abs(zeta), abs(z2 - zeta) / abs(zeta)
    assert extrapolated < 2e-4 and fine > 2 * extrapolated  # agreement beyond the grid error


def test_a_jump_in_activity_converges_with_size_and_a_smooth_profile_to_round_off():
    step = [profile_spectrum({"alpha": "80*step(u - 0.3)"}, size=size, k=2) for size in (64, 96, 128)]
    assert abs(step[2][0] - step[1][0]) < abs(step[1][0] - step[0][0]) < 1e-4 * abs(step[0][0])
    smooth = [
        profile_spectrum({"alpha": examples.half_rod_expression(80.0, 0.05)}, size=size, k=2) for size in (64, 96)
    ]
    assert np.max(np.abs(smooth[1] - smooth[0]) / np.abs(smooth[1])) < 1e-10


def test_node_arrays_interpolate_the_profile_they_sample():
    text = examples.half_rod_expression(70.0, 0.05)
    grid = Grid(400)
    sampled = Expression.parse(text)(grid.u, 0.0)
    zeta = profile_spectrum({"alpha": text}, k=2)
    assert np.max(np.abs(profile_spectrum({"alpha": sampled}, k=2, grid=grid) - zeta) / np.abs(zeta)) < 1e-5


def test_time_dependent_profiles_are_frozen_at_the_given_time():
    assert np.allclose(profile_spectrum({"alpha": "50*t"}, t=1.0), profile_spectrum({"alpha": 50.0}), rtol=1e-12)


def test_refused_profiles():
    with pytest.raises(ParameterError, match="gT jumps"):
        profile_spectrum({"gT": "1 + step(u - 0.3)", "beta": 2.0})
    profile_spectrum({"gT": "1 + step(u - 0.3)", "alpha": 20.0})  # fine without polar activity
    with pytest.raises(ParameterError, match="must be > 0"):
        profile_spectrum({"kR_perp": "1 - 2*u"})
    with pytest.raises(ParameterError, match="not a coefficient"):
        profile_spectrum({"alpha_c": 1.0})


def test_modes_are_eigenfunctions_with_clamped_ends():
    profiles = {"alpha": examples.half_rod_expression(70.0, 0.05), "kR_perp": "1 + u"}
    u = np.linspace(0.0, 1.0, 201)
    modes = profile_modes(profiles, u, k=2)
    assert np.allclose(modes.zeta, profile_spectrum(profiles, k=2), rtol=1e-12)
    assert np.allclose(np.max(np.abs(modes.Pi), axis=0), 1.0) and np.abs(modes.Pi[[0, -1]]).max() < 1e-12


def test_thresholds_of_uniform_families_are_the_known_ones():
    """alpha = A: A_c = alpha_c; with kR_perp = 2 it doubles (nu = alpha L^2 / kR_perp)."""
    alpha_c = stability.alpha_threshold(1)
    assert profile_threshold(lambda A: {"alpha": A}, 0.0, 2 * alpha_c, steps=4).amplitude == pytest.approx(
        alpha_c, rel=1e-10
    )
    doubled = profile_threshold(lambda A: {"alpha": A, "kR_perp": 2.0}, 0.0, 4 * alpha_c, steps=4)
    assert doubled.amplitude == pytest.approx(2 * alpha_c, rel=1e-10) and abs(doubled.zeta) < 1e-8
    with pytest.raises(ParameterError, match="no threshold"):
        profile_threshold(lambda A: {"alpha": A}, 0.0, 0.5 * alpha_c)


# ----------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli() -> typer.Typer:
    app = typer.Typer()
    app.callback()(lambda: None)  # a group, like the stability app it is registered on
    cli_profiles.register(app)
    return app


def test_cli_profile_prints_the_spectrum_and_threshold(cli):
    text = "60*step(u-0.5)"
    result = CliRunner().invoke(cli, ["profile", "--alpha", text, "--k", "3", "--threshold", "2", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    zeta = profile_spectrum({"alpha": text}, k=3)
    assert np.allclose([complex(*z) for z in data["eigenvalues"]], zeta, rtol=1e-12)
    A_c = profile_threshold(lambda A: {"alpha": f"{A!r}*step(u-0.5)"}, 0.0, 120.0, steps=8).amplitude
    assert data["threshold"]["scale"] * 60 == pytest.approx(A_c, rel=1e-10)


def test_cli_profile_refuses_a_bad_expression_with_a_caret(cli):
    text = "60*stp(u-0.5)"
    result = CliRunner().invoke(cli, ["profile", "--alpha", text])
    assert result.exit_code == 2 and text in result.stderr
    assert caret_column(result.stderr.rstrip("\n")) == text.index("stp")


# ----------------------------------------------------------------------------
# Worked examples
# ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def half_rod() -> examples.HalfRodThreshold:
    return examples.half_rod_threshold()


def test_half_rod_activity_grows_above_its_threshold_at_the_predicted_rate(half_rod):
    below = half_rod.amplitudes < half_rod.threshold
    assert below.any() and (~below).any()
    assert np.all(half_rod.simulated[below] < 0) and np.all(half_rod.simulated[~below] > 0)
    assert np.all(half_rod.relative_error < 0.02)


def test_the_smoothed_half_rod_threshold_converges_to_the_sharp_step(half_rod):
    """The tanh smoothing is odd about the step, so the threshold moves by O(width^2): a quarter
    as much at half the width; both lie above the whole rod's alpha_c."""
    alpha_c = stability.alpha_threshold(1)
    halved = profile_threshold(
        lambda A: {"alpha": examples.half_rod_expression(A, half_rod.width / 2)}, alpha_c, 4 * alpha_c
    )
    shift, shift_halved = half_rod.threshold - half_rod.step_threshold, halved.amplitude - half_rod.step_threshold
    assert 3 < shift / shift_halved < 5 and shift_halved > 0 and half_rod.step_threshold > alpha_c


def test_the_ramp_converges_to_the_steady_branch_as_it_slows():
    ramp = examples.ramp_tracking()
    assert np.all(np.diff(ramp.error) < 0)  # ramp_times ascending
    assert ramp.error[-1] < 0.01 and ramp.error[0] > 3 * ramp.error[-1]
    assert np.all(ramp.ramp_speed > ramp.branch_speed)  # alpha falls: the rod lags behind, swimming faster


@pytest.fixture(scope="module")
def turns() -> examples.PulseTurns:
    return examples.pulse_turns()


def test_beta_pulses_turn_the_swimmer_antisymmetrically_and_monotonically(turns):
    order = np.argsort(turns.strengths)
    angles, strengths = turns.angles[order], turns.strengths[order]
    assert np.all(np.diff(angles) > 0)
    mirrored = np.interp(-strengths, strengths, angles)
    assert np.max(np.abs(angles + mirrored)) < 1e-6 * np.max(np.abs(angles))
    slopes = angles / strengths
    smallest = np.argmin(np.abs(strengths))
    assert np.all(np.abs(slopes / slopes[smallest] - 1) < 0.02)  # ~linear for these small pulses
    assert np.allclose(turns.speed_after, turns.speed_before, rtol=1e-6)


def test_the_turn_does_not_depend_on_when_the_pulse_comes(turns):
    """Same pulse at t = 0.1 and t = 0.2: equal turns, to well below the angle itself (both runs at
    rtol = 1e-8, so that the integration error of each, ~1e-8 relative, does not mask a difference)."""
    i = int(np.argmax(turns.strengths))
    tight = SolverSettings(rtol=1e-8, atol=1e-11)
    strength = (turns.strengths[i],)
    early = examples.pulse_turns(strengths=strength, settings=tight)
    later = examples.pulse_turns(strengths=strength, start=0.2, t_end=0.9, settings=tight)
    assert early.angles[0] == pytest.approx(turns.angles[i], rel=1e-4)
    assert later.angles[0] == pytest.approx(early.angles[0], rel=1e-6)


@pytest.mark.slow
def test_modulated_alpha_switches_between_the_straight_rod_and_the_limit_cycle():
    switch = examples.attractor_switching()
    low, cycle, back = switch.amplitude
    assert cycle == pytest.approx(switch.cycle_amplitude, rel=0.01)
    assert low < 1e-2 * cycle and back < 1e-6 * cycle
    for fitted, full, slow in (
        (switch.growth, switch.zeta_high_full, switch.zeta_high),
        (switch.decay, switch.zeta_low_full, switch.zeta_low),
    ):
        assert abs(fitted - full) < 1e-3 * abs(full)  # the linear stages are the full model's leading modes
        assert abs(fitted.real - slow.real) < 0.03 * abs(slow.real) and abs(fitted.imag - slow.imag) < 0.02 * abs(
            slow.imag
        )


@pytest.mark.slow
def test_sweeps_through_the_hopf_point_show_no_hysteresis():
    """Supercritical at beta = 5: up and down sweeps agree, the cycle exists exactly above the full
    model's Hopf point (near the slow manifold's), and its amplitude^2 extrapolates to zero there."""
    sweeps = examples.hopf_sweeps()
    above = sweeps.alphas > sweeps.hopf_alpha_full
    for amplitudes in (sweeps.up, sweeps.down):
        assert np.all(amplitudes[~above] < 1e-6) and np.all(amplitudes[above] > 0.1)
    assert sweeps.hysteresis < 1e-2
    assert abs(sweeps.hopf_alpha_full - sweeps.hopf_alpha) < 0.01 * sweeps.hopf_alpha
    assert abs(sweeps.onset - sweeps.hopf_alpha_full) < 0.01 * sweeps.hopf_alpha_full
