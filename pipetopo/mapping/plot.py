"""map.png: a plot of the map (matplotlib, Agg, no global pyplot state, deterministic bytes)."""

from __future__ import annotations

import io
import math

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pipetopo.config import MapConfig
from pipetopo.mapping.build_map import TopoMap

KIND_STYLE = {
    "entry": ("s", "#2a9d8f"),
    "junction": ("o", "#264653"),
    "bend": ("o", "#8d99ae"),
    "dead_end": ("v", "#e76f51"),
}


def render_png(topomap: TopoMap, config: MapConfig) -> bytes:
    """The map drawn as PNG bytes: pipes with labels, nodes by kind, exits as ticks.

    Explored exits are drawn solid, unexplored ones dashed red. Metadata that would vary (the
    software version aside) is left out, so the same map gives the same bytes.
    """
    figure = Figure(figsize=(config.plot_size_in, config.plot_size_in), dpi=config.plot_dpi)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    position = {n.id: (n.x, n.y) for n in topomap.nodes}
    xs = [p[0] for p in position.values()] or [0.0]
    ys = [p[1] for p in position.values()] or [0.0]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    tick = 0.04 * span
    for edge in topomap.edges:
        (x0, y0), (x1, y1) = position[edge.source], position[edge.target]
        axes.plot([x0, x1], [y0, y1], color="#555555", linewidth=1.5, zorder=1)
        axes.text(0.5 * (x0 + x1), 0.5 * (y0 + y1), str(edge.label), fontsize=7, color="#1d3557",
                  ha="center", va="center", zorder=3,
                  bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none",
                        "alpha": 0.8})
    for node in topomap.nodes:
        x, y = position[node.id]
        for exit_ in node.exits:
            dx, dy = math.cos(math.radians(exit_.heading_deg)), math.sin(math.radians(exit_.heading_deg))
            if exit_.pipe is None:
                axes.plot([x, x + 1.5 * tick * dx], [y, y + 1.5 * tick * dy], color="#d62828",
                          linewidth=1.2, linestyle="--", zorder=2)
            else:
                axes.plot([x, x + tick * dx], [y, y + tick * dy], color="#333333", linewidth=1.2, zorder=2)
        marker, colour = KIND_STYLE.get(node.kind, ("o", "#264653"))
        axes.scatter([x], [y], marker=marker, s=40, color=colour, zorder=4)
        axes.annotate(node.id, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7, zorder=5)
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel("x (m, mission frame)" if topomap.metric else "x (schematic)")
    axes.set_ylabel("y (m, mission frame)" if topomap.metric else "y (schematic)")
    unexplored = sum(1 for n in topomap.nodes for e in n.exits if e.pipe is None)
    axes.set_title(f"{topomap.mission or 'map'}: {len(topomap.nodes)} nodes, {len(topomap.edges)} pipes, "
                   f"{unexplored} unexplored exits ({topomap.method})", fontsize=9)
    axes.grid(True, linewidth=0.3, alpha=0.5)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()
