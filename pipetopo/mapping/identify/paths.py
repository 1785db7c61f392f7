"""Path lengths over a hypothesis's map: the map-path search of the odometry evidence.

Frames and units as :mod:`pipetopo.mapping.identify.state`: lengths in metres.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping
from typing import Any

from pipetopo.mapping.identify.committed import CommittedMap, read_neighbours
from pipetopo.mapping.identify.state import EdgeState, Hypothesis

__all__ = ["map_paths"]


class _Dijkstra:
    """One search from one node over one hypothesis's map, resumable: the nodes it settled
    keep their lengths, and a later call for other targets pops on from where it stopped.

    A node's settled length does not depend on the targets nor on where popping stopped, so
    a resumed search finds what a fresh one would.
    """

    def __init__(
        self, base: CommittedMap, h: Hypothesis, start: int, cutoff_m: float, unknown_m: float, scale: float
    ):
        # The overlay's dicts, not the hypothesis: kept in its memo, it would make a cycle.
        self.base, self.nodes, self.edges = base, h.nodes, h.edges
        self.cutoff, self.unknown, self.scale = cutoff_m, unknown_m, scale
        self.read = _links(base, h, unknown_m, scale)
        self.best = {start: 0.0}
        self.heap = [(0.0, start)]
        self.settled: dict[int, float] = {}
        self.adjacency = base.adjacency_for(unknown_m, scale)
        # Nodes at an end of a pipe the hypothesis changed read their pipes from the records.
        self.touched = _ends(base, h.edges)

    def neighbours(self, node_id: int) -> tuple[tuple[int, float], ...]:
        found = self.read.get(node_id)
        if found is not None:
            return found
        base, committed = self.base, self.base.nodes
        node = self.nodes.get(node_id)
        if node_id in self.touched or (
            node is not None and (node_id not in committed or node.exit_pipe != committed[node_id].exit_pipe)
        ):
            record = node if node is not None else committed[node_id]
            found = self.read[node_id] = read_neighbours(base, record, self.edges, self.unknown, self.scale)
            return found
        # Not changed, or only moved or seen again (loop corrections move many): the
        # committed map's list holds. Kept with the hypothesis's lists too, so the searches of
        # the hypotheses made from this one skip these checks (links_without drops it with the
        # rest when a visit or a commit changes the node or one of its pipes).
        found = self.adjacency.get(node_id) or base.neighbours(node_id, self.unknown, self.scale)
        if node is not None:
            self.read[node_id] = found
        return found

    def run(self, remaining: set[int], reach_m: float) -> None:
        """Pop until every node of ``remaining`` is settled, or the next is beyond ``reach_m``."""
        heap, best, settled = self.heap, self.best, self.settled
        pop, push, inf, cutoff = heapq.heappop, heapq.heappush, math.inf, self.cutoff
        # The lists already read (the hypothesis's own) and the committed map's, looked up
        # here: the method only for the rest (the search's innermost loop).
        read, adjacency, neighbours = self.read.get, self.adjacency.get, self.neighbours
        touched, overlay = self.touched, self.nodes
        if not remaining:
            return
        while heap and heap[0][0] <= reach_m:
            dist, node_id = pop(heap)
            if node_id in settled:
                continue  # a longer path to a node settled already
            settled[node_id] = dist
            found = read(node_id)
            if found is None:
                found = None if node_id in touched or node_id in overlay else adjacency(node_id)
                if not found:
                    found = neighbours(node_id)
            for other, length in found:
                candidate = dist + length
                if candidate <= cutoff and candidate < best.get(other, inf):
                    best[other] = candidate
                    push(heap, (candidate, other))
            # The last target's pipes are pushed before stopping: a resumed search needs them.
            if node_id in remaining:
                remaining.discard(node_id)
                if not remaining:
                    return


def map_paths(
    base: CommittedMap,
    h: Hypothesis,
    start: int,
    targets: set[int],
    cutoff_m: float,
    unknown_length_m: float,
    sigma_per_m: float,
    reach_m: float = math.inf,
) -> dict[int, float]:
    """Map path lengths (m) from ``start`` to the ``targets`` within ``cutoff_m``.

    Dijkstra over the hypothesis's pipes, stopped at the cut-off or when every target is
    reached, so its cost is bounded by the map's density, not its size. A pipe of unknown
    length counts ``unknown_length_m``; a pipe's loop slack (m) adds the path length whose
    position error (``sigma_per_m``, m/m) it amounts to. With ``reach_m`` the search stops
    beyond it: a target farther than that may be missing (and is, unless an earlier search
    of this hypothesis from ``start`` reached it).

    The search is kept with the hypothesis (``h.memo``, while the committed map is
    unchanged): the candidates of its other departures search on from where it stopped.
    """
    scale = max(sigma_per_m, 1e-9)
    memo = h.memo
    if memo.get("version") != base.version:
        memo.clear()
        memo["version"] = base.version
    key = ("paths", start, cutoff_m, unknown_length_m, scale)
    search = memo.get(key)
    if search is None:
        search = memo[key] = _Dijkstra(base, h, start, cutoff_m, unknown_length_m, scale)
    settled = search.settled
    remaining = {k for k in targets if k not in settled}
    if remaining:
        search.run(remaining, reach_m)
    return {k: settled[k] for k in targets if k in settled}


def _links(base: CommittedMap, h: Hypothesis, unknown_m: float, scale: float) -> dict[Any, Any]:
    """The hypothesis's neighbour lists read from its records (``Hypothesis.links``), for
    these path-length settings, emptied when they change or when the committed map changed
    other than by the search's commits (which hand the lists on with the map's version)."""
    links = h.links
    if links.get("lengths") != (unknown_m, scale) or links.get("version") != base.version:
        links.clear()
        links["lengths"] = (unknown_m, scale)
        links["version"] = base.version
    return links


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
