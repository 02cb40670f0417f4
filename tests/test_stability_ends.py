"""Linear stability with ends and loads (issue 16): the slow-manifold operator with clamped, hinged
and free ends, follower and dead tip loads, a tangential force and anisotropic drag.

Reference values come from characteristic equations, beam roots found here by brentq and an
independent Chebyshev collocation of the same operator, never typed in.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq, fsolve
from typer.testing import CliRunner

from shapeflow.cli import stability as cli_stability
from shapeflow.model.params import ParameterError, Params
from shapeflow.solve import stability, stability_ends, stability_profiles


def beam_roots(f, count: int, shift: float) -> np.ndarray:
    """The first ``count`` roots b of f, one in each ((n - shift) pi -+ 0.7), n = 1, 2, ...:
    cos b cosh b = -1 (clamped-free, shift 1/2), = 1 (clamped-clamped, shift -1/2)."""
    return np.array(
        [brentq(f, (n - shift) * math.pi - 0.7, (n - shift) * math.pi + 0.7, xtol=1e-15) for n in range(1, count + 1)]
    )


def cheb(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points s (n + 1,) on [0, 1] (s_0 = 0) and the differentiation matrix d/ds."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.r_[2.0, np.ones(n - 1), 2.0] * (-1.0) ** np.arange(n + 1)
    X = x[:, None] - x[None, :]
    D = np.outer(c, 1 / c) / (X + np.eye(n + 1))
    D -= np.diag(D.sum(axis=1))
    return (1 - x) / 2, -2 * D


def collocation_spectrum(params: Params, n: int = 40) -> np.ndarray:
    """An independent discretisation (kR_perp = gT = L = 1, real activities, local end conditions):
    Chebyshev collocation of -Pi'''' - mu Pi''' - nu Pi'' + (T0 Pi)'' + V0 Pi', two boundary rows
    replacing the first and last two, QZ, infinite eigenvalues dropped."""
    s, D = cheb(n)
    base = stability_ends.base_state(params)
    T0 = np.diag(base.tension(s))
    I = np.eye(n + 1)
    D2 = D @ D
    A = -D2 @ D2 - params.beta * D2 @ D - params.alpha * D2 + D2 @ T0 + base.speed * D
    B = D2 + params.beta * D + params.alpha * I - T0
    local = {"free": (I, D), "clamped": (B, D @ B), "hinged": (I, B)}
    M = I.copy()
    for rows, kind in (((0, 1), params.left), ((n, n - 1), params.right)):
        for row, op in zip(rows, local[kind], strict=True):
            A[row], M[row] = op[rows[0]], 0.0
    zeta = scipy.linalg.eigvals(A, M)
    zeta = zeta[np.isfinite(zeta)]
    return zeta[stability.leading_order(zeta)]


CLAMPED = Params(left="clamped")


# ----------------------------------------------------------------------------
# Passive rods: beam spectra
# ----------------------------------------------------------------------------


def test_passive_clamped_free_rates_are_the_cantilever_roots():
    b = beam_roots(lambda x: math.cos(x) * math.cosh(x) + 1.0, 3, 0.5)
    assert round(b[0], 4) == 1.8751 and round(b[0] ** 4, 3) == 12.362
    for size in (16, 32, 48):
        zeta = stability_ends.spectrum_ends(CLAMPED, size)[:3]
        assert np.all(zeta.imag == 0.0)
        assert np.abs(zeta.real + b**4) / b**4 == pytest.approx(0, abs=1e-6)
    # units: rates kR b^4 / (g L^4)
    params = CLAMPED.replace(kR_perp=2.0, gT=3.0, L=1.5)
    zeta = stability_ends.spectrum_ends(params)[:3]
    assert zeta.real == pytest.approx(-2.0 * b**4 / (3.0 * 1.5**4), rel=1e-12)


def test_spectral_convergence_with_size():
    params = CLAMPED.replace(tip_force=30.0, beta=2.0, p=5.0, alpha=-3.0, delta=1.0)
    reference = stability_ends.spectrum_ends(params, 64)[:3]
    error = {
        n: np.max(np.abs(stability_ends.spectrum_ends(params, n)[:3] - reference) / np.abs(reference))
        for n in (8, 10, 12, 16, 96)
    }
    assert error[8] > 100 * error[10] > 1e4 * error[12]
    assert error[16] < 1e-12 and error[96] < 1e-12  # no growth of round-off with size


def test_hinged_hinged_and_clamped_clamped_passive():
    n = np.arange(1, 5)
    hinged = stability_ends.spectrum_ends(Params(left="hinged", right="hinged"))[:4]
    assert hinged.real == pytest.approx(-((n * math.pi) ** 4), rel=1e-12)
    b = beam_roots(lambda x: math.cos(x) * math.cosh(x) - 1.0, 4, -0.5)
    clamped = stability_ends.spectrum_ends(Params(left="clamped", right="clamped"))[:4]
    assert clamped.real == pytest.approx(-(b**4), rel=1e-12)  # no spurious zero modes (closure rows)


def test_clamped_hinged_is_the_beam_with_tan_b_equal_tanh_b():
    b = np.array(
        [
            brentq(lambda x: math.tan(x) - math.tanh(x), (n + 0.25) * math.pi - 0.3, (n + 0.25) * math.pi + 0.3)
            for n in (1, 2, 3)
        ]
    )
    for left, right in (("clamped", "hinged"), ("hinged", "clamped")):
        zeta = stability_ends.spectrum_ends(Params(left=left, right=right))[:3]
        assert zeta.real == pytest.approx(-(b**4), rel=1e-12)
    # hinged-free: the same roots (the rigid rotation about the hinge is not a curvature mode)
    assert stability_ends.spectrum_ends(Params(left="hinged"))[:3].real == pytest.approx(-(b**4), rel=1e-12)


# ----------------------------------------------------------------------------
# Tip loads
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("kR, L", [(1.0, 1.0), (2.5, 0.7)])
def test_dead_load_buckles_at_the_euler_load(kR, L):
    params = CLAMPED.replace(tip_load="dead", kR_perp=kR, L=L)
    assert stability_ends.buckling_threshold(params) == pytest.approx(math.pi**2 * kR / (4 * L**2), rel=1e-10)


def follower_determinant(f: float, omega: float) -> complex:
    """Clamped-free rod, follower load f, zeta = i omega: Pi = sum c_j exp(r_j s), r^4 + f r^2 + zeta = 0;
    rows B = Pi'' + f Pi, B' at s = 0 and Pi, Pi' at s = 1."""
    zeta = 1j * omega
    root = np.sqrt(complex(f * f - 4 * zeta))
    r = np.concatenate([np.sqrt([(-f + root) / 2, (-f - root) / 2]), -np.sqrt([(-f + root) / 2, (-f - root) / 2])])
    e = np.exp(r - np.max(r.real))
    return complex(np.linalg.det(np.array([r**2 + f, r**3 + f * r, e, r * e])))


def test_follower_load_flutters_at_the_characteristic_equation_root():
    f, omega = stability_ends.flutter_threshold(CLAMPED)
    residual = lambda x: [follower_determinant(*x).real, follower_determinant(*x).imag]  # noqa: E731
    f_char, omega_char = fsolve(residual, [1.02 * f, 0.98 * omega], xtol=1e-13)
    assert (f, omega) == pytest.approx((f_char, omega_char), rel=1e-9)
    zeta = stability_ends.spectrum_ends(CLAMPED.replace(tip_force=f))
    assert abs(zeta[0].real) < 1e-9 * omega and zeta[1] == pytest.approx(np.conj(zeta[0]))
    # the drag ratio does not enter (V0 = 0): same bits
    assert stability_ends.flutter_threshold(CLAMPED.replace(drag_ratio=0.5)) == (f, omega)


def test_hinged_base_with_follower_load_diverges_at_tan_k_equal_k():
    k = brentq(lambda x: math.tan(x) - x, math.pi + 0.1, 1.5 * math.pi - 1e-9, xtol=1e-15)
    found = stability_ends.load_threshold(Params(left="hinged"))
    assert found.kind == "buckling" and found.tip_force == pytest.approx(k**2, rel=1e-10)


def test_hinged_base_under_a_dead_load_rotates_at_3f():
    # the rotation about the hinge (phi0): torque f L theta against the drag moment g L^3 / 3
    growth = [
        stability_ends.spectrum_ends(Params(left="hinged", tip_load="dead", tip_force=f))[0] for f in (1e-3, 1e-2)
    ]
    deviation = [abs(z / (3 * f) - 1) for z, f in zip(growth, (1e-3, 1e-2), strict=True)]
    assert deviation[0] < 1e-4 and deviation[1] == pytest.approx(10 * deviation[0], rel=0.05)  # first order in f
    with pytest.raises(ParameterError, match="hinge"):
        stability_ends.load_threshold(Params(left="hinged", tip_load="dead"))


@pytest.mark.parametrize("drag_ratio", [1.0, 0.5])
def test_free_free_follower_threshold_by_collocation(drag_ratio):
    params = Params(drag_ratio=drag_ratio)
    base = stability_ends.base_state(params.replace(tip_force=3.0, p=2.0))
    assert (base.tension(0.0), base.tension(1.0), base.speed) == pytest.approx((0.0, -3.0, (2.0 - 3.0) / drag_ratio))
    found = stability_ends.load_threshold(params)
    zeta = collocation_spectrum(params.replace(tip_force=found.tip_force))[0]
    assert abs(zeta.real) < 1e-6 * abs(zeta) and abs(zeta.imag) == pytest.approx(found.frequency, rel=1e-8)
    assert found.kind == "flutter"


def test_collocation_agrees_with_the_tau_spectrum_with_p_and_tension():
    """The tau spectrum is converged to round-off at size 40 (1e-14 from sizes 32 to 56); the
    collocation of the fourth-order operator loses accuracy to round-off as n grows (leading pair of
    the first case off by 2e-9, 2e-8, 2e-7, 7e-7 at n = 32, 40, 48, 56, the last digits depending on
    the LAPACK build), so it is compared at n = 32."""
    for params in (CLAMPED.replace(tip_force=20.0, p=-8.0, beta=1.5, alpha=4.0), Params(right="hinged", p=6.0)):
        tau = stability_ends.spectrum_ends(params)[:4]
        assert tau == pytest.approx(collocation_spectrum(params, 32)[:4], rel=1e-8)


# ----------------------------------------------------------------------------
# The free rod: the paper's operator
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("activities", [{}, {"alpha": 50.0, "beta": 3.0}, {"delta": 10.0, "eps": 2.0, "beta": -1.0}])
def test_free_free_defaults_are_bit_identical_to_the_paper_spectrum(activities):
    mu, nu = stability.complex_activities(**activities)
    expected = stability.spectrum(mu, nu)
    for extra in ({}, {"drag_ratio": 0.5, "rot_drag_ratio": 2.0}, {"tip_force": 0.0, "tip_load": "follower"}):
        assert np.array_equal(
            stability_ends.spectrum_ends(Params(**activities, **extra), stability.DEFAULT_SIZE), expected
        )


def test_tau_route_agrees_with_the_galerkin_route_on_the_paper_operator():
    params = Params(alpha=60.0, beta=2.0, delta=3.0, eps=-1.0)
    op = stability_ends.ends_operator(params, 40)
    zeta = scipy.linalg.eigvals(op.A, op.M)
    zeta = zeta[np.isfinite(zeta)]
    zeta = zeta[stability.leading_order(zeta)][:6]
    mu, nu = stability.complex_activities(60.0, 2.0, 3.0, -1.0)
    assert zeta == pytest.approx(stability.spectrum(mu, nu, 40)[:6], rel=1e-10)
    # and a vanishing follower force leaves it there
    assert stability_ends.spectrum_ends(params.replace(tip_force=1e-12))[:6] == pytest.approx(zeta, rel=1e-10)


# ----------------------------------------------------------------------------
# Continuation of the flutter branch
# ----------------------------------------------------------------------------


def test_alpha_on_a_clamped_rod_acts_as_a_follower_compression():
    # -nu Pi'' + (T0 Pi)'' and the clamp's B both hold alpha + f only: f_c(alpha) = f_c(0) - alpha
    branch = stability_ends.flutter_branch(CLAMPED, "alpha", 20.0, size=24)
    f0 = stability_ends.flutter_threshold(CLAMPED, 24)[0]
    assert len(branch.values) > 5 and branch.values[-1] == pytest.approx(20.0)
    assert branch.tip_force + branch.values == pytest.approx(np.full(len(branch.values), f0), rel=1e-9)
    assert branch.frequency == pytest.approx(np.full(len(branch.values), branch.frequency[0]), rel=1e-8)


def test_flutter_branch_in_p_matches_thresholds_found_at_fixed_p():
    branch = stability_ends.flutter_branch(CLAMPED, "p", 10.0, size=24, ds=0.05)
    assert np.all(np.diff(branch.values) > 0) and np.all(np.diff(branch.tip_force) > 0)  # tension delays flutter
    for i in (len(branch.values) // 2, -1):
        f, omega = stability_ends.flutter_threshold(CLAMPED.replace(p=float(branch.values[i])), 24)
        assert (branch.tip_force[i], branch.frequency[i]) == pytest.approx((f, omega), rel=1e-9)


# ----------------------------------------------------------------------------
# Refusals and the CLI
# ----------------------------------------------------------------------------


def test_refusals_name_the_parameter():
    with pytest.raises(ParameterError, match="compare_ends_with_full_model"):
        stability.compare_with_full_model(stability.stiffness_scaled(CLAMPED, 1e4))
    with pytest.raises(ParameterError, match="tip_torque"):
        stability_ends.spectrum_ends(CLAMPED.replace(tip_torque=1.0))
    with pytest.raises(ParameterError, match="flutter"):
        stability_ends.buckling_threshold(CLAMPED)
    with pytest.raises(ParameterError, match="buckling"):
        stability_ends.flutter_threshold(CLAMPED.replace(tip_load="dead"))
    with pytest.raises(ParameterError, match="right='free'"):
        stability_ends.load_threshold(Params(left="clamped", right="hinged"))
    with pytest.raises(ParameterError, match="name"):
        stability_ends.flutter_branch(CLAMPED, "kR_perp", 2.0)
    with pytest.raises(ParameterError, match="f_max"):
        stability_ends.flutter_branch(CLAMPED, "p", 5.0, size=24, f_max=10.0)  # below the threshold
    with pytest.raises(ParameterError, match="left='clamped'"):
        stability_profiles.profile_spectrum({"alpha": "50 * u"}, CLAMPED)
    with pytest.raises(ParameterError, match="not stable at tip_force = 0"):
        stability_ends.load_threshold(CLAMPED.replace(alpha=60.0))


def shapeflow(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "shapeflow", "stability", *args], capture_output=True, text=True, timeout=120
    )


def cli_json(*args: str) -> dict:
    result = CliRunner().invoke(cli_stability.app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_cli_thresholds_defaults_print_the_paper_keys_only():
    assert set(json.loads(shapeflow("thresholds", "--json").stdout)) == {
        "alpha_c",
        "alpha_S",
        "delta_c",
        "alpha_U",
        "analytic",
    }


def test_cli_thresholds_follower_adds_the_flutter_keys():
    done = shapeflow("thresholds", "--left", "clamped", "--tip-load", "follower", "--json")
    out = json.loads(done.stdout)
    assert (out["tip_force_flutter"], out["flutter_frequency"]) == pytest.approx(
        stability_ends.flutter_threshold(CLAMPED, stability.DEFAULT_SIZE)
    )
    assert out["alpha_c"] == pytest.approx(4 * math.pi**2) and "tip_force_buckling" not in out


def test_cli_thresholds_dead_adds_the_buckling_key():
    out = cli_json("thresholds", "--left", "clamped", "--tip-load", "dead")
    assert out["tip_force_buckling"] == pytest.approx(math.pi**2 / 4, rel=1e-10) and "tip_force_flutter" not in out
    assert out["ends"] == {
        "left": "clamped",
        "right": "free",
        "tip_load": "dead",
        "drag_ratio": 1.0,
        "tangential_force": 0.0,
    }
    table = CliRunner().invoke(
        cli_stability.app, ["thresholds", "--left", "clamped", "--drag-ratio", "0.5", "--tangential-force", "2"]
    )
    assert table.exit_code == 0 and "tip_force_flutter" in table.output and "{" not in table.output


def test_cli_spectrum_with_ends_is_the_library_spectrum():
    out = cli_json("spectrum", "--left", "clamped", "--tip-load", "dead", "--tip-force", "1", "--k", "3")
    expected = stability_ends.spectrum_ends(CLAMPED.replace(tip_load="dead", tip_force=1.0), stability.DEFAULT_SIZE)[:3]
    assert np.array(out["eigenvalues"])[:, 0] == pytest.approx(expected.real, rel=1e-12)
    assert out["ends"]["tip_force"] == 1.0


@pytest.mark.parametrize(
    "args, words",
    [
        (["thresholds", "--left", "glued"], "parameter left='glued'"),
        (["thresholds", "--left", "clamped", "--right", "clamped"], "right='free'"),
        (["thresholds", "--tip-load", "dead"], "tip_load='dead'"),
        (["spectrum", "--tip-force", "2"], "--tip-force"),
        (["thresholds", "--left", "clamped", "--drag-ratio", "0"], "parameter drag_ratio=0.0"),
    ],
)
def test_cli_bad_ends_exit_2_with_a_clear_message(args, words):
    result = CliRunner().invoke(cli_stability.app, args)
    assert result.exit_code == 2 and words in result.output and "Traceback" not in result.output


def test_cli_bad_end_in_a_subprocess():
    done = shapeflow("thresholds", "--left", "glued")
    assert done.returncode == 2 and "parameter left='glued'" in done.stderr and "Traceback" not in done.stderr


# ----------------------------------------------------------------------------
# The full six-field model with ends, linearised
# ----------------------------------------------------------------------------


def _approaches_the_slow_manifold(params: Params, ratios: tuple[float, ...], n: int) -> None:
    diff = []
    for ratio in ratios:
        c = stability_ends.compare_ends_with_full_model(stability.stiffness_scaled(params, ratio), n=n, count=4)
        assert np.all(c.discretisation_error < 0.05 * c.relative_difference)
        diff.append(c.relative_difference)
    diff = np.array(diff)
    assert np.all(diff[0] < 2e-2)  # a percent at most at the paper's 1e4
    decade = diff[:-1] / diff[1:]
    assert np.all((decade > 8.0) & (decade < 12.5))  # ~10x per decade of stiffness ratio


SWIMMING = Params(tip_force=50.0, p=10.0, drag_ratio=0.5, alpha=10.0)  # free-free: V0 = (pL - f) / g_par


@pytest.mark.parametrize(
    "params, ratios, n",
    [
        (CLAMPED, (1e4, 1e5, 1e6), 50),
        (CLAMPED.replace(tip_force=30.0, drag_ratio=0.5), (1e4, 1e5, 1e6), 100),  # a damped complex pair
        (Params(left="hinged", right="hinged", p=3.0), (1e4, 1e5, 1e6), 50),  # T0 = p (L/2 - u), inextensible
        (SWIMMING, (1e4, 1e5), 50),
        pytest.param(SWIMMING, (1e4, 1e5, 1e6), 100, marks=pytest.mark.slow),
    ],
)
def test_full_model_with_ends_approaches_the_slow_manifold(params, ratios, n):
    _approaches_the_slow_manifold(params, ratios, n)


@pytest.mark.slow
def test_full_model_with_a_dead_load_agrees_at_the_paper_stiffness():
    # the nonlocal tip condition kR Pi'(L) = -f int Pi (a follower load instead moves the leading
    # rate from -7.58 to -12.4). Larger stiffness ratios are left out: there the full model's
    # eigenvalues with a dead load scatter at ~1e-4 between runs (projection of the load's tilt)
    c = stability_ends.compare_ends_with_full_model(
        stability.stiffness_scaled(CLAMPED.replace(tip_load="dead", tip_force=1.0), 1e4), n=25
    )
    assert np.all(c.relative_difference < 1e-2) and np.all(c.relative_difference[:2] < 1.5e-3)
    assert np.all(c.discretisation_error < 0.05 * c.relative_difference)
