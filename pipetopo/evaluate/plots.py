"""The report's plots as PNG bytes: the registered map over the layout, the heading-error
histogram, the visit timeline.

matplotlib with the Agg canvas and no pyplot state; fixed figure sizes and PNG metadata without
software or dates, so the same report gives the same bytes. Every function copes with empty
inputs (it draws the axes and says there is nothing to show).
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from pipetopo.evaluate.survey import survey_positions
from pipetopo.layout import Layout

DPI = 100
# Heading errors are coloured on one fixed scale (deg) so colours mean the same in every report.
ERROR_SCALE_DEG = 15.0
ERROR_CMAP = "RdYlGn_r"
RIGHT, WRONG, UNKNOWN, MISSING = "#2a9d8f", "#d62828", "#6c757d", "#f4a261"
LAYOUT_GREY, FADED_GREY = "#9aa0a6", "#dfe1e4"
# Node names are written on the overlay only for maps this small (they would hide a large one).
LABEL_MAX_NODES = 60
# The overlay zooms onto the map when it spans less than this fraction of the layout's extent.
ZOOM_BELOW = 0.5


def png_bytes(figure: Figure) -> bytes:
    """The figure as PNG bytes without varying metadata."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def _figure(width_in: float, height_in: float) -> Figure:
    figure = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


# Looked up once: the registry hands out a fresh copy, whose lookup table is rebuilt on first use.
_ERROR_CMAP = colormaps[ERROR_CMAP]


def error_colour(error_deg: float | None) -> Any:
    """RGBA of a heading error on the fixed scale (grey where there is none)."""
    if error_deg is None or not math.isfinite(float(error_deg)):
        return UNKNOWN
    return _ERROR_CMAP(min(abs(float(error_deg)) / ERROR_SCALE_DEG, 1.0))


def map_positions(report: dict[str, Any], map_doc: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """Map node positions in the layout frame (m): :func:`pipetopo.evaluate.survey.survey_positions`."""
    return survey_positions(report, map_doc)


def _origin(layout: Layout, positions: dict[str, tuple[float, float]]) -> tuple[float, float]:
    """A round local origin near the drawing, so that axis ticks read as metres, not 5.3e5."""
    xs = [n.x for n in layout.nodes] + [p[0] for p in positions.values()]
    ys = [n.y for n in layout.nodes] + [p[1] for p in positions.values()]
    if not xs:
        return 0.0, 0.0
    x0, y0 = min(xs), min(ys)
    if max(abs(x0), abs(y0)) < 1e4:
        return 0.0, 0.0
    return math.floor(x0 / 100.0) * 100.0, math.floor(y0 / 100.0) * 100.0


def _limits(
    points: list[tuple[float, float]], origin: tuple[float, float], margin: float = 0.08
) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) framing ``points`` (layout frame) relative to ``origin``, with a margin
    (a fraction of the larger side), never degenerate."""
    xs = [p[0] - origin[0] for p in points] or [0.0]
    ys = [p[1] - origin[1] for p in points] or [0.0]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    span = max(x1 - x0, y1 - y0, 1.0)
    # Keep the shorter side at least a fifth of the longer, so a straight run stays readable.
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    half_x = max(x1 - x0, 0.2 * span) / 2 + margin * span
    half_y = max(y1 - y0, 0.2 * span) / 2 + margin * span
    return cx - half_x, cx + half_x, cy - half_y, cy + half_y


def _frames(
    report: dict[str, Any],
    layout: Layout,
    positions: dict[str, tuple[float, float]],
    origin: tuple[float, float],
) -> tuple[tuple[float, float, float, float], tuple[float, float, float, float] | None]:
    """(limits of the main drawing, limits of the whole layout or None).

    When the map and the covered layout fill less than ZOOM_BELOW of the layout's extent, the
    main drawing zooms onto them (the surrounding layout faded) and the whole layout gets a
    small overview beside it.
    """
    everything = [(n.x, n.y) for n in layout.nodes] + list(positions.values())
    covered = {str(n) for n in (report.get("coverage") or {}).get("covered_nodes") or []}
    focus = list(positions.values()) + [(n.x, n.y) for n in layout.nodes if n.id in covered]
    whole = _limits(everything, origin)
    if not focus:
        return whole, None
    zoomed = _limits(focus, origin, margin=0.15)
    if max(zoomed[1] - zoomed[0], zoomed[3] - zoomed[2]) >= ZOOM_BELOW * max(
        whole[1] - whole[0], whole[3] - whole[2]
    ):
        return whole, None
    return zoomed, whole


def _draw_overview(
    axes: Any,
    layout: Layout,
    positions: dict[str, tuple[float, float]],
    origin: tuple[float, float],
    zoomed: tuple[float, float, float, float],
    whole: tuple[float, float, float, float],
) -> None:
    """The whole layout, small: pipes grey, the map's nodes teal, the zoomed frame outlined."""
    axes.add_collection(
        LineCollection(_layout_segments(layout, None, origin), colors=LAYOUT_GREY, linewidths=0.6)
    )
    if positions:
        xy = np.array([(x - origin[0], y - origin[1]) for x, y in positions.values()])
        axes.scatter(xy[:, 0], xy[:, 1], s=3, color=RIGHT, linewidths=0, zorder=2)
    x0, x1, y0, y1 = zoomed
    axes.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="#222222", linewidth=0.8, zorder=3)
    axes.set_xlim(whole[0], whole[1])
    axes.set_ylim(whole[2], whole[3])
    axes.set_aspect("equal", adjustable="box")
    axes.set_xticks([])
    axes.set_yticks([])
    axes.set_title("whole layout", fontsize=8)


