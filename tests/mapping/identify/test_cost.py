"""The cheaper forms of identification's inner loops against their plain definitions: the near
nodes of the grid and the overlay's search box against a scan of every node, the pose graph's
region without the pushes that cannot pop first, and the records built field by field against
``dataclasses.replace``."""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from pipetopo.config import IdentifyConfig, load_config
from pipetopo.mapping import identify
from pipetopo.mapping.identify import fused, posegraph, updates
from pipetopo.mapping.identify.committed import CommittedMap, node_of, pipe_path_length, read_neighbours
from pipetopo.mapping.identify.state import NO_PIPE, EdgeState, NodeState
from pipetopo.simulate.synthetic import SyntheticMission
from tests.mapping.identify.epanet import simulated
from tests.mapping.identify.test_paths import _committed, _random_map


def _near_ids_by_scan(
    view: Any, h: Any, o: Any, ctx: Any, ids: dict[int, float], inner_m: float, radius: float, limit: int
) -> None:
    """fused._near_ids by its definition: every node of the hypothesis's map looked at."""
    config = view.config
    gate = config.search_gate_sigmas
    n_exits = len(o.exits_deg)
    ranked = []
    for node_id in view.base.nodes.keys() | h.nodes.keys():
        if node_id in ids or node_id == h.node:
            continue
        node = node_of(view.base, h, node_id)
        distance = math.hypot(ctx.px - node.x, ctx.py - node.y)
        if not inner_m < distance <= radius:
            continue
        if n_exits and abs(len(node.exit_cos) - n_exits) > 1:
            continue
        key = distance
        if gate > 0.0:
            sigma = fused._gate_sigma(o, node, math.inf, config)
            if distance > gate * sigma:
                continue
            if inner_m >= 0.0:
                key = distance / sigma if math.isfinite(sigma) else 0.0
        ranked.append((key, distance, node_id))
    ranked.sort()
    for _, distance, node_id in ranked[:limit]:
        ids[node_id] = distance


@pytest.fixture(scope="module")
def ky4_400(shared_data: Path) -> tuple[SyntheticMission, IdentifyConfig, str]:
    """The first 400 visits of observation-level KY4 (seed 1), the settings (no reruns) and
    the repr of their identification by the code as written."""
    sim = simulated(shared_data, "ky4", 400, 1)
    settings = load_config(["sim-realistic"], ["identify.revise_reruns=0"]).identify
    return sim, settings, repr(identify.run(sim.observations, settings, sim.appearance))


