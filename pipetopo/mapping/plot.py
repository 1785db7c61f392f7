"""map.png and map.svg: a drawing of the map (matplotlib, Agg, no global pyplot state).

Both files come from one figure: pipes labelled with their id and length, nodes by kind, exit
ticks drawn above the pipes (unexplored exits dashed red), and a legend. The canvas grows with
the map and labels are placed so they do not pile on each other. The bytes are deterministic:
no date or software metadata, and a fixed SVG id salt.
"""

from __future__ import annotations

import gc
import io
import itertools
import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import Bbox

from pipetopo.config import MapConfig
from pipetopo.mapping.build_map import TopoMap

KIND_STYLE = {
    "entry": ("s", "#2a9d8f"),
    "junction": ("o", "#264653"),
    "bend": ("o", "#8d99ae"),
    "dead_end": ("v", "#e76f51"),
}
KIND_NAME = {"entry": "entry", "junction": "junction", "bend": "bend", "dead_end": "dead end"}
PIPE_COLOUR, EXIT_COLOUR, UNEXPLORED_COLOUR = "#777777", "#111111", "#d62828"
logger = logging.getLogger(__name__)
SVG_SALT = "pipetopo-map"  # svg.hashsalt: the ids inside map.svg stay the same from run to run
NODES_PER_CANVAS = 20  # nodes that fit the configured plot size; above it the canvas grows
COLLECT_FIGURE_NODES = 200  # from here the figure's memory (~50 kB a node) is collected at once
MAX_SIZE_IN = 40.0
# Offsets (points) tried around a node for its id label, in order of preference.
NODE_OFFSETS = (
    (9, 7),
    (-9, 7),
    (9, -7),
    (-9, -7),
    (0, 9),
    (0, -9),
    (12, 0),
    (-12, 0),
    (13, 11),
    (-13, 11),
    (13, -11),
    (-13, -11),
)
# Places (fraction along the pipe, perpendicular offset in points) tried for a pipe's label.
PIPE_SPOTS = (
    (0.5, 0),
    (0.5, 7),
    (0.5, -7),
    (0.35, 0),
    (0.65, 0),
    (0.35, 7),
    (0.65, -7),
    (0.35, -7),
    (0.65, 7),
    (0.5, 13),
    (0.5, -13),
    (0.25, 0),
    (0.75, 0),
)


@dataclass(frozen=True)
class MapImages:
    """The map drawn twice from one figure.

    ``labels`` are the labels placed, each ``(text, x0, y0, x1, y1)``: its box in pixels of
    the PNG (origin bottom left); ``labels_left_out`` counts those that found no free spot.
    """

    png: bytes
    svg: bytes
    labels: tuple[tuple[str, float, float, float, float], ...]
    labels_left_out: int


def canvas_size_in(topomap: TopoMap, config: MapConfig) -> tuple[float, float]:
    """Figure width and height (inches): the configured size, grown with sqrt(nodes / 20).

    The shape follows the map's extent (aspect clamped to [0.6, 1.6]) so little is wasted.
    """
    xs = [n.x for n in topomap.nodes] or [0.0]
    ys = [n.y for n in topomap.nodes] or [0.0]
    width_m, height_m = max(max(xs) - min(xs), 1e-9), max(max(ys) - min(ys), 1e-9)
    scale = max(1.0, math.sqrt(len(topomap.nodes) / NODES_PER_CANVAS))
    side = min(config.plot_size_in * scale, MAX_SIZE_IN)
    aspect = min(max(height_m / width_m, 0.6), 1.6)
    return (side, side * aspect) if aspect <= 1.0 else (side / aspect, side)


