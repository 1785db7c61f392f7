"""report.md and report.html: an evaluation as a person reads it.

:func:`render_pages` is pure apart from reading the map folder's panoramas and per-visit records
(for the thumbnail strip): the report dict (contract section 5), the map (map.json's shape) and the
layout in, the two pages' text out. report.html is self-contained: CSS inline, every plot a PNG
data URI, no script, nothing fetched. Every value may be null and every list empty; the pages say
"n/a" or leave a section out rather than fail. The rows both pages show (metrics, listings, node
and visit tables) come from :mod:`pipetopo.evaluate.page_rows`.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from pipetopo.evaluate import plots, thumbnails
from pipetopo.evaluate.page_rows import (
    DECISION_ROWS,
    MAX_LIST_ROWS,
    METRIC_HEADER,
    METRIC_NOTE,
    NA,
    TABLE_MAX_VISITS,
    ambiguity_reason,
    coverage_text,
    listings,
    metric_rows,
    node_table,
    registration_rows,
    visit_table,
)
from pipetopo.evaluate.thumbnails import caption
from pipetopo.layout import Layout
from pipetopo.text import markdown_cell


def _warnings(report: dict[str, Any]) -> list[str]:
    """The evaluation's warnings (report key ``warnings``, if any), capped."""
    found = report.get("warnings") or []
    return [str(w) for w in found[:MAX_LIST_ROWS]] if isinstance(found, list) else [str(found)]


