"""The metrically enhanced topological map of an identified mission.

:func:`run` turns an :class:`~pipetopo.mapping.identify.Identification` into a :class:`TopoMap`:
nodes (kind, exits with their headings and the pipe each is tied to, position, visits), pipes
(label in the order first traversed, thesis Algorithm 4; length from odometry; heading at each
end; traversals) and the visits with their decisions. Pure.

Headings: revisits measure the IMU's heading drift. Identification already removes the drift
rate it estimated online; here the drift still left is estimated for every visit at once, by
least squares over all revisits (each says how much the drift changed between two visits of one
junction) with a random-walk prior between consecutive visits, and removed from every heading.
Positions come from :func:`~pipetopo.mapping.embed.embed`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from pipetopo.angles import circular_mean_deg, wrap180, wrap360
from pipetopo.config import IdentifyConfig, MapConfig
from pipetopo.mapping.embed import Offset, embed
from pipetopo.mapping.headings import align_node_frames, estimate_drift
from pipetopo.mapping.identify import (
    NO_PIPE,
    EdgeState,
    Identification,
    NodeState,
    VisitDecision,
)
from pipetopo.mapping.map_exits import PipeEnd, judge_node_exits, pipe_ends
from pipetopo.mapping.observe import VisitObservation, odometry_gap
from pipetopo.mapping.topomap import MapEdge, MapExit, MapNode, MapVisit, TopoMap

ExitHeadings = dict[tuple[int, int], float]  # (node id, exit index) -> heading (deg, map frame)


def _kind(exit_count: int, is_entry: bool) -> str:
    if is_entry:
        return "entry"
    if exit_count <= 1:
        return "dead_end"
    if exit_count == 2:
        return "bend"
    return "junction"


_NO_LENGTHS = {  # the reasons of observe.odometry_gap, worded for the schematic map's warning
    "drives": "the odometry log covers none of the drives between visits; pipes drawn at the nominal length",
    "times": "the visits have no capture times to read odometry at; pipes drawn at the nominal length",
    "log": "no odometry, pipes drawn at the nominal length",
}


def _no_lengths(observations: Sequence[VisitObservation], has_pipes: bool) -> str:
    """Why no pipe of the map has a measured length, as the warning of a schematic map says it."""
    if not has_pipes:
        return "the map has no pipes, so no length was measured"
    return _NO_LENGTHS[odometry_gap(observations)]


def run(
    identification: Identification,
    observations: Sequence[VisitObservation],
    config: MapConfig,
    identify_config: IdentifyConfig,
    mission: str = "",
    exit_confidences: Sequence[Sequence[float]] | None = None,
) -> TopoMap:
    """Build the map of an identified mission.

    Parameters
    ----------
    identification
        The decisions and map state from :func:`pipetopo.mapping.identify.run`.
    observations
        The observations identification ran on, in visit order.
    config
        The ``map`` section of the configuration.
    identify_config
        The ``identify`` section (exit tolerances and drift model).
    mission
        The mission's name.
    exit_confidences
        Per visit, the detector's confidence (0..1) of each exit in ``exits_deg`` order, or
        None (every detection counts 1).

    Returns
    -------
    TopoMap

    Raises
    ------
    ValueError
        If the identification and observations do not describe the same visits.
    """
    decisions = identification.decisions
    if len(decisions) != len(observations) or any(
        d.visit != o.visit for d, o in zip(decisions, observations, strict=True)
    ):
        raise ValueError("identification and observations must cover the same visits in the same order")
    if exit_confidences is not None and (
        len(exit_confidences) != len(observations)
        or any(len(c) != len(o.exits_deg) for c, o in zip(exit_confidences, observations, strict=True))
    ):
        raise ValueError("exit_confidences must give one confidence per exit of every visit")
    drift = estimate_drift(identification, observations, identify_config)
    node_states = {n.id: n for n in identification.nodes}
    edge_states = {e.id: e for e in identification.edges}
    node_name = {node_id: f"N{node_id}" for node_id in node_states}
    edge_name = {edge_id: f"P{edge_id + 1}" for edge_id in edge_states}
    first_node = decisions[0].node
    node_drift, exit_heading, frame = _exit_headings(identification, observations, drift)
    edges, offsets = _map_edges(
        edge_states,
        sorted(node_states),
        exit_heading,
        node_drift,
        node_name,
        edge_name,
        config,
        identify_config,
    )
    ends = pipe_ends(
        edge_states,
        [(e.heading_source_deg, e.heading_target_deg) for e in edges],
        observations,
        decisions,
        drift,
        (identify_config.length_sigma_m, identify_config.length_sigma_fraction),
    )
    explored_all = config.explored == "all" or (
        config.explored == "auto" and len(decisions) > 1 and decisions[-1].node == first_node
    )
    nodes, unexplored = _map_nodes(
        node_states,
        exit_heading,
        ends,
        node_name,
        edge_name,
        first_node,
        observations,
        decisions,
        exit_confidences,
        config,
        explored_all,
    )
    edges = _edges_at_exits(edges, nodes)
    embedding = embed(len(nodes), offsets)
    nodes = [
        replace(n, x=round(float(embedding.xy[i, 0]), 6), y=round(float(embedding.xy[i, 1]), 6))
        for i, n in enumerate(nodes)
    ]
    visits = _map_visits(observations, decisions, drift, frame, node_name)
    metric = any(e.length_count for e in edge_states.values())
    warnings = list(identification.warnings)
    if not metric:
        warnings.append(f"positions are schematic: {_no_lengths(observations, bool(edges))}")
    open_bursts = [o for o in observations if not o.closes_circle]
    if open_bursts:
        weights = sorted({round(o.weight, 6) for o in open_bursts})
        warnings.append(
            f"{len(open_bursts)} of {len(observations)} visits' bursts do not close the circle: "
            f"their exits weighed {', '.join(f'{w:g}' for w in weights)}"
        )
    return TopoMap(
        mission,
        identification.method,
        tuple(nodes),
        tuple(edges),
        tuple(visits),
        metric,
        tuple(float(v) for v in drift),
        embedding.residual_rms_m,
        tuple(warnings),
        unexplored,
    )


def _exit_headings(
    identification: Identification, observations: Sequence[VisitObservation], drift: np.ndarray
) -> tuple[dict[int, float], ExitHeadings, dict[int, float]]:
    """Per node its drift (deg), per (node, exit) its heading (deg, map frame), per node its frame
    rotation (deg; 0 with an IMU)."""
    decisions = identification.decisions
    node_states = {n.id: n for n in identification.nodes}
    edge_states = {e.id: e for e in identification.edges}
    first_node = decisions[0].node
    # Per node exit: the drift-corrected headings of every visit that saw it.
    exit_samples: dict[tuple[int, int], list[float]] = {}
    exit_weights: dict[tuple[int, int], list[float]] = {}  # each sample's burst weight
    for o, d, e_k in zip(observations, decisions, drift, strict=True):
        base = d.rotation_deg if not o.has_imu else d.drift_deg
        for i, node_exit in enumerate(d.exit_of):
            heading = o.exits_deg[i] + base - e_k
            if not o.has_imu:
                heading = d.exits_deg[i]
            exit_samples.setdefault((d.node, node_exit), []).append(heading)
            exit_weights.setdefault((d.node, node_exit), []).append(o.weight)
    node_drift = {}
    for node_id in node_states:
        visits = [k for k, d in enumerate(decisions) if d.node == node_id]
        node_drift[node_id] = float(drift[visits[0]]) if visits else 0.0

    exit_heading: dict[tuple[int, int], float] = {}
    for node_id in sorted(node_states):
        for k, heading in enumerate(node_states[node_id].exits_deg):
            samples = exit_samples.get((node_id, k))
            # An open burst's headings weigh its weight; all 1.0 is the plain mean.
            weights = exit_weights.get((node_id, k))
            if weights is not None and all(w == 1.0 for w in weights):
                weights = None
            exit_heading[(node_id, k)] = (
                wrap360(circular_mean_deg(samples, weights, min_resultant=0.0) or 0.0)
                if samples
                else wrap360(heading - node_drift[node_id])
            )
    frame = {node_id: 0.0 for node_id in node_states}
    if not any(o.has_imu for o in observations):
        # Without an IMU each node's headings are in the frame of its first visit; the pipes
        # tie them together (a pipe's two ends point opposite ways), from the first node out.
        frame = align_node_frames(sorted(node_states), list(edge_states.values()), exit_heading, first_node)
        exit_heading = {key: wrap360(value + frame[key[0]]) for key, value in exit_heading.items()}
    return node_drift, exit_heading, frame


def _map_nodes(
    node_states: dict[int, NodeState],
    exit_heading: dict[tuple[int, int], float],
    ends: dict[int, list[PipeEnd]],
    node_name: dict[int, str],
    edge_name: dict[int, str],
    first_node: int,
    observations: Sequence[VisitObservation],
    decisions: Sequence[VisitDecision],
    confidences: Sequence[Sequence[float]] | None,
    config: MapConfig,
    explored_all: bool,
) -> tuple[list[MapNode], tuple[tuple[str, float, float], ...]]:
    """The map's nodes with their exits judged (positions still 0: the embedding sets them),
    and the unexplored exits (node id, heading deg, confidence)."""
    nodes: list[MapNode] = []
    unexplored: list[tuple[str, float, float]] = []
    for node_id in sorted(node_states):
        state = node_states[node_id]
        headings = {k: exit_heading[(node_id, k)] for k in range(len(state.exit_cos))}
        judged = judge_node_exits(
            state,
            headings,
            ends.get(node_id, []),
            observations,
            decisions,
            confidences,
            config.pipe_exit_tolerance_deg,
            config.split_min_separation_deg,
            config.exit_min_confidence,
            not explored_all,
        )
        made = [
            (
                j.counted,
                MapExit(
                    j.heading_deg,
                    None if j.edge is None else edge_name[j.edge],
                    j.seen,
                    j.confidence,
                    j.driven,
                ),
            )
            for j in judged
        ]
        kept = tuple(e for counted, e in made if counted)
        uncounted = tuple(e for counted, e in made if not counted)
        nodes.append(
            MapNode(
                node_name[node_id],
                _kind(len(kept), node_id == first_node),
                kept,
                0.0,
                0.0,
                tuple(observations[v].visit for v in state.visits),
                uncounted,
            )
        )
        unexplored += [(node_name[node_id], j.heading_deg, j.confidence) for j in judged if j.unexplored]
    return nodes, tuple(unexplored)


def _edges_at_exits(edges: Sequence[MapEdge], nodes: Sequence[MapNode]) -> list[MapEdge]:
    """The pipes with each end's heading that of the exit it was judged to leave by."""
    at = {(n.id, e.pipe): e.heading_deg for n in nodes for e in n.exits if e.pipe is not None}
    result = []
    for e in edges:
        if e.source == e.target:
            result.append(e)
            continue
        result.append(
            replace(
                e,
                heading_source_deg=at.get((e.source, e.id), e.heading_source_deg),
                heading_target_deg=at.get((e.target, e.id), e.heading_target_deg),
            )
        )
    return result


