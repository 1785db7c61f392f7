"""Junction identification: for every visit, a new junction or which known one, and at what heading.

The core is pure: a sequence of :class:`~pipetopo.mapping.observe.VisitObservation` and an
appearance model in, an :class:`Identification` (the decision of every visit, with its evidence,
and the map state it implies) out.

Method ``fused`` (the default) is a multiple-hypothesis (beam) search over assignments. Each
hypothesis carries a map (nodes with their exits and dead-reckoned positions, pipes tying exits
together), the robot's pose and its estimate of the IMU heading drift rate. A visit expands every
hypothesis into candidates: for each exit the robot may have left by (those its travel heading
fits; every exit when there is no IMU), the node a mapped exit leads to, known nodes near the
dead-reckoned position whose exit count fits (a loop closure when the exit was unmapped), and a
new node. Each candidate is scored by a log-likelihood ratio against "new node", summing

* exits: the exit headings agree after the best rotation (Gaussian residuals, a penalty per
  exit seen at one visit and not the other), the rotation itself agreeing with the IMU once the
  drift estimate is applied (its uncertainty grows with the time since the node was last seen);
* position: along a mapped pipe, this drive's displacement against the pipe's; otherwise the
  dead-reckoned position against the node's, with an uncertainty that grows with the map path
  between them (loops' accumulated error counted along the pipes that closed them), bounded by
  the path driven since the node's last visit;
* length: the distance driven against a mapped pipe's length;
* structure: a mapped exit predicts the next node (anything else is a violation, unless a second
  pipe hides beside the exit, a small prior tried when nothing else fits); reaching a known node
  by an unmapped exit is a loop closure (a prior), and must arrive by an unmapped exit;
* appearance: masked circular NCC of the panoramas, as a capped two-Gaussian likelihood ratio
  (capped because look-alike junctions score nearly as high as true revisits).

Hypotheses are pruned to ``beam_width`` and to within ``prune_log_likelihood`` of the best;
decisions older than ``commit_depth`` visits are fixed (N-scan pruning). Together with the spatial
grid of node positions, a bounded map-path search and a branch-and-bound on each candidate's
score, this keeps the cost per visit independent of the map size. Hypotheses share the committed
map and carry only what their pending decisions changed.
Revisits measure the IMU's heading drift: the rotation that aligns a revisit's exits onto the
node's measures the drift accumulated since the node's last visit, which updates a least-squares
estimate of the drift rate; the correction follows that rate continuously (it never jumps, so
nodes stored just before stay consistent). build_map then removes what drift is left.

Baselines: ``thesis-ch3`` (appearance against every known node, fixed threshold) and
``thesis-ch4`` (exit pattern and the IMU reversal check among the neighbours of the previous
node), run through the same map bookkeeping with a beam of one.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol

import numpy as np

from pipetopo.angles import wrap180, wrap360
from pipetopo.config import IdentifyConfig
from pipetopo.mapping.observe import VisitObservation

NO_PIPE = -1
LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


class Appearance(Protocol):
    """Appearance similarity between two visits' panoramas."""

    def similarity(self, i: int, j: int) -> tuple[float, float]:
        """Similarity of visits ``i`` and ``j`` and their relative rotation.

        Returns
        -------
        (score, rotation_deg)
            Score in [-1, 1]; the rotation (deg) to add to visit ``i``'s mission-frame headings
            so that its panorama lines up with visit ``j``'s.
        """
        ...


class NoAppearance:
    """The appearance model of a mission without panoramas: no evidence either way."""

    def similarity(self, i: int, j: int) -> tuple[float, float]:
        return float("nan"), float("nan")


# ---------------------------------------------------------------------------------------------
# Map state
# ---------------------------------------------------------------------------------------------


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

    @property
    def exits_deg(self) -> tuple[float, ...]:
        """Circular-mean heading of every exit (deg, [0, 360))."""
        return tuple(
            wrap360(math.degrees(math.atan2(s, c))) for c, s in zip(self.exit_cos, self.exit_sin, strict=True)
        )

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


@dataclass
class _Base:
    """The committed part of the map, shared by all hypotheses (mutable, grown by commits)."""

    cell_m: float
    nodes: dict[int, NodeState] = field(default_factory=dict)
    edges: dict[int, EdgeState] = field(default_factory=dict)
    grid: dict[tuple[int, int], set[int]] = field(default_factory=dict)
    cell_of: dict[int, tuple[int, int]] = field(default_factory=dict)
    by_exit_count: dict[int, set[int]] = field(default_factory=dict)

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return math.floor(x / self.cell_m), math.floor(y / self.cell_m)

    def put_node(self, node: NodeState) -> None:
        old = self.nodes.get(node.id)
        if old is not None:
            self.by_exit_count.get(len(old.exit_cos), set()).discard(node.id)
        self.nodes[node.id] = node
        self.by_exit_count.setdefault(len(node.exit_cos), set()).add(node.id)
        previous = self.cell_of.pop(node.id, None)
        if previous is not None:
            self.grid[previous].discard(node.id)
        if node.has_position:
            cell = self.cell(node.x, node.y)
            self.grid.setdefault(cell, set()).add(node.id)
            self.cell_of[node.id] = cell

    def near(self, x: float, y: float, radius: float) -> list[int]:
        cx, cy = self.cell(x, y)
        reach = max(0, math.ceil(radius / self.cell_m))
        found: list[int] = []
        for ix in range(cx - reach, cx + reach + 1):
            for iy in range(cy - reach, cy + reach + 1):
                ids = self.grid.get((ix, iy))
                if ids:
                    found.extend(ids)
        return found


@dataclass(frozen=True)
class Candidate:
    """One way to explain a visit, with its score terms."""

    node: int | None                 # None: a new node
    rotation_deg: float              # added to the drift-corrected headings of the visit
    log_likelihood: float
    terms: dict[str, float]
    pairs: tuple[tuple[int, int], ...]   # (observed exit, node exit) matched
    arrival_exit: int | None         # node exit the robot arrived by (index in node's exits)
    similarity: float | None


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
class _Step:
    decision: VisitDecision
    nodes: tuple[NodeState, ...]
    edges: tuple[EdgeState, ...]


@dataclass
class _Hypothesis:
    score: float
    pending: tuple[_Step, ...]
    nodes: dict[int, NodeState]      # overlay over the base
    edges: dict[int, EdgeState]
    next_node: int
    next_edge: int
    node: int                        # current node (-1 before the first visit)
    x: float
    y: float
    drift_deg: float                 # heading correction added to raw IMU headings (deg)
    drift_rate: float                # estimated drift rate, subtracted over time (deg/s)
    drift_info: float                # information (1 / variance) of the rate estimate (s²/deg²)
    time_s: float                    # capture time of the current visit (s), NaN when unknown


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


