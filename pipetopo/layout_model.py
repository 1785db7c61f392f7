"""The layout of a pipe network as pipetopo holds it: nodes, pipes and their exits, checked.

A layout is a multigraph: two nodes may be joined by several pipes (EPANET networks have
parallel mains), and a pipe may be curved, in which case its direction leaving each end and its
length are given explicitly. Positions are metres in any fixed frame (the "world" frame);
headings are degrees, counter-clockwise seen from above, in [0, 360). :func:`make_layout`
checks a layout; :func:`fold_zero_length_pipes` folds EPANET's pumps and valves into one node.
Reading and writing the files is :mod:`pipetopo.layout`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import networkx as nx

from pipetopo.angles import wrap360 as wrap_deg
from pipetopo.errors import LayoutError

LAYOUT_FORMAT = "pipetopo.layout/1"
NODE_KINDS = ("junction", "dead_end", "entry", "manhole", "bend")
NODE_KEYS = ("id", "x", "y", "kind")
PIPE_KEYS = ("id", "from", "to", "diameter_m", "length_m", "heading_from_deg", "heading_to_deg")
GEOJSON_SUFFIXES = (".geojson", ".json")
# Two pipe ends closer than this at one node are one direction (deg); a layout may hold such
# parallel pipes, but the exits of a node then coincide, which callers may want to know.
SAME_DIRECTION_DEG = 1e-6
# Nodes closer than this (m) are at one place (EPANET pumps and valves join such pairs).
COINCIDENT_M = 1e-6


def direction_deg(dx: float, dy: float) -> float:
    """Heading of the vector (dx, dy) in degrees, counter-clockwise from +x, in [0, 360)."""
    return wrap_deg(math.degrees(math.atan2(dy, dx)))


@dataclass(frozen=True)
class Node:
    """A junction, bend, dead end, manhole or entry of the network.

    Attributes
    ----------
    id
        Unique name.
    x, y
        Position in metres, world frame.
    kind
        One of ``junction``, ``dead_end``, ``entry``, ``manhole``, ``bend``.
    """

    id: str
    x: float
    y: float
    kind: str


@dataclass(frozen=True)
class Pipe:
    """A pipe between two nodes.

    Attributes
    ----------
    id
        Unique name.
    source, target
        Ids of the nodes at its two ends (contract keys ``from`` and ``to``); never equal.
    diameter_m
        Inner diameter in metres.
    length_m
        Length along the pipe in metres (the straight distance unless surveyed otherwise).
    heading_source_deg, heading_target_deg
        Direction the pipe leaves each end, degrees in [0, 360), world frame. For a straight
        pipe they differ by 180°.
    """

    id: str
    source: str
    target: str
    diameter_m: float
    length_m: float
    heading_source_deg: float
    heading_target_deg: float

    def record(self) -> dict[str, Any]:
        """The pipe under the contract's keys (``PIPE_KEYS``, in that order): layout files and GeoJSON."""
        values = (self.id, self.source, self.target, self.diameter_m, self.length_m)
        values += (self.heading_source_deg, self.heading_target_deg)
        return dict(zip(PIPE_KEYS, values, strict=True))

    def other_end(self, node_id: str) -> str:
        """The node at the other end from ``node_id``."""
        if node_id == self.source:
            return self.target
        if node_id == self.target:
            return self.source
        raise ValueError(f"pipe {self.id} does not meet node {node_id}")

    def heading_at(self, node_id: str) -> float:
        """Direction (deg, world frame) the pipe leaves node ``node_id``."""
        if node_id == self.source:
            return self.heading_source_deg
        if node_id == self.target:
            return self.heading_target_deg
        raise ValueError(f"pipe {self.id} does not meet node {node_id}")


@dataclass(frozen=True)
class Exit:
    """One pipe leaving a node: its direction there and where it leads.

    Attributes
    ----------
    heading_deg
        Direction the pipe leaves the node, degrees in [0, 360), world frame.
    pipe
        The pipe.
    to
        The node at its other end.
    """

    heading_deg: float
    pipe: Pipe
    to: str


