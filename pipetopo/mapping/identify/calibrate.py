"""The appearance model measured on a mission's own visits, from a first identification."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.search import Appearance
from pipetopo.mapping.identify.state import Identification
from pipetopo.mapping.observe import VisitObservation

__all__ = ["calibrate_appearance"]


def _robust_spread(values: Sequence[float], floor: float) -> tuple[float, float]:
    """Median and standard deviation from the median absolute deviation (at least ``floor``)."""
    array = np.asarray(values, dtype=np.float64)
    median = float(np.median(array))
    return median, max(floor, 1.4826 * float(np.median(np.abs(array - median))))


def _most_recent(order: dict[int, int], count: int) -> list[tuple[int, int]]:
    """The last ``count`` (node, latest visit) pairs of an insertion-ordered dict."""
    found = []
    for node in reversed(order):
        if len(found) == count:
            break
        found.append((node, order[node]))
    return found


def calibrate_appearance(
    identification: Identification,
    observations: Sequence[VisitObservation],
    appearance: Appearance,
    config: IdentifyConfig,
) -> IdentifyConfig | None:
    """The appearance model measured on a mission's own visits, from a first identification.

    Same junction: the similarity of every revisit found (``VisitDecision.similarity``, the best
    of the node's latest visits, as candidates are scored). Different junctions: each visit
    against the two junctions of its exit count (+-1) seen most recently before it other than
    its own, scored the same way. Medians and MAD spreads are robust to the few decisions the
    first run got wrong.

    Returns
    -------
    IdentifyConfig or None
        ``config`` with the four appearance figures replaced, or None with too few samples.
    """
    decisions = identification.decisions
    same = [
        d.similarity
        for d in decisions
        if d.decision == "known" and d.similarity is not None and math.isfinite(d.similarity)
    ]
    visits_of: dict[int, list[int]] = {}
    # A junction's exit count is the one its first visit saw; per count, its junctions in the
    # order of their latest visit, so a visit looks at a few of them, not at the whole map.
    latest: dict[int, dict[int, int]] = {}
    different: list[float] = []
    for d, o in zip(decisions, observations, strict=True):
        n = len(o.exits_deg)
        others = sorted(
            (last, node)
            for count in (n - 1, n, n + 1)
            for node, last in _most_recent(latest.get(count, {}), 3)
            if node != d.node
        )
        for _, node in others[-2:]:
            scores = [
                appearance.similarity(d.index, j)[0] for j in visits_of[node][-config.appearance_references :]
            ]
            scores = [s for s in scores if math.isfinite(s)]
            if scores:
                different.append(max(scores))
        visits_of.setdefault(d.node, []).append(d.index)
        order = latest.setdefault(len(observations[visits_of[d.node][0]].exits_deg), {})
        order.pop(d.node, None)
        order[d.node] = d.index
    needed = config.appearance_calibration_min_samples
    if len(same) < needed or len(different) < 2 * needed:
        return None
    same_mean, same_sigma = _robust_spread(same, config.appearance_sigma_min)
    different_mean, different_sigma = _robust_spread(different, config.appearance_sigma_min)
    if same_mean - different_mean < 0.5 * max(same_sigma, different_sigma):
        # Revisits that look no more alike than different junctions: either the mission's
        # junctions are all alike or the first pass merged wrongly; keep the configured model.
        return None
    return replace(
        config,
        appearance_same_mean=same_mean,
        appearance_same_sigma=same_sigma,
        appearance_different_mean=different_mean,
        appearance_different_sigma=different_sigma,
    )
