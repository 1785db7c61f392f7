"""Observation-level simulation: any route of simulate.route drives it, and the scoring of assignments."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipetopo.layout import load_layout
from pipetopo.simulate.route import exploration_route, random_route
from pipetopo.simulate.synthetic import SensorErrors, score_assignment, simulate_observations, stops

TREE6 = Path(__file__).resolve().parents[2] / "sample_missions" / "tree6" / "layout.yaml"


def test_a_route_of_the_renderer_drives_the_same_visits_as_its_pairs() -> None:
    layout = load_layout(TREE6)
    for route in (exploration_route(layout), random_route(layout, np.random.default_rng(4))):
        pairs = stops(route)
        assert [n for n, _ in pairs] == list(route.nodes)
        assert [p for _, p in pairs[1:]] == list(route.pipes_driven)
        by_route = simulate_observations(layout, route, SensorErrors(), 5)
        by_pairs = simulate_observations(layout, pairs, SensorErrors(), 5)
        assert by_route.observations == by_pairs.observations
        assert by_route.truth == route.nodes
        # Each drive's odometry is its pipe's length within the scale error and 4 sigma of noise.
        errors = SensorErrors()
        for (_, pipe), o in zip(pairs[1:], by_route.observations[1:], strict=True):
            length = layout.pipe(pipe).length_m
            bound = errors.odometry_scale * length + 4 * errors.odometry_sigma_per_sqrt_m * length**0.5
            assert o.distance_m is not None and abs(o.distance_m - length) <= bound


def test_score_assignment_counts_the_visits_a_wrong_merge_breaks() -> None:
    truth = ("a", "b", "a", "c", "b")
    assert score_assignment(truth, (0, 1, 0, 2, 1)) == (5, True)
    assert score_assignment(truth, (7, 3, 7, 9, 3)) == (5, True)  # node ids are arbitrary
    # c merged into a: visit 3 is wrong, the rest right.
    assert score_assignment(truth, (0, 1, 0, 0, 1)) == (4, False)
