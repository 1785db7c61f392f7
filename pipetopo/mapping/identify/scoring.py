"""The score of one candidate explanation of a visit: a known node, or a new one.

Each score is a log-likelihood ratio against "new node", the sum of the terms of
:mod:`.evidence` (exits, rotation, position, length, structure, appearance, prior), kept by name
in ``Candidate.terms`` for the map's evidence.
"""

from __future__ import annotations

import math

from pipetopo.angles import wrap180, wrap360
from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.committed import edge_of
from pipetopo.mapping.identify.evidence import (
    LOG_SQRT_2PI,
    align_exits,
    appearance_llr,
    nearest_exit,
    position_llr,
)
from pipetopo.mapping.identify.state import NO_PIPE, Candidate, Context, Hypothesis, NodeState, SearchView
from pipetopo.mapping.observe import VisitObservation

__all__ = ["MERGED_ARRIVAL", "score_known", "score_new"]

# Candidate.arrival_exit of a closure by a second pipe hidden beside a mapped exit: the node
# gains that exit when the candidate is applied.
MERGED_ARRIVAL = -2


def _upper_bound(
    terms: dict[str, float],
    position: float,
    ctx: Context,
    node: NodeState,
    config: IdentifyConfig,
    weight: float = 1.0,
) -> float:
    """The most a known-node candidate could score, from its prior and position alone.

    ``weight`` is the visit's exits weight (:attr:`VisitObservation.weight`): the exit terms
    of the bound are scaled like the exits evidence itself.
    """
    per_exit = math.log(config.exit_chance_spread_deg / config.exit_sigma_deg) - LOG_SQRT_2PI
    n_obs, n_node = len(ctx.exits), len(node.exit_cos)
    n_unseen = node.exit_seen.count(0)
    if n_unseen:
        # Exits no visit saw cost less when unmatched (align_exits): the bound charges none.
        misses = max(0, abs(n_obs - (n_node - n_unseen)) - n_unseen)
        upper = (
            terms["prior"]
            + position
            + config.appearance_cap
            + per_exit * (min(n_obs, n_node) + 1)
            + weight * config.exit_miss_log_likelihood * misses * (n_obs > 0)
        )
        if ctx.mapped != NO_PIPE and (ctx.predicted is None or ctx.predicted[0] != node.id):
            upper += config.violation_log_likelihood
        return upper
    if weight == 1.0:  # the unweighted sum, in its order: results stay the same to the last bit
        upper = (
            terms["prior"]
            + position
            + config.appearance_cap
            + per_exit * (min(n_obs, n_node) + 1)
            + config.exit_miss_log_likelihood * abs(n_obs - n_node) * (n_obs > 0)
        )
    else:
        # A fit's misses scaled down cost less: the bound keeps the unscaled best match and the
        # scaled misses, so it never falls below what the weighted score could reach.
        upper = (
            terms["prior"]
            + position
            + config.appearance_cap
            + per_exit * (min(n_obs, n_node) + 1)
            + weight * config.exit_miss_log_likelihood * abs(n_obs - n_node) * (n_obs > 0)
        )
    if ctx.mapped != NO_PIPE and (ctx.predicted is None or ctx.predicted[0] != node.id):
        upper += config.violation_log_likelihood
    return upper


def _rotation_prior(
    h: Hypothesis,
    o: VisitObservation,
    ctx: Context,
    node: NodeState,
    app_rotation: float | None,
    config: IdentifyConfig,
) -> tuple[float | None, float]:
    """Expected rotation (deg) of the visit's exits onto the node's, and its standard deviation."""
    if o.has_imu:
        dt = 0.0
        if o.time_s is not None and not math.isnan(node.time_s):
            dt = max(0.0, o.time_s - node.time_s)
        rate_sigma = 1.0 / math.sqrt(h.drift_info)
        prior_sigma = math.sqrt(
            config.heading_sigma_deg**2 + (rate_sigma * dt) ** 2 + config.drift_walk_deg_per_sqrt_s**2 * dt
        )
        return 0.0, prior_sigma
    predicted_end = ctx.predicted
    if predicted_end is not None and predicted_end[0] == node.id and predicted_end[1] != NO_PIPE:
        # Arriving by a mapped pipe: its exit at this node is where the body came from.
        prior = wrap180(node.exits_deg[predicted_end[1]] - ctx.entry_heading)
        return prior, config.exit_match_tolerance_deg / 2.0
    if app_rotation is not None:
        return app_rotation, config.appearance_rotation_sigma_deg
    return None, 360.0


