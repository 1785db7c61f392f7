"""The route: the thesis rule step by step, coverage of every pipe, the random alternative."""

from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import pytest
import yaml

from pipetopo.errors import LayoutError
from pipetopo.layout import Layout, parse_layout, wrap_deg
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.route import Route, exploration_route, random_route
from tests.simulate.conftest import LOOP_LAYOUT


def assert_consistent(layout: Layout, route: Route) -> None:
    """Each drive leaves by the pipe the next stop arrives by, from its other end; entry to entry."""
    steps = route.steps
    assert steps[0].node == layout.entry.id and steps[0].arrive_via is None
    assert steps[-1].node == layout.entry.id and steps[-1].leave_via is None
    for here, there in itertools.pairwise(steps):
        assert here.leave_via == there.arrive_via
        assert layout.pipe(here.leave_via).other_end(here.node) == there.node


def test_thesis_rule_on_a_hand_checked_loop(loop_layout: Layout) -> None:
    route = exploration_route(loop_layout)
    # Exits (deg): B: P3 0, P2 90, P1 180, P6 301; D: P4 0, P3 180, P5 239; F: P5 59, P6 121.
    # A -> B by P1 (arrival pipe at 180): the first exit counter-clockwise from 180 is P6 (the
    # robot faces east, P6 is 59° to its right) -> F -> D by P5 (239): P4 (121° on) before P3
    # (301°) -> E, a dead end: back to D. D by P4: P3 is left -> B, known and reached by a new
    # pipe: a loop closure, turn back to D. D has nothing new: back by its first pipe P5 to F,
    # then by F's first pipe P6 to B. B by P6 (301): P2 -> C, a dead end, back to B, then home.
    assert route.nodes == ("A", "B", "F", "D", "E", "D", "B", "D", "F", "B", "C", "B", "A")
    assert (route.steps[6].arrive_via, route.steps[6].leave_via) == ("P3", "P3")
    assert (route.steps[7].leave_via, route.steps[8].leave_via) == ("P5", "P6")
    assert_consistent(loop_layout, route)
    assert Counter(route.pipes_driven) == {p.id: 2 for p in loop_layout.pipes}


def rule_choice(
    layout: Layout,
    route: Route,
    index: int,
    explored: set[str],
    first_pipe: dict[str, str | None],
    visited: set[str],
    came_new: bool,
) -> str | None:
    """What the thesis rule says the robot must do at step ``index`` (an independent statement)."""
    step = route.steps[index]
    if step.arrive_via is not None and came_new and step.node in visited:
        return step.arrive_via
    unexplored = [e for e in layout.exits(step.node) if e.pipe.id not in explored]
    if unexplored:
        if step.arrive_via is None:
            arrival = wrap_deg(route.start_heading_deg + 180.0)
        else:
            arrival = layout.pipe(step.arrive_via).heading_at(step.node)
        turns = {e.pipe.id: wrap_deg(e.heading_deg - arrival) or 360.0 for e in unexplored}
        return min(turns, key=lambda p: (turns[p], p))
    return first_pipe.get(step.node)


@pytest.mark.parametrize(("junctions", "loops", "seed"), [(8, 0, 1), (15, 4, 2), (40, 12, 3)])
def test_rule_route_obeys_the_rule_and_covers_every_pipe(junctions: int, loops: int, seed: int) -> None:
    layout = random_layout(junctions, loops, seed)
    route = exploration_route(layout)
    assert_consistent(layout, route)
    explored: set[str] = set()
    visited: set[str] = set()
    first_pipe: dict[str, str | None] = {layout.entry.id: None}
    came_new = False
    for index, step in enumerate(route.steps):
        assert step.leave_via == rule_choice(layout, route, index, explored, first_pipe, visited, came_new)
        visited.add(step.node)
        if step.leave_via is None:
            break
        came_new = step.leave_via not in explored
        explored.add(step.leave_via)
        first_pipe.setdefault(layout.pipe(step.leave_via).other_end(step.node), step.leave_via)
    # Every pipe driven exactly twice (there and back), every node visited.
    assert Counter(route.pipes_driven) == {p.id: 2 for p in layout.pipes}
    assert set(route.nodes) == {n.id for n in layout.nodes}
    # Visits: one at the start, then one per drive.
    assert len(route.steps) == 2 * len(layout.pipes) + 1


def test_random_route_covers_every_pipe_and_returns() -> None:
    layout = random_layout(20, 5, 4)
    routes = [random_route(layout, np.random.default_rng(seed)) for seed in range(3)]
    for route in routes:
        assert_consistent(layout, route)
        assert set(route.pipes_driven) == {p.id for p in layout.pipes}
    assert routes[0] == random_route(layout, np.random.default_rng(0))
    assert len({r.nodes for r in routes}) == 3
    assert all(r.nodes != exploration_route(layout).nodes for r in routes)


def test_unreachable_nodes_are_named() -> None:
    data = yaml.safe_load(LOOP_LAYOUT)
    data["nodes"] += [{"id": "X", "x": 20.0, "y": 0.0}, {"id": "Y", "x": 23.0, "y": 0.0}]
    data["pipes"].append({"id": "P9", "from": "X", "to": "Y", "diameter_m": 0.2})
    with pytest.raises(LayoutError, match="X, Y"):
        exploration_route(parse_layout(data))
