"""Slender-body theory (docs/theory.md, "Slender-body theory"): the straight rod's resistances
against the exact prolate spheroid, convergence in N, the mobility's symmetry, positivity and
Euclidean invariance, the uniform rod's drag ratio, and ``shapeflow drag`` as a user runs it."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shapeflow.model.hydro import (
    Radius,
    discretise,
    local_sbt,
    mobility,
    prolate_spheroid,
    rigid_resistance,
)
from shapeflow.model.params import ParameterError, Params

KEYS = ("translation_parallel", "translation_perpendicular", "rotation_perpendicular")
#: SBT's error for the spheroid is O(eps^2) relative: the closed forms of Keller-Rubinow SBT
#: (Legendre modes P0, P1) differ from the exact ones by 4 eps^2 (1 - 1/(2c - 2)) along the axis
#: (expanding both in eps; c = ln(1/eps^2)) and < 0.4 eps^2 across it (test_sbt_closed_forms_are_second_order), and the RPY
#: regularisation of width delta = 1.1 e^{3/2} a / 4 adds O(delta^2) = O(eps^2) to the rotation.
SBT_TOLERANCE = 5.0


def _straight(n: int) -> np.ndarray:
    r = np.zeros((n + 1, 3))
    r[:, 0] = np.linspace(0.0, 1.0, n + 1)
    return r


def _sbt_spheroid(aspect: float) -> dict[str, float]:
    """Keller-Rubinow SBT for the spheroid, c = ln(1/eps^2): a constant density (translation)
    and a linear one (rotation) are its exact solutions; the finite part of P1 is -2 P1."""
    c = -2.0 * math.log(aspect)
    return {
        "translation_parallel": 8.0 * math.pi / (2.0 * c - 2.0),
        "translation_perpendicular": 8.0 * math.pi / (c + 1.0),
        "rotation_perpendicular": 8.0 * math.pi / (12.0 * (c + 1.0 - 2.0)),
    }


def test_exact_spheroid_tends_to_the_sphere():
    """Aspect -> 1/2 is the sphere of radius 1/2: Stokes' 6 pi mu a and 8 pi mu a^3."""
    sphere = prolate_spheroid(0.5 - 1e-7)
    assert sphere.translation_parallel == pytest.approx(3.0 * math.pi, rel=1e-5)
    assert sphere.translation_perpendicular == pytest.approx(3.0 * math.pi, rel=1e-5)
    assert sphere.rotation_perpendicular == pytest.approx(math.pi, rel=1e-5)


@pytest.mark.parametrize("aspect", [1 / 20, 1 / 100, 1 / 1000, 1e-5])
def test_sbt_closed_forms_are_second_order(aspect):
    """The SBT closed forms approach the exact spheroid as O(eps^2) (slender-body theory's promise):
    along the axis as 4 eps^2 (1 - 1/(2c - 2)) + O(eps^4 c), across it by less than 0.4 eps^2."""
    exact = prolate_spheroid(aspect)
    c = -2.0 * math.log(aspect)
    errors = {key: value / getattr(exact, key) - 1.0 for key, value in _sbt_spheroid(aspect).items()}
    assert errors["translation_parallel"] == pytest.approx(4.0 * aspect**2 * (1.0 - 1.0 / (2.0 * c - 2.0)), rel=0.05)
    for key in KEYS[1:]:
        assert abs(errors[key]) < 0.4 * aspect**2, key


@pytest.mark.parametrize("n", [10, 37, 200])
def test_constant_density_is_exact(n):
    """The local correction makes a constant density on the straight rod exact: the spheroid's
    translations are SBT's closed forms (= the local resistive-force theory) at every N."""
    computed, sbt, local = rigid_resistance(n, 0.01, "spheroid"), _sbt_spheroid(0.01), local_sbt(0.01)
    for key in KEYS[:2]:
        assert getattr(computed, key) == pytest.approx(sbt[key], rel=1e-12)
        assert getattr(local, key) == pytest.approx(sbt[key], rel=1e-12)


