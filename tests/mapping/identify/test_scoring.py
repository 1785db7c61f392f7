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


# Two pipes leave J due east, to A (10 m) and on to B (20 m; KY4's J-853/J-854/J-873 are drawn
# so): every visit of J sees them as one exit, as every visit of B sees its two western pipes.
# The robot maps J-A-B, then drives J-B by the long pipe (a hidden departure and a merged
# arrival at B), and later A-B again: B then has two exits due west, one seen, one known only
# from the drive, and the robot comes in by the short pipe's.
LINE = {"S": (-10.0, 0.0), "J": (0.0, 0.0), "A": (10.0, 0.0), "B": (20.0, 0.0)}
LINE_PIPES = [("S", "J"), ("J", "A"), ("A", "B"), ("J", "B")]
LINE_ROUTE = ["S", "J", "A", "B", "A", "J", "B", "J", "A", "B", "A", "J", "S"]
LINE_MERGED = {"J": (0.0, 0.0), "B": (180.0, 180.0)}
LINE_STUBS = {"S": (180.0,), "A": (270.0,), "B": (90.0,)}


def test_a_pair_split_by_a_drive_is_driven_again_at_no_cost() -> None:
    observations = observe(LINE, LINE_PIPES, LINE_ROUTE, stubs=LINE_STUBS, merged=LINE_MERGED)
    assert len(observations[3].exits_deg) == 2  # B seen with two exits for three pipes
    cfg = dataclasses.replace(default_config().identify, commit_depth=4)
    result = identify.run(observations, cfg)
    correct, exact = score_assignment(LINE_ROUTE, result.assignment)
    assert exact, f"{len(LINE_ROUTE) - correct} visits wrong: {result.assignment}"
    # B's second visit by A's pipe (visit 9) arrives by that pipe's own exit, uncharged.
    terms = result.decisions[9].evidence["terms"]
    assert terms["structure"] == 0.0 and terms["exits"] > 0.0


def test_an_exit_no_visit_saw_costs_unseen_exit_miss_when_unmatched() -> None:
    cfg = config()
    seen_only = identify.align_exits((0.0, 90.0), (0.0, 90.0), 0.0, 3.0, cfg)
    # The node's third exit, at the first one's heading, was gained by a drive (seen 0).
    with_unseen = identify.align_exits((0.0, 90.0), (0.0, 90.0, 0.0), 0.0, 3.0, cfg, (2, 2, 0))
    assert with_unseen[1] == seen_only[1]  # the seen exits are the ones matched
    assert math.isclose(with_unseen[2], seen_only[2] + cfg.unseen_exit_miss_log_likelihood)
    counted = identify.align_exits((0.0, 90.0), (0.0, 90.0, 0.0), 0.0, 3.0, cfg)
    assert math.isclose(counted[2], seen_only[2] + cfg.exit_miss_log_likelihood)


def test_without_an_imu_no_closure_is_taken_by_a_merged_pairs_hidden_pipe() -> None:
    # Without an IMU the arrival heading is a guess: it cannot tell a merged pair's two pipes
    # apart, and the prior took wrong closures (robustness sweep, "no imu.csv": 34 -> 29 of 34).
    observations = observe(POSITIONS, PIPES, ROUTE, stubs=STUBS, merged=MERGED)
    headless = [dataclasses.replace(o, heading_deg=None) for o in observations]
    assert not any(o.has_imu for o in headless)
    for obs, gains_exit in ((observations, True), (headless, False)):
        result = identify.run(obs, config())
        j = next(n for n in result.nodes if n.id == result.assignment[1])
        assert (len(j.exit_pipe) == 3) is gains_exit  # the hidden pipe's exit, from the closure
        assert (result.assignment[4] == result.assignment[1]) is gains_exit