# ---------------------------------------------------------------------------------------------
# Scoring helpers
# ---------------------------------------------------------------------------------------------


def _gauss_llr(residual: float, sigma: float, spread: float) -> float:
    """log N(residual; 0, sigma) - log(1 / spread): evidence of a residual against a uniform."""
    return math.log(spread / sigma) - LOG_SQRT_2PI - 0.5 * (residual / sigma) ** 2


def _match(observed: Sequence[float], stored: Sequence[float], rotation: float,
           tolerance: float) -> list[tuple[int, int, float]]:
    """Greedy one-to-one matching of rotated observed exits to stored ones (smallest first)."""
    pairs = []
    for i, o in enumerate(observed):
        for j, s in enumerate(stored):
            r = wrap180(s - (o + rotation))
            if abs(r) <= tolerance:
                pairs.append((abs(r), i, j, r))
    pairs.sort()
    used_i: set[int] = set()
    used_j: set[int] = set()
    chosen = []
    for _, i, j, r in pairs:
        if i in used_i or j in used_j:
            continue
        used_i.add(i)
        used_j.add(j)
        chosen.append((i, j, r))
    chosen.sort()
    return chosen


def align_exits(
    observed: Sequence[float], stored: Sequence[float], prior_deg: float | None,
    prior_sigma_deg: float, config: IdentifyConfig,
) -> tuple[float, list[tuple[int, int, float]], float, float]:
    """Best rotation of the observed exits onto a node's, and the evidence of the fit.

    Parameters
    ----------
    observed, stored
        Exit headings (deg): the visit's (map frame) and the node's.
    prior_deg, prior_sigma_deg
        Expected rotation (deg) and its standard deviation, or None when the rotation is free
        (no IMU and no appearance heading).
    config
        Identification settings (``exit_sigma_deg``, ``exit_match_tolerance_deg``,
        ``exit_miss_log_likelihood``).

    Returns
    -------
    (rotation_deg, pairs, exits_llr, rotation_llr)
        ``pairs`` as (observed index, stored index, residual deg) after the rotation.
    """
    sigma = config.exit_sigma_deg
    tolerance = config.exit_match_tolerance_deg
    anchors: list[float] = []
    if prior_deg is not None:
        anchors.append(prior_deg)
        # Exit pairs near the prior give the rotation when the drift estimate is off.
        for o in observed:
            for s in stored:
                rot = wrap180(s - o)
                if abs(wrap180(rot - prior_deg)) <= 3.0 * prior_sigma_deg and abs(
                        wrap180(rot - prior_deg)) > 0.5 * tolerance:
                    anchors.append(rot)
    else:
        anchors = [wrap180(s - o) for o in observed for s in stored] or [0.0]
    best: tuple[float, list[tuple[int, int, float]], float, float] | None = None
    per_exit = math.log(config.exit_chance_spread_deg / sigma) - LOG_SQRT_2PI
    for anchor in anchors:
        pairs = _match(observed, stored, anchor, tolerance)
        rotation = anchor
        if pairs:
            # Refine: the mean residual, pulled towards the prior by its weight.
            weight_data = len(pairs) / sigma**2
            mean_residual = sum(r for _, _, r in pairs) / len(pairs)
            if prior_deg is not None:
                weight_prior = 1.0 / prior_sigma_deg**2
                shift_to_prior = wrap180(prior_deg - anchor)
                delta = (weight_data * mean_residual + weight_prior * shift_to_prior) / (
                    weight_data + weight_prior)
            else:
                delta = mean_residual
            rotation = wrap180(anchor + delta)
            pairs = _match(observed, stored, rotation, tolerance)
        unmatched = len(observed) + len(stored) - 2 * len(pairs)
        exits_llr = sum(per_exit - 0.5 * (r / sigma) ** 2 for _, _, r in pairs)
        exits_llr += unmatched * config.exit_miss_log_likelihood
        if prior_deg is not None:
            rotation_llr = _gauss_llr(wrap180(rotation - prior_deg), prior_sigma_deg,
                                      config.exit_chance_spread_deg)
        else:
            # A free rotation costs one exit's worth of evidence (one fitted parameter).
            rotation_llr = -per_exit if pairs else 0.0
        if best is None or exits_llr + rotation_llr > best[2] + best[3] + 1e-9:
            best = (rotation, pairs, exits_llr, rotation_llr)
    assert best is not None
    return best


def _nearest_exit(headings: Sequence[float], heading: float, tolerance: float) -> int | None:
    best, best_error = None, tolerance
    for k, h in enumerate(headings):
        error = abs(wrap180(h - heading))
        if error <= best_error:
            best, best_error = k, error
    return best


def _with_exit(node: NodeState, heading_deg: float) -> tuple[NodeState, int]:
    """The node with one more (undetected, so unseen) exit at ``heading_deg``, and its index."""
    radians = math.radians(heading_deg)
    grown = replace(
        node, exit_cos=(*node.exit_cos, math.cos(radians)), exit_sin=(*node.exit_sin, math.sin(radians)),
        exit_seen=(*node.exit_seen, 0), exit_pipe=(*node.exit_pipe, NO_PIPE),
    )
    return grown, len(node.exit_cos)


def _same(a: Any, b: Any) -> bool:
    """Equality of two states, NaN fields equal (an unknown position is the same unknown)."""
    if a is b:
        return True
    if a is None or b is None or type(a) is not type(b):
        return False
    for name in a.__slots__:
        x, y = getattr(a, name), getattr(b, name)
        if x != y and not (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)):
            return False
    return True


def hidden(choice: int) -> int:
    """The exit beside which a departure choice ``-2 - k`` supposes a hidden pipe (k)."""
    return -2 - choice


def _rightmost_unexplored(node: NodeState, entry_exit: int | None) -> int | None:
    """The thesis rule's choice: first unexplored exit counter-clockwise from the entry pipe."""
    exits = node.exits_deg
    if not exits:
        return None
    entry_heading = exits[entry_exit] if entry_exit is not None else 0.0
    order = sorted(range(len(exits)), key=lambda k: wrap360(exits[k] - entry_heading - 1e-9))
    for k in order:
        if node.exit_pipe[k] == NO_PIPE and k != entry_exit:
            return k
    return entry_exit


# ---------------------------------------------------------------------------------------------
# The search
# ---------------------------------------------------------------------------------------------


