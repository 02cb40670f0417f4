"""Figures, movies and the viewer: files of the right type and size, images checked by their
structure (not against stored pixels), and the viewer in a real headless browser."""

from __future__ import annotations

import base64
import json
import re
import shutil

import numpy as np
import pytest
import typer
from PIL import Image
from typer.testing import CliRunner

import shapeflow as sf
from shapeflow.analysis import reconstruct
from shapeflow.cli import viz as cli_viz
from shapeflow.model.params import ParameterError
from shapeflow.viz import animate, plot, viewer

MAGIC = {".png": b"\x89PNG", ".pdf": b"%PDF", ".gif": b"GIF8"}


@pytest.fixture(scope="module")
def u_run(tmp_path_factory):
    """alpha = 50 from the paper's initial condition: straight, then a steady U-shape (N = 40)."""
    ds = sf.simulate(sf.Params.preset("u-shape"), 0.6, n_out=60, grid=sf.Grid(n=40))
    return ds, sf.save(ds, tmp_path_factory.mktemp("runs") / "u.nc")


@pytest.fixture(scope="module")
def cycle_run(tmp_path_factory):
    """alpha = 100, beta = 5 on its limit cycle, output fine enough for the rotation (N = 40)."""
    ds = sf.simulate(sf.Params.preset("limit-cycle"), 0.4, dt_out=4e-4, grid=sf.Grid(n=40))
    return ds, sf.save(ds, tmp_path_factory.mktemp("runs") / "cycle.nc")


@pytest.fixture(scope="module")
def cli() -> typer.Typer:
    app = typer.Typer(pretty_exceptions_enable=False, add_completion=False)
    cli_viz.register(app)
    return app


def rgb(fig) -> np.ndarray:
    """The drawn figure as an RGB array (height, width, 3)."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)


def pixel(ax, x: float, y: float, height: int) -> tuple[int, int]:
    """(row, column) of the data point (x, y) of ``ax`` in the figure's pixel array."""
    px, py = ax.transData.transform((x, y))
    return round(height - py), round(px)


# ----------------------------------------------------------------------------
# Every kind writes a file of the right type and size
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("kind", list(plot.KINDS))
def test_every_plot_kind_writes_a_png_of_the_figure_size(kind, cycle_run, tmp_path):
    ds, _ = cycle_run
    path = plot.save_figure(plot.figure(ds, kind), tmp_path / f"{kind}.png", dpi=80)
    assert path.read_bytes()[:4] == MAGIC[".png"]
    width, height = plot.KINDS[kind].figsize
    assert Image.open(path).size == (round(80 * width), round(80 * height))
    colours = np.unique(np.asarray(Image.open(path).convert("RGB")).reshape(-1, 3), axis=0)
    assert len(colours) > 50  # drawn, not blank


@pytest.mark.parametrize("suffix", [".pdf", ".svg"])
def test_vector_formats(suffix, u_run, tmp_path):
    path = plot.save_figure(plot.figure(u_run[0], "kymograph"), tmp_path / f"k{suffix}")
    head = path.read_bytes()[:200]
    assert head.startswith(MAGIC[".pdf"]) if suffix == ".pdf" else b"<svg" in head
    assert path.stat().st_size > 5_000


def test_unknown_kind_and_suffix_are_refused(u_run, tmp_path):
    with pytest.raises(ParameterError, match="allowed"):
        plot.figure(u_run[0], "nope")
    with pytest.raises(ParameterError, match="suffix"):
        plot.save_figure(plot.figure(u_run[0], "kymograph"), tmp_path / "k.jpg")


def test_cycle_snapshots_need_an_oscillation(u_run):
    with pytest.raises(ParameterError, match="period"):
        plot.figure(u_run[0], "cycle")


# ----------------------------------------------------------------------------
# Structure of the images
# ----------------------------------------------------------------------------


