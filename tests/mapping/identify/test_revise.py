"""Committed decisions revised with the later visits (identify/revise.py, issue 16): a close
call taken the wrong way is replayed with its rival once the route contradicts it, the replay
is kept when it scores higher, and the result is one consistent identification."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipetopo.config import load_config
from pipetopo.errors import ConfigError
from pipetopo.mapping import identify
from pipetopo.mapping.identify import revise
from pipetopo.simulate.synthetic import score_assignment
from tests.mapping.identify.epanet import simulated
from tests.mapping.identify.handmade import observe
from tests.mapping.identify.test_search import LOOKALIKE_VISIT, PIPES, POSITIONS, ROUTE, STUBS, config

# test_search's two crossings: the robot comes back into Y2 with 4 m of dead-reckoning error,
# so the look-alike Y1 fits better at the visit; only the drive on round to T says otherwise.
# Deferral is off here: the revision's held commit keeps the rival until T decides (no visit
# of the wrong map scores below a new junction, so no replay is needed; KY4 below needs one).
OBSERVATIONS = observe(POSITIONS, PIPES, ROUTE, bias={LOOKALIKE_VISIT: (-4.0, 0.0)}, stubs=STUBS)


def test_a_misleading_lookalike_is_held_open_until_the_later_visits_contradict_it() -> None:
    revised = identify.run(OBSERVATIONS, config(defer_depth=0, revise=True, revise_window=6))
    correct, exact = score_assignment(ROUTE, revised.assignment)
    assert exact, f"{len(ROUTE) - correct} visits wrong: {revised.assignment}"
    assert revised.assignment[LOOKALIKE_VISIT] == revised.assignment[ROUTE.index("Y2")]
    # The look-alike was the better explanation at the visit: the later visits revised it.
    decision = revised.decisions[LOOKALIKE_VISIT]
    rival = max(decision.evidence["alternatives"], key=lambda a: a["log_likelihood"])
    assert rival["node"] == revised.assignment[ROUTE.index("Y1")]
    assert rival["log_likelihood"] > decision.log_likelihood


def test_with_the_switch_off_the_lookalike_is_kept() -> None:
    kept = identify.run(OBSERVATIONS, config(defer_depth=0, revise=False, revise_window=6))
    _, exact = score_assignment(ROUTE, kept.assignment)
    assert not exact
    assert kept.assignment[LOOKALIKE_VISIT] == kept.assignment[ROUTE.index("Y1")]


def test_a_window_too_short_to_reach_the_contradiction_changes_nothing() -> None:
    # The contradiction comes 4 visits after the call: a window of 3 never sees it.
    short = identify.run(OBSERVATIONS, config(defer_depth=0, revise=True, revise_window=3))
    off = identify.run(OBSERVATIONS, config(defer_depth=0, revise=False))
    assert short == off


def test_a_revised_identification_is_consistent_and_deterministic(shared_data: Path) -> None:
    # KY4 at the observation level, seed 1: visit 187 (J-414, a first visit) is taken for the
    # look-alike J-553 2.3 m away at the visit, and only some 23 visits later does the route say
    # otherwise: the revision maps the first 240 visits right, without it 236, and with its
    # held commits but no replay (the symptom out of reach) 235: the replay is what revises.
    sim = simulated(shared_data, "ky4", 240, 1)
    settings = load_config(["sim-realistic"], ["identify.revise=true"]).identify
    runs = [identify.run(sim.observations, settings, sim.appearance) for _ in range(2)]
    assert repr(runs[0]) == repr(runs[1])
    result = runs[0]
    correct, exact = score_assignment(sim.truth, result.assignment)
    assert exact, f"{len(sim.truth) - correct} visits wrong"
    off = identify.run(
        sim.observations, load_config(["sim-realistic"], ["identify.revise=false"]).identify, sim.appearance
    )
    assert not score_assignment(sim.truth, off.assignment)[1]
    held = load_config(
        ["sim-realistic"], ["identify.revise=true", "identify.revise_symptom_log_likelihood=1e9"]
    )
    assert not score_assignment(
        sim.truth, identify.run(sim.observations, held.identify, sim.appearance).assignment
    )[1]
    # One map: every decision's node and pipe are in it, and each pipe's ends are its nodes.
    nodes = {n.id: n for n in result.nodes}
    edges = {e.id: e for e in result.edges}
    assert sorted({d.node for d in result.decisions}) == sorted(nodes)
    for d in result.decisions[1:]:
        edge = edges[d.edge]
        assert d.node in (edge.source, edge.target)
    for e in result.edges:
        assert nodes[e.source].exit_pipe.count(e.id) + nodes[e.target].exit_pipe.count(e.id) >= 1


def test_decision_keys_compare_what_commits_compare() -> None:
    result = identify.run(OBSERVATIONS, config())
    d = result.decisions[LOOKALIKE_VISIT]
    assert revise.decision_key(d) == (d.node, d.decision, d.edge)


def _ky4(shared_data: Path, visits: int, *settings: str) -> tuple[identify.Identification, bool]:
    # KY4 seed 1's first visits: visit 187's look-alike, the route's contradiction some 23 later.
    sim = simulated(shared_data, "ky4", visits, 1)
    config = load_config(["sim-realistic"], list(settings)).identify
    result = identify.run(sim.observations, config, sim.appearance)
    return result, score_assignment(sim.truth, result.assignment)[1]


def test_the_last_close_calls_are_revised_at_the_missions_end(shared_data: Path) -> None:
    # Cut 32 visits after the call: its commit is still held when the mission ends.
    result, exact = _ky4(shared_data, 219, "identify.revise=true")
    assert exact
    assert "revised with the later visits" in result.notes[0] and "0187" in result.notes[0]
    assert not _ky4(shared_data, 219, "identify.revise=false")[1]


def test_no_replay_budget_means_no_replay(shared_data: Path) -> None:
    # 230 visits: the call's replay comes before the end (the default revises it, above).
    result, exact = _ky4(shared_data, 230, "identify.revise=true", "identify.revise_replays_per_100_visits=0")
    assert not exact and not any("revised" in note for note in result.notes)
    assert _ky4(shared_data, 230, "identify.revise=true")[1]


@pytest.mark.parametrize("window", ["16", "129"])
def test_a_window_that_could_hold_nothing_or_too_much_is_refused(window: str) -> None:
    with pytest.raises(ConfigError, match="revise_window"):
        load_config([], ["identify.revise=true", f"identify.revise_window={window}"])


def test_without_a_second_pass_to_come_the_one_pass_is_revised_once(monkeypatch: pytest.MonkeyPatch) -> None:
    # No panoramas and no reheading: no second pass can follow, so the first is the revised one.
    runs = []
    original = identify.Search.run

    def counted(search: identify.Search) -> identify.Identification:
        runs.append(search.config.revise)
        return original(search)

    monkeypatch.setattr(identify.Search, "run", counted)
    identify.run(OBSERVATIONS, config(defer_depth=0, revise=True, revise_window=6, reheading=False))
    assert runs == [True]