class _Search:
    """Beam search over visit assignments (see the module docstring)."""

    def __init__(self, observations: Sequence[VisitObservation], appearance: Appearance,
                 config: IdentifyConfig):
        self.obs = list(observations)
        self.appearance = appearance
        self.config = config
        self.base = _Base(cell_m=config.grid_cell_m)
        self.warnings: list[str] = []
        self.hypotheses_max = 1
        self.method = config.method
        self._similarity_cache: dict[tuple[int, int], tuple[float, float]] = {}

    # -- state access --------------------------------------------------------------------------

    def node(self, h: _Hypothesis, node_id: int) -> NodeState:
        found = h.nodes.get(node_id)
        return found if found is not None else self.base.nodes[node_id]

    def edge(self, h: _Hypothesis, edge_id: int) -> EdgeState:
        found = h.edges.get(edge_id)
        return found if found is not None else self.base.edges[edge_id]

    def all_node_ids(self, h: _Hypothesis) -> list[int]:
        return list(range(h.next_node))

    def map_paths(self, h: _Hypothesis, start: int, targets: set[int]) -> dict[int, float]:
        """Map path lengths (m) from ``start`` to the ``targets`` within ``path_search_m``.

        Dijkstra over the hypothesis's pipes, stopped at the cut-off or when every target is
        reached, so its cost is bounded by the map's density, not its size.
        """
        cutoff = self.config.path_search_m
        nominal = self.config.nominal_pipe_m
        found: dict[int, float] = {}
        best = {start: 0.0}
        heap = [(0.0, start)]
        remaining = set(targets)
        while heap and remaining:
            dist, node_id = heapq.heappop(heap)
            if dist > best.get(node_id, math.inf):
                continue
            if node_id in remaining:
                found[node_id] = dist
                remaining.discard(node_id)
            for k, pipe in enumerate(self.node(h, node_id).exit_pipe):
                if pipe == NO_PIPE:
                    continue
                edge = self.edge(h, pipe)
                other = edge.other_end(node_id, k)[0]
                length = edge.length_m if edge.length_m is not None else nominal
                length += edge.slack_m / max(self.config.position_sigma_per_m, 1e-9)
                candidate = dist + length
                if candidate <= cutoff and candidate < best.get(other, math.inf):
                    best[other] = candidate
                    heapq.heappush(heap, (candidate, other))
        return found

    def visit_rotation(self, h: _Hypothesis, j: int) -> float:
        """Rotation (deg) that brought visit ``j``'s raw headings into the map frame."""
        for step in h.pending:
            if step.decision.index == j:
                return step.decision.rotation_deg
        return self.committed[j].rotation_deg

    def similarity(self, i: int, node: NodeState,
                   h: _Hypothesis | None = None) -> tuple[float | None, float | None]:
        """Best appearance score of visit ``i`` against the node's latest visits, and its rotation.

        The rotation (deg) takes visit ``i``'s raw headings into the map frame (when ``h`` is
        given; else into the raw frame of the matching visit).
        """
        refs = node.visits[-self.config.appearance_references:] if self.method == "fused" else node.visits[:1]
        best: tuple[float | None, float | None] = (None, None)
        for j in refs:
            key = (i, j)
            if key not in self._similarity_cache:
                self._similarity_cache[key] = self.appearance.similarity(i, j)
            score, rotation = self._similarity_cache[key]
            if math.isnan(score):
                continue
            if best[0] is None or score > best[0]:
                best = (score, rotation + (self.visit_rotation(h, j) if h is not None else 0.0))
        return best

    # -- expansion ------------------------------------------------------------------------------

    def _context(self, h: _Hypothesis, o: VisitObservation, departure_choice: int | None = None,
                 departure_log_prior: float = 0.0) -> dict[str, Any]:
        """What the candidates of one hypothesis share: departure exit, predicted pose.

        ``departure_choice`` is the exit left by (the search branches over the exits the travel
        heading fits, or over all of them without an IMU), with its log prior; ``hidden(k)``
        stands for a second, undetected pipe beside exit k; None for an exit no visit detected.
        """
        a = self.node(h, h.node)
        c = self._drift_now(h, o)
        departure: int | None = None
        missing_departure = None
        if departure_choice is not None and departure_choice >= 0:
            departure = departure_choice
        elif departure_choice is not None:
            missing_departure = a.exits_deg[hidden(departure_choice)]
        elif o.leave_heading_deg is not None:
            # The robot left by an exit no visit of the node detected: it is unexplored.
            missing_departure = wrap360(o.leave_heading_deg + c)
        mapped = a.exit_pipe[departure] if departure is not None else NO_PIPE
        predicted: tuple[int, int] | None = None
        if mapped != NO_PIPE:
            predicted = self.edge(h, mapped).other_end(a.id, departure)  # type: ignore[arg-type]
        px = py = math.nan
        disp: tuple[float, float] | None = None
        if o.displacement_m is not None:
            cos_c, sin_c = math.cos(math.radians(c)), math.sin(math.radians(c))
            dx, dy = o.displacement_m
            disp = (cos_c * dx - sin_c * dy, sin_c * dx + cos_c * dy)
            if not math.isnan(h.x):
                px, py = h.x + disp[0], h.y + disp[1]
        if o.arrive_heading_deg is not None:
            entry_heading: float | None = o.arrive_heading_deg + 180.0 + c
        elif o.heading_deg is not None:
            entry_heading = o.heading_deg + 180.0 + c
        else:
            entry_heading = 180.0  # the visit's own frame: the body faces 0°
        exits = tuple(wrap360(e + c) for e in o.exits_deg) if o.has_imu else tuple(o.exits_deg)
        paths = {predicted[0]: 0.0} if predicted is not None else {}
        return {"a": a, "c": c, "paths": paths, "departure": departure, "disp": disp, "hypothesis": h,
                "departure_prior": departure_log_prior,
                "missing_departure": missing_departure, "mapped": mapped, "predicted": predicted,
                "px": px, "py": py, "entry_heading": entry_heading, "exits": exits}

    def _last_arrival(self, h: _Hypothesis) -> int | None:
        for step in reversed(h.pending):
            return step.decision.arrival_exit
        return None

    def _position_llr(self, o: VisitObservation, ctx: dict[str, Any], node: NodeState) -> tuple[float, float]:
        """(llr, distance) of the dead-reckoned position against the node's; (0, nan) if unknown."""
        if math.isnan(ctx["px"]) or not node.has_position:
            return 0.0, math.nan
        config = self.config
        predicted = ctx["predicted"]
        if predicted is not None and predicted[0] == node.id and ctx["mapped"] != NO_PIPE:
            # Along a mapped pipe, compare this drive with the pipe's own mean displacement:
            # local, so untouched by the slack of loops elsewhere in the map.
            edge = self.edge(ctx["hypothesis"], ctx["mapped"])
            if edge.displacement_count and ctx["disp"] is not None:
                sign = 1.0 if (edge.source == ctx["a"].id and edge.source_exit == ctx["departure"]) else -1.0
                dx = ctx["disp"][0] - sign * edge.dx_sum / edge.displacement_count
                dy = ctx["disp"][1] - sign * edge.dy_sum / edge.displacement_count
                reach = edge.length_m if edge.length_m is not None else math.hypot(dx, dy)
                sigma = config.position_sigma_m + config.position_sigma_per_m * reach
                distance = math.hypot(dx, dy)
                llr = 2.0 * math.log(config.new_node_spread_m / sigma) - 0.5 * (distance / sigma) ** 2
                return llr, distance
        # The error between the dead-reckoned pose and the node grows with the map path between
        # them (the pose is reset to each node revisited); the path the robot drove since the
        # node's last visit bounds it where the map search did not reach.
        driven = math.inf
        if o.odometry_m is not None and not math.isnan(node.odometry_m):
            driven = max(0.0, o.odometry_m - node.odometry_m)
        path = ctx["paths"].get(node.id, math.inf) + (o.distance_m or 0.0)
        reach = min(driven, path)
        if math.isinf(reach):
            reach = config.search_radius_m / max(config.position_sigma_per_m, 1e-9)
        sigma = config.position_sigma_m + config.position_sigma_per_m * reach
        distance = math.hypot(ctx["px"] - node.x, ctx["py"] - node.y)
        spread = config.new_node_spread_m
        llr = 2.0 * math.log(spread / sigma) - 0.5 * (distance / sigma) ** 2
        return llr, distance

    def _appearance_llr(self, score: float | None) -> float:
        if score is None:
            return 0.0
        config = self.config
        same_z = (score - config.appearance_same_mean) / config.appearance_same_sigma
        different_z = (score - config.appearance_different_mean) / config.appearance_different_sigma
        same = -0.5 * same_z**2 - math.log(config.appearance_same_sigma)
        different = -0.5 * different_z**2 - math.log(config.appearance_different_sigma)
        cap = config.appearance_cap
        return max(-cap, min(cap, same - different))

    def _score_known(self, h: _Hypothesis, o: VisitObservation, ctx: dict[str, Any], node: NodeState,
                     prior_log: float) -> Candidate:
        config = self.config
        terms: dict[str, float] = {"prior": prior_log + ctx.get("departure_prior", 0.0)}
        position_llr, distance = self._position_llr(o, ctx, node)
        # Branch and bound: the most every other term could add. A candidate that could not
        # come within prune_log_likelihood of a new node even so is not scored further.
        per_exit = math.log(config.exit_chance_spread_deg / config.exit_sigma_deg) - LOG_SQRT_2PI
        n_obs, n_node = len(ctx["exits"]), len(node.exit_cos)
        upper = (terms["prior"] + position_llr + config.appearance_cap + per_exit * (min(n_obs, n_node) + 1)
                 + config.exit_miss_log_likelihood * abs(n_obs - n_node) * (n_obs > 0))
        if ctx["mapped"] != NO_PIPE and (ctx["predicted"] is None or ctx["predicted"][0] != node.id):
            upper += config.violation_log_likelihood
        if upper < -config.prune_log_likelihood:
            terms["position"] = position_llr
            return Candidate(node.id, 0.0, upper, terms, (), None, None)
        score, app_rotation = self.similarity(o.index, node, h)
        if o.has_imu:
            dt = 0.0
            if o.time_s is not None and not math.isnan(node.time_s):
                dt = max(0.0, o.time_s - node.time_s)
            rate_sigma = 1.0 / math.sqrt(h.drift_info)
            prior_sigma = math.sqrt(config.heading_sigma_deg**2 + (rate_sigma * dt) ** 2
                                    + config.drift_walk_deg_per_sqrt_s**2 * dt)
            prior: float | None = 0.0
        elif ((predicted_end := ctx["predicted"]) is not None and predicted_end[0] == node.id
              and predicted_end[1] != NO_PIPE):
            # Arriving by a mapped pipe: its exit at this node is where the body came from.
            prior = wrap180(node.exits_deg[predicted_end[1]] - ctx["entry_heading"])
            prior_sigma = config.exit_match_tolerance_deg / 2.0
        elif app_rotation is not None:
            prior, prior_sigma = app_rotation, config.appearance_rotation_sigma_deg
        else:
            prior, prior_sigma = None, 360.0
        if ctx["exits"]:
            rotation, pairs, exits_llr, rotation_llr = align_exits(
                ctx["exits"], node.exits_deg, prior, prior_sigma, config)
        else:
            # No exit found at all (the geometry failed: the robot came in by one): no evidence.
            rotation, pairs, exits_llr, rotation_llr = prior or 0.0, [], 0.0, 0.0
        terms["exits"] = exits_llr
        terms["rotation"] = rotation_llr
        arrival = _nearest_exit(node.exits_deg, ctx["entry_heading"] + rotation,
                                config.exit_match_tolerance_deg)
        structure = 0.0
        mapped, predicted = ctx["mapped"], ctx["predicted"]
        if mapped != NO_PIPE:
            if predicted is None or predicted[0] != node.id:
                structure += config.violation_log_likelihood
            else:
                if predicted[1] != NO_PIPE and arrival != predicted[1]:
                    if arrival is None:
                        # No exit of the node lies where the robot came in: the mapped pipe's
                        # exit was seen merged with a neighbour or shifted (pipes 20-30° apart
                        # read as one dip). Charge the angle, as a miss, not a contradiction.
                        gap = abs(wrap180(node.exits_deg[predicted[1]] - (ctx["entry_heading"] + rotation)))
                        sigma = config.exit_match_tolerance_deg / 2.0
                        structure += max(0.5 * config.violation_log_likelihood,
                                         config.exit_miss_log_likelihood - 0.5 * (gap / sigma) ** 2)
                    else:
                        structure += config.violation_log_likelihood * 0.5
                    arrival = predicted[1]
                edge = self.edge(h, mapped)
                if o.distance_m is not None and edge.length_m is not None:
                    sigma = config.length_sigma_m + config.length_sigma_fraction * edge.length_m
                    terms["length"] = -0.5 * ((o.distance_m - edge.length_m) / sigma) ** 2
        else:
            structure += config.loop_closure_log_prior
            if arrival is None and _nearest_exit(ctx["exits"], ctx["entry_heading"],
                                                 config.exit_match_tolerance_deg) is None:
                # Not even this visit saw the pipe it arrived by (a visit that did see it is
                # already charged for the node's missing exit under "exits").
                structure += config.exit_miss_log_likelihood
            elif arrival is not None and node.exit_pipe[arrival] != NO_PIPE:
                far = self.edge(h, node.exit_pipe[arrival]).other_end(node.id, arrival)
                # Arriving by a mapped pipe is fine only when its far end is where we came from
                # and the exit we left by was not known.
                if not (ctx["departure"] is None and far[0] == h.node):
                    structure += config.violation_log_likelihood
        terms["structure"] = structure
        terms["position"] = position_llr
        if not math.isnan(distance):
            terms["distance_m"] = distance
        terms["appearance"] = self._appearance_llr(score)
        total = sum(v for k, v in terms.items() if k != "distance_m")
        return Candidate(node.id, rotation, total, terms, tuple((i, j) for i, j, _ in pairs), arrival, score)

    def _score_new(self, h: _Hypothesis, o: VisitObservation, ctx: dict[str, Any]) -> Candidate:
        config = self.config
        terms: dict[str, float] = {}
        rotation = 0.0
        if not o.has_imu and ctx["departure"] is not None:
            # The entry pipe (180° in the visit's frame) is the departure exit reversed.
            rotation = wrap180(ctx["a"].exits_deg[ctx["departure"]])
        structure = config.violation_log_likelihood if ctx["mapped"] != NO_PIPE else 0.0
        terms["structure"] = structure
        terms["prior"] = ctx.get("departure_prior", 0.0)
        structure += terms["prior"]
        exits = tuple(wrap360(e + rotation) for e in ctx["exits"])
        arrival = _nearest_exit(exits, ctx["entry_heading"] + rotation, config.exit_match_tolerance_deg)
        return Candidate(None, rotation, structure, terms, (), arrival, None)

    def _drift_now(self, h: _Hypothesis, o: VisitObservation) -> float:
        """The heading correction at this visit (deg)."""
        c = h.drift_deg
        if o.time_s is not None and not math.isnan(h.time_s):
            # The correction follows the estimated drift rate continuously (never jumps), so
            # the nodes stored just before stay consistent with the current frame.
            c -= h.drift_rate * max(0.0, o.time_s - h.time_s)
        return c

    def departure_choices(self, h: _Hypothesis, o: VisitObservation) -> list[tuple[int | None, float]]:
        """Exits the robot may have left by, with log priors (0 for the most likely).

        With an IMU: every exit within ``departure_tolerance_deg`` of the travel heading on
        leaving, by a Gaussian of ``departure_sigma_deg``; None when none fits (an undetected
        exit). Without: every exit, the thesis rule's choice favoured when so configured.
        """
        a = self.node(h, h.node)
        config = self.config
        if o.leave_heading_deg is not None:
            leave = o.leave_heading_deg + self._drift_now(h, o)
            near = [(k, abs(wrap180(e - leave))) for k, e in enumerate(a.exits_deg)]
            near = [(k, r) for k, r in near if r <= config.departure_tolerance_deg]
            if not near:
                return [(None, 0.0)]
            best = min(r for _, r in near)
            return [(k, -0.5 * ((r**2 - best**2) / config.departure_sigma_deg**2)) for k, r in near]
        if o.has_imu or o.index == 0:
            return [(None, 0.0)]
        n = len(a.exit_cos)
        if n == 0:
            return [(None, 0.0)]
        if not self.config.rightmost_prior_without_imu or n == 1:
            return [(k, -math.log(n)) for k in range(n)]
        favourite = _rightmost_unexplored(a, self._last_arrival(h))
        return [(k, math.log(0.5) if k == favourite else math.log(0.5 / (n - 1))) for k in range(n)]

    def candidates_fused(self, h: _Hypothesis, o: VisitObservation) -> list[tuple[dict[str, Any], Candidate]]:
        found: list[tuple[dict[str, Any], Candidate]] = []
        choices = self.departure_choices(h, o)
        for choice, prior in choices:
            ctx = self._context(h, o, choice, prior)
            found.extend((ctx, c) for c in self._candidates_fused(h, o, ctx))
        best = max(c.log_likelihood for _, c in found)
        if best < self.config.hidden_pipe_trigger and o.has_imu:
            # The exit left by may hide a second pipe (two pipes a few degrees apart are detected
            # as one exit), unless the mapped pipe's far end fits well.
            a = self.node(h, h.node)
            for choice, prior in choices:
                if choice is None or choice < 0 or a.exit_pipe[choice] == NO_PIPE:
                    continue
                ctx = self._context(h, o, -2 - choice, prior + self.config.hidden_pipe_log_prior)
                found.extend((ctx, c) for c in self._candidates_fused(h, o, ctx))
        return found

    def _candidates_fused(self, h: _Hypothesis, o: VisitObservation, ctx: dict[str, Any]) -> list[Candidate]:
        config = self.config
        ids: dict[int, float] = {}
        if ctx["predicted"] is not None:
            ids[ctx["predicted"][0]] = 0.0
        n_exits = len(o.exits_deg)
        if not math.isnan(ctx["px"]):
            near = self.base.near(ctx["px"], ctx["py"], config.search_radius_m)
            near.extend(k for k, v in h.nodes.items() if v.has_position)
            ranked = []
            for node_id in set(near):
                if node_id in ids or node_id == h.node:
                    # The node just left is not a loop closure: layouts have no pipe from a node
                    # to itself (a mapped exit that leads back to it is the predicted node).
                    continue
                node = self.node(h, node_id)
                if not node.has_position or (n_exits and abs(len(node.exit_cos) - n_exits) > 1):
                    continue  # a visit that found no exit at all says nothing of the count
                distance = math.hypot(ctx["px"] - node.x, ctx["py"] - node.y)
                if distance > config.search_radius_m:
                    continue
                ranked.append((distance, node_id))
            ranked.sort()
            for distance, node_id in ranked[: config.max_candidates]:
                ids[node_id] = distance
        else:
            # No dead-reckoned position (no odometry or no IMU): the exit-pattern signature is
            # the only pruning, so the cost grows with the map here.
            # A visit without exits or a position has nothing but appearance to go by, and
            # appearance must not decide alone: it is only the predicted node, or new.
            if n_exits:
                for count in (n_exits - 1, n_exits, n_exits + 1):
                    for node_id in sorted(self.base.by_exit_count.get(count, ())):
                        ids.setdefault(node_id, math.inf)
                for node_id, node in h.nodes.items():
                    if abs(len(node.exit_cos) - n_exits) <= 1:
                        ids.setdefault(node_id, math.inf)
            if ctx["predicted"] is None or ctx["predicted"][0] != h.node:
                ids.pop(h.node, None)  # the node just left is not a loop closure (as above)
        if ctx["mapped"] == NO_PIPE and ids:
            ctx["paths"] = self.map_paths(h, ctx["a"].id, set(ids))
        found = [self._score_new(h, o, ctx)]
        for node_id in sorted(ids):
            found.append(self._score_known(h, o, ctx, self.node(h, node_id), 0.0))
        return found

    def candidates_ch3(self, h: _Hypothesis, o: VisitObservation) -> list[tuple[dict[str, Any], Candidate]]:
        config = self.config
        choice = self.departure_choices(h, o)
        ctx = self._context(h, o, *max(choice, key=lambda c: c[1]))
        best: tuple[float, int] | None = None
        for node_id in self.all_node_ids(h):
            score, _ = self.similarity(o.index, self.node(h, node_id))
            if score is not None and (best is None or score > best[0]):
                best = (score, node_id)
        if best is not None and best[0] >= config.thesis_ncc_threshold:
            known = self._score_known(h, o, ctx, self.node(h, best[1]), 0.0)
            return [(ctx, replace(known, log_likelihood=1.0))]
        new = self._score_new(h, o, ctx)
        return [(ctx, replace(new, log_likelihood=0.0, similarity=best[0] if best else None))]

    def candidates_ch4(self, h: _Hypothesis, o: VisitObservation) -> list[tuple[dict[str, Any], Candidate]]:
        config = self.config
        choice = self.departure_choices(h, o)
        ctx = self._context(h, o, *max(choice, key=lambda c: c[1]))
        a: NodeState = ctx["a"]
        arriving = o.arrive_heading_deg if o.arrive_heading_deg is not None else o.heading_deg
        exits = ctx["exits"]
        for k, pipe in enumerate(a.exit_pipe):
            if pipe == NO_PIPE:
                continue
            neighbour_id, neighbour_exit = self.edge(h, pipe).other_end(a.id, k)
            neighbour = self.node(h, neighbour_id)
            stored = neighbour.exits_deg
            if len(stored) != len(exits):
                continue
            pairs = _match(exits, stored, 0.0, config.thesis_exit_tolerance_deg)
            if len(pairs) != len(stored):
                continue
            if arriving is not None and neighbour_exit != NO_PIPE:
                # |IMU_now - (IMU_neighbour->prev + 180)|: the neighbour's exit towards the
                # previous node is the reverse of how we drive into the neighbour now.
                expected = stored[neighbour_exit] + 180.0
                if abs(wrap180(arriving - expected)) > config.thesis_imu_tolerance_deg:
                    continue
            known = self._score_known(h, o, ctx, neighbour, 0.0)
            return [(ctx, replace(known, log_likelihood=1.0))]
        new = self._score_new(h, o, ctx)
        return [(ctx, replace(new, log_likelihood=0.0))]

    # -- applying a decision ------------------------------------------------------------------

    def apply(self, h: _Hypothesis, o: VisitObservation, ctx: dict[str, Any] | None, cand: Candidate,
              alternatives: list[dict[str, Any]]) -> _Hypothesis:
        config = self.config
        nodes = dict(h.nodes)
        edges = dict(h.edges)
        next_node, next_edge = h.next_node, h.next_edge
        drift = ctx["c"] if ctx is not None else 0.0
        drift_rate, drift_info = h.drift_rate, h.drift_info
        imu = o.has_imu
        base_rotation = drift if imu else 0.0
        rotation_total = base_rotation + cand.rotation_deg
        exits = tuple(wrap360(e + rotation_total) for e in o.exits_deg)
        odometry = o.odometry_m if o.odometry_m is not None else math.nan
        time_s = o.time_s if o.time_s is not None else math.nan
        changed_nodes: dict[int, NodeState] = {}
        changed_edges: dict[int, EdgeState] = {}
        if ctx is None:  # first visit: the origin of the map
            px, py = 0.0, 0.0
        else:
            px, py = ctx["px"], ctx["py"]
        if cand.node is None:
            node = NodeState(
                id=next_node,
                exit_cos=tuple(math.cos(math.radians(e)) for e in exits),
                exit_sin=tuple(math.sin(math.radians(e)) for e in exits),
                exit_seen=tuple(1 for _ in exits), exit_pipe=tuple(NO_PIPE for _ in exits),
                x=px, y=py, odometry_m=odometry, time_s=time_s, visits=(o.index,),
            )
            next_node += 1
            arrival = cand.arrival_exit
            x, y = px, py
            exit_of = tuple(range(len(exits)))
        else:
            old = self.node(h, cand.node)
            cos_l, sin_l = list(old.exit_cos), list(old.exit_sin)
            seen, pipes = list(old.exit_seen), list(old.exit_pipe)
            assigned: dict[int, int] = {}
            for i, j in cand.pairs:
                cos_l[j] += math.cos(math.radians(exits[i]))
                sin_l[j] += math.sin(math.radians(exits[i]))
                seen[j] += 1
                assigned[i] = j
            for i, e in enumerate(exits):
                if i not in assigned:
                    assigned[i] = len(cos_l)
                    cos_l.append(math.cos(math.radians(e)))
                    sin_l.append(math.sin(math.radians(e)))
                    seen.append(1)
                    pipes.append(NO_PIPE)
            # The pose is reset to the node: the map is the reference, and the error of the next
            # prediction then grows with the map path from here.
            x, y = (old.x, old.y) if old.has_position else (px, py)
            if imu and cand.pairs and o.time_s is not None and not math.isnan(old.time_s):
                # The alignment rotation measures the drift left uncorrected since the node's
                # last visit: rotation = -(rate error) * dt. Update the rate by least squares.
                dt = o.time_s - old.time_s
                if dt > 0.0:
                    weight = dt**2 / (config.heading_sigma_deg**2 + config.drift_walk_deg_per_sqrt_s**2 * dt)
                    drift_info += weight
                    drift_rate += weight * (-cand.rotation_deg / dt) / drift_info
            node = replace(old, exit_cos=tuple(cos_l), exit_sin=tuple(sin_l), exit_seen=tuple(seen),
                           exit_pipe=tuple(pipes), odometry_m=odometry, time_s=time_s,
                           visits=(*old.visits, o.index))
            arrival = cand.arrival_exit
            exit_of = tuple(assigned[i] for i in range(len(exits)))
        edge_id: int | None = None
        departure = ctx["departure"] if ctx is not None else None
        if ctx is not None and arrival is None:
            arrival = _nearest_exit(node.exits_deg, ctx["entry_heading"] + cand.rotation_deg,
                                    config.exit_match_tolerance_deg)
            if arrival is None:
                # The pipe the robot arrived by was not detected: it is an exit all the same.
                node, arrival = _with_exit(node, ctx["entry_heading"] + cand.rotation_deg)
        if ctx is not None:
            a = nodes.get(h.node) or self.base.nodes[h.node]
            if a.id == node.id:
                a = node
            if ctx["missing_departure"] is not None:
                a, departure = _with_exit(a, ctx["missing_departure"])
                if a.id == node.id:
                    node = a
            mapped = ctx["mapped"]
            dist = o.distance_m
            disp = None
            if o.displacement_m is not None:
                cos_c, sin_c = math.cos(math.radians(base_rotation)), math.sin(math.radians(base_rotation))
                dx, dy = o.displacement_m
                disp = (cos_c * dx - sin_c * dy, sin_c * dx + cos_c * dy)
            traversed: EdgeState | None = None
            forward = True
            if mapped != NO_PIPE and ctx["predicted"] is not None and ctx["predicted"][0] == node.id:
                traversed = self.edge(h, mapped)
            elif departure is None and arrival is not None and node.exit_pipe[arrival] != NO_PIPE:
                candidate_edge = self.edge(h, node.exit_pipe[arrival])
                if candidate_edge.other_end(node.id, arrival)[0] == a.id:
                    traversed = candidate_edge
            if traversed is not None:
                forward = traversed.source == a.id and (
                    traversed.source_exit == departure or departure is None or traversed.target != a.id)
                sign = 1.0 if forward else -1.0
                traversed = replace(
                    traversed,
                    length_sum=traversed.length_sum + (dist or 0.0),
                    length_count=traversed.length_count + (dist is not None),
                    dx_sum=traversed.dx_sum + (sign * disp[0] if disp else 0.0),
                    dy_sum=traversed.dy_sum + (sign * disp[1] if disp else 0.0),
                    displacement_count=traversed.displacement_count + (disp is not None),
                    traversals=traversed.traversals + 1,
                )
                edges[traversed.id] = changed_edges[traversed.id] = traversed
                edge_id = traversed.id
            else:
                source_free = departure is not None and a.exit_pipe[departure] == NO_PIPE
                target_free = arrival is not None and node.exit_pipe[arrival] == NO_PIPE
                source_exit = departure if source_free else NO_PIPE
                target_exit = arrival if target_free else NO_PIPE
                if a.id == node.id and source_exit == target_exit:
                    target_exit = NO_PIPE
                slack = 0.0
                if cand.node is not None and not math.isnan(px) and node.has_position:
                    slack = math.hypot(px - node.x, py - node.y)
                leave = math.nan if o.leave_heading_deg is None else o.leave_heading_deg + base_rotation
                arrive = math.nan if o.arrive_heading_deg is None else o.arrive_heading_deg + base_rotation
                new_edge = EdgeState(
                    id=next_edge, source=a.id, target=node.id, source_exit=source_exit,
                    target_exit=target_exit, length_sum=dist or 0.0, length_count=int(dist is not None),
                    dx_sum=disp[0] if disp else 0.0, dy_sum=disp[1] if disp else 0.0,
                    displacement_count=int(disp is not None), leave_heading_deg=leave,
                    arrive_heading_deg=arrive, traversals=1, slack_m=slack,
                )
                next_edge += 1
                edges[new_edge.id] = changed_edges[new_edge.id] = new_edge
                edge_id = new_edge.id
                if source_exit != NO_PIPE:
                    pipes_a = list(a.exit_pipe)
                    pipes_a[source_exit] = new_edge.id
                    a = replace(a, exit_pipe=tuple(pipes_a))
                    if a.id == node.id:
                        node = a
                if target_exit != NO_PIPE:
                    pipes_n = list(node.exit_pipe)
                    pipes_n[target_exit] = new_edge.id
                    node = replace(node, exit_pipe=tuple(pipes_n))
                    if a.id == node.id:
                        a = node
            if a.id != node.id:
                nodes[a.id] = changed_nodes[a.id] = a
        nodes[node.id] = changed_nodes[node.id] = node
        heading = o.heading_deg + rotation_total if o.heading_deg is not None else (
            rotation_total if ctx is not None else 0.0)
        decision = VisitDecision(
            visit=o.visit, index=o.index, node=node.id, decision="new" if cand.node is None else "known",
            similarity=cand.similarity, rotation_deg=rotation_total, drift_deg=drift,
            heading_deg=heading if (o.heading_deg is not None) else None,
            exits_deg=exits, departure_exit=departure, arrival_exit=arrival, exit_of=exit_of, edge=edge_id,
            log_likelihood=cand.log_likelihood,
            evidence={"terms": dict(cand.terms), "alternatives": alternatives},
        )
        step = _Step(decision, tuple(changed_nodes.values()), tuple(changed_edges.values()))
        return _Hypothesis(
            score=h.score + cand.log_likelihood, pending=(*h.pending, step), nodes=nodes, edges=edges,
            next_node=next_node, next_edge=next_edge, node=node.id, x=x, y=y, drift_deg=drift,
            drift_rate=drift_rate, drift_info=drift_info, time_s=time_s,
        )

    # -- committing -----------------------------------------------------------------------------

    def commit_oldest(self, hypotheses: list[_Hypothesis]) -> list[_Hypothesis]:
        """Fix the oldest pending decision of the best hypothesis; drop those that disagree."""
        best = hypotheses[0]
        step = best.pending[0]
        def key(d: VisitDecision) -> tuple[int, str, int | None]:
            return d.node, d.decision, d.edge

        kept = [h for h in hypotheses if key(h.pending[0].decision) == key(step.decision)]
        for node in step.nodes:
            self.base.put_node(node)
        for edge in step.edges:
            self.base.edges[edge.id] = edge
        for h in kept:
            h.pending = h.pending[1:]
            for node in step.nodes:
                if _same(h.nodes.get(node.id), self.base.nodes[node.id]):
                    del h.nodes[node.id]
            for edge in step.edges:
                if _same(h.edges.get(edge.id), self.base.edges[edge.id]):
                    del h.edges[edge.id]
        self.committed.append(step.decision)
        return kept

    # -- the loop -------------------------------------------------------------------------------

    def run(self) -> Identification:
        config = self.config
        self.committed: list[VisitDecision] = []
        method = self.method
        beam = config.beam_width if method == "fused" else 1
        depth = config.commit_depth if method == "fused" else 0
        if not self.obs:
            raise ValueError("identification needs at least one visit")
        if not self.obs[0].has_imu:
            self.warnings.append("no IMU heading: exits are aligned by appearance and exit pattern only")
        if self.obs[0].odometry_m is None and len(self.obs) > 1:
            self.warnings.append("no odometry: no pipe lengths and no dead-reckoned positions")
        start = _Hypothesis(0.0, (), {}, {}, 0, 0, -1, 0.0, 0.0, 0.0, 0.0,
                            1.0 / config.drift_rate_deg_per_s**2, math.nan)
        first = self._score_new(start, self.obs[0], {"mapped": NO_PIPE, "departure": None, "a": None,
                                                      "exits": self.obs[0].exits_deg, "entry_heading": 180.0
                                                      if self.obs[0].heading_deg is None else
                                                      self.obs[0].heading_deg + 180.0})
        hypotheses = [self.apply(start, self.obs[0], None, first, [])]
        if not self.obs[0].displacement_m and self.obs[0].odometry_m is None:
            pass
        generate = {"fused": self.candidates_fused, "thesis-ch3": self.candidates_ch3,
                    "thesis-ch4": self.candidates_ch4}[method]
        for o in self.obs[1:]:
            expansions: list[tuple[float, int, int, Candidate, dict[str, Any], list[dict[str, Any]]]] = []
            for hi, h in enumerate(hypotheses):
                pairs = generate(h, o)
                pairs.sort(key=lambda p: -p[1].log_likelihood)
                summary = [{"node": c.node, "departure_exit": x["departure"],
                            "log_likelihood": c.log_likelihood, "terms": dict(c.terms)}
                           for x, c in pairs[:4]]
                for ci, (ctx, cand) in enumerate(pairs):
                    expansions.append((-(h.score + cand.log_likelihood), hi, ci, cand, ctx, summary))
            expansions.sort(key=lambda e: (e[0], e[1], e[2]))
            best_score = -expansions[0][0]
            chosen = [e for e in expansions if -e[0] >= best_score - config.prune_log_likelihood][:beam]
            hypotheses = [self.apply(hypotheses[hi], o, ctx, cand, summary)
                          for _, hi, _, cand, ctx, summary in chosen]
            self.hypotheses_max = max(self.hypotheses_max, len(hypotheses))
            while len(hypotheses[0].pending) > depth:
                hypotheses = self.commit_oldest(hypotheses)
        while hypotheses[0].pending:
            hypotheses = self.commit_oldest(hypotheses)
        best = hypotheses[0]
        nodes = tuple(self.base.nodes[k] for k in sorted(self.base.nodes))
        edges = tuple(self.base.edges[k] for k in sorted(self.base.edges))
        return Identification(method, tuple(self.committed), nodes, edges, best.score, self.hypotheses_max,
                              tuple(self.warnings))


