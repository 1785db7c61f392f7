"""The scorer behind every mapping benchmark number: it must catch wrong maps, not only pass right ones."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pipetopo.config import default_config
from pipetopo.evaluate.core import evaluate
from pipetopo.evaluate.registration import fit_transform
from pipetopo.evaluate.score import score_map, visit_correctness
from pipetopo.mapping import build_map, identify
from pipetopo.mapping.graph_io import map_to_dict
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

CONFIG = default_config()


def test_visit_correctness_by_first_visits() -> None:
    # Node names are arbitrary: only the partition and first-visit order matter.
    assert visit_correctness(["A", "B", "A"], ["N0", "N1", "N0"]) == [True, True, True]
    # B wrongly merged into A's node: that visit is wrong, the rest right.
    assert visit_correctness(["A", "B", "A"], ["N0", "N0", "N0"]) == [True, False, True]
    # A's revisit made a duplicate node.
    assert visit_correctness(["A", "B", "A"], ["N0", "N1", "N2"]) == [True, True, False]
    with pytest.raises(ValueError, match="2 truth visits but 1"):
        visit_correctness(["A", "B"], ["N0"])


def test_fit_transform_recovers_rotation_and_translation() -> None:
    rng = np.random.default_rng(3)
    points = rng.normal(size=(12, 2)) * 5
    angle = math.radians(37.0)
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved = points @ rotation.T + [4.0, -2.0]
    found, t, scale = fit_transform(points, moved)
    assert found == pytest.approx(37.0, abs=1e-9) and t == pytest.approx([4.0, -2.0]) and scale == 1.0
    # With the scale estimated (schematic maps), a map drawn at half size is found so.
    _, _, half = fit_transform(points, moved * 0.5, with_scale=True)
    assert half == pytest.approx(0.5)


def _mapped(seed: int):
    layout = random_layout(12, 2, seed)
    route = route_explore(layout, seed)
    sim = simulate_observations(layout, route, SensorErrors(), seed)
    result = identify.run(sim.observations, CONFIG.identify, sim.appearance)
    topomap = build_map.run(result, sim.observations, CONFIG.map, CONFIG.identify, "test")
    return layout, sim, topomap, [p for _, p in route if p]


def test_right_map_scores_exact_and_small_errors() -> None:
    layout, sim, topomap, driven = _mapped(71)
    score = score_map(topomap, layout, sim.truth, sim.mission_rotation_deg, driven)
    assert score.exact and score.visits_correct == score.visits == len(sim.truth)
    assert score.exit_count_correct == score.nodes == len(layout.nodes)
    assert len(score.exit_errors_deg) == sum(len(layout.exits_deg(n.id)) for n in layout.nodes)
    assert max(score.exit_errors_deg) < 6.0
    # Fitting the frame rotation (from the positions) gives nearly the same errors.
    estimated = score_map(topomap, layout, sim.truth, None, driven)
    assert np.median(estimated.exit_errors_deg) == pytest.approx(np.median(score.exit_errors_deg), abs=0.5)
    # And the survey alone finds the same correspondence.
    survey = score_map(topomap, layout, sim.truth, None, driven).report["correspondence"]
    alone = evaluate(map_to_dict(topomap, {}), layout, CONFIG.evaluate)
    assert alone["correspondence"] == survey and not alone["registration"]["ambiguous"]


def test_wrong_rotation_wrong_visit_and_missing_pipe_are_caught() -> None:
    layout, sim, topomap, driven = _mapped(72)
    turned = score_map(topomap, layout, sim.truth, sim.mission_rotation_deg + 20.0, driven)
    assert np.median(turned.exit_errors_deg) > 15.0
    # One revisit assigned to the wrong (existing) node.
    revisit = next(i for i, t in enumerate(sim.truth) if t in sim.truth[:i])
    wrong_node = next(v.node for v in topomap.visits if v.node != topomap.visits[revisit].node)
    visits = list(topomap.visits)
    visits[revisit] = dataclasses.replace(visits[revisit], node=wrong_node)
    relabelled = dataclasses.replace(topomap, visits=tuple(visits))
    score = score_map(relabelled, layout, sim.truth, sim.mission_rotation_deg, driven)
    assert not score.exact and score.visits_correct == score.visits - 1
    # A pipe missing from the map breaks the topology even with every visit right.
    fewer = dataclasses.replace(topomap, edges=topomap.edges[:-1])
    assert not score_map(fewer, layout, sim.truth, sim.mission_rotation_deg, driven).exact
