"""Committed decisions revised with the later visits (identify/revise.py, issue 16): a close
call taken the wrong way is replayed with its rival once the route contradicts it, the replay
is kept when it scores higher, and the result is one consistent identification."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipetopo.config import load_config
from pipetopo.errors import ConfigError
from pipetopo.mapping import identify
from pipetopo.mapping.identify import rerun, revise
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


def _decision(index: int, node: int, kind: str, log_likelihood: float) -> identify.VisitDecision:
    return identify.VisitDecision(
        f"{index:04d}", index, node, kind, None, 0.0, 0.0, None, (), None, None, (), None, log_likelihood, {}
    )


def test_a_contradiction_names_the_far_close_calls_onto_its_nodes() -> None:
    # Visits 0-99 new junctions (0.0), but: 10 closes onto node 3 by 1.0 (a close call), 20 onto
    # node 4 by 9.0 (clear), 90 onto node 3 by 2.0 (a close call, but within the window of the
    # contradiction), and 95 is explained 6.0 worse than a new junction at node 3.
    decisions = [_decision(k, k, "new", 0.0) for k in range(100)]
    for k, node, llr in [(10, 3, 1.0), (20, 4, 9.0), (90, 3, 2.0), (95, 3, -6.0)]:
        decisions[k] = _decision(k, node, "known", llr)
    settings = load_config([], ["identify.revise=true", "identify.revise_reruns=2"]).identify
    assert rerun.contradicted_calls(decisions, settings) == [10]
    # Nodes of the contradiction: the junction decided and the one the robot came from.
    decisions[95] = _decision(95, 50, "known", -6.0)
    decisions[94] = _decision(94, 3, "known", 8.0)
    assert rerun.contradicted_calls(decisions, settings) == [10]
    # A contradiction no worse than the symptom (3.0 by default) names nothing; neither does
    # a budget of no reruns.
    decisions[95] = _decision(95, 3, "known", -2.0)
    assert rerun.contradicted_calls(decisions, settings) == []
    decisions[95] = _decision(95, 3, "known", -6.0)
    off = load_config([], ["identify.revise=true", "identify.revise_reruns=0"]).identify
    assert rerun.contradicted_calls(decisions, off) == []


# A first visit taken for a look-alike that the route contradicts only 11 visits later: Y2 is
# first reached from V with 3.5 m of dead-reckoning error, so it is taken for Y1 (a 4-way
# crossing too, its north exit unexplored); the robot drives on east to T and back and forth to
# U, and only on driving from Y1 east (a pipe the wrong map says leads to T, 10 m) does it meet
# Y2 after 6 m (visit 18, explained 15 worse than a new junction).
TWINS = {
    "S": (-10.0, 0.0),
    "Y1": (0.0, 0.0),
    "Y2": (6.0, 0.0),
    "T": (16.0, 0.0),
    "A": (0.0, -10.0),
    "B": (16.0, -10.0),
    "U": (16.0, 12.0),
    "V": (6.0, 12.0),
}
TWIN_PIPES = [
    ("S", "Y1"),
    ("Y1", "Y2"),
    ("Y2", "T"),
    ("Y1", "A"),
    ("A", "B"),
    ("B", "T"),
    ("T", "U"),
    ("U", "V"),
    ("V", "Y2"),
]
TWIN_ROUTE = ["S", "Y1", "A", "B", "T", "U", "V", "Y2", *["T", "U"] * 3, "T", "B", "A", "Y1", "Y2", "T"]
TWIN_VISIT = TWIN_ROUTE.index("Y2")


def test_a_closure_contradicted_long_after_is_revised_by_a_rerun() -> None:
    observations = observe(
        TWINS, TWIN_PIPES, TWIN_ROUTE, bias={TWIN_VISIT: (-3.5, 0.0)}, stubs={"Y1": (90.0,), "Y2": (270.0,)}
    )
    # A window of 3: the replays never reach the contradiction. Exits are exact here, so a
    # look-alike's closure scores some 10 above a new junction (KY4's close calls: under 4).
    settings = {"defer_depth": 0, "revise": True, "revise_window": 3, "revise_rerun_gap_log_likelihood": 10.0}
    rerun_on = identify.run(observations, config(revise_reruns=2, **settings))
    correct, exact = score_assignment(TWIN_ROUTE, rerun_on.assignment)
    assert exact, f"{len(TWIN_ROUTE) - correct} visits wrong: {rerun_on.assignment}"
    assert rerun_on.decisions[TWIN_VISIT].decision == "new"
    assert rerun_on.notes == ("1 committed decision(s) revised by a rerun of the pass: visit 0007",)
    # Without the reruns Y2 is Y1, and so is it when the call is not close enough to be named.
    for off in (
        config(revise_reruns=0, **settings),
        config(revise_reruns=2, **{**settings, "revise_rerun_gap_log_likelihood": 4.0}),
    ):
        kept = identify.run(observations, off)
        assert not score_assignment(TWIN_ROUTE, kept.assignment)[1]
        assert kept.assignment[TWIN_VISIT] == kept.assignment[TWIN_ROUTE.index("Y1")]
        assert not kept.notes


def test_two_far_contradictions_are_both_revised_each_rerun_building_on_the_last() -> None:
    # The twins mission twice, joined by one pipe: the look-alike error happens at two visits.
    positions = {**TWINS, **{f"{k}'": (x + 200.0, y + 37.0) for k, (x, y) in TWINS.items()}}
    pipes = [*TWIN_PIPES, *((f"{a}'", f"{b}'") for a, b in TWIN_PIPES), ("T", "S'")]
    second = [f"{k}'" for k in TWIN_ROUTE]
    route = TWIN_ROUTE + second
    visits = (TWIN_VISIT, len(TWIN_ROUTE) + TWIN_VISIT)
    stubs = {"Y1": (90.0,), "Y2": (270.0,), "Y1'": (90.0,), "Y2'": (270.0,)}
    observations = observe(positions, pipes, route, bias={v: (-3.5, 0.0) for v in visits}, stubs=stubs)
    settings = {"defer_depth": 0, "revise": True, "revise_window": 3, "revise_rerun_gap_log_likelihood": 12.0}
    one, two = (identify.run(observations, config(revise_reruns=n, **settings)) for n in (1, 2))
    assert score_assignment(route, two.assignment)[1]
    assert [two.decisions[v].decision for v in visits] == ["new", "new"]
    assert two.notes == ("2 committed decision(s) revised by a rerun of the pass: visit 0007, 0027",)
    # One rerun fixes the first only; the note names only what the result holds.
    assert [one.decisions[v].decision for v in visits] == ["new", "known"]
    assert one.notes == ("1 committed decision(s) revised by a rerun of the pass: visit 0007",)


def test_the_window_is_checked_on_the_whole_configuration(tmp_path: Path) -> None:
    # A file raising commit_depth, the window raised by a later --set: checked once, at the end.
    deeper = tmp_path / "deeper.yaml"
    deeper.write_text("identify:\n  commit_depth: 40\n")
    assert load_config([str(deeper)], ["identify.revise_window=48"]).identify.revise_window == 48
    with pytest.raises(ConfigError, match="raise revise_window"):
        load_config([str(deeper)])
    # The thesis baselines commit at their own depth: theirs is not refused.
    assert load_config([str(deeper)], ["identify.method=thesis-ch4"]).identify.commit_depth == 40


def test_reruns_are_on_by_default_and_off_with_revise() -> None:
    assert load_config([]).identify.revise_reruns == 2  # the default's gain: docs/posegraph.md
    # Reruns revise the pass's close calls: with revise off there are none, and no error (the
    # window's message tells a user to turn revise off, so that must stay enough).
    observations = observe(
        TWINS, TWIN_PIPES, TWIN_ROUTE, bias={TWIN_VISIT: (-3.5, 0.0)}, stubs={"Y1": (90.0,), "Y2": (270.0,)}
    )
    settings = {"defer_depth": 0, "revise_window": 3, "revise_rerun_gap_log_likelihood": 10.0}
    on = identify.run(observations, config(revise=True, revise_reruns=2, **settings))
    assert on.decisions[TWIN_VISIT].decision == "new"  # the rerun's case (the test above)
    off, plain = (
        identify.run(observations, config(revise=False, revise_reruns=n, **settings)) for n in (2, 0)
    )
    assert off.assignment == plain.assignment and off.notes == plain.notes
    assert off.assignment[TWIN_VISIT] == off.assignment[TWIN_ROUTE.index("Y1")]
