"""Path lengths over a hypothesis's map: the map-path search of the odometry evidence.

Frames and units as :mod:`pipetopo.mapping.identify.state`: lengths in metres.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping

from pipetopo.mapping.identify.state import (
    CommittedMap,
    EdgeState,
    Hypothesis,
    read_neighbours,
)

__all__ = ["map_paths"]


def map_paths(
    base: CommittedMap,
    h: Hypothesis,
    start: int,
    targets: set[int],
    cutoff_m: float,
    unknown_length_m: float,
    sigma_per_m: float,
) -> dict[int, float]:
    """Map path lengths (m) from ``start`` to the ``targets`` within ``cutoff_m``.

    Dijkstra over the hypothesis's pipes, stopped at the cut-off or when every target is
    reached, so its cost is bounded by the map's density, not its size. A pipe of unknown
    length counts ``unknown_length_m``; a pipe's loop slack (m) adds the path length whose
    position error (``sigma_per_m``, m/m) it amounts to.
    """
    found: dict[int, float] = {}
    best = {start: 0.0}
    heap = [(0.0, start)]
    remaining = set(targets)
    scale = max(sigma_per_m, 1e-9)
    adjacency = base.adjacency_for(unknown_length_m, scale)
    committed = base.nodes
    nodes, edges = h.nodes, h.edges
    # Nodes at an end of a pipe the hypothesis changed read their pipes from the records.
    touched = _ends(base, edges)
    pop, push, inf = heapq.heappop, heapq.heappush, math.inf
    while heap and remaining:
        dist, node_id = pop(heap)
        if dist > best.get(node_id, inf):
            continue
        if node_id in remaining:
            found[node_id] = dist
            remaining.discard(node_id)
        node = nodes.get(node_id)
        if node_id in touched or (
            node is not None and (node_id not in committed or node.exit_pipe != committed[node_id].exit_pipe)
        ):
            neighbours = read_neighbours(
                base, node if node is not None else committed[node_id], edges, unknown_length_m, scale
            )
        else:
            # Not changed, or only moved or seen again (loop corrections move many): the
            # committed map's cached list holds.
            neighbours = adjacency.get(node_id) or base.neighbours(node_id, unknown_length_m, scale)
        for other, length in neighbours:
            candidate = dist + length
            if candidate <= cutoff_m and candidate < best.get(other, inf):
                best[other] = candidate
                push(heap, (candidate, other))
    return found


def _ends(base: CommittedMap, edges: Mapping[int, EdgeState]) -> set[int]:
    """The end nodes of the pipes ``edges`` (a hypothesis's changed pipes), committed or not."""
    ends: set[int] = set()
    for edge_id, edge in edges.items():
        ends.add(edge.source)
        ends.add(edge.target)
        old = base.edges.get(edge_id)
        if old is not None:
            ends.add(old.source)
            ends.add(old.target)
    return ends
