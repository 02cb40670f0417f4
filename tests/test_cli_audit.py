"""A new user's pass over the newest options through the command line, with defaults (flows, the
drag command): each test reproduces one finding of that pass in a subprocess (the user's path),
at small N where a default run would be slow."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shapeflow.io.runfile import load
from shapeflow.model.grid import Grid


def shapeflow(*args: object) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shapeflow", *map(str, args)], capture_output=True, text=True, timeout=600)


def test_flow_name_without_a_rate_is_refused_naming_the_rate(tmp_path):
    """``--flow shear`` (the rate forgotten) exits 2 asking for shear:RATE, not for nine numbers."""
    for kind in ("shear", "extension"):
        done = shapeflow("run", "--flow", kind, "--out", tmp_path / "x.nc")
        assert done.returncode == 2 and f"{kind}:RATE" in done.stderr and "Traceback" not in done.stderr
        assert "9 finite numbers" not in done.stderr
    assert not (tmp_path / "x.nc").exists()


def test_drag_local_refuses_the_slender_body_options():
    """``drag --hydro local`` printed the local drag and silently ignored --aspect and
    --radius-profile (``run`` refuses them without --hydro sbt): now exit 2 naming them."""
    for flags, name in ((("--aspect", "0.05"), "--aspect"), (("--radius-profile", "spheroid"), "--radius-profile")):
        done = shapeflow("drag", "--hydro", "local", *flags, "--json")
        assert done.returncode == 2 and name in done.stderr and "--hydro sbt" in done.stderr and not done.stdout
    local = shapeflow("drag", "--hydro", "local", "--json")
    assert local.returncode == 0 and json.loads(local.stdout)["rotation_perpendicular"] == pytest.approx(1 / 12)


def test_default_start_in_shear_is_along_the_flow_and_does_not_tumble(tmp_path):
    """The README said ``run --flow shear:5`` tumbles (Jeffery). The CLI's rod starts along x, the
    flow direction, where Jeffery's rate G B sin(phi)^2 vanishes: over the default t_end (0.5 T,
    2.5 strain units) the rod stays aligned; tumbling needs a tilted start (Python, docs how-to)."""
    out = tmp_path / "shear.nc"
    done = shapeflow("run", "--flow", "shear:5", "--n", 20, "--n-out", 10, "--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    e1 = Rotation.from_rotvec(load(out)["base_theta"].values).apply([1.0, 0.0, 0.0])
    # measured 1.3e-3 rad at t = 0.5 (the first cell's tilt from the relaxing initial bend); a
    # tumble turns by pi
    assert np.abs(np.arctan2(e1[:, 1], e1[:, 0])).max() < 1e-2


def test_default_rod_in_strong_extension_finishes(tmp_path):
    """``run --flow extension:150`` (the README's rate) with the default start: the rod lies along the
    stretching axis and only stretches by 150 / (8 kT) ~ 0.2%, a run as easy as the shear run
    (285 steps to 0.5 T at N = 100). Before the flow was taken relative to the base (fields.first_cell),
    N = 20 exhausted 5000 steps at t = 0.049 (N = 100: 1.18 million steps, 15 min and a 256 MB file to
    t = 0.08): the centre, at x = L/2 on the unstable stretching axis, runs away as exp(RATE t), and the
    step size fell with |G x|."""
    out = tmp_path / "ext.nc"
    done = shapeflow("run", "--flow", "extension:150", "--n", 20, "--t-end", 0.2, "--max-steps", 5000, "--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    ds = load(out)
    assert int(ds.attrs["stat_n_steps"]) < 2000  # measured 1000: the step (3.9e-4) resolves r0's exp(150 t) at rtol 1e-6
    centre = ds["base_r"].values[:, 0] + 0.5  # the first cell's midpoint is dm/2 from u = 0: centre x ~ r0 + L/2
    t = ds["t"].values
    rate = np.polyfit(t[t > 0.05], np.log(centre[t > 0.05]), 1)[0]
    assert rate == pytest.approx(150.0, rel=0.02)  # the centre leaves the stagnation point at the strain rate


def test_seed_of_a_deterministic_run_is_refused(tmp_path):
    """``run --seed 3`` without noise or a random start ran the same deterministic run for every
    seed (the seed silently unused): now exit 2 naming --seed and what it needs; with --ic random
    it is taken."""
    done = shapeflow("run", "--seed", 3, "--n", 10, "--t-end", 0.001, "--out", tmp_path / "x.nc", "--quiet")
    assert done.returncode == 2 and "--seed" in done.stderr and "--ic random" in done.stderr
    assert not (tmp_path / "x.nc").exists()
    taken = shapeflow("run", "--seed", 3, "--ic", "random", "--n", 10, "--t-end", 0.001, "--out", tmp_path / "r.nc", "--quiet")
    assert taken.returncode == 0, taken.stderr


def test_extending_a_reconstructed_run_keeps_its_reconstruction(tmp_path):
    """``run --resume FILE --t-end T`` on a reconstructed file rewrote FILE without r and frames
    (silently dropped); now the reconstruction is redone over every frame."""
    out = tmp_path / "g.nc"
    done = shapeflow("run", "--gravity", "0 -1 0", "--n", 10, "--t-end", 0.01, "--n-out", 4, "--out", out, "--quiet", "--reconstruct")
    assert done.returncode == 0, done.stderr
    extended = shapeflow("run", "--resume", out, "--t-end", 0.02, "--quiet")
    assert extended.returncode == 0, extended.stderr
    ds = load(out)
    assert ds.sizes["t"] == 9 and "r" in ds and ds["r"].shape[0] == 9
    # over the resumed part (t = 0.01 .. 0.02) the centroid sinks by g t / gT = 0.01 L (internal forces sum
    # to zero with isotropic drag): measured 6.9e-9 off (the relaxing initial bend)
    w = Grid(10).weights
    centre = np.einsum("tuk,u->tk", ds["r"].values, w) / w.sum()
    np.testing.assert_allclose(centre[8] - centre[4], [0.0, -0.01, 0.0], atol=1e-7)


def _thermal_run(tmp_path) -> Path:
    """A short active thermal run (alpha = 50, kB T = 0.01, N = 10, 50 frames; ~3 s) with the carried pose."""
    out = tmp_path / "thermal.nc"
    done = shapeflow("run", "--temperature", 0.01, "--seed", 1, "--alpha", 50, "--n", 10, "--t-end", 0.005, "--n-out", 50, "--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    return out


def test_plain_summary_of_a_thermal_run_is_one_aligned_table(tmp_path):
    """``summary`` of an active thermal run printed the ``thermal.*`` keys (up to 34 characters) past the
    22-character key column, so their values started at other columns than the rest, lists came out with
    17 digits and no units: now one column for every key, floats in lists to 6 digits, and the units."""
    done = shapeflow("summary", _thermal_run(tmp_path))
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    starts = {line.index(line.split()[0]) + len(line.split()[0]) for line in lines}  # where each key ends
    assert len(starts) == 1, done.stdout
    rows = {line.split()[0]: line.split(None, 1)[1] for line in lines}
    assert rows["thermal.translational_diffusion"].endswith(" L^2/T") and rows["temperature"] == "0.01 kR_perp/L"
    # (the rod has not bent into the U-shape by t = 0.005: its speed samples are diffusion, refused as None)
    assert rows["thermal.speed_quantiles"] == "None" and "diffusion dominates" in rows["thermal.speed_note"]
    assert re.fullmatch(r"\[[-+.e\d]{1,11}, [-+.e\d]{1,11}, [-+.e\d]{1,11}\] 1", rows["thermal.kappa_bar_quantiles"]), rows


def test_run_and_drag_check_the_aspect_ratio_alike(tmp_path):
    """``drag --aspect`` accepted (0, 0.5) with its own message, ``run --aspect`` [1e-6, 0.1] naming
    "parameter aspect" (not the option); ``run --hydro local --aspect 0.01`` (the default's value) ran
    while ``drag`` refused it. Now one check: the same range, the same message naming --aspect."""
    out = tmp_path / "x.nc"
    refusals = [shapeflow("drag", "--aspect", "0.2", "--json"), shapeflow("run", "--hydro", "sbt", "--aspect", "0.2", "--out", out)]
    refusals.append(shapeflow("drag", "--aspect", "1e-07", "--json"))  # below run's range: drag printed numbers
    assert [done.returncode for done in refusals] == [2, 2, 2] and refusals[0].stderr == refusals[1].stderr, refusals
    for done, value in zip(refusals, ("0.2", "0.2", "1e-07")):
        assert done.stderr.startswith(f"error: --aspect {value}: ") and "[1e-06, 0.1]" in done.stderr and not done.stdout
        assert "Traceback" not in done.stderr
    local = shapeflow("run", "--aspect", "0.01", "--out", out)  # drag --hydro local --aspect 0.01: test_drag_local_refuses_...
    assert local.returncode == 2 and local.stderr.startswith("error: --aspect: only with --hydro sbt")
    assert not out.exists()


def test_solver_options_that_the_stepper_ignores_are_refused(tmp_path):
    """``run --hydro sbt --method rodas4`` ran scipy's BDF (the file said so, the option was dropped
    silently), and ``run --temperature T --rtol/--atol/--method/--max-steps`` ran the fixed-step thermal
    stepper whatever they said: now exit 2 naming them and what runs instead, nothing written."""
    out = tmp_path / "x.nc"
    sbt = shapeflow("run", "--hydro", "sbt", "--method", "rodas4", "--n", 10, "--t-end", 0.001, "--out", out, "--quiet")
    assert sbt.returncode == 2 and sbt.stderr.startswith("error: --method: not used") and "BDF" in sbt.stderr
    thermal = shapeflow("run", "--temperature", 0.01, "--rtol", 1e-3, "--max-steps", 10, "--n", 10, "--t-end", 0.001, "--out", out, "--quiet")
    assert thermal.returncode == 2 and thermal.stderr.startswith("error: --rtol, --max-steps: not used") and "fixed steps" in thermal.stderr
    assert "Traceback" not in sbt.stderr + thermal.stderr and not out.exists()


def test_reconstruction_of_a_thermal_run_follows_its_carried_pose(tmp_path):
    """``reconstruct`` (and ``plot --kind rod-3d``, ``run --reconstruct``) of a thermal run stepped the
    base in time from the stored v, Omega, which are the deterministic drift at noisy states: the rod
    landed 11 L away (N = 10, 0.005 T) and ``plot`` warned of ~1e3 rad between frames. Now it is built
    along u from the pose the run carries (cell_frame, cell_position), as the thermal statistics are."""
    from shapeflow.analysis.thermal import midpoint_chain

    run, out = _thermal_run(tmp_path), tmp_path / "r.nc"
    done = shapeflow("reconstruct", run, "--out", out)
    assert done.returncode == 0, done.stderr
    ds = load(out)
    r = ds["r"].values
    chain, _ = midpoint_chain(ds)  # the cell midpoints of the scheme's own kinematics
    # measured 8e-3 L (magnus4 along u from the nodes' noisy strains against the chain of cells)
    np.testing.assert_allclose(0.5 * (r[:, 1:] + r[:, :-1]).mean(axis=1), chain.mean(axis=1), atol=0.02)
    assert ds.attrs["reconstruction_V0"] == "the thermal run's carried pose (first cell)"


def test_sweep_does_not_offer_the_aspect_ratio_of_a_drag_it_does_not_run(tmp_path):
    """``sweep --param aspect=...`` without --hydro sbt: 0.01 (the default) ran points on which it
    had no effect, any other value failed with "they need hydro='sbt'". Refused by name, before any
    point, with the allowed names (with --hydro sbt it is an axis:
    test_sweep.py::test_cli_sweep_starts_its_points_from_a_preset_and_the_chosen_ends_and_drag_law)."""
    store = tmp_path / "s.zarr"
    done = shapeflow("sweep", "--store", store, "--param", "aspect=0.01", "--n", 10, "--t-end", 0.01, "--n-out", 20, "--workers", 0, "--quiet")
    assert done.returncode == 2 and "--param 'aspect=0.01'" in done.stderr and "local drag" in done.stderr and "drag_ratio" in done.stderr
    assert "Traceback" not in done.stderr and not store.exists()


def test_passive_thermal_scheme_is_refused_for_an_active_rod(tmp_path):
    """``run --temperature T --thermal-scheme midpoint-redraw --alpha 50`` ran, though the scheme redraws
    the fast modes from the passive Boltzmann distribution (docs/theory.md: the thermal U-shape swims at
    42.6 against 48.9) and its help says "not for active rods": now exit 2 naming the activity."""
    out = tmp_path / "x.nc"
    common = ("--temperature", 0.01, "--n", 10, "--t-end", 0.001, "--quiet")
    active = shapeflow("run", *common, "--thermal-scheme", "midpoint-redraw", "--preset", "hairpin", "--out", out)
    assert active.returncode == 2 and "--thermal-scheme midpoint-redraw" in active.stderr and "--delta 10" in active.stderr
    assert "Traceback" not in active.stderr and not out.exists()
    passive = shapeflow("run", *common, "--thermal-scheme", "midpoint-redraw", "--out", out)
    assert passive.returncode == 0, passive.stderr


def test_dkappa_dt_mean_of_a_spectral_run_is_a_mean_over_the_rod(tmp_path):
    """``summary``'s dkappa_dt_mean (and the SM rule's classification_paper) took the plain mean over
    the nodes, which the spectral discretisation's Chebyshev nodes (and --spacing clustered) crowd at the
    ends, where d kappa/dt is small: alpha = 50 at t = 0.05 gave 17.2 (N = 12) and 17.8 (N = 24) against
    27.1 finite-volume (N = 60), though speed and kappa_bar agreed to 1%. Now the rod mean with the
    grid's quadrature weights (spectral N = 12 and 24 then agree to 5 digits, 26.55)."""
    from shapeflow.analysis.summary import summary

    runs = {name: tmp_path / f"{name}.nc" for name in ("spectral", "finite-volume")}
    for (name, out), n in zip(runs.items(), (16, 60)):
        done = shapeflow("run", "--alpha", 50, "--discretisation", name, "--n", n, "--t-end", 0.02, "--n-out", 20, "--out", out, "--quiet")
        assert done.returncode == 0, done.stderr
    done = shapeflow("summary", runs["spectral"], "--json", "--no-lyapunov")
    assert done.returncode == 0, done.stderr
    spectral, reference = json.loads(done.stdout), summary(load(runs["finite-volume"]))
    assert spectral["speed_mean"] == pytest.approx(reference["speed_mean"], rel=0.03)  # measured 2.2% (FV's O(1/N^2))
    # measured 2.9% (32% low before: 3.85 against 5.64)
    assert spectral["dkappa_dt_mean"] == pytest.approx(reference["dkappa_dt_mean"], rel=0.05)


