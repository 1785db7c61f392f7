"""Hand-made layouts and maps of them with known answers, for the evaluation tests.

The base layout (metres; every pipe of its own length so that no two placements fit alike)::

        E               H
        |               |
    A - B ----- C ----- D - I - J
                |
                F --- G

:func:`map_doc` draws a map of any covered part as build-map would have written it, in a mission
frame turned by ``rotation_deg`` and shifted by ``offset`` from the layout's
(``p_layout = R p_mission + offset``), visits in route order.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

from pipetopo.layout import Layout, Node, make_layout, straight_pipe, wrap_deg

XY = {
    "A": (0.0, 0.0),
    "B": (4.0, 0.0),
    "C": (11.0, 0.0),
    "D": (17.5, 0.0),
    "E": (4.0, 3.0),
    "F": (11.0, -5.0),
    "G": (16.0, -5.0),
    "H": (17.5, 3.5),
    "I": (21.0, 0.0),
    "J": (23.5, 0.0),
}
KIND = {
    "A": "entry",
    "B": "junction",
    "C": "junction",
    "D": "junction",
    "E": "dead_end",
    "F": "bend",
    "G": "dead_end",
    "H": "dead_end",
    "I": "bend",
    "J": "dead_end",
}
PIPES = (
    ("P1", "A", "B"),
    ("P2", "B", "E"),
    ("P3", "B", "C"),
    ("P4", "C", "F"),
    ("P5", "F", "G"),
    ("P6", "C", "D"),
    ("P7", "D", "H"),
    ("P8", "D", "I"),
    ("P9", "I", "J"),
)
SMALL = ("A", "B", "C", "D", "E", "F", "G")  # the seven-node tree: P1..P6
# A route over the seven-node tree (depth first, back to the entry).
SMALL_ROUTE = ("A", "B", "E", "B", "C", "D", "C", "F", "G", "F", "C", "B", "A")


def layout(
    names: Sequence[str] = SMALL, origin: tuple[float, float] = (0.0, 0.0), spacing: float = 1.0
) -> Layout:
    """The layout of ``names`` (and the pipes between them), shifted to ``origin``."""
    nodes = [Node(n, origin[0] + spacing * XY[n][0], origin[1] + spacing * XY[n][1], KIND[n]) for n in names]
    index = {n.id: n for n in nodes}
    pipes = [straight_pipe(p, index[a], index[b], 0.15) for p, a, b in PIPES if a in index and b in index]
    return make_layout("handmade", nodes, pipes)


def grid(size: int = 3, step: float = 5.0) -> Layout:
    """A square grid of size x size nodes: as symmetric as a network gets."""
    nodes = [Node(f"G{i}{j}", step * i, step * j, "junction") for i in range(size) for j in range(size)]
    index = {n.id: n for n in nodes}
    pipes = []
    for i in range(size):
        for j in range(size):
            if i + 1 < size:
                pipes.append(straight_pipe(f"H{i}{j}", index[f"G{i}{j}"], index[f"G{i + 1}{j}"], 0.2))
            if j + 1 < size:
                pipes.append(straight_pipe(f"V{i}{j}", index[f"G{i}{j}"], index[f"G{i}{j + 1}"], 0.2))
    return make_layout("grid", nodes, pipes)


def to_mission(x: float, y: float, rotation_deg: float, offset: tuple[float, float]) -> tuple[float, float]:
    """Inverse of ``p_layout = R(rotation) p_mission + offset``."""
    c, s = math.cos(math.radians(rotation_deg)), math.sin(math.radians(rotation_deg))
    dx, dy = x - offset[0], y - offset[1]
    return c * dx + s * dy, -s * dx + c * dy


def route_edges(layout_: Layout, route: Sequence[str]) -> list[str]:
    """Layout pipes driven by a route, in the order first driven."""
    driven: dict[str, None] = {}
    for a, b in itertools.pairwise(route):
        pipe = next(p for p in layout_.pipes if {p.source, p.target} == {a, b})
        driven.setdefault(pipe.id, None)
    return list(driven)


def map_doc(
    layout_: Layout,
    route: Sequence[str],
    rotation_deg: float = 0.0,
    offset: tuple[float, float] = (0.0, 0.0),
    metric: bool = True,
) -> dict[str, Any]:
    """A perfect map of the route over ``layout_``: node ``m<k>`` for the k-th layout node reached."""
    names = list(dict.fromkeys(route))
    mid = {n: f"m{k}" for k, n in enumerate(names)}
    visits = []
    for k, n in enumerate(route):
        visits.append(
            {
                "visit": f"{k:04d}",
                "node": mid[n],
                "decision": "known" if n in route[:k] else "new",
                "similarity": None,
                "heading_deg": None,
                "exits_deg": [wrap_deg(h - rotation_deg) for h in layout_.exits_deg(n)],
            }
        )
    nodes = []
    for n in names:
        node = layout_.node(n)
        x, y = to_mission(node.x, node.y, rotation_deg, offset)
        nodes.append(
            {
                "id": mid[n],
                "kind": node.kind,
                "x": x,
                "y": y,
                "exits_deg": [wrap_deg(h - rotation_deg) for h in layout_.exits_deg(n)],
                "visits": [v["visit"] for v in visits if v["node"] == mid[n]],
            }
        )
    edges = []
    for k, pipe_id in enumerate(route_edges(layout_, route)):
        pipe = layout_.pipe(pipe_id)
        edges.append(
            {
                "id": f"P{k + 1}",
                "source": mid[pipe.source],
                "target": mid[pipe.target],
                "label": k + 1,
                "length_m": pipe.length_m,
                "heading_source_deg": wrap_deg(pipe.heading_source_deg - rotation_deg),
                "heading_target_deg": wrap_deg(pipe.heading_target_deg - rotation_deg),
                "traversals": 1,
            }
        )
    return {
        "format": "pipetopo.map/1",
        "mission": "handmade",
        "method": "fused",
        "metric": metric,
        "nodes": nodes,
        "edges": edges,
        "visits": visits,
    }


def one_and_text_one_ids(doc: dict[str, Any]) -> None:
    """Node 0's id the number 1, node 1's the text "1" (in place, references too): one
    report.json key, one GraphML id."""
    rename = {doc["nodes"][0]["id"]: 1, doc["nodes"][1]["id"]: "1"}
    for node in doc["nodes"]:
        node["id"] = rename.get(node["id"], node["id"])
    for edge in doc["edges"]:
        edge["source"], edge["target"] = (rename.get(edge[k], edge[k]) for k in ("source", "target"))
    for visit in doc["visits"]:
        visit["node"] = rename.get(visit["node"], visit["node"])
