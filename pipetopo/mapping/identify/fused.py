"""Method ``fused`` (the default): every cue, a beam of hypotheses, decisions fixed after a delay.

A visit expands a hypothesis into candidates: for each exit the robot may have left by (those
its travel heading fits; every exit when there is no IMU), the node a mapped exit leads to, known
nodes near the dead-reckoned position whose exit count fits (a loop closure when the exit was
unmapped), and a new node. When nothing explains a visit well, a second pipe hidden beside the
exit left by is tried too. See docs/identify.md for the model.
"""

from __future__ import annotations

import math
from typing import Literal

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.committed import node_of
from pipetopo.mapping.identify.evidence import (
    context,
    departure_choices,
    driven_since_last_visit,
    wide_hidden_choices,
)
from pipetopo.mapping.identify.paths import map_paths
from pipetopo.mapping.identify.scoring import score_known, score_new
from pipetopo.mapping.identify.state import NO_PIPE, Context, Explanations, Hypothesis, NodeState, SearchView
from pipetopo.mapping.observe import VisitObservation

__all__ = ["FUSED", "Fused"]


def _gate_sigma(o: VisitObservation, node: NodeState, path_m: float, config: IdentifyConfig) -> float:
    """Standard deviation (m) of the dead-reckoned position against ``node``, as the position
    evidence models it (:func:`.evidence.position_llr`): grown along the shorter of the map
    path (``path_m``, inf when unknown, plus this drive) and the path driven since the node's
    last visit; inf when neither is known. The definition: :func:`_near_ids` and :func:`_gated`
    write it out in their loops, and tests/mapping/identify/test_cost.py checks both against it."""
    reach = min(driven_since_last_visit(o, node), path_m + (o.distance_m or 0.0))
    return config.position_sigma_m + config.position_sigma_per_m * reach


def _near_ids(
    view: SearchView,
    h: Hypothesis,
    o: VisitObservation,
    ctx: Context,
    ids: dict[int, float],
    inner_m: float,
    radius: float,
    limit: int,
) -> None:
    """Known nodes between ``inner_m`` (exclusive, -1 for none) and ``radius`` (m) of the
    dead-reckoned position, at most ``limit``, nearest first.

    With ``search_gate_sigmas`` (k > 0) a node is kept only within k standard deviations of the
    position model (:func:`_gate_sigma`, by the path driven since its last visit: the map path
    is not known yet); beyond ``inner_m`` ranked by that Mahalanobis distance.
    """
    config = view.config
    gate = config.search_gate_sigmas
    n_exits = len(o.exits_deg)
    px, py = ctx.px, ctx.py
    near = view.base.near(px, py, radius)
    # Overlay nodes (a loop correction may have moved many): only those in the search box,
    # a micrometre wider each way (a superset of the disc, which the distance below decides).
    x0, x1, y0, y1 = px - radius - 1e-6, px + radius + 1e-6, py - radius - 1e-6, py + radius + 1e-6
    overlay, committed = h.nodes, view.base.nodes
    near.extend([k for k, v in overlay.items() if x0 <= v.x <= x1 and y0 <= v.y <= y1])
    # The position model's sigma by the path driven since a node's last visit, as
    # _gate_sigma with no map path (the same arithmetic, inlined: the loop runs per node).
    odometry = o.odometry_m
    sigma_m, sigma_per_m = config.position_sigma_m, config.position_sigma_per_m
    ranked = []
    skip = h.node
    for node_id in set(near):
        if node_id in ids or node_id == skip:
            # The node just left is not a loop closure: layouts have no pipe from a node
            # to itself (a mapped exit that leads back to it is the predicted node).
            continue
        node = overlay.get(node_id)
        if node is None:
            node = committed[node_id]
        distance = math.hypot(px - node.x, py - node.y)
        if not inner_m < distance <= radius:
            continue  # (also a node without a position: its distance is NaN)
        if n_exits and abs(len(node.exit_cos) - n_exits) > 1:
            continue  # a visit that found no exit at all says nothing of the count
        key = distance
        if gate > 0.0:
            last = node.odometry_m
            driven = math.inf if odometry is None or last != last else max(0.0, odometry - last)
            sigma = sigma_m + sigma_per_m * driven
            if distance > gate * sigma:
                continue
            if inner_m >= 0.0:
                # Beyond the fixed radius, where position barely tells them apart, the nodes
                # the robot is most lost against come first.
                key = distance / sigma if math.isfinite(sigma) else 0.0
        ranked.append((key, distance, node_id))
    ranked.sort()
    for _, distance, node_id in ranked[:limit]:
        ids[node_id] = distance


