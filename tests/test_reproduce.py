"""``shapeflow reproduce``: the registry, the tolerance rule, the statuses, and a reduced report
whose table of the paper's stated numbers must hold (the full ``--quick`` run is marked slow)."""

from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from shapeflow.cli import viz as cli_viz
from shapeflow.paper import reproduce
from shapeflow.paper.reproduce import (
    GOOD,
    Claim,
    Context,
    evaluate,
    missing,
    stated_tolerance,
)
from shapeflow.solve import stability


@pytest.mark.parametrize(
    ("stated", "tolerance"),
    [
        ("delta_c ~ 8.99", 0.005),
        ("alpha ~ 77", 0.5),
        ("alpha ~ 80", 5.0),
        ("~ 14.676", 0.0005),
        ("v ~ 14.7 sqrt(alpha - 4 pi^2)", 0.05),
    ],
)
def test_tolerance_is_half_a_unit_of_the_last_stated_digit(stated, tolerance):
    assert stated_tolerance(stated) == pytest.approx(tolerance)


def test_tan_roots_are_the_s_mode_and_delta_c():
    """The first root of x/2 = tan(x/2) (Fig. S2) is delta_c and sqrt(alpha_S) of the spectrum."""
    root = reproduce.tan_roots(3)
    assert root[0] == pytest.approx(stability.analytic_thresholds().delta_c, rel=1e-12)
    th = stability.thresholds()
    assert root[0] == pytest.approx(th.delta_c, rel=1e-9)
    assert root[0] ** 2 == pytest.approx(th.alpha_S, rel=1e-9)
    assert all(math.tan(x / 2) == pytest.approx(x / 2, rel=1e-9) for x in root)


def _claim(paper: float, computed: float, discrepancy: str = "", requires: tuple[str, ...] = ()) -> Claim:
    return Claim("x", "test", "~ 1.0", paper, lambda ctx: computed, discrepancy=discrepancy, requires=requires)


def test_statuses(tmp_path):
    ctx = Context(reproduce.QUICK, tmp_path)
    assert evaluate(_claim(1.0, 1.04), ctx).status == "ok"
    assert evaluate(_claim(1.0, 1.06), ctx).status == "FAIL"
    assert evaluate(_claim(1.0, 1.06, "a slip"), ctx).status == "flagged"
    assert evaluate(_claim(1.0, 1.0, "a slip"), ctx).status == "UNEXPECTED AGREEMENT"
    assert evaluate(_claim(1.0, 1.0, requires=("shapeflow.no_such_module",)), ctx).status == "pending: shapeflow.no_such_module"
    assert missing(("shapeflow.solve.stability:thresholds", "shapeflow.solve.stability:no_such")) == ["shapeflow.solve.stability:no_such"]
    broken = Claim("x", "test", "~ 1", 1.0, lambda ctx: 1 / 0)
    assert evaluate(broken, ctx).status.startswith("error: ZeroDivisionError")


def test_registry_is_consistent():
    keys = [p.key for p in reproduce.PANELS]
    assert len(keys) == len(set(keys))
    papers = " ".join(p.paper for p in reproduce.PANELS)
    for name in (
        "Fig. 4(a)",
        "Fig. 4(b)",
        "Fig. 4(c)",
        "Fig. 4(d)",
        "Fig. 4(e",
        "Fig. S1",
        "Fig. S2",
        "Fig. S3",
        "Movie 1",
        "Movie 2",
        "Movie 3",
    ):
        assert name in papers
    assert {f"Fig. 2({c})" for c in "abcdefghij"} <= {p.paper for p in reproduce.PANELS}
    assert {f"Fig. 3({c})" for c in "abcdef"} | {"Fig. 3(g)"} <= {p.paper for p in reproduce.PANELS}


def _check_report(out: Path, report) -> None:
    """Every row within its tolerance (or flagged / info / pending), every file listed in both pages."""
    bad = [(r.quantity, r.status) for r in report.rows if not (r.status in GOOD or r.status.startswith("pending"))]
    assert bad == []
    assert {r.quantity for r in report.rows} == {c.quantity for c in reproduce.CLAIMS}
    assert [r.status for r in report.rows if r.quantity.startswith("C, value")] == ["flagged", "flagged"]
    index, readme = (out / "index.html").read_text(), (out / "README.md").read_text()
    for result in report.panels:
        assert result.status == "ok" or result.status.startswith("pending"), (result.panel.key, result.status)
        for f in result.files:
            assert f.stat().st_size > 1000
            assert f.relative_to(out).as_posix() in index and f.relative_to(out).as_posix() in readme
    rows = json.loads((out / "numbers.json").read_text())
    assert len(rows) == len(reproduce.CLAIMS)


def test_reduced_report_has_every_number_within_tolerance(tmp_path):
    """The whole table (its runs at the quick profile) and two panels, through the Python API."""
    report = reproduce.reproduce(tmp_path, reproduce.QUICK, only=("fig2c", "figS2"))
    assert [p.panel.key for p in report.panels] == ["fig2c_u-shape_kymograph", "figS2_tan_roots"]
    _check_report(tmp_path, report)
    assert report.ok
    assert re.search(r"\| alpha_c \(first U-mode\) \| 4 pi\^2 \| 39.4784", (tmp_path / "README.md").read_text())


@pytest.mark.slow
def test_reproduce_quick_from_the_command_line(tmp_path):
    """``shapeflow reproduce --quick``: every panel drawn, every number within tolerance, < 10 min."""
    app = typer.Typer(pretty_exceptions_enable=False, add_completion=False)
    cli_viz.register(app)
    start = time.perf_counter()
    result = CliRunner().invoke(app, ["reproduce", "--out", str(tmp_path), "--quick", "--quiet"])
    assert result.exit_code == 0, result.output
    assert time.perf_counter() - start < 600
    index = (tmp_path / "index.html").read_text()
    for panel in reproduce.PANELS:
        assert panel.key in index
    assert len(list((tmp_path / "movies").glob("*.mp4"))) == sum(p.kind == "movie" for p in reproduce.PANELS)
    assert len(list((tmp_path / "viewers").glob("*.html"))) == sum(p.kind == "viewer" for p in reproduce.PANELS)
    assert "flagged" in result.output and "FAIL" not in result.output
