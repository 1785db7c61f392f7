"""The search: a close call is held open until the route's return can overturn it; the search
makes no reference cycles (the cycle collector is held off while it runs); its cache of
similarities stays within its bound."""

from __future__ import annotations

import dataclasses
import gc
from pathlib import Path

import pytest

from pipetopo.config import IdentifyConfig, default_config, load_config
from pipetopo.mapping import identify
from pipetopo.mapping.identify import search
from pipetopo.simulate.synthetic import score_assignment
from tests.mapping.identify.epanet import simulated
from tests.mapping.identify.handmade import observe

# Two crossings 6 m apart, Y1 and Y2, alike in every exit. The robot maps S-Y1-Y2-T, comes
# back down from V into Y2 by its north pipe with 4 m of dead-reckoning error (so Y1, whose
# north pipe is unexplored too, fits the position better), and leaves by Y2's south pipe into
# new pipes that lead round to T: only there does the position say which crossing it was.
POSITIONS = {
    "S": (-10.0, 0.0),
    "Y1": (0.0, 0.0),
    "Y2": (6.0, 0.0),
    "T": (16.0, 0.0),
    "U": (16.0, 12.0),
    "V": (6.0, 12.0),
    "C1": (6.0, -10.0),
    "C2": (6.0, -20.0),
    "C3": (16.0, -20.0),
}
PIPES = [
    ("S", "Y1"),
    ("Y1", "Y2"),
    ("Y2", "T"),
    ("T", "U"),
    ("U", "V"),
    ("V", "Y2"),
    ("Y2", "C1"),
    ("C1", "C2"),
    ("C2", "C3"),
    ("C3", "T"),
]
ROUTE = ["S", "Y1", "Y2", "T", "U", "V", "Y2", "C1", "C2", "C3", "T", "Y2"]
LOOKALIKE_VISIT = ROUTE.index("V") + 1
STUBS = {"Y1": (90.0, 270.0), "S": (180.0,), "C1": (0.0,), "C2": (180.0,), "C3": (0.0,)}


def config(**changes: object) -> IdentifyConfig:
    # A short commit depth keeps the mission short: the return comes 4 visits after the call.
    return dataclasses.replace(default_config().identify, commit_depth=2, **changes)


def test_a_misleading_lookalike_is_revised_when_the_route_comes_round() -> None:
    observations = observe(POSITIONS, PIPES, ROUTE, bias={LOOKALIKE_VISIT: (-4.0, 0.0)}, stubs=STUBS)
    # Deferral alone (the revision, tests/mapping/identify/test_revise.py, would fix it too).
    deferred = identify.run(observations, config(defer_depth=8, revise=False))
    correct, exact = score_assignment(ROUTE, deferred.assignment)
    assert exact, f"{len(ROUTE) - correct} visits wrong: {deferred.assignment}"
    decision = deferred.decisions[LOOKALIKE_VISIT]
    # At the visit itself the look-alike was the better explanation: the decision was revised.
    rival = max(decision.evidence["alternatives"], key=lambda a: a["log_likelihood"])
    assert rival["node"] == deferred.assignment[ROUTE.index("Y1")]
    assert rival["log_likelihood"] > decision.log_likelihood


def test_without_deferring_the_lookalike_is_kept() -> None:
    observations = observe(POSITIONS, PIPES, ROUTE, bias={LOOKALIKE_VISIT: (-4.0, 0.0)}, stubs=STUBS)
    fixed = identify.run(observations, config(defer_depth=0, revise=False))
    _, exact = score_assignment(ROUTE, fixed.assignment)
    assert not exact
    assert fixed.assignment[LOOKALIKE_VISIT] == fixed.assignment[ROUTE.index("Y1")]


def test_identification_leaves_no_reference_cycles_and_the_collector_as_it_was(shared_data: Path) -> None:
    # Identification holds the cycle collector off (its full collections would cost what the
    # whole map holds): that is safe only while the search makes no cycles to collect.
    sim = simulated(shared_data, "ky4", 300, 1)
    settings = load_config(["sim-realistic"]).identify
    enabled = gc.isenabled()
    try:
        gc.collect()
        gc.enable()
        result = identify.run(sim.observations, settings, sim.appearance)
        assert gc.isenabled()
        gc.disable()
        identify.run(sim.observations, settings, sim.appearance)
        assert not gc.isenabled()
        assert gc.collect() == 0
    finally:
        if enabled:
            gc.enable()
    assert sum(d.decision == "known" for d in result.decisions) > 50  # loops were closed


def test_the_similarity_cache_keeps_its_bound_and_no_decision_changes(
    shared_data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Issue 16: the search's cache of appearance answers was a dict of every pair it ever asked.
    sim = simulated(shared_data, "ky4", 200, 2)
    settings = load_config(["sim-realistic"]).identify
    caches: list[Recording] = []

    class Recording(search.SimilarityCache):
        def __init__(self) -> None:
            super().__init__()
            self.largest = 0
            caches.append(self)

        def similarity(self, appearance: identify.Appearance, i: int, j: int) -> tuple[float, float]:
            found = super().similarity(appearance, i, j)
            self.largest = max(self.largest, len(self))
            return found

    monkeypatch.setattr(identify, "SimilarityCache", Recording)
    runs = {}
    for bound in (10**9, 16):
        monkeypatch.setattr(search, "SIMILARITY_CACHE_ENTRIES", bound)
        runs[bound] = identify.run(sim.observations, settings, sim.appearance)
    unbounded, bounded = caches
    assert bounded.largest == 16 < unbounded.largest
    assert bounded.misses > unbounded.misses  # pairs dropped were asked again...
    assert runs[16] == runs[10**9]  # ... and gave the same numbers: the same decisions and map
    assert sum(d.decision == "known" for d in runs[16].decisions) > 30  # loops were closed
