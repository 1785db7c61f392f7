"""Exits judged at the map: merged pipe pairs split by the pipes driven, wall marks rejected."""

from __future__ import annotations

import dataclasses
import math

import pytest

from pipetopo.angles import wrap180
from pipetopo.config import default_config
from pipetopo.evaluate.score import score_map
from pipetopo.layout import Layout, Node, make_layout, straight_pipe
from pipetopo.mapping import build_map, identify
from pipetopo.mapping.graph_io import map_to_dict
from pipetopo.mapping.identify import NO_PIPE
from pipetopo.mapping.map_exits import PipeEnd, _driven_clusters
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

CONFIG = default_config()


def pair_layout(separation_deg: float, length_c_m: float = 6.0) -> Layout:
    """An entry E, a junction J whose pipes to a dead end B (6 m) and to a bend C
    (``length_c_m``) leave ``separation_deg`` apart, and a pipe on from C to a dead end D (B and
    C differ in shape, so identification tells them apart and the map's exits are what is
    tested)."""
    e, j = Node("E", 0.0, 0.0, "entry"), Node("J", 4.0, 0.0, "junction")
    half = math.radians(separation_deg / 2.0)
    b = Node("B", 4.0 + 6.0 * math.cos(half), 6.0 * math.sin(half), "dead_end")
    c = Node("C", 4.0 + length_c_m * math.cos(half), -length_c_m * math.sin(half), "bend")
    d = Node("D", c.x, c.y - 3.0, "dead_end")
    pipes = [
        straight_pipe("P1", e, j, 0.2),
        straight_pipe("P2", j, b, 0.2),
        straight_pipe("P3", j, c, 0.2),
        straight_pipe("P4", c, d, 0.2),
    ]
    return make_layout("pair", [e, j, b, c, d], pipes)


# The detector sees the two mouths as one dark dip: every visit of J reports one exit between them.
MERGING = SensorErrors(merge_deg=30.0)


def mapped(layout: Layout, seed: int, errors: SensorErrors = MERGING, lose_second_leave: bool = False):
    """The map of the route that explores ``layout``; with ``lose_second_leave`` the start of the
    drive from J into the second pipe of the pair is not logged (no leave heading), so
    identification cannot tell that the robot left by a pipe other than the one mapped there."""
    route = route_explore(layout, seed)
    sim = simulate_observations(layout, route, errors, seed)
    observations = list(sim.observations)
    if lose_second_leave:
        first: dict[str, int] = {}
        for k in range(1, len(observations)):
            if sim.truth[k - 1] == "J" and sim.truth[k] in ("B", "C"):
                first.setdefault(sim.truth[k], k)
        k = max(first.values())
        observations[k] = dataclasses.replace(observations[k], leave_heading_deg=None)
    sim = dataclasses.replace(sim, observations=tuple(observations))
    result = identify.run(sim.observations, CONFIG.identify, sim.appearance)
    return build_map.run(result, sim.observations, CONFIG.map, CONFIG.identify, "pair"), sim, route


def node_at(topomap: build_map.TopoMap, sim, truth_node: str) -> build_map.MapNode:
    names = {v.visit: v.node for v in topomap.visits}
    ids = {names[o.visit] for o, t in zip(sim.observations, sim.truth, strict=True) if t == truth_node}
    assert len(ids) == 1
    return next(n for n in topomap.nodes if n.id in ids)


