"""Junction identification: for every visit, a new junction or which known one, and at what heading.

The core is pure: a sequence of :class:`~pipetopo.mapping.observe.VisitObservation` and an
appearance model in, an :class:`Identification` (the decision of every visit, with its evidence,
and the map state it implies) out. ``identify.method`` picks the method by name
(:mod:`.method`): ``fused`` (the default, :mod:`.fused`), or the thesis baselines
``thesis-ch3`` (:mod:`.thesis_ch3`) and ``thesis-ch4`` (:mod:`.thesis_ch4`).

The package, in the order a visit meets it:

* :mod:`.state` - the search state as typed records (nodes, pipes, hypotheses, the context of
  a visit, decisions);
* :mod:`.committed` - the committed map and the lookups over it and a hypothesis's overlay;
* :mod:`.evidence` - exit alignment, departure choices, the predicted pose, and the position
  and appearance likelihoods;
* :mod:`.scoring` - one candidate's log-likelihood ratio against a new node;
* a method's candidate generation (:mod:`.fused`, :mod:`.thesis_ch3`, :mod:`.thesis_ch4`);
* :mod:`.updates` - the map update of a chosen candidate (pure: a new hypothesis out);
* :mod:`.search` - the beam loop and the commits;
* :mod:`.revise` - close calls replayed over a window once the route contradicts them, and
  :mod:`.rerun` - the pass run again with a close call that a much later contradiction names;
* :mod:`.calibrate` - the appearance model measured on the mission, for a second pass;
* :mod:`.reheading` - the IMU drift estimated over the whole first pass, for the second.

docs/identify.md describes the model (score terms, drift estimation, pruning).
"""

from __future__ import annotations

import gc
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.calibrate import calibrate_appearance
from pipetopo.mapping.identify.evidence import align_exits
from pipetopo.mapping.identify.method import METHODS, Method, method_named
from pipetopo.mapping.identify.reheading import fold, heading_corrections, turned
from pipetopo.mapping.identify.search import Appearance, NoAppearance, Search, SimilarityCache
from pipetopo.mapping.identify.state import (
    NO_PIPE,
    Candidate,
    EdgeState,
    Identification,
    NodeState,
    VisitDecision,
)
from pipetopo.mapping.observe import VisitObservation

# The drift rate prior of the second pass over turned headings (deg/s): as good as none.
REHEADED_RATE_DEG_PER_S = 1e-6

__all__ = [
    "METHODS",
    "NO_PIPE",
    "Appearance",
    "Candidate",
    "EdgeState",
    "Identification",
    "Method",
    "NoAppearance",
    "NodeState",
    "VisitDecision",
    "align_exits",
    "calibrate_appearance",
    "method_named",
    "run",
]


def run(
    observations: Sequence[VisitObservation], config: IdentifyConfig, appearance: Appearance | None = None
) -> Identification:
    """Identify every visit of a mission.

    Parameters
    ----------
    observations
        One per visit, in visit order (``index`` 0, 1, ...).
    config
        The ``identify`` section of the configuration (``method`` picks the method).
    appearance
        Panorama similarity between visits; None for no appearance evidence.

    Returns
    -------
    Identification
        The decision of every visit with its evidence, and the map state.

    Raises
    ------
    ValueError
        If there are no observations or they are not in index order.
    """
    for k, o in enumerate(observations):
        if o.index != k:
            raise ValueError(f"observation {k} has index {o.index}: observations must be in visit order")
        if any(not math.isfinite(e) for e in o.exits_deg):
            raise ValueError(f"visit {o.visit}: exit headings must be finite")
    with _no_cycle_collection():
        return _run(observations, config, appearance or NoAppearance())


@contextmanager
def _no_cycle_collection() -> Iterator[None]:
    """Python's cycle collector held off: the search makes no reference cycles (a test checks
    it), yet its allocations set off full collections whose cost grows with everything alive,
    the map included (docs/identify_cost.md)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _run(
    observations: Sequence[VisitObservation], config: IdentifyConfig, appearance: Appearance
) -> Identification:
    method = method_named(config.method)
    if not method.revises:
        config = replace(config, revise=False, revise_reruns=0)
    # Every pass asks the appearance model about the same pairs of visits (the latest kept).
    similarities = SimilarityCache()
    # A second pass is planned where one can follow: appearance to calibrate or headings to turn.
    calibrates = config.appearance_calibration and not isinstance(appearance, NoAppearance)
    reheads = config.reheading and all(o.has_imu for o in observations)
    again_planned = method.calibrates_appearance and (calibrates or reheads)
    # A first pass that only measures the mission for the next is not revised (the revision's
    # replays are most of its cost; the statistics it feeds hardly notice a run of visits).
    first = replace(config, revise=False, revise_reruns=0) if again_planned else config
    # The whole-pass reruns (revise_reruns) follow the last pass only: the earlier ones only
    # measure the mission for the next.
    search = Search(observations, appearance, first, method, similarities)
    result = search.run()
    if not method.calibrates_appearance:
        return search.rerun(result)
    calibrated = None
    if config.appearance_calibration:
        calibrated = calibrate_appearance(result, observations, appearance, config)
    corrections = heading_corrections(result, observations, config) if config.reheading else None
    if calibrated is None and corrections is None:
        if config.revise and again_planned:
            search = Search(observations, appearance, config, method, similarities)
            return search.rerun(search.run())
        return search.rerun(result)
    # Offline, the whole mission is known: identify again with the appearance it has and the
    # headings of the whole mission.
    second = calibrated or config
    turned_observations = observations
    if corrections is not None:
        turned_observations = turned(observations, corrections)
        # Turned headings have no drift rate left to estimate: the online estimate, from the
        # revisits seen so far, would only wander off the whole mission's.
        second = replace(
            second, drift_rate_deg_per_s=REHEADED_RATE_DEG_PER_S, drift_rate_walk_deg_per_s_sqrt_s=0.0
        )
    search = Search(turned_observations, appearance, second, method, similarities)
    again = search.run()
    for _ in range(config.reheading_passes - 1 if corrections is not None else 0):
        # The pass over turned headings may close loops the first could not (its drift put
        # them out of reach): the drift their revisits measure is removed, and again.
        more = heading_corrections(again, turned_observations, second)
        if more is None:
            break
        corrections = corrections + more
        turned_observations = turned(observations, corrections)
        search = Search(turned_observations, appearance, second, method, similarities)
        again = search.run()
    again = search.rerun(again)
    notes = list(again.notes)
    if calibrated is not None:
        notes.append(
            f"appearance calibrated on this mission: same junction "
            f"{calibrated.appearance_same_mean:.3f} +- {calibrated.appearance_same_sigma:.3f}, different "
            f"{calibrated.appearance_different_mean:.3f} +- {calibrated.appearance_different_sigma:.3f}"
        )
    if corrections is not None:
        again = fold(again, corrections)
        notes.append(
            "headings of the second pass turned by the drift estimated over the whole first pass "
            f"(up to {float(max(abs(corrections - [d.drift_deg for d in result.decisions]))):.1f} deg)"
        )
    return replace(again, notes=tuple(notes))
