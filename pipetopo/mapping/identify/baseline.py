"""What the thesis baselines share: one hypothesis, decisions fixed at once.

They compare appearance with a node's first visit (the thesis stores one image set per
junction) and take the most likely departure exit only.
"""

from __future__ import annotations

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.evidence import context, departure_choices
from pipetopo.mapping.identify.state import Context, Hypothesis, NodeState, SearchView
from pipetopo.mapping.observe import VisitObservation

__all__ = ["Baseline"]


class Baseline:
    """Base of the thesis methods (the search limits and references of a greedy method)."""

    calibrates_appearance = False
    corrects_loops = False  # the thesis placed each node once
    revises = False  # the thesis decided each visit once, for good

    def limits(self, config: IdentifyConfig) -> tuple[int, int]:
        return 1, 0

    def defer_depth(self, config: IdentifyConfig) -> int:
        return 0

    def references(self, node: NodeState, config: IdentifyConfig) -> tuple[int, ...]:
        return node.visits[:1]

    @staticmethod
    def likeliest_context(view: SearchView, h: Hypothesis, o: VisitObservation) -> Context:
        """The context of the most likely departure exit."""
        choices = departure_choices(view.base, h, o, view.config)
        return context(view.base, h, o, *max(choices, key=lambda c: c[1]))
