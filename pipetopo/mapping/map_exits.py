"""A node's exits judged at the map: from all its visits' detections and the pipes driven. Pure.

Identification keeps, per node, the exits its visits detected (each visit's detections paired
with the node's, unmatched ones added) and ties an exit to the pipe the robot first drove
through it. That misses what the map as a whole knows:

* Two pipes a few tens of degrees apart may read as one dark dip in every panorama. The robot
  then drives both through the one exit: the second pipe finds the exit taken and stays untied.
  Here the exits come from the pipes first: every end of every pipe at the node is placed at
  the heading the robot drove it at (the odometry-weighted travel heading on leaving, or the
  reverse of that on arriving, averaged over its traversals; without an IMU, the heading of
  the exit identification tied it to), and ends closer than ``map.split_min_separation_deg``
  are one exit when they may be one pipe mapped twice: pipes joining the same two nodes, or
  pipes of one length (within three standard deviations of identification's length model)
  arriving at their far nodes from one direction (within ``map.pipe_exit_tolerance_deg``), as
  a far node mapped twice gives. Other pipes are different pipes however close they leave:
  on rendered KY4, 13 of 814 rightly identified junctions have two pipes 0-10° apart, both
  driven (docs/exits_large.md). Each such driven exit goes through the
  detected exit identification tied it to, else the nearest detected exit within
  ``map.pipe_exit_tolerance_deg``; where one detected exit is the only one's, its heading is
  the detections' (the pipe's dark far end places it best); where several driven exits go
  through one detected exit (a merged pair) or none, each is where it was driven.
* A detection never driven is a pipe the mission did not explore, or a wall mark (a stain or
  a shadow) that looked like one at some visit. Its **confidence** is the mean, over the
  node's visits that reported exits (weighted by each burst's weight), of the detection's own
  confidence at the visits that paired a detection with it and 0 at those that did not: a mark
  seen once at one of four visits with detection confidence 0.6 scores 0.15; a pipe mouth seen
  at every visit keeps its detector's confidence. A driven exit has confidence 1: a pipe was
  driven through it. Undriven exits at or above ``map.exit_min_confidence`` are the map's
  **unexplored exits**, and count as exits of the node (``exits_deg``, its kind) unless the
  mission is taken to have driven every pipe it could (``map.explored``: ``all``, or ``auto``
  and the route ended where it began, as exploring routes do): then an undriven detection is
  a wall mark or a pipe the robot could not enter, listed but not counted. A dead end visited
  once shows why: one panorama, a stain on it read at confidence 0.84 (benchmarks.map_exits),
  and nothing but the route to say that no pipe leaves there. Undriven detections that do not
  count are kept as the node's uncounted exits; an undriven detection within
  ``map.pipe_exit_tolerance_deg`` of a driven exit is the merged image of pipes already
  counted and never counts.

Headings are degrees counter-clockwise in the map frame (the mission frame, drift-corrected),
in [0, 360).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipetopo.angles import circular_mean_deg, wrap180, wrap360
from pipetopo.mapping.identify import NO_PIPE, EdgeState, NodeState, VisitDecision
from pipetopo.mapping.observe import VisitObservation

__all__ = ["JudgedExit", "PipeEnd", "driven_headings", "judge_node_exits", "pipe_ends"]


@dataclass(frozen=True)
class JudgedExit:
    """One exit of a node as the map judges it.

    Attributes
    ----------
    heading_deg
        Direction of the pipe leaving the node (deg, map frame, [0, 360)).
    edge
        Id of the pipe driven through it (identification's edge id), or None.
    seen
        How many visits detected it (0: driven but never detected).
    confidence
        0..1, see the module docstring (1 for a driven exit).
    driven
        Whether a pipe was driven through it.
    counted
        Whether it counts as an exit of the node (driven, or, in a mission not taken to have
        explored everything, confident enough and not the merged image of driven pipes).
    unexplored
        Whether it is one of the map's unexplored exits (undriven, confident enough, not the
        merged image of driven pipes).
    """

    heading_deg: float
    edge: int | None
    seen: int
    confidence: float
    driven: bool
    counted: bool
    unexplored: bool = False


@dataclass(frozen=True)
class PipeEnd:
    """One end of a pipe at a node.

    Attributes
    ----------
    edge
        Identification's edge id.
    node
        Node id at this end.
    exit_index
        The node exit identification tied it to, or ``NO_PIPE``.
    driven_deg
        Circular mean of the headings the robot drove it at, leaving the node (deg, map
        frame), or None without IMU travel headings.
    fallback_deg
        The heading the map's pipe record gives this end (deg), used without ``driven_deg``.
    far_node
        Node id at the pipe's other end, or None (unknown: any close end may be the same pipe).
    far_heading_deg
        The heading the pipe leaves its other end by (deg, map frame; driven, else the record's).
    length_m, length_sigma_m
        The pipe's mean odometry length and its standard deviation under identification's
        length model (m), or None and 0 without odometry.
    """

    edge: int
    node: int
    exit_index: int
    driven_deg: float | None
    fallback_deg: float
    far_node: int | None = None
    far_heading_deg: float | None = None
    length_m: float | None = None
    length_sigma_m: float = 0.0

    @property
    def heading_deg(self) -> float:
        return self.driven_deg if self.driven_deg is not None else self.fallback_deg


def driven_headings(
    observations: Sequence[VisitObservation],
    decisions: Sequence[VisitDecision],
    drift: np.ndarray,
    edges: dict[int, EdgeState],
) -> dict[tuple[int, str], float]:
    """Per (edge id, ``"source"``/``"target"``) the mean heading the pipe leaves that end by (deg).

    Every traversal gives the travel heading on leaving one node (the pipe leaves that node so)
    and on arriving at the other (the pipe leaves it the opposite way), each in the map frame:
    the raw IMU heading plus identification's drift correction less the residual drift
    ``drift`` (deg, per visit). Pipes from a node to itself are left out (which end is which is
    not known per traversal). Missions without IMU travel headings give nothing.
    """
    samples: dict[tuple[int, str], list[float]] = {}
    for k in range(1, len(decisions)):
        d, o = decisions[k], observations[k]
        if d.edge is None or d.edge not in edges or not o.has_imu:
            continue
        edge = edges[d.edge]
        a, b = decisions[k - 1].node, d.node
        if a == b or {a, b} != {edge.source, edge.target}:
            continue
        near, far = ("source", "target") if a == edge.source else ("target", "source")
        if o.leave_heading_deg is not None:
            samples.setdefault((d.edge, near), []).append(
                wrap360(o.leave_heading_deg + d.drift_deg - float(drift[k - 1]))
            )
        if o.arrive_heading_deg is not None:
            samples.setdefault((d.edge, far), []).append(
                wrap360(o.arrive_heading_deg + 180.0 + d.drift_deg - float(drift[k]))
            )
    return {
        key: wrap360(circular_mean_deg(values, min_resultant=0.0) or 0.0) for key, values in samples.items()
    }


def pipe_ends(
    edges: dict[int, EdgeState],
    fallback_deg: Sequence[tuple[float, float]],
    observations: Sequence[VisitObservation],
    decisions: Sequence[VisitDecision],
    drift: np.ndarray,
    length_sigma: tuple[float, float] = (0.0, 0.0),
) -> dict[int, list[PipeEnd]]:
    """Per node id, the ends of the pipes that meet there (a pipe from a node to itself twice).

    ``fallback_deg`` gives, per edge in id order, the heading the map's pipe record has at its
    source and target end (deg); ``length_sigma`` is identification's ``(length_sigma_m,
    length_sigma_fraction)``.
    """
    driven = driven_headings(observations, decisions, drift, edges)
    ends: dict[int, list[PipeEnd]] = {}
    for edge_id, (at_source, at_target) in zip(sorted(edges), fallback_deg, strict=True):
        e = edges[edge_id]
        length = e.length_sum / e.length_count if e.length_count > 0 else None
        sigma = 0.0 if length is None else float(np.hypot(length_sigma[0], length_sigma[1] * length))
        for end, node, exit_index, fallback, far, other, far_fallback in (
            ("source", e.source, e.source_exit, at_source, e.target, "target", at_target),
            ("target", e.target, e.target_exit, at_target, e.source, "source", at_source),
        ):
            far_heading = driven.get((edge_id, other), far_fallback)
            ends.setdefault(node, []).append(
                PipeEnd(
                    edge_id,
                    node,
                    exit_index,
                    driven.get((edge_id, end)),
                    fallback,
                    far,
                    far_heading,
                    length,
                    sigma,
                )
            )
    return ends


def _gap(a: float, b: float) -> float:
    return abs(wrap180(a - b))


def _confidences(
    state: NodeState,
    observations: Sequence[VisitObservation],
    decisions: Sequence[VisitDecision],
    confidences: Sequence[Sequence[float]] | None,
) -> list[float]:
    """Per node exit, its detection confidence over the node's visits (module docstring)."""
    total = [0.0] * len(state.exit_cos)
    weight_sum = 0.0
    for v in state.visits:
        o, d = observations[v], decisions[v]
        if not o.exits_deg:
            continue  # nothing detected at all (geometry failed): the visit says nothing
        weight_sum += o.weight
        for i, k in enumerate(d.exit_of):
            c = 1.0 if confidences is None or i >= len(confidences[v]) else float(confidences[v][i])
            if 0 <= k < len(total):
                total[k] += o.weight * min(max(c, 0.0), 1.0)
    if weight_sum <= 0.0:
        return [0.0] * len(total)
    return [min(t / weight_sum, 1.0) for t in total]