def _map_edges(
    edge_states: dict[int, EdgeState],
    node_ids: list[int],
    exit_heading: dict[tuple[int, int], float],
    node_drift: dict[int, float],
    node_name: dict[int, str],
    edge_name: dict[int, str],
    config: MapConfig,
    identify_config: IdentifyConfig,
) -> tuple[list[MapEdge], list[Offset]]:
    """The map's pipes, and each pipe's offset between its ends for the embedding (m)."""
    edges: list[MapEdge] = []
    offsets: list[Offset] = []
    index_of = {node_id: i for i, node_id in enumerate(node_ids)}
    for edge_id in sorted(edge_states):
        e = edge_states[edge_id]
        mean_drift = 0.5 * (node_drift[e.source] + node_drift[e.target])
        if e.source_exit != NO_PIPE:
            h_source = exit_heading[(e.source, e.source_exit)]
        elif not math.isnan(e.leave_heading_deg):
            h_source = wrap360(e.leave_heading_deg - node_drift[e.source])
        else:
            h_source = math.nan
        if e.target_exit != NO_PIPE:
            h_target = exit_heading[(e.target, e.target_exit)]
        elif not math.isnan(e.arrive_heading_deg):
            h_target = wrap360(e.arrive_heading_deg + 180.0 - node_drift[e.target])
        else:
            h_target = math.nan
        if math.isnan(h_source):
            h_source = wrap360(h_target + 180.0) if not math.isnan(h_target) else 0.0
        if math.isnan(h_target):
            h_target = wrap360(h_source + 180.0)
        length = e.length_m
        edges.append(
            MapEdge(
                edge_name[edge_id],
                node_name[e.source],
                node_name[e.target],
                edge_id + 1,
                length,
                h_source,
                h_target,
                e.traversals,
            )
        )
        if e.source == e.target:
            continue
        if e.displacement_count:
            dx, dy = e.dx_sum / e.displacement_count, e.dy_sum / e.displacement_count
            rad = math.radians(-mean_drift)
            dx, dy = math.cos(rad) * dx - math.sin(rad) * dy, math.sin(rad) * dx + math.cos(rad) * dy
            reach = math.hypot(dx, dy)
        else:
            reach = length if length is not None else config.embed_unknown_length_m
            chord = math.radians(h_source + 0.5 * wrap180(h_target + 180.0 - h_source))
            dx, dy = reach * math.cos(chord), reach * math.sin(chord)
        sigma = identify_config.position_sigma_m + identify_config.position_sigma_per_m * max(reach, 0.1)
        offsets.append(Offset(index_of[e.source], index_of[e.target], dx, dy, sigma))
    return edges, offsets


def _map_visits(
    observations: Sequence[VisitObservation],
    decisions: Sequence[VisitDecision],
    drift: np.ndarray,
    frame: dict[int, float],
    node_name: dict[int, str],
) -> list[MapVisit]:
    """Every visit's record: its node, decision, and exits and heading in the map frame."""
    visits: list[MapVisit] = []
    for o, d, e_k in zip(observations, decisions, drift, strict=True):
        if o.has_imu:
            exits = tuple(wrap360(e + d.drift_deg - e_k) for e in o.exits_deg)
            heading = wrap360(o.heading_deg + d.drift_deg - e_k) if o.heading_deg is not None else None
        else:
            exits, heading = tuple(wrap360(e + frame[d.node]) for e in d.exits_deg), None
        visits.append(
            MapVisit(
                o.visit,
                node_name[d.node],
                d.decision,
                d.similarity,
                heading,
                exits,
                d.evidence,
                o.weight,
                o.closes_circle,
            )
        )
    return visits
