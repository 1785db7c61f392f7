"""The search state as typed records, and their equality (:func:`same`).

A hypothesis's map is the committed map (:class:`~.committed.CommittedMap`, shared by every
hypothesis and grown by commits; :mod:`.committed` has the lookups over both) overlaid with
what the hypothesis's pending decisions changed (:class:`Hypothesis` ``nodes`` / ``edges``).
Every record here is frozen apart from the committed map, so a map update builds new records
and a hypothesis never changes under another.

Frames and units: headings in degrees counter-clockwise, positions in metres, both in the map
frame (the mission frame corrected by the hypothesis's IMU drift estimate); times in seconds.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Protocol

from pipetopo.angles import wrap360
from pipetopo.config import IdentifyConfig

if TYPE_CHECKING:  # the committed map's module reads these records
    from pipetopo.mapping.identify.committed import CommittedMap

__all__ = [
    "NO_PIPE",
    "Candidate",
    "Context",
    "EdgeState",
    "Explanations",
    "Hypothesis",
    "Identification",
    "NodeState",
    "SearchView",
    "Step",
    "VisitDecision",
    "same",
    "trimmed",
]

NO_PIPE = -1


@dataclass(frozen=True, slots=True)
class NodeState:
    """A node of a hypothesis's map.

    Attributes
    ----------
    id
        Node number, from 0 in order of creation.
    exit_cos, exit_sin
        Per exit, the sums of cos / sin of its drift-corrected headings over the visits that saw
        it (so the circular mean is their atan2).
    exit_seen
        Per exit, how many visits saw it.
    exit_pipe
        Per exit, the pipe (edge id) it is tied to, or -1 when unexplored.
    x, y
        Position (m, map frame = drift-corrected mission frame), NaN when unknown.
    odometry_m
        Cumulative odometry at the node's last visit (m), NaN when unknown.
    time_s
        Capture time of the node's last visit (s), NaN when unknown.
    visits
        Indices of the visits assigned to it.

    ``_exits_deg`` caches :attr:`exits_deg` (not part of the record's value: a record built
    with other exits starts without it).
    """

    id: int
    exit_cos: tuple[float, ...]
    exit_sin: tuple[float, ...]
    exit_seen: tuple[int, ...]
    exit_pipe: tuple[int, ...]
    x: float
    y: float
    odometry_m: float
    time_s: float
    visits: tuple[int, ...]
    _exits_deg: tuple[float, ...] | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def exits_deg(self) -> tuple[float, ...]:
        """Circular-mean heading of every exit (deg, [0, 360))."""
        found = self._exits_deg
        if found is None:
            # Every candidate's alignment reads it: computed once per record.
            found = tuple(
                wrap360(math.degrees(math.atan2(s, c)))
                for c, s in zip(self.exit_cos, self.exit_sin, strict=True)
            )
            object.__setattr__(self, "_exits_deg", found)
        return found

    def with_same_exits(self, exit_pipe: tuple[int, ...], x: float, y: float) -> NodeState:
        """This node with its exits tied to ``exit_pipe`` and placed at (x, y) (m), the exit
        headings' cache carried over (the exits are the same). Built field by field:
        dataclasses.replace introspects the fields on every call, and a loop correction
        rebuilds a hundred records."""
        new = NodeState(
            self.id,
            self.exit_cos,
            self.exit_sin,
            self.exit_seen,
            exit_pipe,
            x,
            y,
            self.odometry_m,
            self.time_s,
            self.visits,
        )
        object.__setattr__(new, "_exits_deg", self._exits_deg)
        return new

    @property
    def has_position(self) -> bool:
        return not math.isnan(self.x)


@dataclass(frozen=True, slots=True)
class EdgeState:
    """A pipe of a hypothesis's map.

    Attributes
    ----------
    id
        Edge number; also the label (thesis Algorithm 4: the order first traversed, from 1 = id+1).
    source, target
        Node ids at its two ends, in the direction first traversed.
    source_exit, target_exit
        Exit index at each end, or -1 when the exit it left by was not known.
    length_sum, length_count
        Sum and count of odometry lengths of its traversals (m).
    dx_sum, dy_sum, displacement_count
        Sum of dead-reckoned displacements source -> target (m, map frame) and their count.
    leave_heading_deg, arrive_heading_deg
        Travel headings (deg, map frame) at the source and target end on the first traversal,
        NaN when unknown (for pipes whose exit was not known).
    traversals
        How many times it was driven.
    slack_m
        How far the map's positions of its two ends disagree with its own displacement (m): a
        loop's accumulated dead-reckoning error, carried by the pipe that closed it.
    """

    id: int
    source: int
    target: int
    source_exit: int
    target_exit: int
    length_sum: float
    length_count: int
    dx_sum: float
    dy_sum: float
    displacement_count: int
    leave_heading_deg: float
    arrive_heading_deg: float
    traversals: int
    slack_m: float = 0.0

    @property
    def length_m(self) -> float | None:
        return self.length_sum / self.length_count if self.length_count else None

    def end_at(self, node: int, exit_index: int) -> bool:
        """Whether this pipe meets node ``node`` at exit ``exit_index``."""
        return (self.source == node and self.source_exit == exit_index) or (
            self.target == node and self.target_exit == exit_index
        )

    def other_end(self, node: int, exit_index: int) -> tuple[int, int]:
        """The (node, exit) at the far end from (``node``, ``exit_index``)."""
        if self.source == node and self.source_exit == exit_index:
            return self.target, self.target_exit
        return self.source, self.source_exit


@dataclass(frozen=True)
class Candidate:
    """One way to explain a visit, with its score terms."""

    node: int | None  # None: a new node
    rotation_deg: float  # added to the drift-corrected headings of the visit
    log_likelihood: float
    terms: dict[str, float]
    pairs: tuple[tuple[int, int], ...]  # (observed exit, node exit) matched
    arrival_exit: int | None  # node exit the robot arrived by (index in node's exits)
    similarity: float | None


@dataclass(frozen=True, slots=True)
class Context:
    """What the candidates of one hypothesis and one departure exit share.

    Attributes
    ----------
    a
        The node just left (None at the first visit).
    drift_deg
        The heading correction at this visit (deg), added to raw IMU headings.
    departure
        Exit of ``a`` left by, or None (unknown, or an exit no visit detected).
    departure_prior
        Log prior of that departure choice.
    missing_departure
        Heading (deg, map frame) of an exit of ``a`` no visit detected that the robot left by.
    mapped
        The pipe tied to the departure exit, or ``NO_PIPE``.
    predicted
        (node, exit) at the far end of that pipe, or None.
    displacement
        The drive's dead-reckoned displacement (m, map frame), or None.
    px, py
        Dead-reckoned position at this visit (m, map frame), NaN when unknown.
    entry_heading
        Heading (deg, map frame) of the pipe arrived by, seen from the junction.
    exits
        The visit's exit headings (deg, map frame when there is an IMU, else the visit's frame).
    paths
        Map path lengths (m) from ``a`` to candidate nodes (filled by candidate generation).
    paths_short
        Whether the search behind ``paths`` stopped short of ``path_search_m`` (where no
        longer path could change a score): a node missing from ``paths`` may still lie within
        ``path_search_m``.
    """

    a: NodeState | None
    drift_deg: float
    departure: int | None
    departure_prior: float
    missing_departure: float | None
    mapped: int
    predicted: tuple[int, int] | None
    displacement: tuple[float, float] | None
    px: float
    py: float
    entry_heading: float
    exits: tuple[float, ...]
    paths: Mapping[int, float]
    paths_short: bool = False


Explanations = list[tuple[Context, Candidate]]
"""Candidates of one visit under one hypothesis, each with the context it was scored in."""


@dataclass(frozen=True)
class VisitDecision:
    """How one visit was explained.

    Attributes
    ----------
    visit, index
        The visit.
    node
        Node id assigned.
    decision
        ``"new"`` or ``"known"``.
    similarity
        Appearance similarity with the node's earlier visits (None for new nodes / no panoramas).
    rotation_deg
        Total rotation added to the visit's raw headings to bring them into the map frame
        (drift correction + alignment), degrees.
    drift_deg
        The hypothesis's IMU drift correction after this visit (deg).
    heading_deg
        The drift-corrected body heading at capture start (deg, map frame), or None.
    exits_deg
        The exits seen at this visit, in the map frame (deg, [0, 360)).
    departure_exit
        Exit of the previous node the robot left by, or None.
    arrival_exit
        Exit of this node the robot arrived by, or None.
    exit_of
        For every exit seen at this visit, the index of the node exit it was assigned to.
    edge
        The pipe driven to reach this visit, or None (first visit).
    log_likelihood
        This decision's log-likelihood ratio against a new node.
    evidence
        The terms of the chosen candidate and the best alternatives.
    """

    visit: str
    index: int
    node: int
    decision: Literal["new", "known"]
    similarity: float | None
    rotation_deg: float
    drift_deg: float
    heading_deg: float | None
    exits_deg: tuple[float, ...]
    departure_exit: int | None
    arrival_exit: int | None
    exit_of: tuple[int, ...]
    edge: int | None
    log_likelihood: float
    evidence: dict[str, Any]


@dataclass(frozen=True)
class Step:
    """One pending decision and the map records it changed."""

    decision: VisitDecision
    nodes: tuple[NodeState, ...]
    edges: tuple[EdgeState, ...]


@dataclass(frozen=True)
class Hypothesis:
    """One assignment of the visits so far: score, pending decisions, map overlay and pose.

    ``nodes`` / ``edges`` overlay the committed map with what the pending decisions changed;
    they are never modified once the hypothesis exists (updates build a new hypothesis).
    """

    score: float
    pending: tuple[Step, ...]
    nodes: dict[int, NodeState]
    edges: dict[int, EdgeState]
    next_node: int
    next_edge: int
    node: int  # current node (-1 before the first visit)
    x: float
    y: float
    drift_deg: float  # heading correction added to raw IMU headings (deg)
    drift_rate: float  # estimated drift rate, subtracted over time (deg/s)
    drift_info: float  # information (1 / variance) of the rate estimate (s²/deg²)
    time_s: float  # capture time of the current visit (s), NaN when unknown
    # What searches over this hypothesis's map found (paths.py), valid while the committed
    # map's ``version`` is the one recorded with it: not part of the hypothesis's value.
    memo: dict[Any, Any] = field(default_factory=dict, init=False, repr=False, compare=False)
    # The map-path search's neighbour lists of nodes whose records the overlay changed, by id
    # (paths.py): handed on to the hypotheses made from this one, less the ids a visit or a
    # commit changes (:func:`links_without`), so a search reads each record once, not once
    # a hypothesis a visit. Not part of the hypothesis's value.
    links: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)


@dataclass(frozen=True)
class Identification:
    """The result of identification over a whole mission.

    Attributes
    ----------
    method
        ``fused``, ``thesis-ch3`` or ``thesis-ch4``.
    decisions
        One per visit, in visit order.
    nodes, edges
        The final map state of the best hypothesis.
    log_likelihood
        Total score of the best hypothesis.
    hypotheses_max
        Most hypotheses alive at once.
    warnings
        Degradations (missing logs, ambiguous exits).
    notes
        What identification adapted to the mission (the calibrated appearance model).
    """

    method: str
    decisions: tuple[VisitDecision, ...]
    nodes: tuple[NodeState, ...]
    edges: tuple[EdgeState, ...]
    log_likelihood: float
    hypotheses_max: int
    warnings: tuple[str, ...]
    notes: tuple[str, ...] = ()

    @property
    def assignment(self) -> tuple[int, ...]:
        """The node id of every visit."""
        return tuple(d.node for d in self.decisions)


class SearchView(Protocol):
    """What scoring and candidate generation read from a running search."""

    base: CommittedMap
    config: IdentifyConfig
    leader: Hypothesis | None  # the best hypothesis at the visit being expanded

    def similarity(
        self, i: int, node: NodeState, h: Hypothesis | None = None
    ) -> tuple[float | None, float | None]:
        """Best appearance score of visit ``i`` against the node, and its rotation (deg)."""
        ...


def same(a: Any, b: Any) -> bool:
    """Equality of two states, NaN fields equal (an unknown position is the same unknown)."""
    if a is b:
        return True
    if a is None or b is None or type(a) is not type(b):
        return False
    values = _VALUES[type(a)]
    for x, y in zip(values(a), values(b), strict=True):
        if x != y and not (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)):
            return False
    return True


def trimmed(overlay: Mapping[int, Any], ids: Iterable[int], committed: Mapping[int, Any]) -> dict[int, Any]:
    """A hypothesis's overlay without the records ``ids`` where it equals the committed map's
    (what a commit moved into the map leaves the overlays)."""
    kept = dict(overlay)
    for k in ids:
        if same(kept.get(k), committed.get(k)):
            del kept[k]
    return kept


# A record's value, its caches left out (the fields ``same`` compares).
_VALUES = {
    cls: operator.attrgetter(*(name for name in cls.__slots__ if not name.startswith("_")))
    for cls in (NodeState, EdgeState)
}
