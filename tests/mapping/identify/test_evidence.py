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
# are A's turned by 15°: B scores above hidden_pipe_trigger as A, so only a wide dip puts the
# second pipe beside the mapped one among the hypotheses, and the later visits of A and B
# (each costing the merged node its exits) decide for it.
B = (10.0 * math.cos(math.radians(8.0)), 10.0 * math.sin(math.radians(8.0)))
POSITIONS = {"S": (-10.0, 0.0), "J": (0.0, 0.0), "A": (10.0, 0.0), "B": B}
PIPES = [("S", "J"), ("J", "A"), ("J", "B")]
ROUTE = ["S", "J", "A", "J", "B", "J", "A", "J", "B", "J", "A", "J", "S"]
MERGED = {"J": (heading(POSITIONS["J"], POSITIONS["A"]), heading(POSITIONS["J"], POSITIONS["B"]))}
STUBS = {"S": (180.0,), "A": (90.0, 300.0), "B": (105.0, 315.0)}


def run(leave_width_deg: float) -> identify.Identification:
    """The identification when every departure from J left by a dip ``leave_width_deg`` wide."""
    observations = [
        dataclasses.replace(o, leave_exit_width_deg=leave_width_deg) if k > 0 and ROUTE[k - 1] == "J" else o
        for k, o in enumerate(observe(POSITIONS, PIPES, ROUTE, stubs=STUBS, merged=MERGED))
    ]
    return identify.run(observations, default_config().identify)


def test_a_wide_dip_left_by_lets_the_hidden_second_pipe_explain_the_visit() -> None:
    width = default_config().identify.hidden_pipe_wide_deg
    correct, exact = score_assignment(ROUTE, run(width + 19.0).assignment)
    assert exact, f"{len(ROUTE) - correct} visits wrong"


def test_a_narrow_dip_left_by_takes_the_mapped_pipe_as_before() -> None:
    config = default_config().identify
    result = run(config.hidden_pipe_wide_deg - 11.0)
    assert result.assignment[4] == result.assignment[2]  # B taken for A
    # ... because A fits B well enough that the second pipe is not even tried.
    assert result.decisions[4].log_likelihood >= config.hidden_pipe_trigger
