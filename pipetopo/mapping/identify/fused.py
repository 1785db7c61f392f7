"""Method ``fused`` (the default): every cue, a beam of hypotheses, decisions fixed after a delay.

A visit expands a hypothesis into candidates: for each exit the robot may have left by (those
its travel heading fits; every exit when there is no IMU), the node a mapped exit leads to, known
nodes near the dead-reckoned position whose exit count fits (a loop closure when the exit was
unmapped), and a new node. When nothing explains a visit well, a second pipe hidden beside the
exit left by is tried too. See docs/identify.md for the model.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.evidence import context, departure_choices
from pipetopo.mapping.identify.scoring import score_known, score_new
from pipetopo.mapping.identify.state import (
    NO_PIPE,
    Context,
    Explanations,
    Hypothesis,
    NodeState,
    SearchView,
    map_paths,
    node_of,
)
from pipetopo.mapping.observe import VisitObservation

__all__ = ["FUSED", "Fused"]


def _near_ids(
    view: SearchView, h: Hypothesis, o: VisitObservation, ctx: Context, ids: dict[int, float]
) -> None:
    """Known nodes within ``search_radius_m`` of the dead-reckoned position, nearest first."""
    config = view.config
    n_exits = len(o.exits_deg)
    near = view.base.near(ctx.px, ctx.py, config.search_radius_m)
    radius = config.search_radius_m
    # Overlay nodes (a loop correction may have moved many): only those in the search box.
    near.extend(k for k, v in h.nodes.items() if abs(v.x - ctx.px) <= radius and abs(v.y - ctx.py) <= radius)
    ranked = []
    for node_id in set(near):
        if node_id in ids or node_id == h.node:
            # The node just left is not a loop closure: layouts have no pipe from a node
            # to itself (a mapped exit that leads back to it is the predicted node).
            continue
        node = node_of(view.base, h, node_id)
        if not node.has_position or (n_exits and abs(len(node.exit_cos) - n_exits) > 1):
            continue  # a visit that found no exit at all says nothing of the count
        distance = math.hypot(ctx.px - node.x, ctx.py - node.y)
        if distance > config.search_radius_m:
            continue
        ranked.append((distance, node_id))
    ranked.sort()
    for distance, node_id in ranked[: config.max_candidates]:
        ids[node_id] = distance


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


def candidates_for(view: SearchView, h: Hypothesis, o: VisitObservation, ctx: Context) -> Explanations:
    """A new node, the predicted node and the nearby (or pattern-matching) known nodes, scored."""
    config = view.config
    ids: dict[int, float] = {}
    if ctx.predicted is not None:
        ids[ctx.predicted[0]] = 0.0
    if not math.isnan(ctx.px):
        _near_ids(view, h, o, ctx, ids)
    else:
        _signature_ids(view, h, o, ctx, ids)
    if ctx.mapped == NO_PIPE and ids:
        assert ctx.a is not None
        ctx = replace(
            ctx,
            paths=map_paths(
                view.base,
                h,
                ctx.a.id,
                set(ids),
                config.path_search_m,
                config.path_search_unknown_length_m,
                config.position_sigma_per_m,
            ),
        )
    found = [score_new(ctx, o, config)]
    for node_id in sorted(ids):
        found.append(score_known(view, h, o, ctx, node_of(view.base, h, node_id), 0.0))
    return [(ctx, c) for c in found]


class Fused:
    """The multiple-hypothesis search over every cue (the default method)."""

    name = "fused"
    calibrates_appearance = True
    corrects_loops = True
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
                ctx = context(view.base, h, o, -2 - choice, prior + config.hidden_pipe_log_prior)
                found.extend(candidates_for(view, h, o, ctx))
        return found


FUSED = Fused()
