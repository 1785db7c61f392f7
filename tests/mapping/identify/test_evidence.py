"""Evidence: a wide dip at the exit left by makes a second pipe beside it a departure choice."""

from __future__ import annotations

import dataclasses
import math

from pipetopo.config import default_config
from pipetopo.mapping import identify
from pipetopo.simulate.synthetic import score_assignment
from tests.mapping.identify.handmade import heading, observe

# J has pipes to A and, 8° from it, to B (its far end 1.4 m from A): every visit of J sees them
# as one exit. The robot maps J-A, then leaves J by that exit again and reaches B, whose exits
# are not A's. Only a second pipe beside the mapped one explains B without a contradiction.
B = (10.0 * math.cos(math.radians(8.0)), 10.0 * math.sin(math.radians(8.0)))
POSITIONS = {"S": (-10.0, 0.0), "J": (0.0, 0.0), "A": (10.0, 0.0), "B": B}
PIPES = [("S", "J"), ("J", "A"), ("J", "B")]
ROUTE = ["S", "J", "A", "J", "B", "J", "S"]
MERGED = {"J": (heading(POSITIONS["J"], POSITIONS["A"]), heading(POSITIONS["J"], POSITIONS["B"]))}
STUBS = {"S": (180.0,), "A": (90.0, 300.0), "B": (115.0, 325.0)}


def run(leave_width_deg: float) -> tuple[int, ...]:
    """The assignment when every departure from J left by a dip ``leave_width_deg`` wide."""
    observations = [
        dataclasses.replace(o, leave_exit_width_deg=leave_width_deg) if k > 0 and ROUTE[k - 1] == "J" else o
        for k, o in enumerate(observe(POSITIONS, PIPES, ROUTE, stubs=STUBS, merged=MERGED))
    ]
    config = dataclasses.replace(default_config().identify, commit_depth=2)
    return identify.run(observations, config).assignment


def test_a_wide_dip_left_by_lets_the_hidden_second_pipe_explain_the_visit() -> None:
    width = default_config().identify.hidden_pipe_wide_deg
    correct, exact = score_assignment(ROUTE, run(width + 19.0))
    assert exact, f"{len(ROUTE) - correct} visits wrong"


def test_a_narrow_dip_left_by_takes_the_mapped_pipe_as_before() -> None:
    width = default_config().identify.hidden_pipe_wide_deg
    assignment = run(width - 11.0)
    assert assignment[4] == assignment[2]  # B taken for A: the hidden pipe costs too much
