"""An open burst's exits weigh less (issue 12): the map follows the visits whose bursts closed."""

from __future__ import annotations

import dataclasses

import pytest

from pipetopo.angles import wrap180, wrap360
from pipetopo.config import default_config
from pipetopo.mapping import build_map, identify
from pipetopo.mapping.graph_io import map_to_dict
from pipetopo.mapping.observe import VisitObservation
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

CONFIG = default_config()
OPEN_WEIGHT = CONFIG.stitch.open_burst_weight
WRONG_BY_DEG = 12.0  # one exit of the bad visit off by this much (inside the match tolerance)


def _map(observations: tuple[VisitObservation, ...], appearance):
    result = identify.run(observations, CONFIG.identify, appearance)
    return result, build_map.run(result, observations, CONFIG.map, CONFIG.identify, "test")


def _exit_heading(topomap: build_map.TopoMap, node: str, pipe: str) -> float:
    found = [e.heading_deg for n in topomap.nodes if n.id == node for e in n.exits if e.pipe == pipe]
    assert len(found) == 1
    return found[0]


def _wrong_visit(seed: int):
    """A mission, its clean map, and a revisit with one exit turned: (sim, clean map, k, node, pipe)."""
    layout = random_layout(12, 1, 700 + seed)
    sim = simulate_observations(layout, route_explore(layout, seed), SensorErrors(), seed)
    result, clean = _map(sim.observations, sim.appearance)
    # The last revisit of a node with at least two visits; its first exit is the one turned.
    k = max(i for i, d in enumerate(result.decisions) if d.decision == "known" and d.exit_of)
    node = clean.visits[k].node
    node_exit = result.decisions[k].exit_of[0]
    state = next(n for n in result.nodes if n.id == result.decisions[k].node)
    pipe_id = state.exit_pipe[node_exit]
    assert pipe_id >= 0  # full exploration: every exit driven
    return sim, clean, k, node, f"P{pipe_id + 1}"


def _turned(
    observations: tuple[VisitObservation, ...], k: int, weight: float
) -> tuple[VisitObservation, ...]:
    o = observations[k]
    exits = sorted(wrap360(e + (WRONG_BY_DEG if i == 0 else 0.0)) for i, e in enumerate(o.exits_deg))
    bad = dataclasses.replace(o, exits_deg=tuple(exits), weight=weight, closes_circle=weight == 1.0)
    return (*observations[:k], bad, *observations[k + 1 :])


@pytest.mark.parametrize("seed", range(3))
def test_an_open_burst_pulls_a_node_exit_less(seed: int) -> None:
    sim, clean, k, node, pipe = _wrong_visit(seed)
    reference = _exit_heading(clean, node, pipe)
    pulls = {}
    for weight in (1.0, OPEN_WEIGHT):
        _, topomap = _map(_turned(sim.observations, k, weight), sim.appearance)
        # The wrong visit does not change what is identified: same nodes for every visit.
        assert [v.node for v in topomap.visits] == [v.node for v in clean.visits]
        pulls[weight] = abs(wrap180(_exit_heading(topomap, node, pipe) - reference))
    n_visits = sum(1 for v in clean.visits if v.node == node)
    # A weighted circular mean of n samples moves by ~ w / (n - 1 + w) of one sample's shift.
    expected = {w: WRONG_BY_DEG * w / (n_visits - 1 + w) for w in pulls}
    assert pulls[1.0] > 0.5 * expected[1.0]
    assert pulls[OPEN_WEIGHT] < pulls[1.0]
    assert pulls[OPEN_WEIGHT] == pytest.approx(expected[OPEN_WEIGHT], abs=0.35 * expected[1.0])


def test_open_burst_exits_evidence_is_scaled_and_reported() -> None:
    sim, _, k, _, _ = _wrong_visit(0)
    full, full_map = _map(sim.observations, sim.appearance)
    opened = tuple(
        dataclasses.replace(o, weight=OPEN_WEIGHT, closes_circle=False) if i == k else o
        for i, o in enumerate(sim.observations)
    )
    weak, weak_map = _map(opened, sim.appearance)
    assert full.decisions[k].node == weak.decisions[k].node
    exits_full = full.decisions[k].evidence["terms"]["exits"]
    exits_weak = weak.decisions[k].evidence["terms"]["exits"]
    assert exits_weak == pytest.approx(OPEN_WEIGHT * exits_full)
    assert weak_map.open_bursts == 1 and full_map.open_bursts == 0
    assert any("do not close the circle" in w for w in weak_map.warnings)
    assert not any("do not close the circle" in w for w in full_map.warnings)
    # map.json: the keys only where the burst is open, so maps of good missions do not change.
    doc_weak, doc_full = map_to_dict(weak_map, {}), map_to_dict(full_map, {})
    assert doc_weak["visits"][k]["weight"] == OPEN_WEIGHT
    assert doc_weak["visits"][k]["closes_circle"] is False
    assert all("weight" not in v and "closes_circle" not in v for v in doc_full["visits"])
    assert sum("weight" in v for v in doc_weak["visits"]) == 1


@pytest.mark.parametrize("weight", [0.0, -0.5, 1.5, float("nan")])
def test_a_weight_outside_zero_to_one_is_refused(weight: float) -> None:
    with pytest.raises(ValueError, match="weight"):
        VisitObservation("v", 0, (0.0,), weight=weight)