def _robust_spread(values: Sequence[float], floor: float) -> tuple[float, float]:
    """Median and standard deviation from the median absolute deviation (at least ``floor``)."""
    array = np.asarray(values, dtype=np.float64)
    median = float(np.median(array))
    return median, max(floor, 1.4826 * float(np.median(np.abs(array - median))))


def calibrate_appearance(identification: Identification, observations: Sequence[VisitObservation],
                         appearance: Appearance, config: IdentifyConfig) -> IdentifyConfig | None:
    """The appearance model measured on a mission's own visits, from a first identification.

    Same junction: the similarity of every revisit found (``VisitDecision.similarity``, the best
    of the node's latest visits, as candidates are scored). Different junctions: each visit
    against the two junctions of its exit count (+-1) seen most recently before it other than
    its own, scored the same way. Medians and MAD spreads are robust to the few decisions the
    first run got wrong.

    Returns
    -------
    IdentifyConfig or None
        ``config`` with the four appearance figures replaced, or None with too few samples.
    """
    decisions = identification.decisions
    same = [d.similarity for d in decisions
            if d.decision == "known" and d.similarity is not None and math.isfinite(d.similarity)]
    visits_of: dict[int, list[int]] = {}
    different: list[float] = []
    for d, o in zip(decisions, observations, strict=True):
        # A junction's exit count is the one its first visit saw.
        others = sorted((visits[-1], node) for node, visits in visits_of.items()
                        if node != d.node
                        and abs(len(observations[visits[0]].exits_deg) - len(o.exits_deg)) <= 1)
        for _, node in others[-2:]:
            scores = [appearance.similarity(d.index, j)[0]
                      for j in visits_of[node][-config.appearance_references:]]
            scores = [s for s in scores if math.isfinite(s)]
            if scores:
                different.append(max(scores))
        visits_of.setdefault(d.node, []).append(d.index)
    needed = config.appearance_calibration_min_samples
    if len(same) < needed or len(different) < 2 * needed:
        return None
    same_mean, same_sigma = _robust_spread(same, config.appearance_sigma_min)
    different_mean, different_sigma = _robust_spread(different, config.appearance_sigma_min)
    if same_mean - different_mean < 0.5 * max(same_sigma, different_sigma):
        # Revisits that look no more alike than different junctions: either the mission's
        # junctions are all alike or the first pass merged wrongly; keep the configured model.
        return None
    return replace(config, appearance_same_mean=same_mean, appearance_same_sigma=same_sigma,
                   appearance_different_mean=different_mean, appearance_different_sigma=different_sigma)


