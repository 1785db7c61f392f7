"""map.png and map.svg: deterministic bytes, a legend, every label placed without overlaps, the
figure freed once drawn."""

from __future__ import annotations

import dataclasses
import gc
import io
import re
import weakref

import pytest
from matplotlib.figure import Figure
from PIL import Image

from pipetopo.config import default_config
from pipetopo.mapping import build_map, identify, plot
from pipetopo.mapping.build_map import TopoMap
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

CONFIG = default_config()


def a_map(nodes: int, loops: int, seed: int) -> TopoMap:
    layout = random_layout(nodes, loops, seed)
    sim = simulate_observations(layout, route_explore(layout, seed), SensorErrors(), seed, odometry=True)
    result = identify.run(sim.observations, CONFIG.identify, sim.appearance)
    return build_map.run(result, sim.observations, CONFIG.map, CONFIG.identify, f"plot-{nodes}")


@pytest.fixture(scope="module")
def small() -> TopoMap:
    return a_map(10, 1, 3)


def svg_texts(svg: bytes) -> list[str]:
    return [
        re.sub(r"<[^>]+>", "", t).strip()
        for t in re.findall(rb"<text[^>]*>(.*?)</text>", svg, re.S)
        for t in [t.decode()]
    ]


def test_svg_and_png_are_deterministic_and_undated(small: TopoMap) -> None:
    first, second = plot.render_map(small, CONFIG.map), plot.render_map(small, CONFIG.map)
    assert first.svg == second.svg and first.png == second.png
    assert b"<dc:date>" not in first.svg and b"Matplotlib v" not in first.svg
    assert plot.render_png(small, CONFIG.map) == first.png


def test_small_map_shows_every_id_length_and_the_legend(small: TopoMap) -> None:
    images = plot.render_map(small, CONFIG.map)
    assert images.labels_left_out == 0
    texts = svg_texts(images.svg)
    for node in small.nodes:
        assert node.id in texts, node.id
    for edge in small.edges:
        assert f"{edge.id} {edge.length_m:.1f} m" in texts, edge.id
    kinds = {n.kind.replace("_", " ") for n in small.nodes}
    assert kinds <= set(texts) and "exit (unexplored)" in texts and "pipe: id, length" in texts
    # Ten nodes fit the configured size: the canvas (plus the legend's strip) does not grow.
    width, height = Image.open(io.BytesIO(images.png)).size
    side = CONFIG.map.plot_size_in * CONFIG.map.plot_dpi
    assert max(width, height - 0.6 * CONFIG.map.plot_dpi) == pytest.approx(side, rel=0.01)


@pytest.mark.parametrize("seed", [11, 12])
def test_dense_map_grows_the_canvas_and_no_labels_overlap(seed: int) -> None:
    topomap = a_map(45, 6, seed)
    images = plot.render_map(topomap, CONFIG.map)
    width, height = Image.open(io.BytesIO(images.png)).size
    assert max(width, height) > 1.3 * CONFIG.map.plot_size_in * CONFIG.map.plot_dpi
    boxes = images.labels
    assert len(boxes) == len(topomap.nodes) + len(topomap.edges) - images.labels_left_out
    assert images.labels_left_out <= 0.2 * len(boxes)
    for i, (text_a, *a) in enumerate(boxes):
        assert a[0] >= 0 and a[2] <= width and a[1] >= 0 and a[3] <= height, text_a
        for text_b, *b in boxes[i + 1 :]:
            overlap = a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
            assert not overlap, (text_a, text_b)


@pytest.mark.parametrize(
    ("nodes", "loops", "seed", "flat", "size_in"),
    # A flat map on a small canvas: the rotated y label, not the x axis, reaches lowest.
    [(10, 1, 3, False, None), (45, 6, 11, False, None), (6, 0, 21, False, None), (10, 1, 3, True, 2.0)],
)
def test_the_legend_hangs_from_the_bottom_of_everything_the_axes_draw(
    nodes: int, loops: int, seed: int, flat: bool, size_in: float | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    # plot._bottom leaves out the parts of axes.get_tightbbox that cannot reach below the axes.
    legend, seen = plot._legend, []

    def checked(axes, topomap: TopoMap) -> None:
        full = axes.get_tightbbox(axes.figure.canvas.get_renderer())
        seen.append((plot._bottom(axes), float(full.transformed(axes.figure.transFigure.inverted()).y0)))
        legend(axes, topomap)

    monkeypatch.setattr(plot, "_legend", checked)
    topomap = a_map(nodes, loops, seed)
    if flat:
        nodes_flat = tuple(dataclasses.replace(n, y=0.01 * n.y) for n in topomap.nodes)
        topomap = dataclasses.replace(topomap, nodes=nodes_flat)
    config = CONFIG.map if size_in is None else dataclasses.replace(CONFIG.map, plot_size_in=size_in)
    plot.render_map(topomap, config)
    assert len(seen) == 1 and seen[0][0] == seen[0][1]


def test_the_figure_is_freed_when_its_bytes_are_made(small: TopoMap, monkeypatch: pytest.MonkeyPatch) -> None:
    # Issue 16: the figure's artists refer to each other, so without a collection they (and
    # the canvas's pixels) outlived render_map and were still held while the map was written.
    made: list[weakref.ref[Figure]] = []

    class Tracked(Figure):
        def __init__(self, *args: object, **kwargs: object) -> None:
            super().__init__(*args, **kwargs)
            made.append(weakref.ref(self))

    monkeypatch.setattr(plot, "Figure", Tracked)
    monkeypatch.setattr(plot, "COLLECT_FIGURE_NODES", len(small.nodes))  # as a large map's
    enabled = gc.isenabled()
    gc.disable()  # only render_map's own collection may free the figure
    try:
        images = plot.render_map(small, CONFIG.map)
        assert len(made) == 1 and made[0]() is None
    finally:
        if enabled:
            gc.enable()
    assert images.png.startswith(b"\x89PNG") and b"<svg" in images.svg


def test_a_small_maps_figure_is_left_to_the_collector(
    small: TopoMap, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A full collection costs 40-80 ms at the end of every build-map; a small figure is not worth it.
    calls: list[tuple] = []
    monkeypatch.setattr(plot.gc, "collect", lambda *a: calls.append(a) or 0)
    assert len(small.nodes) < plot.COLLECT_FIGURE_NODES
    plot.render_map(small, CONFIG.map)
    assert calls == []
    monkeypatch.setattr(plot, "COLLECT_FIGURE_NODES", len(small.nodes))
    plot.render_map(small, CONFIG.map)
    assert len(calls) == 1
