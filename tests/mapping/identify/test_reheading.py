"""The second pass over headings turned by the drift of the whole first pass."""

from __future__ import annotations

import dataclasses

import numpy as np

from pipetopo.config import default_config
from pipetopo.mapping import identify
from pipetopo.mapping.identify.reheading import fold, turned
from pipetopo.simulate.synthetic import score_assignment
from tests.mapping.identify.handmade import observe

# Two squares of 10 m side by side, driven round in both directions; the IMU drifts at
# 0.04 °/s (3° a drive), which the online estimate, starting from nothing, learns late.
POSITIONS = {
    "A": (0.0, 0.0),
    "B": (10.0, 0.0),
    "C": (10.0, 10.0),
    "D": (0.0, 10.0),
    "E": (20.0, 0.0),
    "F": (20.0, 10.0),
}
PIPES = [("A", "B"), ("B", "C"), ("C", "D"), ("D", "A"), ("B", "E"), ("E", "F"), ("F", "C")]
ROUTE = ["A", "B", "C", "D", "A", "B", "E", "F", "C", "B", "A", "D", "C", "F", "E", "B", "C", "D", "A"]
RATE = 0.04


def worst_heading_error(reheading: bool) -> float:
    observations = observe(POSITIONS, PIPES, ROUTE, drift_deg_per_s=RATE)
    config = dataclasses.replace(default_config().identify, reheading=reheading)
    result = identify.run(observations, config)
    _, exact = score_assignment(ROUTE, result.assignment)
    assert exact
    # A decision's drift_deg is what it adds to the raw IMU headings: the truth is -RATE * t.
    return max(
        abs(d.drift_deg + RATE * o.time_s) for d, o in zip(result.decisions, observations, strict=True)
    )


def test_the_whole_mission_drift_corrects_headings_better_than_the_online_estimate() -> None:
    online, reheaded = worst_heading_error(False), worst_heading_error(True)
    assert reheaded < 0.7 * online, (online, reheaded)


def test_turned_observations_folded_back_give_the_same_map_frame() -> None:
    observations = observe(POSITIONS, PIPES, ROUTE, drift_deg_per_s=RATE)
    corrections = np.array([-RATE * (o.time_s or 0.0) for o in observations])
    back = turned(observations, corrections)
    for o, b, c in zip(observations, back, corrections.tolist(), strict=True):
        assert b.heading_deg is not None and o.heading_deg is not None
        assert abs(b.heading_deg - (o.heading_deg + c)) < 1e-9
    result = identify.run(back, dataclasses.replace(default_config().identify, reheading=False))
    folded = fold(result, corrections)
    for d, f, c in zip(result.decisions, folded.decisions, corrections.tolist(), strict=True):
        assert abs(f.drift_deg - (d.drift_deg + c)) < 1e-9 and f.exits_deg == d.exits_deg