def _structure_mapped(
    view: SearchView,
    h: Hypothesis,
    o: VisitObservation,
    ctx: Context,
    node: NodeState,
    rotation: float,
    arrival: int | None,
    terms: dict[str, float],
) -> tuple[float, int | None]:
    """Structure term and arrival exit when the robot left by a mapped pipe (adds ``length``)."""
    config = view.config
    structure = 0.0
    predicted = ctx.predicted
    if predicted is None or predicted[0] != node.id:
        structure += config.violation_log_likelihood
    else:
        if predicted[1] != NO_PIPE and arrival != predicted[1]:
            gap = abs(wrap180(node.exits_deg[predicted[1]] - (ctx.entry_heading + rotation)))
            if gap <= config.exit_match_tolerance_deg:
                # Two exits of the node lie where the robot came in (a pair seen as one dip,
                # split by an earlier drive): it came in by the pipe's own, at no cost.
                pass
            elif arrival is None:
                # No exit of the node lies where the robot came in: the mapped pipe's
                # exit was seen merged with a neighbour or shifted (pipes 20-30° apart
                # read as one dip). Charge the angle, as a miss, not a contradiction.
                sigma = config.exit_match_tolerance_deg / 2.0
                structure += max(
                    0.5 * config.violation_log_likelihood,
                    config.exit_miss_log_likelihood - 0.5 * (gap / sigma) ** 2,
                )
            else:
                structure += config.violation_log_likelihood * 0.5
            arrival = predicted[1]
        edge = edge_of(view.base, h, ctx.mapped)
        if o.distance_m is not None and edge.length_m is not None:
            sigma = config.length_sigma_m + config.length_sigma_fraction * edge.length_m
            terms["length"] = -0.5 * ((o.distance_m - edge.length_m) / sigma) ** 2
    return structure, arrival


def _retraced(view: SearchView, h: Hypothesis, ctx: Context, node: NodeState, arrival: int) -> bool:
    """Whether arriving by exit ``arrival`` is consistent: a free exit, or a mapped pipe whose
    far end is where the robot came from and the exit it left by was not known."""
    if node.exit_pipe[arrival] == NO_PIPE:
        return True
    far = edge_of(view.base, h, node.exit_pipe[arrival]).other_end(node.id, arrival)
    return ctx.departure is None and far[0] == h.node


def _free_arrival(node: NodeState, heading: float, tolerance: float, nearest: int) -> int:
    """The exit of ``node`` nearest ``heading`` (deg) within ``tolerance`` that no pipe is tied
    to, or ``nearest`` when every exit there is tied."""
    best, best_error = nearest, math.inf
    for k, e in enumerate(node.exits_deg):
        error = abs(wrap180(e - heading))
        if node.exit_pipe[k] == NO_PIPE and error <= tolerance and error < best_error:
            best, best_error = k, error
    return best


def _structure_unmapped(
    view: SearchView,
    h: Hypothesis,
    ctx: Context,
    node: NodeState,
    arrival: int | None,
    heading: float,
    headed: bool = True,
) -> tuple[float, int | None]:
    """Structure term and arrival exit of reaching a known node by an unmapped exit (a loop
    closure). ``headed``: the visit has an IMU heading.

    The arrival exit returned is :data:`MERGED_ARRIVAL` when the robot is taken to have
    come in by a second pipe hidden beside a mapped exit: :func:`.updates.apply` then gives the
    node that exit.
    """
    config = view.config
    structure = config.loop_closure_log_prior
    unseen = nearest_exit(ctx.exits, ctx.entry_heading, config.exit_match_tolerance_deg) is None
    if arrival is not None and not _retraced(view, h, ctx, node, arrival):
        # A pair seen as one dip and split by an earlier drive leaves two exits where the
        # robot came in: the free one is the pipe it came by.
        arrival = _free_arrival(node, heading, config.exit_match_tolerance_deg, arrival)
    if arrival is None and unseen:
        # Not even this visit saw the pipe it arrived by (a visit that did see it is
        # already charged for the node's missing exit under "exits").
        structure += config.exit_miss_log_likelihood
    elif arrival is not None and not _retraced(view, h, ctx, node, arrival):
        # Arriving by a mapped pipe is fine only when its far end is where we came from.
        if headed and config.merged_arrival_log_prior > config.violation_log_likelihood:
            # Two pipes 20-30° apart read as one exit at every visit so far: the robot
            # came in by the one never driven. A prior, not a contradiction; without an IMU
            # the arrival heading is a guess that cannot tell the pair's pipes apart.
            return structure + config.merged_arrival_log_prior, MERGED_ARRIVAL
        structure += config.violation_log_likelihood
    return structure, arrival