def _gated(view: SearchView, h: Hypothesis, o: VisitObservation, ctx: Context, ids: dict[int, float]) -> None:
    """Drop the known nodes (not the predicted one) farther than ``search_gate_sigmas``
    standard deviations of the position model, now that their map paths are known."""
    config = view.config
    gate = config.search_gate_sigmas
    keep = ctx.predicted[0] if ctx.predicted is not None else None
    overlay, committed, paths, inf = h.nodes, view.base.nodes, ctx.paths, math.inf
    odometry, drive = o.odometry_m, o.distance_m or 0.0
    for node_id in [k for k in ids if k != keep]:
        # _gate_sigma written out (the same arithmetic: the loop runs per candidate).
        node = overlay.get(node_id)
        last = (node if node is not None else committed[node_id]).odometry_m
        driven = inf if odometry is None or last != last else max(0.0, odometry - last)
        reach = min(driven, paths.get(node_id, inf) + drive)
        if ids[node_id] > gate * (config.position_sigma_m + config.position_sigma_per_m * reach):
            del ids[node_id]


def _signature_ids(
    view: SearchView, h: Hypothesis, o: VisitObservation, ctx: Context, ids: dict[int, float]
) -> None:
    """Without a dead-reckoned position: known nodes whose exit count fits (+-1)."""
    n_exits = len(o.exits_deg)
    # The exit-pattern signature is the only pruning, so the cost grows with the map here.
    # A visit without exits or a position has nothing but appearance to go by, and
    # appearance must not decide alone: it is only the predicted node, or new.
    if n_exits:
        for count in (n_exits - 1, n_exits, n_exits + 1):
            for node_id in sorted(view.base.by_exit_count.get(count, ())):
                ids.setdefault(node_id, math.inf)
        for node_id, node in h.nodes.items():
            if abs(len(node.exit_cos) - n_exits) <= 1:
                ids.setdefault(node_id, math.inf)
    if ctx.predicted is None or ctx.predicted[0] != h.node:
        ids.pop(h.node, None)  # the node just left is not a loop closure (as above)


def _with_paths(
    view: SearchView, h: Hypothesis, o: VisitObservation, ctx: Context, targets: set[int]
) -> Context:
    """``ctx`` with the map path lengths from the node left to ``targets`` added.

    The search stops at the longest path that can still change a score: every use of a path
    (the gate, the position evidence) takes the shorter of it plus this drive and the path
    driven since the node's last visit, so a target's path beyond that is as good as none
    (:func:`_path_reach`). Where it stopped short, ``paths_short`` says so.
    """
    config = view.config
    assert ctx.a is not None
    reach = _path_reach(view, h, o, targets)
    short = reach < config.path_search_m
    found = map_paths(
        view.base,
        h,
        ctx.a.id,
        targets,
        config.path_search_m,
        config.path_search_unknown_length_m,
        config.position_sigma_per_m,
        reach,
    )
    # Built field by field: dataclasses.replace introspects the fields on every call.
    return Context(
        a=ctx.a,
        drift_deg=ctx.drift_deg,
        departure=ctx.departure,
        departure_prior=ctx.departure_prior,
        missing_departure=ctx.missing_departure,
        mapped=ctx.mapped,
        predicted=ctx.predicted,
        displacement=ctx.displacement,
        px=ctx.px,
        py=ctx.py,
        entry_heading=ctx.entry_heading,
        exits=ctx.exits,
        paths={**ctx.paths, **found} if ctx.paths else found,
        paths_short=short or ctx.paths_short,
    )


def _path_reach(view: SearchView, h: Hypothesis, o: VisitObservation, targets: set[int]) -> float:
    """The longest map path (m) to any of ``targets`` that a score reads: beyond
    ``driven - distance`` (the path driven since the target's last visit, less this drive) the
    position model takes the path driven instead; inf where a target has no odometry."""
    if o.odometry_m is None:
        return math.inf
    reach = 0.0
    drive = o.distance_m or 0.0
    for k in targets:
        driven = driven_since_last_visit(o, node_of(view.base, h, k))
        if math.isinf(driven):
            return math.inf
        # A millimetre more: a path at the limit, rounded either way, is still found.
        reach = max(reach, driven - drive + 1e-3)
    return reach