def _layout_segments(layout: Layout, pipe_ids: set[str] | None, origin: tuple[float, float]) -> list[Any]:
    segments = []
    for pipe in layout.pipes:
        if pipe_ids is not None and pipe.id not in pipe_ids:
            continue
        a, b = layout.node(pipe.source), layout.node(pipe.target)
        segments.append([(a.x - origin[0], a.y - origin[1]), (b.x - origin[0], b.y - origin[1])])
    return segments


def _pipe_set(report: dict[str, Any], key: str, layout: Layout) -> set[str]:
    known = {p.id for p in layout.pipes}
    return {str(p) for p in (report.get("coverage") or {}).get(key) or [] if str(p) in known}


def _draw_layout(axes: Any, report: dict[str, Any], layout: Layout, origin: tuple[float, float]) -> None:
    """Layout pipes: covered ones grey, uncovered faded, missing ones (the map lacks) orange."""
    covered = _pipe_set(report, "covered_pipes", layout)
    uncovered = _pipe_set(report, "uncovered_pipes", layout)
    missing = {str(p) for p in report.get("missing_edges") or []} & {p.id for p in layout.pipes}
    if not covered and not uncovered:
        covered = {p.id for p in layout.pipes}
    rest = covered | ({p.id for p in layout.pipes} - uncovered - missing)
    width = 1.5 if len(layout.pipes) > 300 else 5.0
    for ids, colour, line, z in (
        (uncovered, FADED_GREY, "-", 0),
        (rest - missing, LAYOUT_GREY, "-", 1),
        (missing, MISSING, "--", 2),
    ):
        if ids:
            axes.add_collection(
                LineCollection(
                    _layout_segments(layout, ids, origin),
                    colors=colour,
                    linewidths=width,
                    linestyles=line,
                    zorder=z,
                )
            )
    uncovered_nodes = {str(n) for n in (report.get("coverage") or {}).get("uncovered_nodes") or []}
    xy = np.array([(n.x - origin[0], n.y - origin[1]) for n in layout.nodes]).reshape(-1, 2)
    faded = np.array([n.id in uncovered_nodes for n in layout.nodes], dtype=bool)
    size = 6 if len(layout.nodes) > 300 else 30
    axes.scatter(xy[~faded, 0], xy[~faded, 1], s=size, color=LAYOUT_GREY, zorder=1, linewidths=0)
    axes.scatter(xy[faded, 0], xy[faded, 1], s=size, color=FADED_GREY, zorder=0, linewidths=0)
    missing_nodes = {str(n) for n in (report.get("coverage") or {}).get("missing_nodes") or []}
    lacking = np.array([n.id in missing_nodes for n in layout.nodes], dtype=bool)
    if lacking.any():
        axes.scatter(
            xy[lacking, 0],
            xy[lacking, 1],
            s=size * 3,
            facecolors="none",
            edgecolors=MISSING,
            linewidths=1.5,
            zorder=2,
        )