def score_known(
    view: SearchView, h: Hypothesis, o: VisitObservation, ctx: Context, node: NodeState, prior_log: float
) -> Candidate:
    """Visit ``o`` explained as a revisit of ``node`` under hypothesis ``h``.

    A branch and bound comes first: a candidate that could not come within
    ``prune_log_likelihood`` of a new node even with the best of every other term is returned
    with that bound as its score, unscored further.
    """
    config = view.config
    terms: dict[str, float] = {"prior": prior_log + ctx.departure_prior}
    position, distance = position_llr(view.base, h, o, ctx, node, config)
    upper = _upper_bound(terms, position, ctx, node, config, o.weight)
    if upper < -config.prune_log_likelihood:
        terms["position"] = position
        return Candidate(node.id, 0.0, upper, terms, (), None, None)
    score, app_rotation = view.similarity(o.index, node, h)
    prior, prior_sigma = _rotation_prior(h, o, ctx, node, app_rotation, config)
    if ctx.exits:
        rotation, pairs, exits_llr, rotation_llr = align_exits(
            ctx.exits, node.exits_deg, prior, prior_sigma, config, node.exit_seen
        )
    else:
        # No exit found at all (the geometry failed: the robot came in by one): no evidence.
        rotation, pairs, exits_llr, rotation_llr = prior or 0.0, [], 0.0, 0.0
    # An open burst's exits (weight < 1) count for less, so one cannot outvote closed ones.
    terms["exits"] = exits_llr if o.weight == 1.0 else o.weight * exits_llr
    terms["rotation"] = rotation_llr
    arrival = nearest_exit(node.exits_deg, ctx.entry_heading + rotation, config.exit_match_tolerance_deg)
    if ctx.mapped != NO_PIPE:
        structure, arrival = _structure_mapped(view, h, o, ctx, node, rotation, arrival, terms)
    else:
        structure, arrival = _structure_unmapped(
            view, h, ctx, node, arrival, ctx.entry_heading + rotation, o.has_imu
        )
    terms["structure"] = structure
    terms["position"] = position
    if not math.isnan(distance):
        terms["distance_m"] = distance
    terms["appearance"] = appearance_llr(score, config)
    # Summed in insertion order: the order is part of the result, to the last bit.
    total = sum(v for k, v in terms.items() if k != "distance_m")
    return Candidate(node.id, rotation, total, terms, tuple((i, j) for i, j, _ in pairs), arrival, score)


def score_new(ctx: Context, o: VisitObservation, config: IdentifyConfig) -> Candidate:
    """Visit ``o`` explained as a new node (the reference every other score is a ratio against)."""
    terms: dict[str, float] = {}
    rotation = 0.0
    if not o.has_imu and ctx.departure is not None:
        assert ctx.a is not None
        # The entry pipe (180° in the visit's frame) is the departure exit reversed.
        rotation = wrap180(ctx.a.exits_deg[ctx.departure])
    structure = config.violation_log_likelihood if ctx.mapped != NO_PIPE else 0.0
    terms["structure"] = structure
    terms["prior"] = ctx.departure_prior
    structure += terms["prior"]
    exits = tuple(wrap360(e + rotation) for e in ctx.exits)
    arrival = nearest_exit(exits, ctx.entry_heading + rotation, config.exit_match_tolerance_deg)
    return Candidate(None, rotation, structure, terms, (), arrival, None)