@dataclass(frozen=True)
class Layout:
    """A pipe network: nodes and the pipes between them (a multigraph).

    Use :func:`make_layout` or :func:`parse_layout` to build one checked; the constructor
    itself only indexes.

    Attributes
    ----------
    name
        Free text.
    nodes
        The nodes, in file order.
    pipes
        The pipes, in file order.
    folded
        ``{node id folded away: the node id it was folded into}`` when zero-length pipes
        between coincident nodes were folded (:func:`fold_zero_length_pipes`), else empty.
    """

    name: str
    nodes: tuple[Node, ...]
    pipes: tuple[Pipe, ...]
    folded: dict[str, str] = field(default_factory=dict, compare=False)
    _node_index: dict[str, Node] = field(init=False, repr=False, compare=False)
    _pipe_index: dict[str, Pipe] = field(init=False, repr=False, compare=False)
    _exits: dict[str, tuple[Exit, ...]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_node_index", {n.id: n for n in self.nodes})
        object.__setattr__(self, "_pipe_index", {p.id: p for p in self.pipes})
        exits: dict[str, list[Exit]] = {n.id: [] for n in self.nodes}
        for pipe in self.pipes:
            for end in (pipe.source, pipe.target):
                if end in exits:
                    exits[end].append(Exit(pipe.heading_at(end), pipe, pipe.other_end(end)))
        ordered = {
            node: tuple(sorted(found, key=lambda e: (e.heading_deg, e.pipe.id)))
            for node, found in exits.items()
        }
        object.__setattr__(self, "_exits", ordered)

    def node(self, node_id: str) -> Node:
        """The node named ``node_id`` (KeyError if unknown)."""
        return self._node_index[node_id]

    def pipe(self, pipe_id: str) -> Pipe:
        """The pipe named ``pipe_id`` (KeyError if unknown)."""
        return self._pipe_index[pipe_id]

    def has_node(self, node_id: str) -> bool:
        return node_id in self._node_index

    def exits(self, node_id: str) -> tuple[Exit, ...]:
        """The pipes leaving ``node_id``, sorted by heading (then pipe id)."""
        return self._exits[node_id]

    def exits_deg(self, node_id: str) -> tuple[float, ...]:
        """Headings (deg, world frame, [0, 360), ascending) of the pipes at ``node_id``."""
        return tuple(e.heading_deg for e in self._exits[node_id])

    def degree(self, node_id: str) -> int:
        """Number of pipe ends at ``node_id`` (its exit count)."""
        return len(self._exits[node_id])

    def neighbours(self, node_id: str) -> tuple[str, ...]:
        """Distinct nodes one pipe away from ``node_id``, in exit order."""
        seen: dict[str, None] = {}
        for exit_ in self._exits[node_id]:
            seen.setdefault(exit_.to, None)
        return tuple(seen)

    @property
    def entry(self) -> Node:
        """Where a mission starts: the first node of kind ``entry``, else the first node."""
        for node in self.nodes:
            if node.kind == "entry":
                return node
        return self.nodes[0]

    @property
    def independent_loops(self) -> int:
        """Cycle rank E - V + C of the multigraph (C = connected components)."""
        return len(self.pipes) - len(self.nodes) + nx.number_connected_components(self.graph())

    def graph(self) -> nx.MultiGraph:
        """The layout as a networkx MultiGraph (node attributes x, y, kind; edge key = pipe id)."""
        graph = nx.MultiGraph(name=self.name)
        for node in self.nodes:
            graph.add_node(node.id, x=node.x, y=node.y, kind=node.kind)
        for pipe in self.pipes:
            graph.add_edge(
                pipe.source,
                pipe.target,
                key=pipe.id,
                id=pipe.id,
                diameter_m=pipe.diameter_m,
                length_m=pipe.length_m,
                heading_source_deg=pipe.heading_source_deg,
                heading_target_deg=pipe.heading_target_deg,
                source=pipe.source,
            )
        return graph


# ---------------------------------------------------------------------------------------------
# Building and checking
# ---------------------------------------------------------------------------------------------


def id_listing(ids: list[str], most: int = 8) -> str:
    shown = ", ".join(ids[:most])
    return shown + (f" (and {len(ids) - most} more)" if len(ids) > most else "")


def make_layout(
    name: str,
    nodes: list[Node] | tuple[Node, ...],
    pipes: list[Pipe] | tuple[Pipe, ...],
    source: str | Path | None = None,
    folded: dict[str, str] | None = None,
) -> Layout:
    """Check nodes and pipes and build a :class:`Layout`.

    Raises
    ------
    LayoutError
        Naming the offending ids: duplicate node or pipe ids, a pipe end at an unknown node,
        a pipe from a node to itself, a node without pipes (a dangling node), a length or
        diameter that is not positive and finite, an unknown node kind.
    """
    for label, ids in (("node", [n.id for n in nodes]), ("pipe", [p.id for p in pipes])):
        duplicates = sorted(i for i, count in Counter(ids).items() if count > 1)
        if duplicates:
            raise LayoutError(f"duplicate {label} ids: {id_listing(duplicates)}", source)
    if not nodes:
        raise LayoutError("the layout has no nodes", source)
    bad_kind = [f"{n.id} ({n.kind!r})" for n in nodes if n.kind not in NODE_KINDS]
    if bad_kind:
        raise LayoutError(
            f"unknown node kind at {id_listing(bad_kind)}; kinds: {', '.join(NODE_KINDS)}", source
        )
    bad_xy = [n.id for n in nodes if not (math.isfinite(n.x) and math.isfinite(n.y))]
    if bad_xy:
        raise LayoutError(f"node coordinates not finite at {id_listing(bad_xy)}", source)
    known = {n.id for n in nodes}
    unknown = [f"{p.id} -> {end}" for p in pipes for end in (p.source, p.target) if end not in known]
    if unknown:
        raise LayoutError(f"pipes to unknown nodes: {id_listing(unknown)}", source)
    loops = [f"{p.id} at {p.source}" for p in pipes if p.source == p.target]
    if loops:
        raise LayoutError(f"pipes that start and end at one node: {id_listing(loops)}", source)
    zero = [p.id for p in pipes if not (math.isfinite(p.length_m) and p.length_m > 0.0)]
    if zero:
        hint = ""
        if any(p.length_m == 0.0 for p in pipes):
            hint = " (a pump or valve between coincident nodes? --merge-zero-length folds those)"
        raise LayoutError(f"pipes of zero or invalid length: {id_listing(zero)}{hint}", source)
    thin = [p.id for p in pipes if not (math.isfinite(p.diameter_m) and p.diameter_m > 0.0)]
    if thin:
        raise LayoutError(f"pipes of zero or invalid diameter: {id_listing(thin)}", source)
    bad_heading = [
        p.id
        for p in pipes
        if not (math.isfinite(p.heading_source_deg) and math.isfinite(p.heading_target_deg))
    ]
    if bad_heading:
        raise LayoutError(f"pipe headings not finite: {id_listing(bad_heading)}", source)
    used = {end for p in pipes for end in (p.source, p.target)}
    lonely = [n.id for n in nodes if n.id not in used]
    if lonely:
        raise LayoutError(f"nodes without any pipe: {id_listing(lonely)}", source)
    return Layout(name=name, nodes=tuple(nodes), pipes=tuple(pipes), folded=dict(folded or {}))


def straight_pipe(pipe_id: str, a: Node, b: Node, diameter_m: float) -> Pipe:
    """A straight pipe from ``a`` to ``b``: length and headings from the coordinates."""
    heading = direction_deg(b.x - a.x, b.y - a.y)
    return Pipe(
        pipe_id,
        a.id,
        b.id,
        float(diameter_m),
        math.hypot(b.x - a.x, b.y - a.y),
        heading,
        wrap_deg(heading + 180.0),
    )


def merge_zero_length_pipes(nodes: list[Node], pipes: list[Pipe]) -> tuple[list[Node], list[Pipe]]:
    """:func:`fold_zero_length_pipes` without the names of the folded nodes."""
    kept_nodes, kept_pipes, _ = fold_zero_length_pipes(nodes, pipes)
    return kept_nodes, kept_pipes


def fold_zero_length_pipes(
    nodes: list[Node], pipes: list[Pipe]
) -> tuple[list[Node], list[Pipe], dict[str, str]]:
    """Fold every zero-length pipe between two coincident nodes into one node.

    EPANET models a pump or valve as a link of no length between two nodes at one place; to a
    robot that is one junction. The first end's id, position and kind are kept, the other end's
    pipes are re-attached to it. Zero-length pipes between nodes that do not coincide are left
    alone (and :func:`make_layout` rejects them).

    Returns
    -------
    (nodes, pipes, folded)
        New lists (the input is not changed) and ``{folded node id: the kept node id}``.
    """
    index = {n.id: n for n in nodes}
    alias: dict[str, str] = {}

    def root(node_id: str) -> str:
        while node_id in alias:
            node_id = alias[node_id]
        return node_id

    for pipe in pipes:
        a, b = root(pipe.source), root(pipe.target)
        if pipe.length_m != 0.0 or a == b:
            continue
        if math.hypot(index[a].x - index[b].x, index[a].y - index[b].y) <= COINCIDENT_M:
            alias[b] = a
    if not alias:
        return list(nodes), list(pipes), {}
    kept_nodes = [n for n in nodes if n.id not in alias]
    kept_pipes = []
    for pipe in pipes:
        a, b = root(pipe.source), root(pipe.target)
        if a == b and pipe.length_m == 0.0:
            continue
        kept_pipes.append(dataclasses.replace(pipe, source=a, target=b))
    return kept_nodes, kept_pipes, {node_id: root(node_id) for node_id in sorted(alias)}
