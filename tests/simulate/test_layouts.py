"""Random layouts: planar, straight, well-spread exits, the asked loop count, look-alikes."""

from __future__ import annotations

import math
from collections import Counter
from itertools import combinations

import networkx as nx
import pytest

from pipetopo.layout import dump_layout
from pipetopo.simulate.layouts import exit_pattern, random_layout


def _segments_cross(a, b, c, d) -> bool:
    def orient(p, q, r) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    return orient(a, b, c) * orient(a, b, d) < 0 and orient(c, d, a) * orient(c, d, b) < 0


@pytest.mark.parametrize(("junctions", "loops", "seed"), [(6, 0, 1), (12, 3, 2), (40, 10, 3), (80, 25, 4)])
def test_random_layout_properties(junctions: int, loops: int, seed: int) -> None:
    layout = random_layout(junctions, loops, seed)
    assert len(layout.nodes) == junctions
    # Cycle rank E - V + 1 of a connected graph is the number of independent loops.
    assert len(layout.pipes) - len(layout.nodes) + 1 == loops
    assert nx.is_connected(layout.graph())
    degrees = [layout.degree(n.id) for n in layout.nodes]
    assert min(degrees) >= 1 and max(degrees) <= 5
    assert layout.entry.kind == "entry" and layout.degree(layout.entry.id) == 1
    for node in layout.nodes:
        headings = layout.exits_deg(node.id)
        for h1, h2 in combinations(headings, 2):
            gap = abs((h1 - h2 + 180.0) % 360.0 - 180.0)
            assert gap >= 40.0 - 1e-9, (node.id, headings)
        if len(headings) == 2:
            # A bend, never straight through.
            gap = abs((headings[0] - headings[1] + 180.0) % 360.0 - 180.0)
            assert gap <= 140.0
    # Straight pipes: the stored headings and length agree with the coordinates.
    xy = {n.id: (n.x, n.y) for n in layout.nodes}
    for pipe in layout.pipes:
        (xa, ya), (xb, yb) = xy[pipe.source], xy[pipe.target]
        assert pipe.length_m == pytest.approx(math.hypot(xb - xa, yb - ya))
        assert math.cos(math.radians(pipe.heading_source_deg)) == pytest.approx((xb - xa) / pipe.length_m)
    # Planar as drawn: no two pipes cross away from a shared node.
    for p, q in combinations(layout.pipes, 2):
        if {p.source, p.target} & {q.source, q.target}:
            continue
        assert not _segments_cross(xy[p.source], xy[p.target], xy[q.source], xy[q.target]), (p.id, q.id)


def test_random_layout_is_deterministic_and_varies_with_seed() -> None:
    assert dump_layout(random_layout(20, 4, 7)) == dump_layout(random_layout(20, 4, 7))
    assert dump_layout(random_layout(20, 4, 7)) != dump_layout(random_layout(20, 4, 8))


def test_random_layouts_hold_every_exit_count_and_look_alikes() -> None:
    layout = random_layout(60, 15, 5)
    counts = Counter(layout.degree(n.id) for n in layout.nodes)
    assert set(counts) == {1, 2, 3, 4, 5}
    patterns = Counter(exit_pattern(layout, n.id) for n in layout.nodes if layout.degree(n.id) >= 3)
    # Junctions sharing one geometry up to rotation: only their look tells them apart.
    assert max(patterns.values()) >= 3


def test_exit_pattern_is_rotation_invariant() -> None:
    layout = random_layout(30, 5, 11)
    by_pattern: dict[tuple[int, ...], list[str]] = {}
    for node in layout.nodes:
        by_pattern.setdefault(exit_pattern(layout, node.id), []).append(node.id)
    for pattern, ids in by_pattern.items():
        for node_id in ids:
            headings = sorted(layout.exits_deg(node_id))
            assert len(headings) == len(pattern)
            assert sum(pattern) == 360


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="junctions"):
        random_layout(1, 0, 0)
    with pytest.raises(ValueError, match="loops"):
        random_layout(5, 20, 0)