def _md_table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(markdown_cell(str(c)) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _title(report: dict[str, Any], map_doc: dict[str, Any]) -> str:
    return f"Evaluation of {report.get('mission') or map_doc.get('mission') or 'a map'}"


def _sources(report: dict[str, Any]) -> list[tuple[str, str]]:
    return [(k, "none" if report.get(k) is None else str(report.get(k))) for k in ("map", "layout", "truth")]


def render_markdown(report: dict[str, Any], map_doc: dict[str, Any]) -> str:
    """report.md text: the tables of report.html, no plots (report.md stays one file)."""
    out = [f"# {_title(report, map_doc)}", ""]
    out += [_md_table(("input", "path"), _sources(report)), ""]
    reg = report.get("registration") or {}
    if reg.get("ambiguous"):
        out += [
            f"**The registration is ambiguous**: {ambiguity_reason(report)}; node correspondences and "
            "errors below may be wrong.",
            "",
        ]
    if _warnings(report):
        out += ["## Warnings", "", *[f"- {w}" for w in _warnings(report)], ""]
    out += ["## Metrics", "", _md_table(METRIC_HEADER, metric_rows(report)), "", METRIC_NOTE]
    decisions = (report.get("metrics") or {}).get("decisions")
    if decisions:
        out += [
            "",
            "### Visit decisions",
            "",
            _md_table(
                ("decision", "visits"), [(label, str(decisions.get(key, NA))) for key, label in DECISION_ROWS]
            ),
        ]
    out += [
        "",
        "## Registration",
        "",
        _md_table(("", "value"), registration_rows(report)),
        "",
        "## Coverage",
        "",
        coverage_text(report),
    ]
    thesis = report.get("thesis_comparison") or []
    if thesis:
        out += [
            "",
            "## Beside the thesis",
            "",
            _md_table(
                ("measure", "thesis", "pipetopo"),
                [(str(r.get("measure")), str(r.get("thesis")), str(r.get("pipetopo"))) for r in thesis],
            ),
        ]
    for title, header, rows in listings(report):
        out += ["", f"## {title}", "", _md_table(header, rows)]
    if 0 < len(report.get("nodes") or []) <= TABLE_MAX_VISITS:
        out += ["", "## Nodes", "", _md_table(*node_table(report))]
    if 0 < len(report.get("visits") or []) <= TABLE_MAX_VISITS:
        out += ["", "## Visits", "", _md_table(*visit_table(report, map_doc))]
    out += [
        "",
        "The plots (the map over the layout, heading errors, the visit timeline, panoramas) "
        "are in report.html beside this file.",
    ]
    # Timings (report.json's timings_s) stay out of the pages, so that the pages of one map are
    # byte-identical from run to run.
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------------
# report.html
# ---------------------------------------------------------------------------------------------

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:1.5em auto;max-width:1100px;
color:#222;padding:0 1em;line-height:1.4}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.2em .6em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
.warn{background:#fff3cd;border:1px solid #e0c060;padding:.6em;border-radius:4px}
figure{margin:1em 0}figcaption{font-size:.85em;color:#555}
img{max-width:100%;height:auto}
.strip{display:flex;flex-wrap:wrap;gap:6px}.strip figure{margin:0;width:320px}
.strip figcaption{font-size:.75em}
.grid{display:flex;flex-wrap:wrap;gap:2em}.grid>div{flex:2 1 320px}.grid>div:first-child{flex:3 1 420px}
.note{font-size:.8em;color:#555;margin:.2em 0}
"""


def _esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def html_table(header: tuple[str, ...] | None, rows: list[tuple[str, ...]]) -> str:
    """An HTML table; cells escaped."""
    head = "<tr>" + "".join(f"<th>{_esc(h)}</th>" for h in header) + "</tr>" if header else ""
    body = "".join("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table>{head}{body}</table>"


def img_tag(data_uri: str, alt: str, width: int | None = None, height: int | None = None) -> str:
    """An <img> with a data URI (and its pixel size, so the page does not reflow)."""
    size = f' width="{width}" height="{height}"' if width and height else ""
    return f'<img src="{data_uri}" alt="{_esc(alt)}"{size}>'


def render_html(
    report: dict[str, Any], map_doc: dict[str, Any], figures: list[str] | None = None, strip: str = ""
) -> str:
    """report.html text. ``figures``: ready HTML fragments (plots) placed after the metrics;
    ``strip``: the panorama strip's HTML."""
    title = _title(report, map_doc)
    parts = [
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{_esc(title)}</title>',
        f"<style>{CSS}</style></head><body>",
        f"<h1>{_esc(title)}</h1>",
        html_table(("input", "path"), _sources(report)),
    ]
    reg = report.get("registration") or {}
    if reg.get("ambiguous"):
        reason = _esc(ambiguity_reason(report))
        parts.append(
            f'<p class="warn"><b>The registration is ambiguous</b>: {reason}; '
            "node correspondences and errors below may be wrong.</p>"
        )
    if _warnings(report):
        parts.append(
            '<div class="warn"><b>Warnings</b><ul>'
            + "".join(f"<li>{_esc(w)}</li>" for w in _warnings(report))
            + "</ul></div>"
        )
    parts.append('<div class="grid"><div><h2>Metrics</h2>')
    parts.append(html_table(METRIC_HEADER, metric_rows(report)))
    parts.append(f'<p class="note">{_esc(METRIC_NOTE)}</p>')
    decisions = (report.get("metrics") or {}).get("decisions")
    if decisions:
        parts.append("<h2>Visit decisions</h2>")
        parts.append(
            html_table(
                ("decision", "visits"), [(label, str(decisions.get(key, NA))) for key, label in DECISION_ROWS]
            )
        )
    parts.append("</div><div><h2>Registration</h2>")
    parts.append(html_table(None, registration_rows(report)))
    parts.append(f"<h2>Coverage</h2><p>{_esc(coverage_text(report))}</p>")
    thesis = report.get("thesis_comparison") or []
    if thesis:
        parts.append("<h2>Beside the thesis</h2>")
        parts.append(
            html_table(
                ("measure", "thesis", "pipetopo"),
                [(str(r.get("measure")), str(r.get("thesis")), str(r.get("pipetopo"))) for r in thesis],
            )
        )
    parts.append("</div></div>")
    parts.extend(figures or [])
    for title, header, rows in listings(report):
        parts.append(f"<h2>{_esc(title)}</h2>")
        parts.append(html_table(header, rows))
    if strip:
        parts.append(strip)
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _figure_html(png: bytes, alt: str, caption_text: str) -> str:
    width, height = png_size(png)
    uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    return f"<figure>{img_tag(uri, alt, width, height)}<figcaption>{_esc(caption_text)}</figcaption></figure>"


def png_size(png: bytes) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk."""
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


def strip_html(items: list[dict[str, Any]], total: int) -> str:
    """The panorama strip section (empty text without thumbnails)."""
    if not items:
        return ""
    cells = "".join(
        "<figure>"
        + img_tag(item["data_uri"], "panorama of visit " + item["visit"], item["width"], item["height"])
        + f"<figcaption>{_esc(caption(item['row']))}</figcaption></figure>"
        for item in items
    )
    note = (
        f"{len(items)} of {total} visits: the wrongly decided ones first, then an even sample. "
        "Red ticks: exits detected in the panorama; teal dashes: the exits of the layout node the "
        "visit should be at, turned into the mission frame by the registration."
    )
    return f'<h2>Panoramas</h2><p>{_esc(note)}</p><div class="strip">{cells}</div>'


def render_pages(
    report: dict[str, Any], map_doc: dict[str, Any], layout: Layout, map_dir: Path | None
) -> tuple[str, str]:
    """(report.md text, report.html text).

    Parameters
    ----------
    report
        The report dict (contract section 5, the keys listed in docs/report.md).
    map_doc
        The map in map.json's shape, mission frame.
    layout
        The surveyed layout (layout frame), drawn under the registered map.
    map_dir
        The build-map output folder holding ``panoramas/`` and ``visits/``, or None (no strip).
    """
    figures = [
        _figure_html(
            plots.overlay_png(report, map_doc, layout),
            "the map over the layout",
            "The map moved into the layout's frame by the registration, over the layout. Grey: "
            "layout pipes (faded where the mission did not go; orange dashed: layout pipes "
            "between reached nodes that the map lacks; orange rings: layout nodes reached that "
            "the map lacks). Teal: map nodes and pipes that are right; red: wrong. Rays: the "
            "map's exits, coloured by heading error.",
        ),
        _figure_html(
            plots.histogram_png(report),
            "heading error histogram",
            "Exit heading errors after registration (exits matched by assignment): left, the "
            "exits of the map's nodes; right, the exits seen at each visit.",
        ),
        _figure_html(
            plots.timeline_png(report),
            "visit timeline",
            "Each visit's decision (new / known) and its similarity to the node it was "
            "matched to; red: decided wrongly (with truth), grey: no truth to judge by.",
        ),
    ]
    if 0 < len(report.get("nodes") or []) <= TABLE_MAX_VISITS:
        header, table = node_table(report)
        figures.append("<h2>Nodes</h2>" + html_table(header, table))
    rows = report.get("visits") or []
    if 0 < len(rows) <= TABLE_MAX_VISITS:
        header, table = visit_table(report, map_doc)
        figures.append("<h2>Visits</h2>" + html_table(header, table))
    strip = strip_html(thumbnails.strip_items(report, map_doc, layout, map_dir), len(rows))
    return render_markdown(report, map_doc), render_html(report, map_doc, figures, strip)
