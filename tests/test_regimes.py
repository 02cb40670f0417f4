"""Every regime classified and measured from the plain command line (issue 13).

`shapeflow run --preset P --out f.nc` then `shapeflow summary f.nc --json`, every default left
alone, in subprocesses as a user runs them; the answers must not depend on the output schedule.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

EXPECTED = {"straight": "straight", "u-shape": "fixed_point", "hairpin": "fixed_point", "limit-cycle": "limit_cycle"}


def shapeflow(*args: str) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, "-m", "shapeflow", *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done


def run_and_summarise(tmp_path, preset: str, *run_args: str, summary_args: tuple[str, ...] = ()) -> dict:
    out = tmp_path / f"{preset}{'_'.join(run_args)}.nc"
    shapeflow("run", "--preset", preset, "--out", str(out), "--quiet", *run_args)
    return json.loads(shapeflow("summary", str(out), "--json", *summary_args).stdout)


def check_regime(preset: str, s: dict) -> None:
    assert s["classification"] == EXPECTED[preset], s["classification_reason"]
    if preset == "limit-cycle":
        for key in ("period", "period_error", "frame_period", "frame_period_error"):
            assert s[key] is not None and s[key] > 0, key
        assert s["period_error"] < 1e-3 * s["period"]
        assert s["frame_period"] == pytest.approx(2 * s["period"], rel=1e-9)  # a half-turn relative periodic orbit
    if preset == "hairpin":  # a rigid rotation: the lab rate is the shape-space |Omega|
        assert s["rotation_rate"] == pytest.approx(s["angular_speed_mean"], rel=2e-3)
    if preset == "u-shape":  # a rigid translation at the shape-space speed
        assert s["com_speed"] == pytest.approx(s["speed_mean"], rel=1e-3)
        assert s["angular_speed_spread"] is None and "not meaningful" in s["angular_speed_spread_note"]


@pytest.mark.parametrize("preset", list(EXPECTED))
def test_defaults_classify_and_measure_every_regime(tmp_path, preset):
    check_regime(preset, run_and_summarise(tmp_path, preset))


@pytest.mark.slow
@pytest.mark.parametrize("preset", list(EXPECTED))
def test_defaults_classify_and_measure_every_regime_at_n200(tmp_path, preset):
    check_regime(preset, run_and_summarise(tmp_path, preset, "--n", "200"))


@pytest.mark.slow
def test_defaults_classify_chaos_with_a_tangent_linear_exponent_to_15_percent(tmp_path):
    s = run_and_summarise(tmp_path, "chaos")
    assert s["classification"] == "chaos", s["classification_reason"]
    ly = s["lyapunov"]
    assert ly["method"] == "tangent-linear" and ly["ci"][0] > 0
    assert ly["relative_halfwidth"] <= 0.15 and ly["t_run"] > 0 and ly["wall_s"] > 0


@pytest.mark.slow
def test_chaos_at_n200_with_a_given_lyapunov_length(tmp_path):
    s = run_and_summarise(tmp_path, "chaos", "--n", "200", summary_args=("--lyapunov-t", "0.3"))
    assert s["classification"] == "chaos", s["classification_reason"]
    assert s["lyapunov"]["t_run"] == pytest.approx(0.3) and s["lyapunov"]["ci"][0] > 0


@pytest.fixture(scope="module")
def chaos_run(tmp_path_factory) -> str:
    """The chaos preset with every default, run once for the tests below."""
    out = tmp_path_factory.mktemp("chaos") / "chaos.nc"
    shapeflow("run", "--preset", "chaos", "--out", str(out), "--quiet")
    return str(out)


def test_no_lyapunov_leaves_an_aperiodic_run_undetermined_naming_the_flag(chaos_run):
    s = json.loads(shapeflow("summary", chaos_run, "--json", "--no-lyapunov").stdout)
    assert s["classification"] == "undetermined" and s["lyapunov"] is None
    assert "--no-lyapunov" in s["classification_reason"]


def test_the_lyapunov_run_reports_progress_on_stderr_keeping_stdout_json(chaos_run):
    done = shapeflow("summary", chaos_run, "--json", "--lyapunov-t", "0.3")
    s = json.loads(done.stdout)  # nothing but the JSON object on stdout
    assert s["lyapunov"]["t_run"] == pytest.approx(0.3)
    progress = [line for line in done.stderr.splitlines() if line.startswith("Lyapunov exponent: 0.25 T of 0.30 T")]
    assert len(progress) == 1, done.stderr
    quiet = shapeflow("summary", chaos_run, "--json", "--no-lyapunov", "--quiet")
    assert quiet.stderr == ""


def test_output_schedule_does_not_change_the_answers(tmp_path):
    found = {n: run_and_summarise(tmp_path, "limit-cycle", "--n-out", str(n)) for n in (50, 200, 5000)}
    periods = np.array([s["period"] for s in found.values()])
    assert all(s["classification"] == "limit_cycle" for s in found.values())
    assert np.ptp(periods) < 1e-3 * periods.mean()
    assert np.ptp([s["frame_period"] for s in found.values()]) < 1e-3 * periods.mean()
    spinning = [run_and_summarise(tmp_path, "hairpin", "--n-out", str(n))["rotation_rate"] for n in (50, 5000)]
    assert spinning[0] == pytest.approx(spinning[1], rel=1e-3)


def test_summary_text_shows_units(tmp_path):
    out = tmp_path / "u.nc"
    shapeflow("run", "--preset", "u-shape", "--out", str(out), "--quiet")
    lines = {line.split()[0]: line for line in shapeflow("summary", str(out)).stdout.splitlines() if line.strip()}
    assert lines["speed_mean"].endswith("L/T") and lines["t_end"].endswith(" T") and lines["kappa_max"].endswith("1/L")
    assert lines["angular_speed_spread"].split()[1] == "None"


def test_bad_summary_flags_are_refused_by_name(tmp_path):
    out = tmp_path / "u.nc"
    shapeflow("run", "--preset", "u-shape", "--t-end", "0.05", "--out", str(out), "--quiet")
    for flag, value in (("--lyapunov-t", "-1"), ("--lyapunov-spectrum", "1000"), ("--floquet", "-2")):
        done = subprocess.run([sys.executable, "-m", "shapeflow", "summary", str(out), flag, value], capture_output=True, text=True)
        assert done.returncode == 2 and flag in done.stderr and "Traceback" not in done.stderr