def test_u_shape_kymograph_is_constant_in_t_after_the_transient(u_run):
    """Columns of the kymograph image at late times are equal; the first (straight) is not; in
    each late column the brightest pixel (viridis: largest kappa) sits at the midpoint u = L/2."""
    ds, _ = u_run
    ax = plot.kymograph(ds)
    image = rgb(ax.figure)
    height = image.shape[0]
    top, _ = pixel(ax, 0.0, 0.98, height)
    bottom, _ = pixel(ax, 0.0, 0.02, height)

    def column(t: float) -> np.ndarray:
        return image[top:bottom, pixel(ax, t, 0.5, height)[1]]

    late = [column(t) for t in (0.35, 0.45, 0.55)]
    for other in late[1:]:
        assert np.abs(other - late[0]).max() <= 3
    assert np.abs(column(0.0) - late[0]).mean() > 30
    brightness = late[0].sum(axis=1)
    u_at = np.linspace(0.98, 0.02, brightness.size)
    assert abs(u_at[np.argmax(brightness)] - 0.5) < 0.05


def test_midpoint_traces_oscillate_on_the_limit_cycle_and_not_on_the_u_shape(u_run, cycle_run):
    """The Pi2 line of the midpoint traces swings about its mean on the limit cycle; on the steady
    U-shape it is flat (to round-off) over the second half of the run."""

    def second_half(ds) -> np.ndarray:
        y = plot.midpoint_traces(ds).lines[0].get_ydata()
        return y[len(ds["t"]) // 2 :]

    cycle, u = second_half(cycle_run[0]), second_half(u_run[0])
    assert int(np.sum(np.diff(np.sign(cycle - cycle.mean())) != 0)) >= 10
    assert np.ptp(cycle) > 0.1 * np.abs(cycle).max()
    assert np.ptp(u) < 1e-8 * np.abs(u).max()


def test_pca_projection_of_the_limit_cycle_is_a_closed_loop(cycle_run):
    """After one period the projected trajectory returns to where it was (to 5% of its size)."""
    ds, _ = cycle_run
    ax = plot.pca_projection(ds, k=2)
    points = np.concatenate([s[:1] for s in ax.collections[0].get_segments()])
    size = np.ptp(points, axis=0).max()
    period = plot.oscillation_period(ds)  # Pi2, Pi3 repeat after the frame period (two shape periods)
    t = ds["t"].values[-points.shape[0] - 1 : -1]
    later = [np.interp(t[0] + period, t, points[:, j]) for j in range(2)]
    assert np.linalg.norm(later - points[0]) < 0.03 * size
    halfway = [np.interp(t[0] + period / 2, t, points[:, j]) for j in range(2)]
    assert np.linalg.norm(halfway - points[0]) > 0.3 * size  # it is a loop, not a point


def test_tube_surrounds_the_centreline_at_its_radius(u_run):
    ds = plot.with_rod(u_run[0])
    r, e2, e3 = plot.rod_arrays(ds, -1)
    X = plot.tube_mesh(r, e2, e3, radius=0.01, sides=8)
    d = X - r[:, None]
    assert X.shape == (r.shape[0], 9, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 0.01, rtol=1e-6)
    tangent = np.gradient(r, ds["u"].values, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    assert np.abs(np.einsum("uk,usk->us", tangent, d)).max() < 0.01 * 0.05  # cross-sections normal to the rod


def test_snapshots_cover_at_most_the_span_of_the_path(u_run):
    ds = plot.with_rod(u_run[0])
    k = plot.snapshot_indices(ds, n=4, span=4.0)
    com = reconstruct.centre_of_mass(ds).values
    path = np.linalg.norm(np.diff(com[k[0] : k[-1] + 1], axis=0), axis=1).sum()
    assert k.size == 4 and k[-1] == ds.sizes["t"] - 1
    assert 3.0 < path <= 4.0  # the rod moves ~0.5 L between saved frames


def test_sparse_output_warns_before_drawing_the_rod(hairpin_run):
    """The hairpin turns ~20 rad between the fixture's saved frames: drawing it in space warns."""
    assert plot.frame_rotation(hairpin_run) > reconstruct.MAX_FRAME_ROTATION
    with pytest.warns(UserWarning, match="finer output"):
        plot.with_rod(hairpin_run.isel(t=slice(-5, None)))


# ----------------------------------------------------------------------------
# Movies
# ----------------------------------------------------------------------------


def test_movie_time_line_moves_with_the_frame_and_the_camera_follows(u_run):
    ds = animate.movie_dataset(u_run[0], n_frames=7)
    renderer = animate.FrameRenderer(ds, animate.MovieSettings())
    axk = renderer.time_line.axes
    xs = []
    for k in range(ds.sizes["t"]):
        image = renderer.render(k)
        assert image.shape == (animate.FRAME_PIXELS[1], animate.FRAME_PIXELS[0], 3)
        height = image.shape[0]
        top, left = pixel(axk, float(ds["t"][0]), 0.9, height)
        bottom, right = pixel(axk, float(ds["t"][-1]), 0.1, height)
        white = np.all(image[top:bottom, left : right + 1] >= 250, axis=-1).sum(axis=0)
        assert white.max() > 0.9 * (bottom - top)  # a white line across the kymograph
        xs.append(left + int(np.argmax(white)))
        assert abs(xs[-1] - pixel(axk, float(ds["t"][k]), 0.5, height)[1]) <= 2
        centre = [np.mean(lim()) for lim in (renderer.ax3d.get_xlim, renderer.ax3d.get_ylim, renderer.ax3d.get_zlim)]
        np.testing.assert_allclose(centre, renderer.com[k], atol=1e-9)
    assert np.all(np.diff(xs) > 0)


def test_mp4_and_gif_have_one_frame_per_time(u_run, tmp_path):
    import imageio_ffmpeg

    settings = animate.MovieSettings(n_frames=5, camera="fixed", fps=10)
    mp4 = animate.animate(u_run[0], tmp_path / "m.mp4", settings)
    assert mp4.read_bytes()[4:8] == b"ftyp"
    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = next(reader)
    assert tuple(meta["size"]) == animate.FRAME_PIXELS
    assert sum(1 for _ in reader) == 5
    gif = animate.animate(u_run[0], tmp_path / "m.gif", settings)
    assert gif.read_bytes()[:4] == MAGIC[".gif"]
    image = Image.open(gif)
    assert image.n_frames == 5 and image.size == animate.FRAME_PIXELS
    assert not list(tmp_path.glob(".*partial*"))


def test_parallel_frames_equal_serial_frames(u_run, monkeypatch):
    ds = animate.movie_dataset(u_run[0], n_frames=4)
    monkeypatch.setattr(animate, "PARALLEL_MIN_FRAMES", 2)
    parallel = list(animate.render_frames(ds, animate.MovieSettings(workers=2)))
    serial = list(animate.render_frames(ds, animate.MovieSettings(workers=1)))
    assert len(parallel) == 4
    for a, b in zip(parallel, serial):
        np.testing.assert_array_equal(a, b)


def test_movie_settings_are_validated():
    with pytest.raises(ParameterError, match="camera"):
        animate.MovieSettings(camera="orbit")
    with pytest.raises(ParameterError, match="n_frames"):
        animate.MovieSettings(n_frames=0)


# ----------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------


def test_cli_help_lists_every_plot_kind(cli):
    result = CliRunner().invoke(cli, ["plot", "--help"], terminal_width=400)
    assert all(kind in result.output for kind in plot.KINDS)


def test_cli_plot_animate_view(cli, u_run, tmp_path):
    _, path = u_run
    runner = CliRunner()
    result = runner.invoke(cli, ["plot", str(path), "--kind", "profiles", "--out", str(tmp_path / "p.svg")])
    assert result.exit_code == 0, result.output
    assert b"<svg" in (tmp_path / "p.svg").read_bytes()[:300]
    result = runner.invoke(cli, ["animate", str(path), "--out", str(tmp_path / "m.gif"), "--frames", "3", "--quiet"])
    assert result.exit_code == 0, result.output
    assert Image.open(tmp_path / "m.gif").n_frames == 3
    result = runner.invoke(cli, ["view", str(path), "--out", str(tmp_path / "v.html")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "v.html").stat().st_size > 10_000


def test_cli_refuses_bad_requests(cli, u_run, tmp_path):
    _, path = u_run
    runner = CliRunner()
    result = runner.invoke(cli, ["plot", str(path), "--kind", "nope", "--out", str(tmp_path / "a.png")])
    assert result.exit_code == 2 and all(kind in result.output for kind in plot.KINDS)
    result = runner.invoke(cli, ["plot", str(path), "--kind", "kymograph", "--out", str(tmp_path / "a.jpg")])
    assert result.exit_code == 2 and "suffix" in result.output
    result = runner.invoke(cli, ["animate", str(path), "--out", str(tmp_path / "a.avi")])
    assert result.exit_code == 2 and not (tmp_path / "a.avi").exists()


# ----------------------------------------------------------------------------
# Viewer
# ----------------------------------------------------------------------------


def test_viewer_page_is_self_contained_and_carries_the_run(u_run, tmp_path):
    ds, _ = u_run
    page = viewer.write_viewer(ds, tmp_path / "v.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)
    assert "<script src" not in page and "@import" not in page
    data = json.loads(re.search(r'<script type="application/json" id="shapeflow-data">(.*?)</script>', page, re.DOTALL).group(1))
    nt, nu = data["nt"], data["nu"]
    assert (nt, nu) == (ds.sizes["t"], ds.sizes["u"])
    r = np.frombuffer(base64.b64decode(data["r"]), "<f4").reshape(nt, nu, 3)
    np.testing.assert_allclose(r, plot.with_rod(ds)["r"].values, atol=1e-5)
    kappa = np.frombuffer(base64.b64decode(data["kappa"]), "<f4").reshape(nt, nu)
    np.testing.assert_allclose(kappa, ds["kappa"].values, rtol=1e-6, atol=1e-6)
    assert data["params"]["alpha"] == ds.attrs["param_alpha"]
    assert data["summary"]["kappa_bar"] == pytest.approx(sf.summary(ds)["kappa_bar"])


def test_viewer_subsamples_long_runs(u_run):
    data = viewer.viewer_data(u_run[0], max_frames=10)
    assert data["nt"] == 10 and data["t"][0] == 0.0 and data["t"][-1] == pytest.approx(float(u_run[0]["t"][-1]))


def _browser():
    """A headless Chromium driven by Selenium, or skip with what to install."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("the viewer's browser test needs selenium: pip install selenium")
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not (chromium and driver):
        pytest.skip("no browser: apt-get install -y chromium chromium-driver")
    options = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1000"):
        options.add_argument(arg)
    options.binary_location = chromium
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=options)


CANVAS_PIXELS = "const c = document.getElementById(arguments[0]); return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data);"


def test_viewer_in_a_real_browser(u_run, tmp_path):
    """No console error; the 3D canvas draws the rod; moving the slider changes the drawn rod
    (straight at t = 0, a U at the end) and the kymograph's time marker; dragging orbits the
    camera, the wheel zooms in; play toggles."""
    page = viewer.write_viewer(u_run[0], tmp_path / "v.html")
    browser = _browser()
    try:
        browser.get(page.as_uri())
        assert browser.execute_script("return window.shapeflowViewer && window.shapeflowViewer.ready") is True
        errors = [entry for entry in browser.get_log("browser") if entry["level"] == "SEVERE"]
        assert errors == []

        def canvas(name: str) -> np.ndarray:
            return np.array(browser.execute_script(CANVAS_PIXELS, name), dtype=np.uint8).reshape(-1, 4)[:, :3]

        first, kymo_first = canvas("rod"), canvas("kymo")
        drawn = np.any(first != 255, axis=1).mean()
        assert drawn > 0.005
        last = browser.execute_script("return window.shapeflowViewer.nFrames") - 1
        browser.execute_script(
            "const s = document.getElementById('slider'); s.value = String(arguments[0]); s.dispatchEvent(new Event('input'));",
            last,
        )
        assert browser.execute_script("return window.shapeflowViewer.frame") == last
        changed = np.any(canvas("rod") != first, axis=1).mean()
        assert changed > 0.2 * drawn
        assert np.any(canvas("kymo") != kymo_first)
        from selenium.webdriver.common.action_chains import ActionChains

        before = canvas("rod")
        ActionChains(browser).drag_and_drop_by_offset(browser.find_element("id", "rod"), 120, 40).perform()
        orbited = canvas("rod")
        assert np.any(orbited != before, axis=1).mean() > 0.2 * drawn
        browser.execute_script("document.getElementById('rod').dispatchEvent(new WheelEvent('wheel', {deltaY: -400}))")
        assert np.any(canvas("rod") != 255, axis=1).mean() > np.any(orbited != 255, axis=1).mean()  # zoomed in: bigger
        browser.execute_script("document.getElementById('play').click()")
        assert browser.execute_script("return document.getElementById('play').textContent").strip().endswith("pause")
        assert [e for e in browser.get_log("browser") if e["level"] == "SEVERE"] == []
    finally:
        browser.quit()