class _Placer:
    """Greedy label placement: each label takes the first candidate spot that overlaps nothing."""

    def __init__(self, figure: Figure, axes, blocked: Iterable[Bbox]):
        self.renderer = figure.canvas.get_renderer()
        self.axes = axes
        self.taken = [tuple(b.extents) for b in blocked]  # (x0, y0, x1, y1) pixels
        self.left_out = 0
        self.placed: list[tuple[str, float, float, float, float]] = []

    def place(
        self,
        text: str,
        spots: Sequence[tuple[float, float, float, float]],
        lines: np.ndarray | None = None,
        **style,
    ) -> bool:
        """Try ``(x, y, dx_pt, dy_pt)`` spots in turn; keep the first free one (False if none).

        The label is centred on each spot; its size is measured once, each spot's box follows.
        With ``lines`` (points along the drawn lines, pixels, n x 2) a spot clear of them is
        preferred; failing that, one clear of other labels only.
        """
        if lines is not None and len(lines):
            return self._place(text, spots, lines, **style) or self._place(text, spots, None, **style)
        return self._place(text, spots, None, **style)

    def _place(
        self, text: str, spots: Sequence[tuple[float, float, float, float]], lines: np.ndarray | None, **style
    ) -> bool:
        artist = self.axes.annotate(
            text,
            (spots[0][0], spots[0][1]),
            textcoords="offset points",
            xytext=(spots[0][2], spots[0][3]),
            **style,
        )
        extent = artist.get_window_extent(self.renderer)
        half_w, half_h = 0.54 * extent.width, 0.575 * extent.height  # a little room around it
        inside = self.axes.get_window_extent(self.renderer)
        pixels_per_point = self.axes.figure.dpi / 72.0
        taken = np.asarray(self.taken, dtype=float).reshape(-1, 4)
        for x, y, dx, dy in spots:
            px, py = self.axes.transData.transform((x, y))
            cx, cy = px + dx * pixels_per_point, py + dy * pixels_per_point
            x0, y0, x1, y1 = cx - half_w, cy - half_h, cx + half_w, cy + half_h
            fits = inside.x0 <= x0 and x1 <= inside.x1 and inside.y0 <= y0 and y1 <= inside.y1
            clear = lines is None or not np.any(
                (lines[:, 0] > x0) & (lines[:, 0] < x1) & (lines[:, 1] > y0) & (lines[:, 1] < y1)
            )
            if (
                fits
                and clear
                and not np.any(
                    (taken[:, 0] < x1) & (taken[:, 2] > x0) & (taken[:, 1] < y1) & (taken[:, 3] > y0)
                )
            ):
                artist.xy = (x, y)
                artist.set_position((dx, dy))
                self.taken.append((x0, y0, x1, y1))
                self.placed.append(
                    (
                        text,
                        cx - extent.width / 2,
                        cy - extent.height / 2,
                        cx + extent.width / 2,
                        cy + extent.height / 2,
                    )
                )
                return True
        artist.remove()
        if lines is None:
            self.left_out += 1
        return False


def _pipe_text(edge) -> str:
    return edge.id if edge.length_m is None else f"{edge.id} {edge.length_m:.1f} m"


def _draw(axes, topomap: TopoMap, tick: float) -> dict[str, tuple[float, float]]:
    """Pipes, exit ticks (above the pipes) and node markers; returns node positions."""
    position = {n.id: (n.x, n.y) for n in topomap.nodes}
    for edge in topomap.edges:
        (x0, y0), (x1, y1) = position[edge.source], position[edge.target]
        axes.plot([x0, x1], [y0, y1], color=PIPE_COLOUR, linewidth=1.6, zorder=1, solid_capstyle="butt")
    for node in topomap.nodes:
        x, y = position[node.id]
        for exit_ in node.exits:
            if exit_.pipe is not None:
                dx, dy = math.cos(math.radians(exit_.heading_deg)), math.sin(math.radians(exit_.heading_deg))
                axes.plot([x, x + tick * dx], [y, y + tick * dy], color=EXIT_COLOUR, linewidth=1.4, zorder=3)
    # The map's unexplored exits, counted as exits of their node or not (map.explored).
    for node_id, heading, _ in topomap.unexplored_exits:
        (x, y), rad = position[node_id], math.radians(heading)
        axes.plot(
            [x, x + 1.6 * tick * math.cos(rad)],
            [y, y + 1.6 * tick * math.sin(rad)],
            color=UNEXPLORED_COLOUR,
            linewidth=1.4,
            linestyle=(0, (2, 1.5)),
            zorder=3,
        )
    for kind in sorted({n.kind for n in topomap.nodes}):
        marker, colour = KIND_STYLE.get(kind, ("o", "#264653"))
        points = [position[n.id] for n in topomap.nodes if n.kind == kind]
        axes.scatter(
            [p[0] for p in points],
            [p[1] for p in points],
            marker=marker,
            s=36,
            color=colour,
            zorder=4,
            edgecolors="white",
            linewidths=0.5,
        )
    return position