@pytest.mark.parametrize(("seed", "lose_second_leave"), [(3, False), (4, False), (3, True), (6, True)])
def test_a_pair_24_degrees_apart_driven_both_ways_is_two_exits(seed: int, lose_second_leave: bool) -> None:
    # Without the map's judgement the second case maps J with 2 exits: the pipe the robot left
    # by unseen was tied to no exit; its return drive says where it leaves J.
    layout = pair_layout(24.0)
    topomap, sim, route = mapped(layout, seed, lose_second_leave=lose_second_leave)
    j_obs = [o for o, t in zip(sim.observations, sim.truth, strict=True) if t == "J"]
    assert all(len(o.exits_deg) == 2 for o in j_obs)  # the pair is merged in every panorama
    j = node_at(topomap, sim, "J")
    assert len(j.exits) == 3 and j.kind == "junction"
    assert all(e.driven and e.pipe is not None for e in j.exits)
    assert len({e.pipe for e in j.exits}) == 3
    # The split exits lie near the true headings (mission frame), not at the merged dip.
    for h in layout.exits_deg("J"):
        assert min(abs(wrap180(h - sim.mission_rotation_deg - e.heading_deg)) for e in j.exits) < 5.0
    score = score_map(topomap, layout, sim.truth, sim.mission_rotation_deg, [p for _, p in route if p])
    assert score.exit_count_correct == score.nodes == len(layout.nodes)
    assert topomap.unexplored_exits == ()


def test_a_stain_seen_at_one_of_several_visits_is_rejected() -> None:
    layout = pair_layout(90.0)
    route = route_explore(layout, 1)
    sim = simulate_observations(layout, route, SensorErrors(), 1)
    visits_j = [k for k, t in enumerate(sim.truth) if t == "J"]
    assert len(visits_j) >= 3
    # A dark wall mark read as an exit at one visit of J, 90° from every pipe there.
    k = visits_j[1]
    o = sim.observations[k]
    gaps = sorted(o.exits_deg)
    stain = (gaps[0] + 180.0) % 360.0
    observations = list(sim.observations)
    observations[k] = dataclasses.replace(o, exits_deg=tuple(sorted((*o.exits_deg, stain))))
    confidences = [tuple(0.9 for _ in ob.exits_deg) for ob in observations]
    confidences[k] = tuple(0.6 if h == stain else 0.9 for h in observations[k].exits_deg)
    result = identify.run(tuple(observations), CONFIG.identify, sim.appearance)
    topomap = build_map.run(result, tuple(observations), CONFIG.map, CONFIG.identify, "stain", confidences)
    j = node_at(topomap, sim, "J")
    assert len(j.exits) == 3 and all(e.driven for e in j.exits)
    assert len(j.uncounted_exits) == 1
    mark = j.uncounted_exits[0]
    assert not mark.driven and mark.pipe is None and mark.seen == 1
    assert mark.confidence == pytest.approx(0.6 / len(visits_j), abs=1e-6)
    assert topomap.unexplored_exits == ()
    doc = map_to_dict(topomap, {})
    node = next(n for n in doc["nodes"] if n["id"] == j.id)
    assert len(node["exits_deg"]) == 3 and node["uncounted_exits"][0]["driven"] is False
    assert doc["unexplored_exits"] == []


def untaken_branch(end_at_c: bool):
    """The pair layout driven without pipe P4 (C to its dead end D), which every visit of C
    sees; the route returns to the entry, or with ``end_at_c`` stops at C's last visit."""
    layout = pair_layout(90.0)
    route = [s for s in route_explore(layout, 1) if s[0] != "D" and s[1] != "P4"]
    route = [s for k, s in enumerate(route) if k == 0 or route[k - 1][0] != s[0]]  # C, D, C -> C
    if end_at_c:
        route = route[: max(k for k, s in enumerate(route) if s[0] == "C") + 1]
    sim = simulate_observations(layout, route, SensorErrors(), 1)
    assert "D" not in sim.truth and (sim.truth[-1] == "C") == end_at_c
    return layout, sim


