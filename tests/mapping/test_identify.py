"""Identification on observation-level simulations: exact visit assignment against the truth."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import pytest

from pipetopo.config import IdentifyConfig, default_config
from pipetopo.layout import Layout, Node, load_layout, make_layout, straight_pipe
from pipetopo.mapping import identify
from pipetopo.mapping.observe import VisitObservation
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import (
    SensorErrors,
    route_explore,
    route_wander,
    score_assignment,
    simulate_observations,
)

REALISTIC = SensorErrors()
HARD = SensorErrors(
    exit_sigma_deg=2.5,
    miss_probability=0.03,
    imu_drift_deg_per_s=0.02,
    imu_walk_deg_per_sqrt_s=0.05,
    odometry_scale=0.05,
    odometry_sigma_per_sqrt_m=0.05,
    appearance_same=(0.5, 0.15),
    appearance_lookalike=(0.45, 0.15),
)


def config(**changes: object) -> IdentifyConfig:
    return dataclasses.replace(default_config().identify, **changes)


Case = tuple[int, int, bool, identify.Identification]


def run_case(
    layout: Layout,
    seed: int,
    errors: SensorErrors = REALISTIC,
    method: str = "fused",
    wander: int = 0,
    imu: bool = True,
    odometry: bool = True,
) -> Case:
    route = route_wander(layout, seed, wander) if wander else route_explore(layout, seed)
    sim = simulate_observations(layout, route, errors, seed, imu=imu, odometry=odometry)
    result = identify.run(sim.observations, config(method=method), sim.appearance)
    correct, exact = score_assignment(sim.truth, result.assignment)
    return correct, len(route), exact, result


@pytest.mark.parametrize("seed", range(6))
def test_random_trees_are_exact(seed: int) -> None:
    layout = random_layout(12 + 8 * seed, 0, seed)
    correct, visits, exact, _ = run_case(layout, seed)
    assert exact, f"{visits - correct} of {visits} visits wrong"


@pytest.mark.parametrize("seed", range(6))
def test_random_loops_are_exact(seed: int) -> None:
    layout = random_layout(15 + 6 * seed, 2 + seed % 3, 100 + seed)
    correct, visits, exact, result = run_case(layout, seed)
    assert exact, f"{visits - correct} of {visits} visits wrong"
    # Every loop closes on a known node: one pipe per layout pipe, no duplicates.
    assert len(result.nodes) == len(layout.nodes)
    assert len(result.edges) == len(layout.pipes)


@pytest.mark.parametrize("seed", range(3))
def test_joystick_routes_are_exact(seed: int) -> None:
    layout = random_layout(20, 3, 200 + seed)
    correct, visits, exact, _ = run_case(layout, seed, wander=90)
    assert exact, f"{visits - correct} of {visits} visits wrong"


@pytest.mark.parametrize("name", ["net1", "anytown", "net3"])
def test_epanet_networks_full_of_loops(shared_data: Path, name: str) -> None:
    layout = load_layout(shared_data / "layouts" / f"epanet-{name}.yaml", merge_zero_length=True)
    correct, visits, exact, _ = run_case(layout, 1)
    assert exact, f"{visits - correct} of {visits} visits wrong"


def test_hard_errors_stay_above_99_percent() -> None:
    correct = total = 0
    for seed in range(6):
        layout = random_layout(30, 3, 300 + seed)
        c, n, _, _ = run_case(layout, seed, errors=HARD)
        correct += c
        total += n
    assert correct / total >= 0.99


def lookalike_grid() -> Layout:
    """A 3x3 grid of crosses and tees: many junctions of one shape and orientation, 4 loops."""
    nodes = [
        Node(f"G{i}{j}", 4.0 * i, 4.0 * j, "entry" if i == j == 0 else "junction")
        for i in range(3)
        for j in range(3)
    ]
    by_id = {n.id: n for n in nodes}
    pipes = []
    for i in range(3):
        for j in range(3):
            if i < 2:
                pipes.append(straight_pipe(f"H{i}{j}", by_id[f"G{i}{j}"], by_id[f"G{i + 1}{j}"], 0.2))
            if j < 2:
                pipes.append(straight_pipe(f"V{i}{j}", by_id[f"G{i}{j}"], by_id[f"G{i}{j + 1}"], 0.2))
    return make_layout("grid", nodes, pipes)


def test_lookalikes_with_high_appearance_scores() -> None:
    # Different junctions of one shape score almost like revisits (parallax, dark openings).
    errors = dataclasses.replace(REALISTIC, appearance_same=(0.55, 0.12), appearance_lookalike=(0.5, 0.12))
    for seed in range(4):
        correct, visits, exact, _ = run_case(lookalike_grid(), seed, errors=errors)
        assert exact, f"seed {seed}: {visits - correct} of {visits} visits wrong"


def test_thesis_ch3_merges_lookalikes_and_ch4_duplicates_loop_closures() -> None:
    errors = dataclasses.replace(REALISTIC, appearance_lookalike=(0.45, 0.05))
    layout = lookalike_grid()
    _, _, exact_ch3, ch3 = run_case(layout, 0, errors=errors, method="thesis-ch3")
    _, _, exact_ch4, ch4 = run_case(layout, 0, errors=errors, method="thesis-ch4")
    _, _, exact_fused, fused = run_case(layout, 0, errors=errors)
    assert exact_fused and len(fused.nodes) == 9
    assert not exact_ch3 and len(ch3.nodes) < 9  # look-alikes above 0.36 are merged
    assert not exact_ch4 and len(ch4.nodes) > 9  # every loop closure is a new node


def test_beam_of_one_is_worse_than_the_search_on_hard_data() -> None:
    correct = {}
    for beam in (1, 8):
        total = right = 0
        for seed in range(4):
            layout = random_layout(30, 4, 400 + seed)
            route = route_explore(layout, seed)
            sim = simulate_observations(layout, route, HARD, seed)
            result = identify.run(sim.observations, config(beam_width=beam), sim.appearance)
            c, _ = score_assignment(sim.truth, result.assignment)
            right += c
            total += len(route)
        correct[beam] = right / total
    assert correct[8] >= correct[1]


def test_drift_rate_is_estimated_from_revisits() -> None:
    layout = random_layout(40, 3, 7)
    errors = dataclasses.replace(REALISTIC, imu_drift_deg_per_s=0.01, imu_walk_deg_per_sqrt_s=0.0)
    route = route_explore(layout, 7)
    sim = simulate_observations(layout, route, errors, 7)
    result = identify.run(sim.observations, config(), sim.appearance)
    assert score_assignment(sim.truth, result.assignment)[1]
    # The correction at the last visit cancels most of the drift accumulated by then.
    last = sim.observations[-1]
    true_drift = sim.appearance.drift[-1]
    assert abs(true_drift) > 5.0
    assert abs(true_drift + result.decisions[-1].drift_deg) < 0.25 * abs(true_drift)
    assert last.time_s is not None


def test_without_imu_trees_still_map() -> None:
    layout = random_layout(12, 0, 3)
    _, _, exact, result = run_case(layout, 3, imu=False)
    assert exact
    assert result.warnings and "IMU" in result.warnings[0]


@pytest.mark.parametrize("odometry", [True, False])
def test_no_visit_closes_a_loop_onto_the_node_just_left(odometry: bool) -> None:
    # Layouts have no pipe from a node to itself, whatever the cues; without an IMU (nor a
    # position to prune by) look-alike appearance and a missed exit once made a dead end the
    # node before it.
    for seed in range(8):
        layout = random_layout(10, 1, 700 + seed)
        _, _, _, result = run_case(layout, seed, HARD, imu=False, odometry=odometry)
        nodes = [d.node for d in result.decisions]
        assert all(a != b for a, b in itertools.pairwise(nodes)), (seed, nodes)


def test_without_odometry_loops_still_map() -> None:
    layout = random_layout(15, 2, 5)
    _, _, exact, result = run_case(layout, 5, odometry=False)
    assert exact
    assert any("odometry" in w for w in result.warnings)
    assert all(e.length_m is None for e in result.edges)


def test_every_decision_records_its_evidence() -> None:
    layout = random_layout(10, 1, 9)
    _, _, _, result = run_case(layout, 9)
    assert result.decisions[0].decision == "new"
    for decision in result.decisions[1:]:
        assert "terms" in decision.evidence and "alternatives" in decision.evidence
        assert decision.edge is not None
        if decision.decision == "known":
            assert {"exits", "position", "appearance", "structure"} <= set(decision.evidence["terms"])


def test_labels_follow_first_traversal() -> None:
    layout = random_layout(12, 2, 4)
    _, _, _, result = run_case(layout, 4)
    first_seen = []
    for decision in result.decisions[1:]:
        if decision.edge not in first_seen:
            first_seen.append(decision.edge)
    assert first_seen == sorted(first_seen) == list(range(len(result.edges)))


def test_bad_input_is_rejected() -> None:
    with pytest.raises(ValueError, match="at least one visit"):
        identify.run([], config())
    good = VisitObservation("a", 0, (0.0, 180.0))
    with pytest.raises(ValueError, match="visit order"):
        identify.run([good, dataclasses.replace(good, index=5)], config())
    with pytest.raises(ValueError, match="finite"):
        identify.run([dataclasses.replace(good, exits_deg=(float("nan"),))], config())


def test_deterministic() -> None:
    layout = random_layout(20, 3, 12)
    first = run_case(layout, 12)[3]
    second = run_case(layout, 12)[3]
    assert first.assignment == second.assignment
    assert first.log_likelihood == second.log_likelihood


def test_appearance_is_calibrated_on_the_mission() -> None:
    # A clean mission: revisits score about 0.85, different junctions about 0.3 (the configured
    # model says 0.6 and 0.25); the calibration measures that from the first identification.
    errors = dataclasses.replace(
        REALISTIC,
        appearance_same=(0.85, 0.05),
        appearance_lookalike=(0.35, 0.1),
        appearance_different=(0.3, 0.1),
    )
    layout = random_layout(20, 2, 31)
    route = route_explore(layout, 31)
    sim = simulate_observations(layout, route, errors, 31)
    first = identify.run(sim.observations, config(appearance_calibration=False), sim.appearance)
    calibrated = identify.calibrate_appearance(first, sim.observations, sim.appearance, config())
    assert calibrated is not None
    assert abs(calibrated.appearance_same_mean - 0.85) < 0.03
    assert 0.03 < calibrated.appearance_same_sigma < 0.08
    assert 0.25 < calibrated.appearance_different_mean < 0.4
    result = identify.run(sim.observations, config(), sim.appearance)
    assert result.notes and "appearance calibrated" in result.notes[0]
    assert score_assignment(sim.truth, result.assignment)[1]
    # Too short a mission to measure anything: the configured model stays.
    short = simulate_observations(layout, route[:6], errors, 31)
    assert identify.run(short.observations, config(), short.appearance).notes == ()


def test_a_visit_without_exits_can_still_be_a_revisit() -> None:
    # The geometry found no exit at a loop closure (a known junction reached by a new pipe, so
    # no mapped pipe predicts it): the exit count must not prune its node from the candidates.
    layout = random_layout(12, 2, 41)
    route = route_explore(layout, 41)
    sim = simulate_observations(layout, route, REALISTIC, 41)
    revisit = next(
        k
        for k, (node, pipe) in enumerate(route)
        if node in [n for n, _ in route[:k]]
        and pipe not in [p for _, p in route[:k]]
        and len(layout.exits_deg(node)) >= 3
    )
    observations = list(sim.observations)
    observations[revisit] = dataclasses.replace(observations[revisit], exits_deg=())
    result = identify.run(observations, config(), sim.appearance)
    correct, exact = score_assignment(sim.truth, result.assignment)
    assert exact, (revisit, correct, len(route))