def test_the_near_nodes_are_those_a_scan_of_every_node_finds(
    ky4_400: tuple[SyntheticMission, IdentifyConfig, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # Loop corrections move many nodes in the overlays, some across grid cells: the grid and
    # the overlay's box must find every node a scan of the whole map finds, in every decision.
    sim, settings, fast = ky4_400
    calls = {"n": 0}

    def scan(*args: Any) -> None:
        calls["n"] += 1
        _near_ids_by_scan(*args)

    monkeypatch.setattr(fused, "_near_ids", scan)
    scanned = identify.run(sim.observations, settings, sim.appearance)
    assert calls["n"] > 1000 and sum(d.decision == "known" for d in scanned.decisions) > 100
    assert fast == repr(scanned)


def _region_pushing_all(
    base: CommittedMap,
    nodes: dict[int, NodeState],
    edges: dict[int, EdgeState],
    closing: EdgeState,
    limit: int,
    reach_m: float,
) -> tuple[list[int], set[int]]:
    """posegraph._region as first written: every pipe to a node not reached yet pushed."""
    seen: dict[int, float] = {}
    heap = [(0.0, closing.source), (0.0, closing.target)]
    pipes = {closing.id}
    order: list[int] = []
    while heap and len(order) < limit:
        dist, node_id = heapq.heappop(heap)
        if node_id in seen:
            continue
        seen[node_id] = dist
        order.append(node_id)
        for pipe in (nodes.get(node_id) or base.nodes[node_id]).exit_pipe:
            if pipe == NO_PIPE:
                continue
            pipes.add(pipe)
            edge = edges.get(pipe) or base.edges[pipe]
            other = edge.target if edge.source == node_id else edge.source
            further = dist + (edge.length_m or 1.0)
            if other not in seen and further <= reach_m:
                heapq.heappush(heap, (further, other))
    return order, pipes


def test_the_pose_graph_region_is_the_one_every_push_gives() -> None:
    rng = random.Random(13)
    cut = 0
    for trial in range(40):
        nodes, edges = _random_map(rng, 60, 110)
        base = _committed(nodes, edges)
        # Ties on purpose: many pipes of one length (a tie pops by node id, either way).
        overlay_edges = {e.id: replace(e, length_sum=5.0, length_count=1) for e in rng.sample(edges, 30)}
        closing = rng.choice(edges)
        limit = rng.choice([5, 20, 200])
        reach = rng.choice([10.0, 40.0, math.inf])
        got = posegraph._region(base, {}, overlay_edges, closing, limit, reach)
        want = _region_pushing_all(base, {}, overlay_edges, closing, limit, reach)
        assert got == want, trial
        cut += len(got[0]) == limit
    assert cut  # the node limit did stop some regions


def _node(rng: random.Random) -> NodeState:
    n = rng.randint(1, 4)
    headings = [rng.uniform(0.0, 360.0) for _ in range(n)]
    return NodeState(
        rng.randrange(100),
        tuple(math.cos(math.radians(d)) for d in headings),
        tuple(math.sin(math.radians(d)) for d in headings),
        tuple(rng.randint(0, 3) for _ in range(n)),
        tuple(rng.choice([NO_PIPE, 1, 2, 3]) for _ in range(n)),
        rng.uniform(-50.0, 50.0),
        rng.uniform(-50.0, 50.0),
        rng.uniform(0.0, 900.0),
        rng.uniform(0.0, 900.0),
        (1, 2),
    )


def test_records_built_field_by_field_equal_those_replace_builds() -> None:
    rng = random.Random(17)
    for _ in range(50):
        node = _node(rng)
        node.exits_deg  # noqa: B018 (the cache the built records carry over, or not)
        edge = EdgeState(
            *(rng.randrange(9) for _ in range(5)),
            rng.uniform(1.0, 50.0), 2, 3.0, -4.0, 1, 10.0, 20.0, 2, rng.uniform(0.0, 1.0),
        )  # fmt: skip
        built = [
            (updates._tied(node, 0, 7), replace(node, exit_pipe=(7, *node.exit_pipe[1:]))),
            (node.with_same_exits(node.exit_pipe, 1.5, -2.5), replace(node, x=1.5, y=-2.5)),
            (posegraph._slackened(edge, 0.25), replace(edge, slack_m=0.25)),
            (updates._traverse(edge, node, None, 4.0, (1.0, 2.0)), None),
        ]
        grown, _ = updates.with_exit(node, 45.0)
        assert grown.exits_deg[:-1] == node.exits_deg and math.isclose(grown.exits_deg[-1], 45.0)
        for got, want in built:
            if want is not None:
                assert repr(got) == repr(want) and got == want
            if isinstance(got, NodeState):
                fresh = replace(got, x=got.x)  # no cache: the headings computed again
                assert got.exits_deg == fresh.exits_deg
        traversed = built[-1][0]
        assert isinstance(traversed, EdgeState)
        assert traversed.traversals == edge.traversals + 1 and traversed.length_count == edge.length_count + 1
        assert traversed.slack_m == edge.slack_m and traversed.leave_heading_deg == edge.leave_heading_deg


def test_a_grown_node_and_a_driven_pipe_are_those_replace_builds() -> None:
    # Every field a different value, so that two fields swapped in a positional build show.
    rng = random.Random(19)
    for _ in range(20):
        node = _node(rng)
        grown, index = updates.with_exit(node, 45.0)
        radians = math.radians(45.0)
        want = replace(
            node,
            exit_cos=(*node.exit_cos, math.cos(radians)),
            exit_sin=(*node.exit_sin, math.sin(radians)),
            exit_seen=(*node.exit_seen, 0),
            exit_pipe=(*node.exit_pipe, NO_PIPE),
        )
        assert index == len(node.exit_cos) and repr(grown) == repr(want)
    edge = EdgeState(11, 1, 2, 3, 4, 5.5, 6, 7.5, 8.5, 9, 10.5, 11.5, 12, 13.5)
    for at, sign in ((1, 1.0), (2, -1.0)):  # left from the source, then from the target
        a = replace(_node(rng), id=at)
        got = updates._traverse(edge, a, None, 4.0, (1.25, -2.5))
        want_edge = replace(
            edge,
            length_sum=9.5,
            length_count=7,
            dx_sum=7.5 + sign * 1.25,
            dy_sum=8.5 - sign * 2.5,
            displacement_count=10,
            traversals=13,
        )
        assert repr(got) == repr(want_edge)
    unmeasured = updates._traverse(edge, replace(_node(rng), id=1), 3, None, None)
    assert repr(unmeasured) == repr(replace(edge, traversals=13))


def _gated_by_definition(view: Any, h: Any, o: Any, ctx: Any, ids: dict[int, float]) -> None:
    """fused._gated with the gate's sigma from fused._gate_sigma, its definition."""
    keep = ctx.predicted[0] if ctx.predicted is not None else None
    gate = view.config.search_gate_sigmas
    for node_id in [k for k in ids if k != keep]:
        node = node_of(view.base, h, node_id)
        sigma = fused._gate_sigma(o, node, ctx.paths.get(node_id, math.inf), view.config)
        if ids[node_id] > gate * sigma:
            del ids[node_id]


def test_the_gate_on_map_paths_is_the_one_its_definition_gives(
    ky4_400: tuple[SyntheticMission, IdentifyConfig, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    sim, settings, fast = ky4_400
    dropped = {"n": 0}

    def by_definition(view: Any, h: Any, o: Any, ctx: Any, ids: dict[int, float]) -> None:
        before = len(ids)
        _gated_by_definition(view, h, o, ctx, ids)
        dropped["n"] += before - len(ids)

    monkeypatch.setattr(fused, "_gated", by_definition)
    defined = identify.run(sim.observations, settings, sim.appearance)
    assert dropped["n"] > 100  # the gate did drop candidates
    assert fast == repr(defined)


def test_neighbour_lists_are_the_far_ends_and_lengths_of_their_definitions() -> None:
    rng = random.Random(23)
    for _ in range(10):
        nodes, edges = _random_map(rng, 40, 70)
        base = _committed(nodes, edges)
        overlay = {
            e.id: replace(e, length_sum=0.0, length_count=0, slack_m=2.0) for e in rng.sample(edges, 20)
        }
        for node in nodes.values():
            want = []
            for k, pipe in enumerate(node.exit_pipe):
                if pipe != NO_PIPE:
                    edge = overlay.get(pipe) or base.edges[pipe]
                    want.append((edge.other_end(node.id, k)[0], pipe_path_length(edge, 7.0, 0.5)))
            assert read_neighbours(base, node, overlay, 7.0, 0.5) == tuple(want)