def _legendre_rayleigh_errors(n: int, aspect: float, degrees: range) -> np.ndarray:
    """Relative error of <P_k, M P_k>_W / <P_k, P_k>_W against SBT's eigenvalue on the straight
    spheroid, across and along the axis: c + 1 - 2 H_k and 2 c - 2 - 4 H_k (8 pi mu units),
    H_k the harmonic number (the finite part of the Legendre polynomial P_k is -2 H_k P_k)."""
    radius = Radius("spheroid", aspect)
    r = _straight(n)
    M = 8.0 * math.pi * mobility(r, radius).reshape(n + 1, 3, n + 1, 3)
    w, x = discretise(r, radius).w, 2.0 * r[:, 0] - 1.0
    c = -2.0 * math.log(aspect)
    errors = []
    for k in degrees:
        P = np.polynomial.legendre.Legendre.basis(k)(x)
        harmonic = sum(1.0 / j for j in range(1, k + 1))
        for component, eigenvalue in ((1, c + 1.0 - 2.0 * harmonic), (0, 2.0 * c - 2.0 - 4.0 * harmonic)):
            quotient = (w * P * (M[:, component, :, component] @ P)).sum() / (w * P * P).sum()
            errors.append(quotient / eigenvalue - 1.0)
    return np.array(errors)


def test_nonlocal_operator_reproduces_the_legendre_spectrum():
    """The finite-part integral, checked beyond rigid motions: on the spheroid at eps = 1/1000 the
    Rayleigh quotients of P_1..P_6 converge at second order to SBT's eigenvalues, P_0 is exact."""
    degrees = range(1, 7)
    coarse, fine = (np.abs(_legendre_rayleigh_errors(n, 1e-3, degrees)) for n in (200, 400))
    assert np.all(coarse / fine > 2.5), coarse / fine
    assert fine.max() < 2e-3, fine
    assert np.abs(_legendre_rayleigh_errors(50, 1e-3, range(1))).max() < 1e-12


@pytest.mark.parametrize("aspect", [1 / 20, 1 / 100, 1 / 1000])
def test_spheroid_resistances_match_the_exact_spheroid(aspect):
    """N = 100, 200, 400: the rotation converges (measured order >= 1.5); its Richardson limit and
    the translations agree with Oberbeck / Chwang-Wu to SBT_TOLERANCE eps^2 (relative)."""
    runs = [rigid_resistance(n, aspect, "spheroid") for n in (100, 200, 400)]
    exact = prolate_spheroid(aspect)
    rot = [r.rotation_perpendicular for r in runs]
    order = math.log2((rot[1] - rot[0]) / (rot[2] - rot[1]))
    assert order >= 1.5, order
    limit = {key: getattr(runs[-1], key) for key in KEYS}
    limit["rotation_perpendicular"] = rot[2] + (rot[2] - rot[1]) / (2.0**order - 1.0)
    for key, value in limit.items():
        assert abs(value / getattr(exact, key) - 1.0) < SBT_TOLERANCE * aspect**2, (key, value, getattr(exact, key))


def _curves(n: int) -> dict[str, np.ndarray]:
    u = np.linspace(0.0, 1.0, n + 1)
    arc = np.stack([np.sin(math.pi * u), 1.0 - np.cos(math.pi * u), 0 * u], axis=1) / math.pi  # half circle
    turns = 2.0 * math.pi * u * 1.5
    helix = np.stack([0.1 * np.cos(turns), 0.1 * np.sin(turns), 0.8 * u], axis=1)
    return {"straight": _straight(n), "half-circle": arc, "helix": helix}


@pytest.mark.parametrize("profile", ["uniform", "spheroid"])
@pytest.mark.parametrize("aspect", [1 / 20, 1 / 1000])
@pytest.mark.parametrize("n", [16, 128])
def test_mobility_is_symmetric_positive_definite(profile, aspect, n):
    """W M is symmetric positive definite for straight and curved rods, on grids coarser and
    finer than the radius (n = 128 at eps = 1/20: h = a / 6, where plain SBT is indefinite)."""
    radius = Radius(profile, aspect)
    for name, r in _curves(n).items():
        M = mobility(r, radius)
        WM = np.repeat(discretise(r, radius).w, 3)[:, None] * M
        np.testing.assert_allclose(WM, WM.T, rtol=0, atol=1e-14 * np.abs(WM).max(), err_msg=name)
        assert np.linalg.eigvalsh(WM).min() > 0.0, name


def test_mobility_is_euclidean_invariant():
    """Rotating and translating the rod rotates the mobility: M(Q r + b) = Q M(r) Q^T node by node."""
    r = _curves(40)["helix"]
    Q = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    radius = Radius("uniform", 0.01)
    M = mobility(r, radius).reshape(41, 3, 41, 3)
    moved = mobility(r @ Q.T + [1.0, -2.0, 0.5], radius).reshape(41, 3, 41, 3)
    np.testing.assert_allclose(moved, np.einsum("ab,ibjc,dc->iajd", Q, M, Q), rtol=0, atol=1e-12 * np.abs(M).max())