def ray_length(layout: Layout, segments: list[list[tuple[float, float]]]) -> float:
    """Exit ray length (m): 0.3 of the median map pipe drawn (``segments``, straight), so that a
    map zoomed inside a large survey keeps rays shorter than its pipes; else of the layout's pipes."""
    spans = sorted(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in segments)
    spans = [s for s in spans if s > 0] or sorted(p.length_m for p in layout.pipes if p.length_m > 0)
    return 0.3 * (spans[len(spans) // 2] if spans else 1.0)


def overlay_png(report: dict[str, Any], map_doc: dict[str, Any], layout: Layout) -> bytes:
    """The map after registration over the layout (layout frame, m from a local origin).

    Layout pipes grey (uncovered faded, lacking from the map orange dashed); map pipes teal,
    wrong ones red; map nodes teal, wrong or unmatched ones red; each map exit a short ray in
    the layout frame coloured by its heading error (fixed 0-15° scale).
    """
    positions = map_positions(report, map_doc)
    origin = _origin(layout, positions)
    limits, whole = _frames(report, layout, positions, origin)
    aspect = (limits[3] - limits[2]) / (limits[1] - limits[0])
    main_width_in = 9.0 * (0.78 if whole is not None else 0.95)
    figure = _figure(9.0, min(max(main_width_in * aspect, 3.0), 8.0) + 2.0)
    if whole is None:
        axes = figure.add_subplot(1, 1, 1)
    else:
        grid = figure.add_gridspec(2, 2, width_ratios=(4.0, 1.0))
        axes = figure.add_subplot(grid[:, 0])
        _draw_overview(figure.add_subplot(grid[0, 1]), layout, positions, origin, limits, whole)
    _draw_layout(axes, report, layout, origin)
    edge_rows = {str(e.get("id")): e for e in report.get("edges") or []}
    right, wrong = [], []
    for edge in map_doc.get("edges") or []:
        a, b = positions.get(str(edge["source"])), positions.get(str(edge["target"]))
        if a is None or b is None:
            continue
        segment = [(a[0] - origin[0], a[1] - origin[1]), (b[0] - origin[0], b[1] - origin[1])]
        (wrong if edge_rows.get(str(edge["id"]), {}).get("correct") is False else right).append(segment)
    large = len(positions) > 300
    for segments, colour in ((right, RIGHT), (wrong, WRONG)):
        if segments:
            axes.add_collection(
                LineCollection(segments, colors=colour, linewidths=0.8 if large else 1.6, zorder=3)
            )
    _draw_exits(axes, report, positions, origin, ray_length(layout, right + wrong), large)
    _draw_nodes(axes, report, positions, origin, large)
    axes.set_xlim(limits[0], limits[1])
    axes.set_ylim(limits[2], limits[3])
    axes.set_aspect("equal", adjustable="box")
    axes.set_xlabel(f"x - {origin[0]:.0f} (m, layout frame)" if origin[0] else "x (m, layout frame)")
    axes.set_ylabel(f"y - {origin[1]:.0f} (m, layout frame)" if origin[1] else "y (m, layout frame)")
    axes.grid(True, linewidth=0.3, alpha=0.5)
    legend = [
        Line2D([], [], color=LAYOUT_GREY, lw=3, label="layout pipe"),
        Line2D([], [], color=FADED_GREY, lw=3, label="layout, not covered"),
        Line2D(
            [],
            [],
            color=MISSING,
            lw=2,
            ls="--",
            marker="o",
            markerfacecolor="none",
            label="layout pipe / node the map lacks",
        ),
        Line2D([], [], color=RIGHT, lw=2, marker="o", label="map, right"),
        Line2D([], [], color=WRONG, lw=2, marker="X", label="map, wrong"),
    ]
    figure.legend(handles=legend, loc="outside lower center", ncol=5, fontsize=8, frameon=False)
    figure.colorbar(
        _error_mappable(),
        ax=axes,
        location="bottom",
        shrink=0.6,
        aspect=40,
        pad=0.01,
        label="exit heading error (deg)",
        extend="max",
    )
    reg = report.get("registration") or {}
    axes.set_title(
        f"{report.get('mission') or map_doc.get('mission') or 'map'} over the layout "
        f"(registration: {reg.get('method') or 'n/a'}"
        + (", AMBIGUOUS" if reg.get("ambiguous") else "")
        + ")",
        fontsize=10,
        parse_math=False,
    )
    return png_bytes(figure)


def _error_mappable() -> Any:
    return ScalarMappable(norm=Normalize(0.0, ERROR_SCALE_DEG), cmap=_ERROR_CMAP)


def _draw_exits(
    axes: Any,
    report: dict[str, Any],
    positions: dict[str, tuple[float, float]],
    origin: tuple[float, float],
    length: float,
    large: bool,
) -> None:
    segments, colours = [], []
    for row in report.get("nodes") or []:
        where = positions.get(str(row.get("id")))
        if where is None:
            continue
        for exit_ in row.get("exits") or []:
            heading = exit_.get("heading_survey_deg")
            if heading is None:
                continue
            x, y = where[0] - origin[0], where[1] - origin[1]
            h = math.radians(float(heading))
            segments.append([(x, y), (x + length * math.cos(h), y + length * math.sin(h))])
            colours.append(error_colour(exit_.get("error_deg")))
    if segments:
        axes.add_collection(
            LineCollection(segments, colors=colours, linewidths=1.2 if large else 2.5, zorder=4)
        )


def _draw_nodes(
    axes: Any,
    report: dict[str, Any],
    positions: dict[str, tuple[float, float]],
    origin: tuple[float, float],
    large: bool,
) -> None:
    rows = {str(n.get("id")): n for n in report.get("nodes") or []}
    groups: dict[str, list[tuple[float, float]]] = {"right": [], "wrong": [], "unknown": []}
    for node_id, (x, y) in positions.items():
        row = rows.get(node_id, {})
        group = (
            "wrong"
            if row.get("correct") is False or (row and row.get("layout_node") is None)
            else "right"
            if row.get("correct")
            else "unknown"
        )
        groups[group].append((x - origin[0], y - origin[1]))
    size = 8 if large else 40
    for group, colour, marker in (("right", RIGHT, "o"), ("unknown", UNKNOWN, "o"), ("wrong", WRONG, "X")):
        if groups[group]:
            xy = np.array(groups[group])
            axes.scatter(
                xy[:, 0],
                xy[:, 1],
                s=size * (3.0 if group == "wrong" else 1.0),
                color=colour,
                marker=marker,
                zorder=5,
                edgecolors="white",
                linewidths=0.5,
            )
    if len(positions) <= LABEL_MAX_NODES:
        for node_id, (x, y) in positions.items():
            layout_node = rows.get(node_id, {}).get("layout_node")
            label = node_id + (f" → {layout_node}" if layout_node else "")
            axes.annotate(
                label,
                (x - origin[0], y - origin[1]),
                textcoords="offset points",
                xytext=(5, 5),
                fontsize=7,
                zorder=6,
                parse_math=False,
            )  # ids are text, '$' is no maths


def heading_errors(report: dict[str, Any]) -> tuple[list[float], list[float]]:
    """(per map node exit errors, per visit exit errors), deg, absolute, nulls left out.

    Map nodes of the right exit count only, as the report's median and p95 (a wrong count is an
    exit count error, not a heading error)."""
    per_node = [
        abs(float(e["error_deg"]))
        for n in report.get("nodes") or []
        if n.get("layout_node") is not None and n.get("exit_count") == n.get("layout_exit_count")
        for e in n.get("exits") or []
        if e.get("error_deg") is not None
    ]
    per_visit = [
        abs(float(v))
        for row in report.get("visits") or []
        for v in row.get("exit_errors_deg") or []
        if v is not None
    ]
    return per_node, per_visit


def histogram_png(report: dict[str, Any]) -> bytes:
    """Histograms of exit heading errors after registration: map nodes' exits and visits' exits."""
    per_node, per_visit = heading_errors(report)
    figure = _figure(8.0, 3.0)
    spread = (report.get("metrics") or {}).get("exit_heading_error_deg") or {}
    top = max(per_node + per_visit + [ERROR_SCALE_DEG / 3])
    bins = np.linspace(0.0, top * 1.0001, 31)
    panels = ((per_node, "exits of map nodes of the right exit count"), (per_visit, "exits seen at visits"))
    for k, (values, title) in enumerate(panels):
        axes = figure.add_subplot(1, 2, k + 1)
        if values:
            counts, edges = np.histogram(values, bins=bins)
            centres = 0.5 * (edges[:-1] + edges[1:])
            axes.bar(
                centres,
                counts,
                width=np.diff(edges),
                color=[error_colour(c) for c in centres],
                edgecolor="#444444",
                linewidth=0.3,
            )
            axes.set_title(f"{title} ({len(values)})", fontsize=9)
        else:
            axes.text(0.5, 0.5, "no matched exits", ha="center", va="center", transform=axes.transAxes)
            axes.set_title(title, fontsize=9)
        if k == 0:
            for key, style in (("median", "-"), ("p95", "--")):
                if spread.get(key) is not None:
                    axes.axvline(
                        float(spread[key]),
                        color="#222222",
                        linestyle=style,
                        linewidth=0.8,
                        label=f"{key} {float(spread[key]):.2f}°",
                    )
            if any(spread.get(k_) is not None for k_ in ("median", "p95")):
                axes.legend(fontsize=7, frameon=False)
        axes.set_xlabel("heading error (deg)")
        axes.set_ylabel("exits")
        axes.yaxis.set_major_locator(MaxNLocator(integer=True))
        axes.set_xlim(0.0, bins[-1])
    return png_bytes(figure)


def visit_colour(row: dict[str, Any]) -> str:
    """Right / wrong / unknown colour of a visit row."""
    return RIGHT if row.get("correct") is True else WRONG if row.get("correct") is False else UNKNOWN


def timeline_png(report: dict[str, Any]) -> bytes:
    """The visit timeline: each visit's decision (new ▲ / known ●), right / wrong / unknown by
    colour, at the height of its evidence (similarity to the node chosen; new visits without a
    score in a band below)."""
    rows = report.get("visits") or []
    figure = _figure(10.0, 2.8)
    axes = figure.add_subplot(1, 1, 1)
    n = len(rows)
    size = 30 if n <= 100 else 12 if n <= 500 else 4
    for decision, marker in (("new", "^"), ("known", "o")):
        for colour in (RIGHT, UNKNOWN, WRONG):
            picked = [
                (k, r)
                for k, r in enumerate(rows)
                if (r.get("decision") == "new") == (decision == "new") and visit_colour(r) == colour
            ]
            if not picked:
                continue
            xs = [k for k, _ in picked]
            ys = [-0.1 if r.get("similarity") is None else float(r["similarity"]) for _, r in picked]
            axes.scatter(
                xs,
                ys,
                marker=marker,
                s=size * (2.5 if colour == WRONG else 1.0),
                color=colour,
                zorder=3 if colour == WRONG else 2,
                linewidths=0,
            )
    if not rows:
        axes.text(0.5, 0.5, "no visits", ha="center", va="center", transform=axes.transAxes)
    axes.axhline(0.0, color="#bbbbbb", linewidth=0.5)
    axes.set_ylim(-0.2, 1.05)
    axes.set_yticks([-0.1, 0.0, 0.5, 1.0], ["no score", "0", "0.5", "1"])
    axes.set_xlim(-0.5, max(n - 0.5, 0.5))
    axes.set_xlabel("visit (in mission order)")
    axes.set_ylabel("similarity")
    legend = [
        Line2D([], [], ls="", marker="^", color=UNKNOWN, label="new"),
        Line2D([], [], ls="", marker="o", color=UNKNOWN, label="known"),
        Line2D([], [], ls="", marker="s", color=RIGHT, label="right"),
        Line2D([], [], ls="", marker="s", color=WRONG, label="wrong"),
    ]
    if any(r.get("correct") is None for r in rows):
        legend.append(Line2D([], [], ls="", marker="s", color=UNKNOWN, label="no truth"))
    axes.legend(handles=legend, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    axes.set_title("visit decisions and their evidence", fontsize=10)
    return png_bytes(figure)