def _driven_clusters(
    ends: Sequence[PipeEnd], heading: dict[int, float], min_separation_deg: float, tolerance_deg: float
) -> list[list[tuple[float, PipeEnd]]]:
    """The node's pipe ends grouped into exits: each end at the heading it was driven at (else
    the heading of the exit identification tied it to), ends closer than the separation in one
    group when they may be one pipe mapped twice (:func:`_same_pipe`)."""
    placed: list[tuple[float, PipeEnd]] = []
    for end in ends:
        if end.driven_deg is not None:
            placed.append((wrap360(end.driven_deg), end))
        elif end.exit_index != NO_PIPE and end.exit_index in heading:
            placed.append((heading[end.exit_index], end))
        # else: neither measured nor tied (no IMU, an exit already taken): nothing to place it by
    placed.sort(key=lambda p: (p[0], p[1].edge))
    if not placed:
        return []
    groups: list[list[tuple[float, PipeEnd]]] = []
    for item in placed:
        # Into the nearest group that holds a close end of the same pipe, else a group of its own.
        near = [
            (min(_gap(item[0], h) for h, _ in g), i)
            for i, g in enumerate(groups)
            if any(
                _gap(item[0], h) < min_separation_deg and _same_pipe(item[1], e, tolerance_deg) for h, e in g
            )
        ]
        if near:
            groups[min(near)[1]].append(item)
        else:
            groups.append([item])
    return groups


