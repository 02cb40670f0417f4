"""The report of ``reproduce``: the panel results and the numbers table, written as
``index.html``, ``README.md`` and ``numbers.json``."""

from __future__ import annotations

import html
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from shapeflow.paper.claims import GOOD, Row, missing
from shapeflow.paper.panels import Panel
from shapeflow.paper.runs import Context, Profile

# ----------------------------------------------------------------------------
# The report
# ----------------------------------------------------------------------------


@dataclass
class PanelResult:
    panel: Panel
    files: list[Path] = field(default_factory=list)
    status: str = ""
    seconds: float = 0.0


@dataclass
class Report:
    """What ``reproduce`` made: panel results, table rows, profile, wall time [s], output folder."""

    panels: list[PanelResult]
    rows: list[Row]
    profile: Profile
    seconds: float
    out: Path

    @property
    def ok(self) -> bool:
        """No panel failed and every table row is ok, flagged, info or pending."""
        return all(not p.status.startswith("failed") for p in self.panels) and all(
            r.status in GOOD or r.status.startswith("pending") for r in self.rows
        )


def draw_panel(panel: Panel, ctx: Context) -> PanelResult:
    result = PanelResult(panel)
    absent = missing(panel.requires)
    if absent:
        result.status = "pending: " + ", ".join(absent)
        return result
    start = time.perf_counter()
    try:
        result.files = panel.draw(ctx, panel.key)
        result.status = "ok"
    except Exception as exc:  # noqa: BLE001 -- one failing panel is reported, the rest goes on
        result.status = f"failed: {type(exc).__name__}: {exc}"
    result.seconds = time.perf_counter() - start
    return result


def _fmt(value: float | str | None) -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    return f"{value:.6g}"


def _table(rows: list[Row]) -> list[list[str]]:
    head = ["quantity", "paper says", "paper value", "computed", "rel. diff.", "tolerance", "status", "where / note"]
    body = [
        [
            r.quantity,
            r.stated,
            _fmt(r.paper),
            _fmt(r.computed),
            "-" if r.rel_diff is None else f"{r.rel_diff:.2g}",
            r.tolerance or "-",
            r.status,
            "; ".join(x for x in (r.source, r.note) if x),
        ]
        for r in rows
    ]
    return [head, *body]


def _relative(report: Report, path: Path) -> str:
    return path.relative_to(report.out).as_posix()


def write_report(report: Report) -> tuple[Path, Path]:
    """index.html, README.md and numbers.json of the report, in its folder."""
    table = _table(report.rows)
    (report.out / "numbers.json").write_text(json.dumps([r.__dict__ for r in report.rows], indent=1, default=str))
    return _write_markdown(report, table), _write_html(report, table)


def _header(report: Report) -> str:
    p = report.profile
    return (
        f"shapeflow reproduce, profile '{p.name}' (N = {p.n}), {time.strftime('%Y-%m-%d %H:%M')}, "
        f"{report.seconds / 60:.1f} min; overall: {'OK' if report.ok else 'PROBLEMS (see status)'}"
    )


def _write_markdown(report: Report, table: list[list[str]]) -> Path:
    lines = ["# Paper reproduction report", "", _header(report), "", "## Stated numbers", ""]
    lines += ["| " + " | ".join(table[0]) + " |", "|" + "---|" * len(table[0])]
    lines += ["| " + " | ".join(cell.replace("|", "/") for cell in row) + " |" for row in table[1:]]
    lines += ["", "## Panels", "", "| paper | panel | status | files | caption |", "|---|---|---|---|---|"]
    for r in report.panels:
        files = ", ".join(f"[{f.name}]({_relative(report, f)})" for f in r.files) or "-"
        lines.append(f"| {r.panel.paper} | {r.panel.key} | {r.status} | {files} | {r.panel.caption} |")
    lines += ["", "## Figures", ""]
    for r in report.panels:
        for f in r.files:
            if f.suffix == ".png":
                lines += [f"**{r.panel.paper}** {r.panel.caption}", "", f"![{r.panel.key}]({_relative(report, f)})", ""]
    path = report.out / "README.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _media(report: Report, result: PanelResult) -> str:
    parts = []
    for f in result.files:
        src = html.escape(_relative(report, f))
        if f.suffix == ".png":
            parts.append(f'<img src="{src}" alt="{html.escape(result.panel.key)}">')
        elif f.suffix == ".mp4":
            parts.append(f'<video src="{src}" controls loop muted></video>')
        elif f.suffix == ".html":
            parts.append(f'<a href="{src}">open the interactive viewer</a>')
        else:
            parts.append(f'<a href="{src}">{html.escape(f.name)}</a>')
    return "".join(parts)


def _write_html(report: Report, table: list[list[str]]) -> Path:
    def cls(status: str) -> str:
        return status.split(":")[0].split(" ")[0].lower()

    rows = "".join(
        "<tr>"
        + "".join(f"<td>{html.escape(c)}</td>" for c in row[:-2])
        + f'<td class="{cls(row[-2])}">{html.escape(row[-2])}</td><td>{html.escape(row[-1])}</td></tr>'
        for row in table[1:]
    )
    cards = "".join(
        f"<figure><figcaption><b>{html.escape(r.panel.paper)}</b> {html.escape(r.panel.caption)} "
        f'<span class="{cls(r.status)}">[{html.escape(r.status)}]</span></figcaption>{_media(report, r)}</figure>'
        for r in report.panels
    )
    page = f"""<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>shapeflow: paper reproduction</title>
<style>body{{font-family:sans-serif;margin:1.5em;color:#222}}table{{border-collapse:collapse;font-size:.85em}}
td,th{{border:1px solid #ddd;padding:.25em .5em;text-align:left}}th{{background:#f3f3f3}}
.ok{{color:#1a7f37}}.flagged{{color:#b35900;font-weight:bold}}.fail,.failed,.unexpected,.error{{color:#c62828;font-weight:bold}}.pending{{color:#777}}
figure{{display:inline-block;vertical-align:top;margin:.6em;max-width:48%}}figure img,figure video{{max-width:100%}}figcaption{{font-size:.85em;margin-bottom:.3em}}</style>
</head><body><h1>Paper reproduction</h1><p>{html.escape(_header(report))}</p>
<h2>Stated numbers</h2><table><tr>{"".join(f"<th>{html.escape(h)}</th>" for h in table[0])}</tr>{rows}</table>
<h2>Figures, movies and viewers</h2>{cards}</body></html>"""
    path = report.out / "index.html"
    path.write_text(page)
    return path
