"""The committed map (shared by every hypothesis, grown by commits) and the lookups over it
and a hypothesis's overlay: node and pipe records as a hypothesis sees them, a node's
neighbours and the pipes' lengths in the map-path search.

The records themselves are in :mod:`.state`. Frames and units as there: headings in degrees
counter-clockwise, positions in metres, both in the map frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from pipetopo.mapping.identify.state import NO_PIPE, EdgeState, Hypothesis, NodeState

__all__ = [
    "COARSE",
    "CommittedMap",
    "edge_of",
    "links_without",
    "node_of",
    "pipe_path_length",
    "read_neighbours",
]

# Side of a coarse grid cell, in grid cells.
COARSE = 4


@dataclass
class CommittedMap:
    """The committed part of the map, shared by all hypotheses (mutable, grown by commits).

    ``grid`` buckets node positions into square cells of ``cell_m`` metres and ``by_exit_count``
    nodes by their number of exits, so that candidate lookups cost what the neighbourhood holds,
    not what the map holds. ``adjacency`` caches, per committed node, its pipes' far ends and
    path lengths (the map-path search's inner loop); records change only through
    :meth:`put_node` and :meth:`put_edge`, which drop the entries they make stale.
    """

    cell_m: float
    nodes: dict[int, NodeState] = field(default_factory=dict)
    edges: dict[int, EdgeState] = field(default_factory=dict)
    grid: dict[tuple[int, int], set[int]] = field(default_factory=dict)
    cell_of: dict[int, tuple[int, int]] = field(default_factory=dict)
    by_exit_count: dict[int, set[int]] = field(default_factory=dict)
    adjacency: dict[int, tuple[tuple[int, float], ...]] = field(default_factory=dict)
    adjacency_lengths: tuple[float, float] = (math.nan, math.nan)
    # The same positions in cells COARSE times larger, for the wide searches after long loops.
    coarse: dict[tuple[int, int], set[int]] = field(default_factory=dict)
    # Bumped by every change of a record: what was read from an older map is stale.
    version: int = 0

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return math.floor(x / self.cell_m), math.floor(y / self.cell_m)

    def put_edge(self, edge: EdgeState) -> None:
        self.version += 1
        self.edges[edge.id] = edge
        self.adjacency.pop(edge.source, None)
        self.adjacency.pop(edge.target, None)

    def neighbours(
        self, node_id: int, unknown_length_m: float, slack_scale: float
    ) -> tuple[tuple[int, float], ...]:
        """(far-end node, path length m) per mapped exit of committed node ``node_id``, in exit
        order, lengths as :func:`pipe_path_length` gives them (cached; :func:`read_neighbours`
        writes it out, checked against it in tests/mapping/identify/test_cost.py)."""
        found = self.adjacency_for(unknown_length_m, slack_scale).get(node_id)
        if found is None:
            found = read_neighbours(self, self.nodes[node_id], {}, unknown_length_m, slack_scale)
            self.adjacency[node_id] = found
        return found

    def adjacency_for(
        self, unknown_length_m: float, slack_scale: float
    ) -> dict[int, tuple[tuple[int, float], ...]]:
        """The cached adjacency for these path-length settings (emptied when they change)."""
        if self.adjacency_lengths != (unknown_length_m, slack_scale):
            self.adjacency.clear()
            self.adjacency_lengths = (unknown_length_m, slack_scale)
        return self.adjacency

    def put_node(self, node: NodeState) -> None:
        self.version += 1
        old = self.nodes.get(node.id)
        if old is None or old.exit_pipe != node.exit_pipe:
            # A node's pipes are all its cached adjacency reads (a correction only moves it).
            self.adjacency.pop(node.id, None)
        self.nodes[node.id] = node
        if old is None or len(old.exit_cos) != len(node.exit_cos):
            if old is not None:
                self.by_exit_count[len(old.exit_cos)].discard(node.id)
            self.by_exit_count.setdefault(len(node.exit_cos), set()).add(node.id)
        cell = self.cell(node.x, node.y) if node.has_position else None
        previous = self.cell_of.get(node.id)
        if cell == previous:
            return  # a loop correction moves many nodes a little: most stay in their cell
        if previous is not None:
            del self.cell_of[node.id]
            self.grid[previous].discard(node.id)
            self.coarse[(previous[0] // COARSE, previous[1] // COARSE)].discard(node.id)
        if cell is not None:
            self.grid.setdefault(cell, set()).add(node.id)
            self.coarse.setdefault((cell[0] // COARSE, cell[1] // COARSE), set()).add(node.id)
            self.cell_of[node.id] = cell

    def near(self, x: float, y: float, radius: float) -> list[int]:
        """Nodes in the grid cells the square of half-side ``radius`` (m) round (x, y) meets
        (a superset of the disc), in no particular order."""
        # A micrometre more each way: a node on the disc's edge stays in whatever rounding.
        reach = max(radius, 0.0) + 1e-6
        x0, y0 = self.cell(x - reach, y - reach)
        x1, y1 = self.cell(x + reach, y + reach)
        grid = self.grid
        if x1 - x0 >= 2 * COARSE:
            # A wide square: fewer, larger cells to visit (more nodes to filter, far fewer look-ups).
            x0, y0, x1, y1 = x0 // COARSE, y0 // COARSE, x1 // COARSE, y1 // COARSE
            grid = self.coarse
        found: list[int] = []
        for ix in range(x0, x1 + 1):
            for iy in range(y0, y1 + 1):
                ids = grid.get((ix, iy))
                if ids:
                    found.extend(ids)
        return found


def node_of(base: CommittedMap, h: Hypothesis, node_id: int) -> NodeState:
    """Node ``node_id`` as hypothesis ``h`` sees it."""
    found = h.nodes.get(node_id)
    return found if found is not None else base.nodes[node_id]


def edge_of(base: CommittedMap, h: Hypothesis, edge_id: int) -> EdgeState:
    """Pipe ``edge_id`` as hypothesis ``h`` sees it."""
    found = h.edges.get(edge_id)
    return found if found is not None else base.edges[edge_id]


def links_without(
    links: dict[Any, Any],
    nodes: Iterable[NodeState],
    edges: Iterable[EdgeState],
    version: int | None = None,
) -> dict[Any, Any]:
    """A copy of a hypothesis's ``links`` without the neighbour lists that records ``nodes``
    and ``edges`` (new or changed) make stale: those of the nodes and of both ends of the pipes.
    ``version``: the committed map's, after a commit that put those records (else the copy
    keeps the one it was read at)."""
    if not links:
        return {}
    kept = dict(links)
    if version is not None:
        kept["version"] = version
    pop = kept.pop
    for node in nodes:
        pop(node.id, None)
    for edge in edges:
        pop(edge.source, None)
        pop(edge.target, None)
    return kept


def pipe_path_length(edge: EdgeState, unknown_length_m: float, slack_scale: float) -> float:
    """A pipe's length (m) in the map-path search: its mean length (``unknown_length_m`` when
    unknown) plus the path length its loop slack amounts to (slack / ``slack_scale``, m/m)."""
    length = edge.length_m if edge.length_m is not None else unknown_length_m
    return length + edge.slack_m / slack_scale


def read_neighbours(
    base: CommittedMap,
    node: NodeState,
    edges: Mapping[int, EdgeState],
    unknown_length_m: float,
    slack_scale: float,
) -> tuple[tuple[int, float], ...]:
    """(far end, path length) per mapped exit of ``node``, its pipes read from ``edges`` first,
    then from the committed map."""
    found = []
    node_id, committed = node.id, base.edges
    for k, pipe in enumerate(node.exit_pipe):
        if pipe == NO_PIPE:
            continue
        edge = edges.get(pipe)
        if edge is None:
            edge = committed[pipe]
        # EdgeState.other_end and pipe_path_length written out, the same arithmetic (the
        # map-path search reads every changed node's list through here).
        source = edge.source
        far = edge.target if source == node_id and edge.source_exit == k else source
        count = edge.length_count
        length = edge.length_sum / count if count else unknown_length_m
        found.append((far, length + edge.slack_m / slack_scale))
    return tuple(found)