@pytest.mark.parametrize(
    ("explored", "end_at_c", "counted"),
    [("partial", False, True), ("all", False, False), ("auto", False, False), ("auto", True, True)],
)
def test_an_exit_seen_at_every_visit_but_never_driven_is_unexplored(
    explored: str, end_at_c: bool, counted: bool
) -> None:
    layout, sim = untaken_branch(end_at_c)
    confidences = [tuple(0.9 for _ in ob.exits_deg) for ob in sim.observations]
    config = dataclasses.replace(CONFIG.map, explored=explored)
    result = identify.run(sim.observations, CONFIG.identify, sim.appearance)
    topomap = build_map.run(result, sim.observations, config, CONFIG.identify, "cut", confidences)
    c = node_at(topomap, sim, "C")
    ((node, heading, confidence),) = topomap.unexplored_exits
    assert node == c.id and confidence == pytest.approx(0.9)
    to_d = next(x.heading_deg for x in layout.exits("C") if x.to == "D")
    assert abs(wrap180(heading - (to_d - sim.mission_rotation_deg))) < 5.0
    undriven = [e for e in c.exits + c.uncounted_exits if not e.driven]
    assert [e.heading_deg for e in undriven] == [heading]
    # Counted as an exit of C only where the mission may have left pipes unexplored.
    assert len(c.exits) == (2 if counted else 1)
    assert c.kind == ("bend" if counted else "dead_end")
    doc = map_to_dict(topomap, {})
    assert doc["unexplored_exits"] == [{"node": c.id, "heading_deg": round(heading, 6), "confidence": 0.9}]


@pytest.mark.parametrize("seed", [1, 2, 5])
@pytest.mark.parametrize("separation_deg", [3.0, 7.0])
def test_pipes_a_few_degrees_apart_to_different_nodes_are_two_exits(seed: int, separation_deg: float) -> None:
    # Closer than map.split_min_separation_deg, the driven headings alone cannot part them (as
    # before: J mapped with 2 exits of 3); that they end at different nodes, of different
    # lengths, does.
    layout = pair_layout(separation_deg, length_c_m=9.0)
    assert separation_deg < CONFIG.map.split_min_separation_deg
    topomap, sim, route = mapped(layout, seed)
    assert all(len(o.exits_deg) == 2 for o, t in zip(sim.observations, sim.truth, strict=True) if t == "J")
    j = node_at(topomap, sim, "J")
    assert len(j.exits) == 3 and j.kind == "junction"
    assert all(e.driven for e in j.exits) and len({e.pipe for e in j.exits}) == 3
    score = score_map(topomap, layout, sim.truth, sim.mission_rotation_deg, [p for _, p in route if p])
    assert score.visits_correct == score.visits
    assert score.exit_count_correct == score.nodes == len(layout.nodes)


@pytest.mark.parametrize(
    ("far_b", "length_b", "far_heading_b", "exits"),
    [
        (7, 6.0, 180.0, 1),  # one pipe mapped twice between the same two nodes
        (8, 6.05, 181.0, 1),  # a far node mapped twice: one length, arriving from one direction
        (8, 9.0, 181.0, 2),  # different lengths: two pipes
        (8, 6.05, 140.0, 2),  # arriving at their far nodes from different directions: two pipes
        (None, 9.0, 140.0, 1),  # far node unknown: nothing to part them by
    ],
)
def test_close_ends_are_one_exit_only_when_they_may_be_one_pipe(
    far_b: int | None, length_b: float, far_heading_b: float, exits: int
) -> None:
    sigma = (CONFIG.identify.length_sigma_m, CONFIG.identify.length_sigma_fraction)

    def end(edge: int, heading: float, far: int | None, length: float, far_heading: float) -> PipeEnd:
        return PipeEnd(
            edge,
            1,
            NO_PIPE,
            heading,
            heading,
            far,
            far_heading,
            length,
            math.hypot(sigma[0], sigma[1] * length),
        )

    ends = [
        end(0, 10.0, 7, 6.0, 180.0),
        end(1, 14.0, far_b, length_b, far_heading_b),
        end(2, 200.0, 9, 3.0, 20.0),
    ]
    groups = _driven_clusters(
        ends, {}, CONFIG.map.split_min_separation_deg, CONFIG.map.pipe_exit_tolerance_deg
    )
    assert len(groups) == exits + 1
    assert sorted(len(g) for g in groups) == ([1, 2] if exits == 1 else [1, 1, 1])
