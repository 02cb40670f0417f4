"""``shapeflow reproduce``: the paper's figures, movies and stated numbers, regenerated.

Two registries drive it. :data:`PANELS` lists every figure panel (main-text Figs. 2-4, SM
Figs. S1-S3), movie (SM Movies 1-3) and interactive viewer: a key, the paper's number, a caption
and a function ``draw(ctx, key) -> [files]``. :data:`CLAIMS` lists the numbers the paper states,
each with how to compute it and its tolerance (by default half a unit in the last digit the
paper prints). A panel or claim whose ``requires`` (``"module"`` or ``"module:attribute"``) is
missing is reported as pending, not failed; any other error is reported as failed and the
rest goes on. Simulations are shared through :class:`Context` (run once, saved under runs/).

This is the entry module; the parts are :mod:`shapeflow.paper.runs` (profiles, shared runs),
:mod:`shapeflow.paper.panels`, :mod:`shapeflow.paper.claims` and :mod:`shapeflow.paper.report`,
whose public names are importable from here too.

Output (``--out DIR``): ``index.html`` and ``README.md`` (every figure, movie and viewer, and
the table of stated against computed numbers), ``numbers.json``, ``figures/``, ``movies/``,
``viewers/``, ``runs/`` (the NetCDF trajectories).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from shapeflow.paper.claims import CLAIMS, GOOD, Claim, Row, evaluate, missing, stated_tolerance
from shapeflow.paper.panels import PANELS, Panel, tan_roots
from shapeflow.paper.report import PanelResult, Report, draw_panel, write_report
from shapeflow.paper.runs import FULL, QUICK, RUNS, Context, Profile

__all__ = [
    "CLAIMS", "FULL", "GOOD", "PANELS", "QUICK", "RUNS", "Claim", "Context", "Panel", "PanelResult", "Profile", "Report",
    "Row", "draw_panel", "evaluate", "missing", "reproduce", "stated_tolerance", "tan_roots", "write_report",
]  # fmt: skip


def reproduce(
    out: str | Path,
    profile: Profile = QUICK,
    only: tuple[str, ...] | None = None,
    claims: bool = True,
    progress: Callable[[str, int, int], None] | None = None,
) -> Report:
    """Regenerate the panels (those whose key starts with one of ``only``, or all) and the table
    of stated numbers (unless ``claims`` is False) into ``out``; write index.html, README.md and
    numbers.json; progress(label, done, total) is called after each step."""
    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(profile, out)
    panels = [p for p in PANELS if only is None or p.key.startswith(tuple(only))]
    todo = len(panels) + (len(CLAIMS) if claims else 0)
    results, rows = [], []
    for panel in panels:
        results.append(draw_panel(panel, ctx))
        if progress:
            progress(panel.key, len(results), todo)
    for claim in CLAIMS if claims else []:
        rows.append(evaluate(claim, ctx))
        if progress:
            progress(claim.quantity, len(results) + len(rows), todo)
    report = Report(results, rows, profile, time.perf_counter() - start, out)
    write_report(report)
    return report
