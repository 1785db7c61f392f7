"""The appearance calibration: each visit against the junctions of its exit count seen last."""

from __future__ import annotations

import math
import random

from pipetopo.config import default_config
from pipetopo.mapping.identify.calibrate import calibrate_appearance
from pipetopo.mapping.identify.state import Identification, VisitDecision
from pipetopo.mapping.observe import VisitObservation

CONFIG = default_config().identify


class _Recording:
    """An appearance model that records the pairs compared (scores seeded by the pair)."""

    def __init__(self, same: set[tuple[int, int]]) -> None:
        self.same = same
        self.calls: list[tuple[int, int]] = []

    def similarity(self, i: int, j: int) -> tuple[float, float]:
        self.calls.append((i, j))
        base = 0.8 if (i, j) in self.same else 0.2
        return base + random.Random(i * 100_003 + j).uniform(-0.1, 0.1), 0.0


def _mission(
    rng: random.Random, visits: int, junctions: int
) -> tuple[Identification, list[VisitObservation]]:
    """A route over random junctions (exit counts 1 to 4), identified without mistakes."""
    counts = [rng.randint(1, 4) for _ in range(junctions)]
    route = [rng.randrange(junctions) for _ in range(visits)]
    numbers: dict[int, int] = {}
    decisions, observations = [], []
    for i, junction in enumerate(route):
        known = junction in numbers
        node = numbers.setdefault(junction, len(numbers))
        seen = max(0, counts[junction] + rng.choice([0, 0, 0, -1, 1]))  # exits missed or extra
        exits = tuple(sorted(rng.uniform(0.0, 360.0) for _ in range(seen)))
        observations.append(VisitObservation(f"{i:04d}", i, exits))
        similarity = 0.8 if known else None
        decisions.append(
            VisitDecision(
                f"{i:04d}", i, node, "known" if known else "new", similarity, 0.0, 0.0, None, exits,
                None, None, (), None, 0.0, {},
            )
        )  # fmt: skip
    return Identification("fused", tuple(decisions), (), (), 0.0, 1, ()), observations


def _reference_pairs(
    identification: Identification, observations: list[VisitObservation]
) -> list[tuple[int, int]]:
    """The pairs compared for "different junctions", by their definition: every junction mapped
    so far whose first visit saw an exit count within one of this visit's, the two most recently
    visited, each against its latest ``appearance_references`` visits."""
    visits_of: dict[int, list[int]] = {}
    pairs = []
    for d, o in zip(identification.decisions, observations, strict=True):
        others = sorted(
            (visits[-1], node)
            for node, visits in visits_of.items()
            if node != d.node and abs(len(observations[visits[0]].exits_deg) - len(o.exits_deg)) <= 1
        )
        for _, node in others[-2:]:
            pairs.extend((d.index, j) for j in visits_of[node][-CONFIG.appearance_references :])
        visits_of.setdefault(d.node, []).append(d.index)
    return pairs


def test_calibration_compares_each_visit_with_the_junctions_of_its_count_seen_last() -> None:
    rng = random.Random(5)
    for visits, junctions in ((60, 8), (300, 40), (400, 150)):
        identification, observations = _mission(rng, visits, junctions)
        appearance = _Recording(set())
        calibrated = calibrate_appearance(identification, observations, appearance, CONFIG)
        assert appearance.calls == _reference_pairs(identification, observations)
        assert calibrated is not None
        # The two populations are told apart: revisits at 0.8, other junctions 0.1 to 0.3 (the
        # best of a junction's latest visits, so above their 0.2 median).
        assert math.isclose(calibrated.appearance_same_mean, 0.8)
        assert 0.2 < calibrated.appearance_different_mean < 0.3
