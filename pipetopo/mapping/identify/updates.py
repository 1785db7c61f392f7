"""Map updates: a hypothesis and the chosen explanation of a visit in, the next hypothesis out.

Pure: :func:`apply` reads the committed map and the hypothesis and builds new records (the node
visited, the node left, the pipe driven, the pose and the drift estimate); nothing it is given is
changed, so hypotheses that share a parent stay independent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from pipetopo.angles import wrap360
from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.committed import CommittedMap, edge_of, links_without, node_of
from pipetopo.mapping.identify.evidence import nearest_exit, rotate
from pipetopo.mapping.identify.paths import map_paths
from pipetopo.mapping.identify.posegraph import correct_loop
from pipetopo.mapping.identify.scoring import MERGED_ARRIVAL
from pipetopo.mapping.identify.state import (
    NO_PIPE,
    Candidate,
    Context,
    EdgeState,
    Hypothesis,
    NodeState,
    Step,
    VisitDecision,
)
from pipetopo.mapping.observe import VisitObservation

__all__ = ["apply", "with_exit"]


def with_exit(node: NodeState, heading_deg: float) -> tuple[NodeState, int]:
    """The node with one more (undetected, so unseen) exit at ``heading_deg``, and its index."""
    radians = math.radians(heading_deg)
    grown = NodeState(
        node.id,
        (*node.exit_cos, math.cos(radians)),
        (*node.exit_sin, math.sin(radians)),
        (*node.exit_seen, 0),
        (*node.exit_pipe, NO_PIPE),
        node.x,
        node.y,
        node.odometry_m,
        node.time_s,
        node.visits,
    )
    return grown, len(node.exit_cos)


@dataclass(frozen=True, slots=True)
class _Visited:
    """The node a visit is assigned to, after the visit, and what the visit changed of the pose."""

    node: NodeState
    x: float
    y: float
    exit_of: tuple[int, ...]
    drift_rate: float
    drift_info: float


def _new_node(
    node_id: int,
    exits: tuple[float, ...],
    px: float,
    py: float,
    odometry: float,
    time_s: float,
    index: int,
    h: Hypothesis,
) -> _Visited:
    node = NodeState(
        id=node_id,
        exit_cos=tuple(math.cos(math.radians(e)) for e in exits),
        exit_sin=tuple(math.sin(math.radians(e)) for e in exits),
        exit_seen=tuple(1 for _ in exits),
        exit_pipe=tuple(NO_PIPE for _ in exits),
        x=px,
        y=py,
        odometry_m=odometry,
        time_s=time_s,
        visits=(index,),
    )
    return _Visited(node, px, py, tuple(range(len(exits))), h.drift_rate, h.drift_info)


def _revisit(
    old: NodeState,
    cand: Candidate,
    exits: tuple[float, ...],
    px: float,
    py: float,
    odometry: float,
    time_s: float,
    o: VisitObservation,
    h: Hypothesis,
    config: IdentifyConfig,
) -> _Visited:
    """A known node with this visit's exits merged in, and the drift rate updated."""
    drift_rate, drift_info = h.drift_rate, h.drift_info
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
    if o.has_imu and cand.pairs and o.time_s is not None and not math.isnan(old.time_s):
        # The alignment rotation measures the drift left uncorrected since the node's
        # last visit: rotation = -(rate error) * dt. Update the rate by least squares.
        dt = o.time_s - old.time_s
        if dt > 0.0:
            weight = dt**2 / (config.heading_sigma_deg**2 + config.drift_walk_deg_per_sqrt_s**2 * dt)
            drift_info += weight
            drift_rate += weight * (-cand.rotation_deg / dt) / drift_info
    node = NodeState(
        id=old.id,
        exit_cos=tuple(cos_l),
        exit_sin=tuple(sin_l),
        exit_seen=tuple(seen),
        exit_pipe=tuple(pipes),
        x=old.x,
        y=old.y,
        odometry_m=odometry,
        time_s=time_s,
        visits=(*old.visits, o.index),
    )
    return _Visited(node, x, y, tuple(assigned[i] for i in range(len(exits))), drift_rate, drift_info)


def _traverse(
    edge: EdgeState, a: NodeState, departure: int | None, dist: float | None, disp: tuple[float, float] | None
) -> EdgeState:
    """A mapped pipe driven once more: its length and displacement sums updated."""
    forward = edge.source == a.id and (
        edge.source_exit == departure or departure is None or edge.target != a.id
    )
    sign = 1.0 if forward else -1.0
    return EdgeState(
        edge.id,
        edge.source,
        edge.target,
        edge.source_exit,
        edge.target_exit,
        edge.length_sum + (dist or 0.0),
        edge.length_count + (dist is not None),
        edge.dx_sum + (sign * disp[0] if disp else 0.0),
        edge.dy_sum + (sign * disp[1] if disp else 0.0),
        edge.displacement_count + (disp is not None),
        edge.leave_heading_deg,
        edge.arrive_heading_deg,
        edge.traversals + 1,
        edge.slack_m,
    )