def _legend(axes, topomap: TopoMap) -> None:
    kinds = sorted(
        {n.kind for n in topomap.nodes},
        key=lambda k: list(KIND_STYLE).index(k) if k in KIND_STYLE else len(KIND_STYLE),
    )
    handles = [
        Line2D(
            [],
            [],
            linestyle="none",
            marker=KIND_STYLE.get(k, ("o", "#264653"))[0],
            color=KIND_STYLE.get(k, ("o", "#264653"))[1],
            label=KIND_NAME.get(k, k),
        )
        for k in kinds
    ]
    handles += [
        Line2D([], [], color=PIPE_COLOUR, linewidth=1.6, label="pipe: id, length"),
        Line2D([], [], color=EXIT_COLOUR, linewidth=1.4, label="exit (explored)"),
        Line2D(
            [], [], color=UNEXPLORED_COLOUR, linewidth=1.4, linestyle=(0, (2, 1.5)), label="exit (unexplored)"
        ),
    ]
    figure = axes.figure
    columns = max(1, min(len(handles), int(figure.get_figwidth() / 1.15)))  # about 1.1 in each
    # Under the x label wherever the equal aspect leaves the axes' bottom (a fixed axes fraction
    # fell on the label of a long, flat map).
    centre = axes.get_position().x0 + 0.5 * axes.get_position().width
    figure.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(centre, _bottom(axes)),
        bbox_transform=figure.transFigure,
        ncol=columns,
        fontsize=7,
        frameon=False,
        handlelength=1.8,
        columnspacing=1.2,
    )


def _bottom(axes) -> float:
    """The bottom of ``axes.get_tightbbox`` (figure fraction) without its titles (above the axes)
    and artists (clipped to the axes, or labels placed inside): a tenth of the drawing's time
    less (docs/speed.md, sixth pass)."""
    renderer = axes.figure.canvas.get_renderer()
    parts = [axes.xaxis.get_tightbbox(renderer), axes.yaxis.get_tightbbox(renderer)]
    box = Bbox.union([b for b in [*parts, axes.get_window_extent(renderer)] if b is not None])
    return float(box.transformed(axes.figure.transFigure.inverted()).y0)


def _line_points(axes, step_px: float = 3.0) -> np.ndarray:
    """Points every ``step_px`` along every line drawn in ``axes`` (pipes and ticks), pixels, n x 2."""
    chunks = []
    for line in axes.get_lines():
        xy = axes.transData.transform(np.column_stack(line.get_data()).astype(float))
        for (x0, y0), (x1, y1) in itertools.pairwise(xy):
            count = max(2, int(math.hypot(x1 - x0, y1 - y0) / step_px) + 1)
            t = np.linspace(0.0, 1.0, count)[:, None]
            chunks.append(np.array([x0, y0]) + t * np.array([x1 - x0, y1 - y0]))
    return np.concatenate(chunks) if chunks else np.empty((0, 2))


def _label(figure: Figure, axes, topomap: TopoMap, position: dict[str, tuple[float, float]]) -> _Placer:
    """Node ids, then pipe labels, each where it overlaps nothing (the placer holds the outcome)."""
    to_display = axes.transData.transform
    markers = []
    for x, y in position.values():
        px, py = to_display((x, y))
        markers.append(Bbox.from_extents(px - 4, py - 4, px + 4, py + 4))
    placer = _Placer(figure, axes, markers)
    lines = _line_points(axes)
    node_style = {"fontsize": 7, "color": "#111111", "zorder": 6, "ha": "center", "va": "center"}
    for node in sorted(topomap.nodes, key=lambda n: (-len(n.exits), n.id)):
        x, y = position[node.id]
        placer.place(node.id, [(x, y, dx, dy) for dx, dy in NODE_OFFSETS], lines, **node_style)
    pipe_style = {
        "fontsize": 6,
        "color": "#1d3557",
        "zorder": 5,
        "ha": "center",
        "va": "center",
        "bbox": {"boxstyle": "round,pad=0.12", "facecolor": "white", "edgecolor": "none", "alpha": 0.85},
    }
    for edge in topomap.edges:
        (x0, y0), (x1, y1) = position[edge.source], position[edge.target]
        (p0, q0), (p1, q1) = to_display((x0, y0)), to_display((x1, y1))
        norm = math.hypot(p1 - p0, q1 - q0) or 1.0
        nx_, ny_ = -(q1 - q0) / norm, (p1 - p0) / norm  # display-space normal of the pipe
        spots = [(x0 + f * (x1 - x0), y0 + f * (y1 - y0), off * nx_, off * ny_) for f, off in PIPE_SPOTS]
        if not placer.place(_pipe_text(edge), spots, **pipe_style) and edge.length_m is not None:
            placer.left_out -= 1
            placer.place(edge.id, spots, **pipe_style)  # where crowded, the id alone
    return placer