def _scored(
    view: SearchView, h: Hypothesis, o: VisitObservation, ctx: Context, ids: dict[int, float]
) -> Explanations:
    return [(ctx, score_known(view, h, o, ctx, node_of(view.base, h, k), 0.0)) for k in sorted(ids)]


def candidates_for(view: SearchView, h: Hypothesis, o: VisitObservation, ctx: Context) -> Explanations:
    """A new node, the predicted node and the nearby (or pattern-matching) known nodes, scored.

    Leaving by a mapped pipe, only its far end and a new node are scored: any other known node
    would contradict the map (``violation_log_likelihood``, as the new node does), and the
    branch and bound ended three in four of them unscored at 2,111 visits of KY4.

    A visit that none of them explains (the best under ``search_wide_trigger``), reached by a
    pipe not mapped yet, may close a loop whose dead-reckoning error put the node beyond
    ``search_radius_m``: the known nodes out to ``search_radius_max_m`` whose position
    uncertainty (the path driven since their last visit, and the map path) admits them
    within ``search_gate_sigmas`` standard deviations are scored too.
    """
    config = view.config
    ids: dict[int, float] = {}
    if ctx.predicted is not None:
        ids[ctx.predicted[0]] = 0.0
    positioned = not math.isnan(ctx.px)
    if positioned and ctx.mapped == NO_PIPE:
        _near_ids(view, h, o, ctx, ids, -1.0, config.search_radius_m, config.max_candidates)
    elif not positioned:
        _signature_ids(view, h, o, ctx, ids)
    if ctx.mapped == NO_PIPE and ids:
        ctx = _with_paths(view, h, o, ctx, set(ids))
    if positioned and config.search_gate_sigmas > 0.0:
        _gated(view, h, o, ctx, ids)
    found = [(ctx, score_new(ctx, o, config)), *_scored(view, h, o, ctx, ids)]
    if (
        positioned
        and ctx.mapped == NO_PIPE
        and h is view.leader  # a recovery: the beam follows the leader if it finds the closure
        and config.search_radius_max_m > config.search_radius_m
        and config.search_gate_sigmas > 0.0
        and max(c.log_likelihood for _, c in found) < config.search_wide_trigger
    ):
        wide: dict[int, float] = {}
        inner, outer = config.search_radius_m, config.search_radius_max_m
        _near_ids(view, h, o, ctx, wide, inner, outer, config.search_wide_candidates)
        for k in ids:
            wide.pop(k, None)
        if wide:
            ctx = _with_paths(view, h, o, ctx, set(wide))
            _gated(view, h, o, ctx, wide)
            found.extend(_scored(view, h, o, ctx, wide))
    return found


class Fused:
    """The multiple-hypothesis search over every cue (the default method)."""

    name = "fused"
    calibrates_appearance = True
    corrects_loops = True
    revises = True
    appearance_mode: Literal["band-pass", "raw"] = "band-pass"

    def limits(self, config: IdentifyConfig) -> tuple[int, int]:
        return config.beam_width, config.commit_depth

    def defer_depth(self, config: IdentifyConfig) -> int:
        return max(config.commit_depth, config.defer_depth)

    def references(self, node: NodeState, config: IdentifyConfig) -> tuple[int, ...]:
        return node.visits[-config.appearance_references :]

    def candidates(self, view: SearchView, h: Hypothesis, o: VisitObservation) -> Explanations:
        config = view.config
        found: Explanations = []
        choices = departure_choices(view.base, h, o, config)
        hidden = wide_hidden_choices(view.base, h, o, choices, config)
        choices = [*choices, *hidden]
        for choice, prior in choices:
            found.extend(candidates_for(view, h, o, context(view.base, h, o, choice, prior)))
        best = max(c.log_likelihood for _, c in found)
        if best < config.hidden_pipe_trigger and o.has_imu:
            # The exit left by may hide a second pipe (two pipes a few degrees apart are detected
            # as one exit), unless the mapped pipe's far end fits well.
            a = node_of(view.base, h, h.node)
            for choice, prior in choices:
                if choice is None or choice < 0 or a.exit_pipe[choice] == NO_PIPE:
                    continue
                if any(k == -2 - choice for k, _ in hidden):
                    continue  # already tried, as a wide dip's second pipe
                ctx = context(view.base, h, o, -2 - choice, prior + config.hidden_pipe_log_prior)
                found.extend(candidates_for(view, h, o, ctx))
        return found


FUSED = Fused()