def test_uniform_drag_ratio_tends_to_two_logarithmically():
    """Perpendicular / parallel drag of the uniform rod -> 2 as 2 - 2 / ln(1/eps): the local term's
    constants, (c + 1) across and (2 c - 2) along, differ by one unit per logarithm."""
    ratios = {aspect: 1.0 / rigid_resistance(100, aspect, "uniform").drag_ratio for aspect in (1e-2, 1e-3, 1e-4, 1e-6)}
    gaps = [2.0 - ratio for ratio in ratios.values()]
    assert all(0 < b < a for a, b in itertools.pairwise(gaps)), ratios
    for aspect, ratio in ratios.items():
        assert (2.0 - ratio) * math.log(1.0 / aspect) == pytest.approx(2.0, abs=0.15), (aspect, ratio)


def test_rigid_resistance_refuses_bad_input():
    with pytest.raises(ParameterError, match="aspect"):
        rigid_resistance(50, 0.5)
    with pytest.raises(ParameterError, match="profile"):
        rigid_resistance(50, 0.01, "cylinder")
    with pytest.raises(ParameterError, match="n 4"):
        rigid_resistance(4, 0.01)
    with pytest.raises(ParameterError, match="viscosity"):
        mobility(_straight(8), Radius(), mu=0.0)
    with pytest.raises(ParameterError, match="distinct"):
        mobility(np.zeros((5, 3)), Radius())


def _drag(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shapeflow", "drag", *args], capture_output=True, text=True, timeout=120, check=False)


def test_cli_drag_defaults():
    """`shapeflow drag --json` with its defaults: SBT, uniform, eps = 0.01, N = 200, and the local theory beside it."""
    done = _drag("--json")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    expected = rigid_resistance(200, 0.01, "uniform")
    assert (out["hydro"], out["radius_profile"], out["aspect"], out["n"]) == ("sbt", "uniform", 0.01, 200)
    for key in KEYS:
        assert out[key] == pytest.approx(getattr(expected, key), rel=1e-12)
        assert out["resistive_force_theory"][key] == pytest.approx(getattr(local_sbt(0.01), key), rel=1e-12)
    assert out["drag_ratio"] == pytest.approx(expected.drag_ratio, rel=1e-12)
    table = _drag()
    assert table.returncode == 0 and "translation_perpendicular" in table.stdout and "[mu L^3]" in table.stdout


def _invoke(*args: str):
    """``shapeflow drag ARGS`` in this process (the command as registered on the main app)."""
    from typer.testing import CliRunner

    from shapeflow.cli.main import app

    return CliRunner().invoke(app, ["drag", *args])


def test_cli_drag_local_and_spheroid():
    local = json.loads(_invoke("--hydro", "local", "--json").stdout)
    params = Params()
    assert local["translation_parallel"] == params.gT_par * params.L
    assert local["rotation_perpendicular"] == pytest.approx(params.gT * params.L**3 / 12)
    spheroid = json.loads(_invoke("--radius-profile", "spheroid", "--aspect", "0.05", "--n", "50", "--json").stdout)
    assert spheroid["prolate_spheroid_exact"]["translation_parallel"] == pytest.approx(prolate_spheroid(0.05).translation_parallel)
    assert spheroid["rotation_perpendicular"] == pytest.approx(rigid_resistance(50, 0.05, "spheroid").rotation_perpendicular, rel=1e-12)


@pytest.mark.parametrize(
    "args, word",
    [(("--aspect", "0"), "--aspect"), (("--aspect", "0.5"), "--aspect"), (("--aspect", "nan"), "--aspect"),
     (("--radius-profile", "cylinder"), "--radius-profile"), (("--n", "3"), "--n"), (("--n", "1001"), "--n"),
     (("--hydro", "stokes"), "--hydro")],
)  # fmt: skip
def test_cli_drag_refuses_bad_input(args, word):
    """Exit 2 naming the option and its range, nothing on stdout."""
    done = _invoke(*args, "--json")
    assert done.exit_code == 2, done.output
    assert word in done.stderr and done.stdout == ""


def test_cli_drag_refusal_in_a_subprocess():
    done = _drag("--aspect", "-1")
    assert done.returncode == 2 and "--aspect" in done.stderr and "[1e-06, 0.1]" in done.stderr  # run --aspect's range
    assert "Traceback" not in done.stderr and done.stdout == ""