def _tied(node: NodeState, exit_index: int, edge_id: int) -> NodeState:
    """The node with exit ``exit_index`` tied to pipe ``edge_id``."""
    pipes = list(node.exit_pipe)
    pipes[exit_index] = edge_id
    return node.with_same_exits(tuple(pipes), node.x, node.y)


def _new_pipe(
    edge_id: int,
    a: NodeState,
    node: NodeState,
    departure: int | None,
    arrival: int | None,
    o: VisitObservation,
    ctx: Context,
    cand: Candidate,
    base_rotation: float,
    disp: tuple[float, float] | None,
) -> tuple[EdgeState, NodeState, NodeState]:
    """A pipe first driven, tied to the free exits at its ends: (pipe, node left, node reached)."""
    source_free = departure is not None and a.exit_pipe[departure] == NO_PIPE
    target_free = arrival is not None and node.exit_pipe[arrival] == NO_PIPE
    source_exit = departure if source_free else NO_PIPE
    target_exit = arrival if target_free else NO_PIPE
    if a.id == node.id and source_exit == target_exit:
        target_exit = NO_PIPE
    slack = 0.0
    if cand.node is not None and not math.isnan(ctx.px) and node.has_position:
        slack = math.hypot(ctx.px - node.x, ctx.py - node.y)
    leave = math.nan if o.leave_heading_deg is None else o.leave_heading_deg + base_rotation
    arrive = math.nan if o.arrive_heading_deg is None else o.arrive_heading_deg + base_rotation
    dist = o.distance_m
    edge = EdgeState(
        id=edge_id,
        source=a.id,
        target=node.id,
        source_exit=source_exit,
        target_exit=target_exit,
        length_sum=dist or 0.0,
        length_count=int(dist is not None),
        dx_sum=disp[0] if disp else 0.0,
        dy_sum=disp[1] if disp else 0.0,
        displacement_count=int(disp is not None),
        leave_heading_deg=leave,
        arrive_heading_deg=arrive,
        traversals=1,
        slack_m=slack,
    )
    if source_exit != NO_PIPE:
        a = _tied(a, source_exit, edge.id)
        if a.id == node.id:
            node = a
    if target_exit != NO_PIPE:
        node = _tied(node, target_exit, edge.id)
        if a.id == node.id:
            a = node
    return edge, a, node


@dataclass(frozen=True, slots=True)
class _Drive:
    """What the drive to a visit changed: the two nodes, the pipe, the exits at its ends."""

    a: NodeState
    node: NodeState
    edge: EdgeState
    departure: int | None
    arrival: int | None
    created: bool  # the pipe is new (takes the next edge id)


def _drive(
    base: CommittedMap,
    h: Hypothesis,
    o: VisitObservation,
    ctx: Context,
    cand: Candidate,
    node: NodeState,
    next_edge: int,
    base_rotation: float,
    config: IdentifyConfig,
) -> _Drive:
    """The pipe driven from the node left to ``node``: an existing one traversed, or a new one."""
    departure = ctx.departure
    arrival = cand.arrival_exit
    if arrival == MERGED_ARRIVAL:
        # Arrived by a second pipe hidden beside a mapped exit (scoring's merged arrival).
        node, arrival = with_exit(node, ctx.entry_heading + cand.rotation_deg)
    elif arrival is None:
        arrival = nearest_exit(
            node.exits_deg, ctx.entry_heading + cand.rotation_deg, config.exit_match_tolerance_deg
        )
        if arrival is None:
            # The pipe the robot arrived by was not detected: it is an exit all the same.
            node, arrival = with_exit(node, ctx.entry_heading + cand.rotation_deg)
    a = node_of(base, h, h.node)
    if a.id == node.id:
        a = node
    if ctx.missing_departure is not None:
        a, departure = with_exit(a, ctx.missing_departure)
        if a.id == node.id:
            node = a
    disp = None if o.displacement_m is None else rotate(o.displacement_m, base_rotation)
    traversed: EdgeState | None = None
    if ctx.mapped != NO_PIPE and ctx.predicted is not None and ctx.predicted[0] == node.id:
        traversed = edge_of(base, h, ctx.mapped)
    elif departure is None and arrival is not None and node.exit_pipe[arrival] != NO_PIPE:
        candidate_edge = edge_of(base, h, node.exit_pipe[arrival])
        if candidate_edge.other_end(node.id, arrival)[0] == a.id:
            traversed = candidate_edge
    if traversed is not None:
        driven = _traverse(traversed, a, departure, o.distance_m, disp)
        return _Drive(a, node, driven, departure, arrival, False)
    edge, a, node = _new_pipe(next_edge, a, node, departure, arrival, o, ctx, cand, base_rotation, disp)
    return _Drive(a, node, edge, departure, arrival, True)