def render_map(topomap: TopoMap, config: MapConfig) -> MapImages:
    """The map drawn as PNG and SVG bytes (one figure, labels decluttered, legend below).

    Positions are metres of the mission frame (schematic units when the map is not metric).
    A label that finds no free spot is left out (map.json has every id and length); the
    caption says how many.
    """
    images = _render_map(topomap, config)
    # The figure's artists refer to each other (cycles): freed now, not at some later
    # collection, so the map's writing reuses their memory (~50 MB at 900 nodes; issue 16).
    # A small map's figure is a few MB, not worth a full collection (40-80 ms) on every run.
    if len(topomap.nodes) >= COLLECT_FIGURE_NODES:
        gc.collect()
    return images


def _render_map(topomap: TopoMap, config: MapConfig) -> MapImages:
    width_in, height_in = canvas_size_in(topomap, config)
    figure = Figure(figsize=(width_in, height_in + 0.6), dpi=config.plot_dpi)
    FigureCanvasAgg(figure)
    bottom = 0.6 / (height_in + 0.6)
    axes = figure.add_axes((0.07, bottom + 0.05, 0.9, 0.88 - bottom))
    xs = [n.x for n in topomap.nodes] or [0.0]
    ys = [n.y for n in topomap.nodes] or [0.0]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    margin = 0.06 * span
    axes.set_xlim(min(xs) - margin, max(xs) + margin)
    axes.set_ylim(min(ys) - margin, max(ys) + margin)
    axes.set_aspect("equal", adjustable="box")
    axes.apply_aspect()
    points_per_metre = axes.transData.transform((1.0, 0.0))[0] - axes.transData.transform((0.0, 0.0))[0]
    tick = min(0.04 * span, 14.0 * figure.dpi / 72.0 / max(points_per_metre, 1e-9))
    position = _draw(axes, topomap, tick)
    placer = _label(figure, axes, topomap, position)
    left_out = placer.left_out
    unit = "m, mission frame" if topomap.metric else "schematic"
    axes.set_xlabel(f"x ({unit})", fontsize=8)
    axes.set_ylabel(f"y ({unit})", fontsize=8)
    axes.tick_params(labelsize=7)
    unexplored = len(topomap.unexplored_exits)
    axes.set_title(f"Map of {topomap.mission or 'a mission'}", fontsize=10, loc="left")
    caption = (
        f"{len(topomap.nodes)} nodes, {len(topomap.edges)} pipes, {unexplored} unexplored exits; "
        f"method {topomap.method}"
    )
    if left_out:
        caption += f"; {left_out} labels left out where crowded (map.json has them all)"
    axes.set_title(caption, fontsize=7, loc="right", color="#444444")
    axes.grid(True, linewidth=0.3, alpha=0.5)
    _legend(axes, topomap)
    png, svg = io.BytesIO(), io.BytesIO()
    figure.savefig(png, format="png", metadata={"Software": None})
    with matplotlib.rc_context({"svg.hashsalt": SVG_SALT, "svg.fonttype": "none"}):
        figure.savefig(svg, format="svg", metadata={"Date": None, "Creator": None})
    logger.debug(
        "map drawn at %.1f x %.1f in, %d labels placed, %d left out",
        width_in,
        height_in,
        len(placer.placed),
        left_out,
    )
    return MapImages(png.getvalue(), svg.getvalue(), tuple(placer.placed), left_out)


def render_png(topomap: TopoMap, config: MapConfig) -> bytes:
    """The map drawn as PNG bytes (see :func:`render_map`, which also gives the SVG)."""
    return render_map(topomap, config).png