def run(observations: Sequence[VisitObservation], config: IdentifyConfig,
        appearance: Appearance | None = None) -> Identification:
    """Identify every visit of a mission.

    Parameters
    ----------
    observations
        One per visit, in visit order (``index`` 0, 1, ...).
    config
        The ``identify`` section of the configuration.
    appearance
        Panorama similarity between visits; None for no appearance evidence.

    Returns
    -------
    Identification
        The decision of every visit with its evidence, and the map state.

    Raises
    ------
    ValueError
        If there are no observations or they are not in index order.
    """
    for k, o in enumerate(observations):
        if o.index != k:
            raise ValueError(f"observation {k} has index {o.index}: observations must be in visit order")
        if any(not math.isfinite(e) for e in o.exits_deg):
            raise ValueError(f"visit {o.visit}: exit headings must be finite")
    appearance = appearance or NoAppearance()
    result = _Search(observations, appearance, config).run()
    if config.method != "fused" or not config.appearance_calibration:
        return result
    calibrated = calibrate_appearance(result, observations, appearance, config)
    if calibrated is None:
        return result
    # Offline, the whole mission is known: identify again with the appearance it has.
    again = _Search(observations, appearance, calibrated).run()
    note = (f"appearance calibrated on this mission: same junction "
            f"{calibrated.appearance_same_mean:.3f} +- {calibrated.appearance_same_sigma:.3f}, different "
            f"{calibrated.appearance_different_mean:.3f} +- {calibrated.appearance_different_sigma:.3f}")
    return replace(again, notes=(*again.notes, note))
