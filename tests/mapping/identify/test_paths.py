"""identify.paths.map_paths (and the committed map's cached adjacency it reads): against a plain Dijkstra."""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import replace
from pathlib import Path

import pytest

from pipetopo.config import load_config
from pipetopo.mapping import identify
from pipetopo.mapping.identify import paths
from pipetopo.mapping.identify.committed import CommittedMap, edge_of, node_of
from pipetopo.mapping.identify.paths import map_paths
from pipetopo.mapping.identify.state import NO_PIPE, EdgeState, Hypothesis, NodeState
from tests.mapping.identify.epanet import simulated

UNKNOWN_M = 4.0
SIGMA_PER_M = 0.02


def _node(node_id: int, pipes: list[int], x: float, y: float) -> NodeState:
    n = len(pipes)
    return NodeState(node_id, (1.0,) * n, (0.0,) * n, (1,) * n, tuple(pipes), x, y, 0.0, 0.0, (node_id,))


def _random_map(
    rng: random.Random, n_nodes: int, n_edges: int
) -> tuple[dict[int, NodeState], list[EdgeState]]:
    """Nodes with pipes between random pairs (some of unknown length, some with loop slack)."""
    pipes: dict[int, list[int]] = {k: [] for k in range(n_nodes)}
    edges = []
    for e in range(n_edges):
        a, b = rng.sample(range(n_nodes), 2)
        known = rng.random() < 0.8
        edges.append(
            EdgeState(
                e, a, b, len(pipes[a]), len(pipes[b]),
                rng.uniform(1.0, 30.0) if known else 0.0, int(known), 0.0, 0.0, 0,
                math.nan, math.nan, 1, rng.choice([0.0, 0.0, rng.uniform(0.0, 2.0)]),
            )
        )  # fmt: skip
        pipes[a].append(e)
        pipes[b].append(e)
    for k in range(n_nodes):
        if rng.random() < 0.2:
            pipes[k].append(NO_PIPE)  # an unexplored exit
    nodes = {k: _node(k, pipes[k], rng.uniform(0, 100), rng.uniform(0, 100)) for k in range(n_nodes)}
    return nodes, edges


def _hypothesis(nodes: dict[int, NodeState], edges: dict[int, EdgeState]) -> Hypothesis:
    return Hypothesis(0.0, (), nodes, edges, 0, 0, -1, 0.0, 0.0, 0.0, 0.0, 1.0, math.nan)


def _reference_paths(
    base: CommittedMap,
    h: Hypothesis,
    start: int,
    targets: set[int],
    cutoff: float,
    unknown_m: float = UNKNOWN_M,
) -> dict[int, float]:
    """Dijkstra straight over the records, nothing cached (the definition)."""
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
        for k, pipe in enumerate(node_of(base, h, node_id).exit_pipe):
            if pipe == NO_PIPE:
                continue
            edge = edge_of(base, h, pipe)
            other = edge.other_end(node_id, k)[0]
            length = edge.length_m if edge.length_m is not None else unknown_m
            length += edge.slack_m / SIGMA_PER_M
            if dist + length <= cutoff and dist + length < best.get(other, math.inf):
                best[other] = dist + length
                heapq.heappush(heap, (dist + length, other))
    return found


def test_map_paths_equal_a_plain_dijkstra_under_overlays_and_commits() -> None:
    rng = random.Random(7)
    for trial in range(30):
        nodes, edges = _random_map(rng, 40, 70)
        base = CommittedMap(cell_m=4.0)
        for node in nodes.values():
            base.put_node(node)
        for edge in edges:
            base.put_edge(edge)
        for _ in range(6):
            # A hypothesis's overlay: pipes re-measured or given slack by a loop correction,
            # nodes moved (same pipes) or with a pipe cut off.
            overlay_edges = {
                e.id: replace(e, length_sum=e.length_sum * rng.uniform(0.5, 1.5), slack_m=rng.uniform(0, 1))
                for e in rng.sample(edges, 5)
            }
            overlay_nodes = {k: replace(nodes[k], x=nodes[k].x + 1.0) for k in rng.sample(range(40), 5)}
            for k in rng.sample(range(40), 3):
                cut = list(nodes[k].exit_pipe)
                if cut:
                    cut[0] = NO_PIPE
                overlay_nodes[k] = replace(nodes[k], exit_pipe=tuple(cut))
            h = _hypothesis(overlay_nodes, overlay_edges)
            start = rng.randrange(40)
            targets = set(rng.sample(range(40), 6))
            cutoff = rng.choice([30.0, 80.0, 1e9])
            got = map_paths(base, h, start, targets, cutoff, UNKNOWN_M, SIGMA_PER_M)
            assert got == _reference_paths(base, h, start, targets, cutoff), trial
            # The committed map changes (a commit): the cached adjacency must follow.
            edge = rng.choice(edges)
            changed = replace(base.edges[edge.id], length_sum=rng.uniform(1.0, 30.0), length_count=1)
            base.put_edge(changed)
            k = rng.randrange(40)
            pipes = list(base.nodes[k].exit_pipe)
            rng.shuffle(pipes)
            base.put_node(replace(base.nodes[k], exit_pipe=tuple(pipes)))


