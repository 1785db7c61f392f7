"""Map updates: the drift rate estimate keeps following when the rate changes mid-mission; a
closed loop's length is searched for past where the candidates' search stopped."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from pipetopo.config import default_config
from pipetopo.mapping import identify
from pipetopo.mapping.identify.committed import CommittedMap
from pipetopo.mapping.identify.evidence import first_context
from pipetopo.mapping.identify.reheading import turned
from pipetopo.mapping.identify.state import EdgeState, Hypothesis, NodeState
from pipetopo.mapping.identify.updates import _loop_path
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


def test_a_loop_length_is_searched_for_past_a_search_stopped_short() -> None:
    # A chain 0 - 1 - 2 - 3 of 10 m pipes; the candidates' search from 0 stopped short of 3.
    base = CommittedMap(cell_m=4.0)
    for k in range(4):
        pipes = tuple(p for p in (k - 1, k) if 0 <= p < 3)
        base.put_node(NodeState(k, (1.0,) * len(pipes), (0.0,) * len(pipes), (1,) * len(pipes), pipes,
                                10.0 * k, 0.0, 0.0, 0.0, (k,)))  # fmt: skip
    for k in range(3):
        base.put_edge(EdgeState(k, k, k + 1, 1 if k else 0, 0, 10.0, 1, 10.0, 0.0, 1, 0.0, 0.0, 1))
    h = Hypothesis(0.0, (), {}, {}, 4, 3, 0, 0.0, 0.0, 0.0, 0.0, 1.0, math.nan)
    config = default_config().identify
    (o,) = observe({"A": (0.0, 0.0)}, [], ["A"])
    ctx = dataclasses.replace(first_context(o), a=base.nodes[0], paths={1: 10.0})
    assert _loop_path(base, h, dataclasses.replace(ctx, paths_short=True), 3, config) == 30.0
    assert _loop_path(base, h, ctx, 3, config) == math.inf  # the search went all the way
    assert _loop_path(base, h, ctx, 1, config) == 10.0
