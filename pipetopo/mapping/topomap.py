"""The map of one mission as records: :class:`TopoMap` with its nodes, exits, pipes and visits.

Made by :func:`pipetopo.mapping.build_map.run`; written and read as map.json and map.graphml by
:mod:`pipetopo.mapping.graph_io`. Headings in degrees counter-clockwise in the mission frame,
positions and lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx

MAP_FORMAT = "pipetopo.map/1"


@dataclass(frozen=True)
class MapExit:
    """One exit of a node.

    Attributes
    ----------
    heading_deg
        Direction of the pipe leaving the node (deg, mission frame, [0, 360)), the circular
        mean over the visits that saw it.
    pipe
        Id of the pipe it is tied to, or None when unexplored.
    seen
        How many visits detected it (0 for a pipe driven but never detected).
    confidence
        0..1: 1 for a driven exit, else the detections' confidence over the node's visits
        (:mod:`pipetopo.mapping.map_exits`).
    driven
        Whether a pipe was driven through it (default: whether ``pipe`` is set).
    """

    heading_deg: float
    pipe: str | None
    seen: int
    confidence: float = 1.0
    driven: bool | None = None

    def __post_init__(self) -> None:
        if self.driven is None:
            object.__setattr__(self, "driven", self.pipe is not None)


@dataclass(frozen=True)
class MapNode:
    """A junction, bend, dead end or the entry.

    Attributes
    ----------
    id
        ``N<k>``, k from 0 in order of first visit.
    kind
        ``entry`` (where the mission started), ``dead_end`` (1 exit), ``bend`` (2), ``junction``.
    exits
        Its exits, sorted by heading: the driven ones and those detected confidently enough.
    x, y
        Position (m, mission frame); the entry is at the origin.
    visits
        Names of the visits assigned to it, in order.
    uncounted_exits
        Detections no pipe was driven through that do not count as exits (a wall mark, the
        merged image of driven pipes, or in a mission that explored everything, a pipe it
        could not enter), sorted by heading.
    """

    id: str
    kind: str
    exits: tuple[MapExit, ...]
    x: float
    y: float
    visits: tuple[str, ...]
    uncounted_exits: tuple[MapExit, ...] = ()

    @property
    def exits_deg(self) -> tuple[float, ...]:
        return tuple(e.heading_deg for e in self.exits)


@dataclass(frozen=True)
class MapEdge:
    """A pipe.

    Attributes
    ----------
    id
        ``P<label>``.
    source, target
        Node ids, in the direction first traversed.
    label
        Order first traversed, from 1 (thesis Algorithm 4).
    length_m
        Mean odometry length of its traversals (m), or None without odometry.
    heading_source_deg, heading_target_deg
        Direction the pipe leaves each end (deg, mission frame).
    traversals
        How many times it was driven.
    """

    id: str
    source: str
    target: str
    label: int
    length_m: float | None
    heading_source_deg: float
    heading_target_deg: float
    traversals: int


@dataclass(frozen=True)
class MapVisit:
    """One visit's decision.

    Attributes
    ----------
    visit
        Visit name.
    node
        Node id assigned.
    decision
        ``new`` or ``known``.
    similarity
        Appearance similarity with the node's earlier visits, or None.
    heading_deg
        Drift-corrected body heading at capture start (deg, mission frame, [0, 360)), or None (no IMU).
    exits_deg
        The exits seen at this visit (deg, mission frame, drift-corrected).
    evidence
        The score terms of the decision and of its best alternatives.
    weight
        How much its exits counted
        (:attr:`~pipetopo.mapping.observe.VisitObservation.weight`; < 1 for an open burst).
    closes_circle
        Whether its burst covered the full circle.
    """

    visit: str
    node: str
    decision: str
    similarity: float | None
    heading_deg: float | None
    exits_deg: tuple[float, ...]
    evidence: dict
    weight: float = 1.0
    closes_circle: bool = True


@dataclass(frozen=True)
class TopoMap:
    """The map of one mission.

    Attributes
    ----------
    mission
        Mission name.
    method
        Identification method.
    nodes, edges, visits
        See :class:`MapNode`, :class:`MapEdge`, :class:`MapVisit`.
    metric
        Whether positions come from odometry (False: schematic, nominal pipe lengths).
    drift_deg
        Heading drift removed at every visit by the global estimate (deg), in visit order.
    embedding_rms_m
        RMS residual of the position fit (m).
    warnings
        Degradations worth knowing.
    unexplored_exits
        (node id, heading deg, confidence) of every exit detected confidently but never
        driven, in node then heading order: where a next mission should go.
    """

    mission: str
    method: str
    nodes: tuple[MapNode, ...]
    edges: tuple[MapEdge, ...]
    visits: tuple[MapVisit, ...]
    metric: bool
    drift_deg: tuple[float, ...]
    embedding_rms_m: float
    warnings: tuple[str, ...]
    unexplored_exits: tuple[tuple[str, float, float], ...] = ()

    @property
    def open_bursts(self) -> int:
        """How many visits' bursts did not close the circle (their exits weighed less)."""
        return sum(1 for v in self.visits if not v.closes_circle)

    def graph(self) -> nx.MultiGraph:
        """The map as a networkx MultiGraph (edge key = pipe id; list attributes as tuples)."""
        graph = nx.MultiGraph(format=MAP_FORMAT, mission=self.mission, method=self.method)
        for node in self.nodes:
            graph.add_node(
                node.id,
                kind=node.kind,
                exits_deg=node.exits_deg,
                exit_pipes=tuple(e.pipe for e in node.exits),
                exit_confidences=tuple(e.confidence for e in node.exits),
                exit_driven=tuple(e.driven for e in node.exits),
                x=node.x,
                y=node.y,
                visits=node.visits,
            )
        for edge in self.edges:
            graph.add_edge(
                edge.source,
                edge.target,
                key=edge.id,
                id=edge.id,
                source=edge.source,
                target=edge.target,
                label=edge.label,
                length_m=edge.length_m,
                heading_source_deg=edge.heading_source_deg,
                heading_target_deg=edge.heading_target_deg,
                traversals=edge.traversals,
            )
        return graph