def test_the_cached_adjacency_is_dropped_when_the_path_lengths_change() -> None:
    nodes, edges = _random_map(random.Random(3), 10, 20)
    base = CommittedMap(cell_m=4.0)
    for node in nodes.values():
        base.put_node(node)
    for edge in edges:
        base.put_edge(edge)
    h = _hypothesis({}, {})
    found = []
    for unknown in (UNKNOWN_M, 40.0):
        got = map_paths(base, h, 0, set(range(1, 10)), 1e9, unknown, SIGMA_PER_M)
        assert got == _reference_paths(base, h, 0, set(range(1, 10)), 1e9, unknown)
        found.append(got)
    assert found[0] != found[1]  # the unknown length mattered


def _committed(nodes: dict[int, NodeState], edges: list[EdgeState]) -> CommittedMap:
    base = CommittedMap(cell_m=4.0)
    for node in nodes.values():
        base.put_node(node)
    for edge in edges:
        base.put_edge(edge)
    return base


def test_a_resumed_search_finds_what_a_fresh_one_finds() -> None:
    # One hypothesis searched again and again from one node (its departures, the wide search,
    # a loop's length): each call pops on from where the last stopped, at its own reach.
    rng = random.Random(11)
    cut_short = 0
    for trial in range(30):
        nodes, edges = _random_map(rng, 40, 70)
        base = _committed(nodes, edges)
        overlay = {e.id: replace(e, slack_m=rng.uniform(0, 1)) for e in rng.sample(edges, 5)}
        h = _hypothesis({}, overlay)
        start = rng.randrange(40)
        for _ in range(5):
            targets = set(rng.sample(range(40), 4))
            reach = rng.choice([5.0, 20.0, 60.0, math.inf])
            got = map_paths(base, h, start, targets, 80.0, UNKNOWN_M, SIGMA_PER_M, reach)
            want = _reference_paths(base, h, start, targets, 80.0)
            # What it returns is the full search's; it may leave out only what lies beyond reach.
            assert all(want.get(k) == v for k, v in got.items()), trial
            assert {k for k, v in want.items() if v <= reach} <= got.keys(), trial
            cut_short += len(want) > len(got)
        # A commit changes the committed map: the kept search is dropped, not resumed.
        edge = rng.choice(edges)
        base.put_edge(replace(base.edges[edge.id], length_sum=rng.uniform(1.0, 30.0), length_count=1))
        targets = set(range(40))
        got = map_paths(base, h, start, targets, 80.0, UNKNOWN_M, SIGMA_PER_M)
        assert got == _reference_paths(base, h, start, targets, 80.0), trial
    assert cut_short  # the reach did stop some searches short


def test_neighbour_lists_handed_on_give_what_reading_every_record_gives(
    shared_data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Hypotheses hand their record-read neighbour lists to the hypotheses made from them, less
    # what a visit or a commit changed (loop corrections move many nodes and re-slack pipes):
    # the decisions and the map must be those of searches that read every record afresh.
    sim = simulated(shared_data, "ky4", 400, 2)
    settings = load_config(["sim-realistic"]).identify
    handed = identify.run(sim.observations, settings, sim.appearance)
    reads = {"calls": 0}
    original = paths._links

    def fresh(*args: object) -> dict[object, object]:
        reads["calls"] += 1
        original(*args)  # type: ignore[arg-type]
        return {}

    monkeypatch.setattr(paths, "_links", fresh)
    afresh = identify.run(sim.observations, settings, sim.appearance)
    assert reads["calls"] > 100 and sum(d.decision == "known" for d in afresh.decisions) > 50
    assert repr((handed.decisions, handed.nodes, handed.edges)) == repr(
        (afresh.decisions, afresh.nodes, afresh.edges)
    )


def test_a_moved_nodes_committed_list_is_handed_on_with_the_hypothesis() -> None:
    # Loop corrections leave many nodes moved, their pipes unchanged: a search reads each one's
    # committed list once, keeps it with the hypothesis's lists, and a search of a hypothesis
    # those lists are handed to finds the same paths without reading them again.
    nodes, edges = _random_map(random.Random(5), 30, 50)
    base = _committed(nodes, edges)
    moved = {k: replace(node, x=node.x + 1.0) for k, node in nodes.items()}
    h = _hypothesis(moved, {})
    targets = set(range(1, 30))
    got = map_paths(base, h, 0, targets, 1e9, UNKNOWN_M, SIGMA_PER_M)
    assert got == _reference_paths(base, h, 0, targets, 1e9)
    (search,) = (v for k, v in h.memo.items() if k != "version")
    assert search.settled and set(search.settled) <= h.links.keys()
    child = replace(h, links=h.links)  # a fresh memo: searched again, from the lists handed on
    for k in search.settled:
        base.adjacency.pop(k, None)  # what the search would read afresh is gone
    got_again = map_paths(base, child, 0, targets, 1e9, UNKNOWN_M, SIGMA_PER_M)
    assert got_again == got and not base.adjacency.keys() & set(search.settled)