def _same_pipe(a: PipeEnd, b: PipeEnd, tolerance_deg: float) -> bool:
    """Whether two ends at one node may be one pipe mapped twice (module docstring). A pipe
    from the node to itself leaves by two exits."""
    if a.edge == b.edge:
        return False
    if a.far_node is None or b.far_node is None or a.far_node == b.far_node:
        return True
    if a.length_m is None or b.length_m is None or a.far_heading_deg is None or b.far_heading_deg is None:
        return True  # nothing to tell them apart by: one pipe, as before
    same_length = abs(a.length_m - b.length_m) <= 3.0 * float(np.hypot(a.length_sigma_m, b.length_sigma_m))
    return same_length and _gap(a.far_heading_deg, b.far_heading_deg) <= tolerance_deg


def _detected_for(
    group: list[tuple[float, PipeEnd]],
    centre: float,
    state: NodeState,
    heading: dict[int, float],
    tolerance_deg: float,
) -> int | None:
    """The detected exit a group of pipe ends goes through: the one identification tied most of
    them to, else the nearest detected (seen) exit within the tolerance, or None."""
    tied = [
        end.exit_index
        for _, end in group
        if end.exit_index in heading and state.exit_seen[end.exit_index] > 0
    ]
    if tied:
        return max(sorted(set(tied)), key=tied.count)
    near = sorted(
        (_gap(heading[k], centre), k)
        for k in heading
        if state.exit_seen[k] > 0 and _gap(heading[k], centre) <= tolerance_deg
    )
    return near[0][1] if near else None


def judge_node_exits(
    state: NodeState,
    heading: dict[int, float],
    ends: Sequence[PipeEnd],
    observations: Sequence[VisitObservation],
    decisions: Sequence[VisitDecision],
    confidences: Sequence[Sequence[float]] | None,
    tolerance_deg: float,
    split_min_separation_deg: float,
    min_confidence: float,
    count_undriven: bool = True,
) -> list[JudgedExit]:
    """The exits of one node, sorted by heading (then pipe).

    Parameters
    ----------
    state
        The node as identification left it.
    heading
        Per node exit index, its heading (deg, map frame).
    ends
        The pipe ends at this node.
    observations, decisions
        Every visit's observation and decision (indexed by visit).
    confidences
        Per visit, the detection confidence of each exit in ``observations[v].exits_deg``
        order, or None (every detection counts 1).
    tolerance_deg, split_min_separation_deg, min_confidence
        ``map.pipe_exit_tolerance_deg``, ``map.split_min_separation_deg``,
        ``map.exit_min_confidence``.
    count_undriven
        Whether a confident undriven exit counts as an exit of the node (False when the
        mission is taken to have driven every pipe it could, ``map.explored``).
    """
    confidence = _confidences(state, observations, decisions, confidences)
    groups = _driven_clusters(ends, heading, split_min_separation_deg, tolerance_deg)
    centres = [wrap360(circular_mean_deg([h for h, _ in g], min_resultant=0.0) or 0.0) for g in groups]
    through = [
        _detected_for(g, c, state, heading, tolerance_deg) for g, c in zip(groups, centres, strict=True)
    ]
    judged: list[JudgedExit] = []
    for group, centre, k in zip(groups, centres, through, strict=True):
        edge = min(end.edge for _, end in group)
        if k is not None and through.count(k) == 1:
            # One pipe through one detected exit: the detections place it best (its dark far end).
            judged.append(JudgedExit(heading[k], edge, state.exit_seen[k], 1.0, True, True))
        else:
            # Not detected, or one dark dip several pipes were driven through: where it was driven.
            judged.append(JudgedExit(centre, edge, 0 if k is None else state.exit_seen[k], 1.0, True, True))
    for k in sorted(heading):
        if k in through:
            continue
        absorbed = any(_gap(heading[k], c) <= tolerance_deg for c in centres)
        confident = confidence[k] >= min_confidence and not absorbed and state.exit_seen[k] > 0
        judged.append(
            JudgedExit(
                heading[k],
                None,
                state.exit_seen[k],
                round(confidence[k], 6),
                False,
                confident and count_undriven,
                confident,
            )
        )
    judged.sort(key=lambda j: (j.heading_deg, -1 if j.edge is None else j.edge))
    return judged
