"""Map updates: the drift rate estimate keeps following when the rate changes mid-mission."""

from __future__ import annotations

import dataclasses

import numpy as np

from pipetopo.config import default_config
from pipetopo.mapping import identify
from pipetopo.mapping.identify.reheading import turned
from pipetopo.simulate.synthetic import score_assignment
from tests.mapping.identify.handmade import observe
from tests.mapping.identify.test_reheading import PIPES, POSITIONS, ROUTE

# The two squares driven round three times; the gyro holds still for the first half, then
# drifts at 0.02 °/s (a bias that warmed up). A rate estimate settled on the first half
# must still follow the second.
LONG = ROUTE + ROUTE[1:] + ROUTE[1:]


def run(walk: float) -> tuple[bool, float]:
    plain = observe(POSITIONS, PIPES, LONG)
    start = plain[len(plain) // 2].time_s or 0.0
    drift = np.array([0.02 * max(0.0, (o.time_s or 0.0) - start) for o in plain])
    observations = turned(plain, drift)
    config = dataclasses.replace(
        default_config().identify, drift_rate_walk_deg_per_s_sqrt_s=walk, reheading=False
    )
    result = identify.run(observations, config)
    _, exact = score_assignment(LONG, result.assignment)
    worst = max(abs(d.drift_deg + a) for d, a in zip(result.decisions, drift.tolist(), strict=True))
    return exact, worst


def test_a_wandering_rate_estimate_follows_a_rate_that_starts_mid_mission() -> None:
    exact, worst = run(1e-4)
    assert exact
    assert worst < 20.0


def test_a_constant_rate_estimate_loses_the_map_when_the_rate_changes() -> None:
    exact, worst = run(0.0)
    assert not exact or worst > 20.0