def _loop_path(
    base: CommittedMap, h: Hypothesis, ctx: Context, node_id: int, config: IdentifyConfig
) -> float:
    """Map path (m) from the node left to ``node_id`` within ``path_search_m``, inf beyond: the
    candidate search's when it reached the node, else searched out to ``path_search_m`` (the
    candidates' search stops where no longer path changes a score, a loop's length still does)."""
    found = ctx.paths.get(node_id)
    if found is not None or not ctx.paths_short:
        return math.inf if found is None else found
    assert ctx.a is not None
    full = map_paths(
        base,
        h,
        ctx.a.id,
        {node_id},
        config.path_search_m,
        config.path_search_unknown_length_m,
        config.position_sigma_per_m,
    )
    return full.get(node_id, math.inf)


def apply(
    base: CommittedMap,
    h: Hypothesis,
    o: VisitObservation,
    ctx: Context | None,
    cand: Candidate,
    alternatives: list[dict[str, Any]],
    config: IdentifyConfig,
    correct_loops: bool = False,
) -> Hypothesis:
    """The hypothesis after visit ``o`` is explained by ``cand`` (``ctx`` None: the first visit).

    ``alternatives`` are the best other candidates, kept in the decision's evidence;
    ``correct_loops``: a loop closure re-solves the positions around it (:mod:`.posegraph`).
    """
    walk = config.drift_rate_walk_deg_per_s_sqrt_s
    if walk > 0.0 and o.time_s is not None and not math.isnan(h.time_s) and o.time_s > h.time_s:
        # The drift rate itself wanders (temperature, a gyro's bias instability): its estimate
        # forgets, so revisits late in a long mission still correct a rate set early.
        h = replace(h, drift_info=1.0 / (1.0 / h.drift_info + walk**2 * (o.time_s - h.time_s)))
    nodes = dict(h.nodes)
    edges = dict(h.edges)
    next_node, next_edge = h.next_node, h.next_edge
    drift = ctx.drift_deg if ctx is not None else 0.0
    base_rotation = drift if o.has_imu else 0.0
    rotation_total = base_rotation + cand.rotation_deg
    exits = tuple(wrap360(e + rotation_total) for e in o.exits_deg)
    odometry = o.odometry_m if o.odometry_m is not None else math.nan
    time_s = o.time_s if o.time_s is not None else math.nan
    px, py = (0.0, 0.0) if ctx is None else (ctx.px, ctx.py)
    if cand.node is None:
        visited = _new_node(next_node, exits, px, py, odometry, time_s, o.index, h)
        next_node += 1
    else:
        visited = _revisit(node_of(base, h, cand.node), cand, exits, px, py, odometry, time_s, o, h, config)
    node = visited.node
    changed_nodes: dict[int, NodeState] = {}
    changed_edges: dict[int, EdgeState] = {}
    edge_id: int | None = None
    departure, arrival = None, cand.arrival_exit
    if ctx is not None:
        drive = _drive(base, h, o, ctx, cand, node, next_edge, base_rotation, config)
        node, departure, arrival, edge_id = drive.node, drive.departure, drive.arrival, drive.edge.id
        if drive.created:
            next_edge += 1
        edges[edge_id] = changed_edges[edge_id] = drive.edge
        if drive.a.id != node.id:
            nodes[drive.a.id] = changed_nodes[drive.a.id] = drive.a
    nodes[node.id] = changed_nodes[node.id] = node
    x, y = visited.x, visited.y
    if ctx is not None and cand.node is not None and drive.created and correct_loops:
        # A loop closed: spread its dead-reckoning error over the loop's pipes.
        loop_m = _loop_path(base, h, ctx, cand.node, config) + (o.distance_m or 0.0)
        corrected = correct_loop(base, h, nodes, edges, drive.edge, loop_m, config)
        for moved in (corrected.nodes, corrected.edges):
            for record in moved.values():
                target = (nodes, changed_nodes) if isinstance(record, NodeState) else (edges, changed_edges)
                target[0][record.id] = target[1][record.id] = record
        node = nodes[node.id]
        x, y = (node.x, node.y) if node.has_position else (x, y)
    heading = (
        o.heading_deg + rotation_total
        if o.heading_deg is not None
        else (rotation_total if ctx is not None else 0.0)
    )
    decision = VisitDecision(
        visit=o.visit,
        index=o.index,
        node=node.id,
        decision="new" if cand.node is None else "known",
        similarity=cand.similarity,
        rotation_deg=rotation_total,
        drift_deg=drift,
        heading_deg=heading if (o.heading_deg is not None) else None,
        exits_deg=exits,
        departure_exit=departure,
        arrival_exit=arrival,
        exit_of=visited.exit_of,
        edge=edge_id,
        log_likelihood=cand.log_likelihood,
        evidence={"terms": dict(cand.terms), "alternatives": alternatives},
    )
    step = Step(decision, tuple(changed_nodes.values()), tuple(changed_edges.values()))
    return Hypothesis(
        score=h.score + cand.log_likelihood,
        pending=(*h.pending, step),
        nodes=nodes,
        edges=edges,
        next_node=next_node,
        next_edge=next_edge,
        node=node.id,
        x=x,
        y=y,
        drift_deg=drift,
        drift_rate=visited.drift_rate,
        drift_info=visited.drift_info,
        time_s=time_s,
        links=links_without(h.links, changed_nodes.values(), changed_edges.values()),
    )
