"""Scoring: a closure by the second pipe of a pair that every visit saw as one exit."""

from __future__ import annotations

import dataclasses
import math

from pipetopo.config import IdentifyConfig, default_config
from pipetopo.mapping import identify
from pipetopo.simulate.synthetic import score_assignment
from tests.mapping.identify.handmade import heading, observe

# J has three pipes: west to S, east to A and, 24° from that, to B. The two eastern pipes are
# seen as one exit at every visit of J. The robot maps S-J-A by that exit, drives A-B and
# comes back into J by the B pipe, the one never driven, then leaves for S.
B = (10.0 * math.cos(math.radians(24.0)), 10.0 * math.sin(math.radians(24.0)))
POSITIONS = {"S": (-10.0, 0.0), "J": (0.0, 0.0), "A": (10.0, 0.0), "B": B}
PIPES = [("S", "J"), ("J", "A"), ("A", "B"), ("B", "J")]
ROUTE = ["S", "J", "A", "B", "J", "S"]
MERGED = {"J": (heading(POSITIONS["J"], POSITIONS["A"]), heading(POSITIONS["J"], POSITIONS["B"]))}
STUBS = {"S": (180.0,), "A": (0.0,), "B": (90.0,)}


def config(**changes: object) -> IdentifyConfig:
    return dataclasses.replace(default_config().identify, commit_depth=2, **changes)


def test_a_closure_by_the_hidden_second_pipe_of_a_merged_pair_is_taken() -> None:
    observations = observe(POSITIONS, PIPES, ROUTE, stubs=STUBS, merged=MERGED)
    assert len(observations[1].exits_deg) == 2  # J seen with two exits for three pipes
    result = identify.run(observations, config())
    correct, exact = score_assignment(ROUTE, result.assignment)
    assert exact, f"{len(ROUTE) - correct} visits wrong: {result.assignment}"
    j = next(n for n in result.nodes if n.id == result.assignment[1])
    # The pipe arrived by is a third exit of J, next to the merged one: both eastern pipes
    # and the western one are tied.
    assert len(j.exit_pipe) == 3 and all(p >= 0 for p in j.exit_pipe)


def test_without_merged_arrivals_the_closure_is_refused() -> None:
    observations = observe(POSITIONS, PIPES, ROUTE, stubs=STUBS, merged=MERGED)
    cfg = config()
    result = identify.run(observations, config(merged_arrival_log_prior=cfg.violation_log_likelihood))
    _, exact = score_assignment(ROUTE, result.assignment)
    assert not exact
    assert result.assignment[4] != result.assignment[1]  # J's second visit taken for a new node