def test_end_to_end_distance_of_a_rod_carried_far_away(tmp_path):
    """The flows how-to's ``run --flow extension:150`` carries the rod's centre to x ~ 2e32 L by the
    default t_end, as it physically does; ``summary`` then said end_to_end_distance 0 (the difference of
    two lab positions of 2e32 in float64). Now it comes from the shape: the rod's length, stretched by
    the flow's tension ~ RATE L^2 / (8 kT) ~ 0.2%."""
    out = tmp_path / "ext.nc"
    done = shapeflow("run", "--flow", "extension:150", "--n", 10, "--n-out", 10, "--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    assert load(out)["base_r"].values[-1, 0] > 1e30
    summary = shapeflow("summary", out, "--json", "--no-lyapunov")
    assert summary.returncode == 0, summary.stderr
    assert 1.0 < json.loads(summary.stdout)["end_to_end_distance"] < 1.005  # measured 1.00125 (N = 20)


def test_summary_of_a_clamped_rod_under_gravity(tmp_path):
    """``run --gravity "0 -10 0" --left clamped`` ran, but ``summary`` of it died with a traceback
    (exit 1, NotImplementedError): d kappa/dt was evaluated by the numpy reference of the right-hand side,
    which has no lab-frame fields, whenever the state held no base frame (a clamped rod's fields act
    through the clamp's frame). Now the compiled one, as for a free rod in a field."""
    out = tmp_path / "hanging.nc"
    done = shapeflow("run", "--gravity", "0 -10 0", "--left", "clamped", "--n", 10, "--t-end", 0.02, "--n-out", 10, "--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    summary = shapeflow("summary", out, "--json", "--no-lyapunov")
    assert summary.returncode == 0 and "Traceback" not in summary.stderr, summary.stderr
    result = json.loads(summary.stdout)
    assert result["dkappa_dt_mean"] > 0 and result["com_velocity"][1] < 0  # the rod swings down


def test_thermal_sweep_stores_the_curvature_of_a_passive_rod(tmp_path):
    """``sweep --temperature T`` at alpha = 0 stored kappa_bar (and kappa_bar_std) as NaN, so
    ``phase-diagram --quantity kappa_bar`` showed nothing over a temperature axis of a passive rod, though
    the run's curvature is as defined as an active rod's (summary printed it): now the same mean over
    the frames after the burn-in as an active rod's."""
    import xarray as xr

    store = tmp_path / "s.zarr"
    done = shapeflow("sweep", "--store", store, "--temperature", "0.05:0.1:2", "--n", 10, "--t-end", 0.01, "--n-out", 50,
                     "--workers", 0, "--quiet", "--json")  # fmt: skip
    assert done.returncode == 0, done.stderr
    view = xr.open_zarr(store).load()
    kappa, spread = view["kappa_bar"].values, view["kappa_bar_std"].values
    assert np.all(np.isfinite(kappa)) and np.all(np.isfinite(spread)) and np.all(spread > 0)
    # thermal bending at kB T / kR_perp = 0.05, 0.1: the curvature grows with the temperature (measured 0.76, 1.08)
    assert 0.2 < kappa[0] < kappa[1] < 2.0


def test_cycle_figure_of_a_run_without_a_period_names_what_to_do(tmp_path):
    """``plot --kind cycle`` of a run without an oscillation said "give period= or a longer run":
    period= is a Python argument, which the command line has not. Now it names --t-end."""
    run, out = tmp_path / "x.nc", tmp_path / "c.png"
    assert shapeflow("run", "--alpha", 50, "--n", 10, "--t-end", 0.01, "--n-out", 20, "--out", run, "--quiet").returncode == 0
    done = shapeflow("plot", run, "--kind", "cycle", "--out", out)
    assert done.returncode == 2 and "--t-end" in done.stderr and "Traceback" not in done.stderr and not out.exists()


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_during_the_reconstruction_keeps_the_finished_run(tmp_path, signum, code):
    """``run --reconstruct``: a SIGTERM or Ctrl-C after the last frame (during the reconstruction or the
    final write, seconds at N = 100) killed the process or raised KeyboardInterrupt there, so the finished
    run was lost (no file, a temporary left behind). Now the signal waits for them: the complete run is
    written, and the exit code is still 143/130. The signal is sent from inside the reconstruction."""
    out = tmp_path / "x.nc"
    script = (
        "import os, sys\n"
        "import shapeflow.analysis.reconstruct as rec\n"
        "from shapeflow.cli.main import main\n"
        "original = rec.reconstruct_dataset\n"
        f"def stopped(*a, **k):\n    os.kill(os.getpid(), {int(signum)})\n    return original(*a, **k)\n"
        "rec.reconstruct_dataset = stopped\n"
        f"sys.argv = ['shapeflow', 'run', '--n', '10', '--t-end', '0.01', '--n-out', '10', '--reconstruct', '--quiet', '--out', {str(out)!r}]\n"
        "main()\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == code and "Traceback" not in done.stderr, done.stderr
    assert "the complete run is written" in done.stderr
    ds = load(out)
    assert ds.attrs["status"] == "complete" and ds.sizes["t"] == 11 and "r" in ds
    assert [p.name for p in tmp_path.iterdir()] == ["x.nc"]  # no temporary left


def _stopped_at_the_first_poll(*args: object) -> subprocess.CompletedProcess:
    """``run ARGS --n-out 1 --quiet`` in a subprocess whose SIGTERM handler reports a stop request at
    the stepper's first poll (as a SIGTERM arriving then would)."""
    argv = ["shapeflow", "run", *map(str, args), "--n-out", "1", "--quiet"]
    script = (
        "import sys\n"
        "from shapeflow.cli import main as m\n"
        "def stop(self):\n    self.reason = 'SIGTERM'\n    return self.reason\n"
        "m.StopOnSignal.__call__ = stop\n"
        f"sys.argv = {argv!r}\n"
        "m.main()\n"
    )
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)


def test_interrupted_and_resumed_slender_body_run_summarises(tmp_path):
    """``run --hydro sbt``, stopped (Ctrl-C, SIGTERM), then ``run --resume``: the interrupted file kept
    BDF's steps past its last frame in the step record, the resume appended from that frame, and
    ``summary`` / ``reconstruct`` of the finished run died with a traceback ("x must be strictly
    increasing"). Also, the SBT path polled a stop request only at outputs: with sparse outputs a
    SIGTERM waited for the next one (10 min at N = 3000, where ``timeout`` gave up). Now it polls
    between outputs as the Rosenbrock path does, and the record ends at the last frame. The stop
    request arrives at the stepper's first poll (the run's SIGTERM handler, patched)."""
    from shapeflow.analysis.summary import summary

    out = tmp_path / "sbt.nc"
    stopped = _stopped_at_the_first_poll("--hydro", "sbt", "--alpha", 100, "--beta", 5, "--n", 12, "--t-end", 0.1, "--out", out)
    assert stopped.returncode == 143, stopped.stderr
    ds = load(out)
    assert ds.attrs["status"] == "interrupted" and ds.sizes["t"] == 1  # stopped 0.2 s in, before the only output (t = 0.1, 0.5 s)
    assert ds["t_step"].values.max() <= ds["t"].values[-1]
    resumed = shapeflow("run", "--resume", out, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    ds = load(out)
    assert ds.attrs["status"] == "complete" and np.all(np.diff(ds["t_step"].values) > 0)
    assert summary(ds)["speed_mean"] > 1.0  # what ``summary`` prints (died in its reconstruction before)


def test_thermal_run_stops_between_outputs_and_resumes_to_the_bit(tmp_path):
    """``run --temperature T`` polled a stop request only at outputs: with --n-out 1 a SIGTERM waited for
    the end of the run (``timeout`` gave up and killed it: no file), and no progress was shown. Now it
    polls every 0.2 s between outputs too, stops at the last output with that output's generator state,
    and the resume continues to the same bits as an uninterrupted run."""
    import shapeflow as sf

    out = tmp_path / "thermal.nc"
    stopped = _stopped_at_the_first_poll("--temperature", 0.01, "--alpha", 20, "--seed", 4, "--n", 10, "--t-end", 0.4, "--out", out)
    assert stopped.returncode == 143, stopped.stderr
    ds = load(out)
    assert ds.attrs["status"] == "interrupted" and ds.sizes["t"] == 1  # stopped 0.2 s in, before the only output (4000 steps)
    resumed = shapeflow("run", "--resume", out, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    ref = sf.simulate(sf.Params(alpha=20.0, temperature=0.01), 0.4, n_out=1, grid=sf.Grid(10), seed=4)
    ds = load(out)
    np.testing.assert_array_equal(ds["state"].values, ref["state"].values)
    np.testing.assert_array_equal(ds["cell_position"].values, ref["cell_position"].values)


def test_demo_refuses_to_overwrite_its_earlier_results(tmp_path):
    """``demo --out FOLDER`` rewrote the runs, figures and summary.json of an earlier demo (or any
    file of those names) without asking, unlike every other command: now exit 2 before any work,
    naming the file, unless --overwrite."""
    (tmp_path / "chaos.png").write_bytes(b"an earlier figure")
    done = subprocess.run([sys.executable, "-m", "shapeflow", "demo", "--out", str(tmp_path), "--quiet"],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert done.returncode == 2 and "chaos.png" in done.stderr and "--overwrite" in done.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["chaos.png"] and (tmp_path / "chaos.png").read_bytes() == b"an earlier figure"


def test_sweep_checks_the_output_intervals_as_run_does(tmp_path):
    """``run --n-out`` is refused beyond 1e7 (exit 2), but ``sweep --n-out 1e8`` created the store and
    recorded every point as failed (and retried it), exit 3. Now the one check of run's output
    intervals (``stepping.check_n_out``; a sweep's need at least 2): exit 2, nothing written."""
    store = tmp_path / "s.zarr"
    done = shapeflow("sweep", "--store", store, "--n-out", 100_000_000, "--n", 10, "--t-end", 0.001, "--workers", 0, "--quiet")
    assert done.returncode == 2 and "n_out=100000000 must be an integer in [2, 1e7]" in done.stderr and not store.exists()
    run = shapeflow("run", "--n-out", 100_000_000, "--out", tmp_path / "x.nc")
    assert run.returncode == 2 and "n_out=100000000 must be an integer in [1, 1e7]" in run.stderr


def test_thermal_summary_has_no_lyapunov_spectrum(tmp_path):
    """``summary --lyapunov-spectrum 2`` of a thermal run printed exponents (0.0016, -169 1/T) beside
    "lyapunov None" and the note that a thermal run's exponents are not measured: they were the
    deterministic model's, continued from the last noisy state. Now None with a note, as --floquet."""
    done = shapeflow("summary", _thermal_run(tmp_path), "--lyapunov-spectrum", 2, "--json", "--quiet")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["lyapunov"] is None and result["lyapunov_spectrum"] is None and "thermal" in result["lyapunov_spectrum_note"]
