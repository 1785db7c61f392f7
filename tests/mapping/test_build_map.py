"""The map of an identified mission, scored against the surveyed layout."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipetopo.config import default_config
from pipetopo.evaluate.score import score_map
from pipetopo.layout import Layout, Node, Pipe, make_layout, straight_pipe
from pipetopo.mapping import build_map, identify
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

CONFIG = default_config()


REALISTIC = SensorErrors()


def make(layout: Layout, seed: int, errors: SensorErrors = REALISTIC, **observe: bool):
    route = route_explore(layout, seed)
    sim = simulate_observations(layout, route, errors, seed, **observe)
    result = identify.run(sim.observations, CONFIG.identify, sim.appearance)
    topomap = build_map.run(result, sim.observations, CONFIG.map, CONFIG.identify, "test")
    return topomap, sim, route


@pytest.mark.parametrize("seed", range(4))
def test_map_matches_the_layout(seed: int) -> None:
    layout = random_layout(25, 3, 500 + seed)
    topomap, sim, route = make(layout, seed)
    score = score_map(topomap, layout, sim.truth, sim.mission_rotation_deg, [p for _, p in route if p])
    assert score.exact
    assert score.exit_count_correct == score.nodes == len(layout.nodes)
    errors = np.array(score.exit_errors_deg)
    # 1.5° per-visit noise, averaged over the visits, drift estimated from revisits.
    assert np.median(errors) < 1.5 and np.percentile(errors, 95) < 4.0
    # 2% odometry scale error, noise 2 cm/sqrt(m), pipes 2-5 m long.
    assert np.median(score.length_errors_m) < 0.12
    assert score.position_rmse_m < 0.4


def test_kinds_exits_and_labels() -> None:
    layout = random_layout(15, 2, 42)
    topomap, sim, _ = make(layout, 42)
    nodes = {n.id: n for n in topomap.nodes}
    assert topomap.nodes[0].kind == "entry" and topomap.nodes[0].x == 0.0 and topomap.nodes[0].y == 0.0
    for node in topomap.nodes[1:]:
        expected = {1: "dead_end", 2: "bend"}.get(len(node.exits), "junction")
        assert node.kind == expected
    # Full exploration: every exit tied to a pipe, each pipe to exactly two exit ends.
    ends = [(n.id, e.pipe) for n in topomap.nodes for e in n.exits]
    assert all(pipe is not None for _, pipe in ends)
    for edge in topomap.edges:
        assert (edge.source, edge.id) in ends and (edge.target, edge.id) in ends
        assert edge.id == f"P{edge.label}"
        assert edge.traversals >= 1 and edge.length_m is not None and edge.length_m > 0
        source_exits = nodes[edge.source].exits_deg
        assert min(abs(((h - edge.heading_source_deg) + 180) % 360 - 180) for h in source_exits) < 1e-6
    assert [e.label for e in topomap.edges] == list(range(1, len(topomap.edges) + 1))
    assert [v.visit for v in topomap.visits] == [o.visit for o in sim.observations]
    assert sum(len(n.visits) for n in topomap.nodes) == len(topomap.visits)


def test_parallel_pipes_make_a_multigraph() -> None:
    a, b = Node("A", 0.0, 0.0, "entry"), Node("B", 4.0, 0.0, "junction")
    c, d = Node("C", -3.0, 0.0, "dead_end"), Node("D", 7.0, 0.0, "dead_end")
    pipes = [
        straight_pipe("P1", a, b, 0.2),
        Pipe("P2", "A", "B", 0.2, 6.3, 60.0, 120.0),
        straight_pipe("P3", c, a, 0.2),
        straight_pipe("P4", b, d, 0.2),
    ]
    layout = make_layout("parallel", [a, b, c, d], pipes)
    topomap, sim, route = make(layout, 3)
    score = score_map(topomap, layout, sim.truth, sim.mission_rotation_deg, [p for _, p in route if p])
    assert score.exact
    graph = topomap.graph()
    node_a = topomap.visits[sim.truth.index("A")].node
    node_b = topomap.visits[sim.truth.index("B")].node
    assert graph.number_of_edges(node_a, node_b) == 2
    lengths = sorted(e.length_m for e in topomap.edges if {e.source, e.target} == {node_a, node_b})
    assert lengths[0] == pytest.approx(4.0, abs=0.3) and lengths[1] == pytest.approx(6.3, abs=0.3)


def test_global_drift_estimate_follows_the_true_drift() -> None:
    # A random-walk drift, which no rate estimate removes: revisits must measure it.
    # (reheading off: it would apply this same estimate inside identification already)
    config = dataclasses.replace(CONFIG.identify, drift_walk_deg_per_sqrt_s=0.1, reheading=False)
    errors = dataclasses.replace(SensorErrors(), imu_drift_deg_per_s=0.0, imu_walk_deg_per_sqrt_s=0.1)
    before = after = 0.0
    for seed in range(80, 83):
        layout = random_layout(30, 4, seed)
        sim = simulate_observations(layout, route_explore(layout, seed), errors, seed)
        result = identify.run(sim.observations, config, sim.appearance)
        estimate = build_map.estimate_drift(result, sim.observations, config)
        # What is left after identification's correction: true drift + correction.
        left = np.array(sim.appearance.drift) + np.array([d.drift_deg for d in result.decisions])
        left -= left[0]
        before += float(np.sqrt(np.mean(left**2)))
        after += float(np.sqrt(np.mean((estimate - left) ** 2)))
    assert before > 3.0
    assert after < 0.6 * before


def test_without_odometry_positions_are_schematic() -> None:
    layout = random_layout(12, 0, 8)
    topomap, _, _ = make(layout, 8, odometry=False)
    assert not topomap.metric
    assert all(e.length_m is None for e in topomap.edges)
    assert any("schematic" in w for w in topomap.warnings)
    assert all(np.isfinite([n.x, n.y]).all() for n in topomap.nodes)


def test_a_one_visit_map_says_it_has_no_pipes_not_no_odometry() -> None:
    # Before: "no odometry, pipes drawn at the nominal length" though odometry was logged and
    # the map has no pipe to draw (HU4 D8).
    layout = random_layout(12, 0, 8)
    route = route_explore(layout, 8)
    sim = simulate_observations(layout, route, REALISTIC, 8)
    first = sim.observations[:1]
    assert first[0].odometry_m is not None  # the odometry log is there
    result = identify.run(first, CONFIG.identify, sim.appearance)
    topomap = build_map.run(result, first, CONFIG.map, CONFIG.identify, "one")
    schematic = [w for w in topomap.warnings if "schematic" in w]
    assert schematic == ["positions are schematic: the map has no pipes, so no length was measured"]
    # The same mission in full is metric: no such warning.
    assert not any("schematic" in w for w in make(layout, 8)[0].warnings)


def test_odometry_that_covers_no_drive_is_named() -> None:
    layout = random_layout(12, 0, 8)
    route = route_explore(layout, 8)
    sim = simulate_observations(layout, route, REALISTIC, 8)
    # The log read at each capture start, but none of the drives between visits.
    cut = [dataclasses.replace(o, distance_m=None, displacement_m=None) for o in sim.observations]
    topomap = build_map.run(
        identify.run(cut, CONFIG.identify, sim.appearance), cut, CONFIG.map, CONFIG.identify
    )
    assert any("the odometry log covers none of the drives" in w for w in topomap.warnings)


@pytest.mark.parametrize("seed", range(3))
def test_without_imu_node_frames_are_tied_by_the_pipes(seed: int) -> None:
    # Each node's exits are first known in the frame of its first visit; the map must put them
    # in one frame (a pipe's two ends point opposite ways), or headings differ node to node.
    layout = random_layout(12, 0, 60 + seed)
    topomap, sim, route = make(layout, seed, imu=False)
    score = score_map(topomap, layout, sim.truth, None, [p for _, p in route if p])
    assert score.exact
    errors = np.array(score.exit_errors_deg)
    assert np.median(errors) < 3.0 and errors.max() < 10.0, np.round(errors, 1)


def test_mismatched_inputs_are_rejected() -> None:
    layout = random_layout(8, 0, 1)
    route = route_explore(layout, 1)
    sim = simulate_observations(layout, route, SensorErrors(), 1)
    result = identify.run(sim.observations, CONFIG.identify, sim.appearance)
    with pytest.raises(ValueError, match="same visits"):
        build_map.run(result, sim.observations[:-1], CONFIG.map, CONFIG.identify)
