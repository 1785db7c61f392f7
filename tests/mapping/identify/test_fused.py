"""Candidate search of method ``fused``: the position gate, narrow where the robot is well
localised and wide after a long loop, the reheading passes that follow such closures, and a
second pipe inside a mapped exit tried at a close call (near-duplicate junctions)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, cast

import pytest

from pipetopo.config import IdentifyConfig, default_config, load_config
from pipetopo.layout import Layout, load_layout
from pipetopo.mapping import identify
from pipetopo.mapping.identify import fused
from pipetopo.mapping.observe import VisitObservation
from pipetopo.simulate import synthetic
from tests.mapping.identify.handmade import heading, observe

# Sixteen junctions round a 200 m square, 50 m apart, each with a stub pointing outwards (the
# corners along the diagonal): an 800 m loop, its map path far beyond ``path_search_m``.
SIDE = 200.0
STEP = 50.0
RING = (
    [(STEP * k, 0.0) for k in range(4)]
    + [(SIDE, STEP * k) for k in range(4)]
    + [(SIDE - STEP * k, SIDE) for k in range(4)]
    + [(0.0, SIDE - STEP * k) for k in range(4)]
)
CENTRE = (SIDE / 2, SIDE / 2)


def config(**changes: object) -> IdentifyConfig:
    return dataclasses.replace(default_config().identify, **changes)


def ring_mission(drift_m: float, laps: float = 1.25) -> tuple[list[VisitObservation], list[int]]:
    """Round the ring ``laps`` times; every drive's dead reckoning off diagonally so that the
    loop's drift is ``drift_m`` (m) when the robot is back at the first junction."""
    n = len(RING)
    names = {f"R{k}": point for k, point in enumerate(RING)}
    pipes = [(f"R{k}", f"R{(k + 1) % n}") for k in range(n)]
    stubs = {f"R{k}": [heading(CENTRE, point)] for k, point in enumerate(RING)}
    route = [k % n for k in range(int(laps * n) + 1)]
    off = drift_m / n / math.sqrt(2.0)
    bias = {i: (off, off) for i in range(1, len(route))}
    return observe(names, pipes, [f"R{k}" for k in route], bias=bias, stubs=stubs), route


# The gate and the wide search as named here, independent of the defaults; FIXED: neither.
WIDE = {"search_gate_sigmas": 4.0, "search_radius_max_m": 40.0}
FIXED = {"search_gate_sigmas": 0.0, "search_radius_max_m": 12.0}


def test_a_long_loop_drifting_past_the_fixed_radius_is_closed_by_the_wide_gate() -> None:
    observations, route = ring_mission(drift_m=25.0)
    truth = [route.index(k) for k in route]  # each junction's first visit
    result = identify.run(observations, config(**WIDE))
    first = [result.assignment[t] for t in truth]
    assert list(result.assignment) == first
    assert len(result.nodes) == len(RING)
    # The check that the test can fail: within the fixed 12 m the first junction, 25 m off,
    # is never a candidate, and the second lap maps the ring again.
    fixed = identify.run(observations, config(**{**WIDE, "search_radius_max_m": 12.0}))
    assert len(fixed.nodes) > len(RING)


def test_the_wide_gate_needs_the_path_driven_to_admit_a_far_node() -> None:
    # The same ring with 25 m of drift, but the robot's position error modelled as 20 times
    # smaller: 25 m off is then beyond four standard deviations, and no closure is made.
    observations, _ = ring_mission(drift_m=25.0)
    result = identify.run(observations, config(**WIDE, position_sigma_per_m=0.0015))
    assert len(result.nodes) > len(RING)


def _identified(cfg: IdentifyConfig, layout: Layout, seed: int) -> tuple[int, int, bool, int]:
    """(visits, visits right, map exact, known-node candidates scored) of ``layout`` explored
    with realistic sensor errors."""
    route = synthetic.route_explore(layout, seed)
    sim = synthetic.simulate_observations(layout, route, synthetic.SensorErrors(), seed)
    calls = 0
    original = fused.score_known

    def counting(*args):  # type: ignore[no-untyped-def]
        nonlocal calls
        calls += 1
        return original(*args)

    fused.score_known = counting  # type: ignore[assignment]
    try:
        result = identify.run(sim.observations, cfg, sim.appearance)
    finally:
        fused.score_known = original
    correct, exact = synthetic.score_assignment(sim.truth, result.assignment)
    return len(route), correct, exact, calls


def test_the_gate_scores_fewer_candidates_where_the_robot_is_well_localised(shared_data: Path) -> None:
    layout = load_layout(shared_data / "layouts" / "epanet-net3.yaml", merge_zero_length=True)
    visits, correct, exact, gated = _identified(config(**WIDE), layout, 1)
    *_, fixed = _identified(config(**FIXED), layout, 1)
    # Every visit still right, at fewer candidates: a junction visited a few pipes ago is
    # within a metre or two of where dead reckoning puts it, not anywhere within 12 m.
    assert exact, (correct, visits)
    assert gated < 0.8 * fixed, (gated, fixed)


def test_a_second_reheading_pass_removes_the_drift_the_first_left() -> None:
    # The ring driven 2.25 times with the IMU drifting 0.0035 deg/s (35 deg over the mission):
    # the first pass's revisits give a drift the pass over turned headings still finds 1.7 deg
    # off; a second reheading pass, from that pass's revisits, removes it.
    n = len(RING)
    names = {f"R{k}": point for k, point in enumerate(RING)}
    pipes = [(f"R{k}", f"R{(k + 1) % n}") for k in range(n)]
    stubs = {f"R{k}": [heading(CENTRE, point)] for k, point in enumerate(RING)}
    route = [k % n for k in range(int(2.25 * n) + 1)]
    rate = 0.0035
    observations = observe(names, pipes, [f"R{k}" for k in route], stubs=stubs, drift_deg_per_s=rate)
    truth = [route.index(k) for k in route]

    def heading_errors(passes: int) -> list[float]:
        result = identify.run(observations, config(**WIDE, reheading_passes=passes))
        assert list(result.assignment) == [result.assignment[t] for t in truth]
        # The drift removed against the drift applied, relative to the first visit (deg).
        errors = [d.drift_deg + rate * o.time_s for d, o in zip(result.decisions, observations, strict=True)]
        return [abs(e - errors[0]) for e in errors]

    assert max(heading_errors(2)) < 0.6
    assert max(heading_errors(1)) > 1.5  # the check that the test can fail


def test_leaving_by_a_mapped_pipe_scores_only_its_far_end_and_a_new_node(shared_data: Path) -> None:
    layout = load_layout(shared_data / "layouts" / "epanet-net3.yaml", merge_zero_length=True)
    route = synthetic.route_explore(layout, 1)
    sim = synthetic.simulate_observations(layout, route, synthetic.SensorErrors(), 1)
    elsewhere = mapped = 0
    original = fused.score_known

    def counting(view, h, o, ctx, node, prior):  # type: ignore[no-untyped-def]
        nonlocal elsewhere, mapped
        if ctx.predicted is not None:
            mapped += 1
            elsewhere += node.id != ctx.predicted[0]
        return original(view, h, o, ctx, node, prior)

    fused.score_known = counting  # type: ignore[assignment]
    try:
        result = identify.run(sim.observations, config(), sim.appearance)
    finally:
        fused.score_known = original
    assert synthetic.score_assignment(sim.truth, result.assignment)[1]
    assert mapped > 100 and elsewhere == 0, (mapped, elsewhere)


def _decisions(result: identify.Identification) -> list[tuple[object, ...]]:
    """Everything a decision holds, the score terms and the alternatives included."""
    return [dataclasses.astuple(d) for d in result.decisions]


def test_map_paths_stopped_where_no_score_reads_them_change_no_decision(
    shared_data: Path, monkeypatch: object
) -> None:
    layout = load_layout(shared_data / "layouts" / "epanet-ky4.yaml", merge_zero_length=True)
    route = synthetic.route_explore(layout, 3)[:500]
    sim = synthetic.simulate_observations(layout, route, synthetic.SensorErrors(), 3)
    settings = load_config(["sim-realistic"]).identify
    short = 0
    original_with_paths = fused._with_paths

    def counting_with_paths(*args: Any) -> Any:
        nonlocal short
        found = original_with_paths(*args)
        short += found.paths_short
        return found

    mp = cast(pytest.MonkeyPatch, monkeypatch)
    mp.setattr(fused, "_with_paths", counting_with_paths)
    bounded = identify.run(sim.observations, settings, sim.appearance)
    mp.setattr(fused, "_path_reach", lambda *args: math.inf)  # every search out to path_search_m
    full = identify.run(sim.observations, settings, sim.appearance)
    assert _decisions(bounded) == _decisions(full)
    assert bounded.nodes == full.nodes and bounded.edges == full.edges
    assert short > 100, short  # not vacuous: searches did stop short


def _polar(origin: tuple[float, float], r: float, deg: float) -> tuple[float, float]:
    return (origin[0] + r * math.cos(math.radians(deg)), origin[1] + r * math.sin(math.radians(deg)))


# Near-duplicate junctions (KY4's J-651 -> J-652 / J-761): A's pipes to B (3.5 m) and to C
# (2.8 m) leave 1.5 deg apart, so every visit of A sees them as one exit; B and C are 0.7 m
# apart and alike in their exits (B: A, D at 90, a stub at 300; C: A, E at 95, a stub at 315).
# The robot maps A-B first, then leaves A by that exit again and reaches C for the first time.
TWIN_A = (0.0, 0.0)
TWIN_B = _polar(TWIN_A, 3.5, 0.0)
TWIN_C = _polar(TWIN_A, 2.8, 1.5)
TWINS = {
    "S": (-10.0, 0.0),
    "A": TWIN_A,
    "B": TWIN_B,
    "C": TWIN_C,
    "D": _polar(TWIN_B, 10.0, 90.0),
    "E": _polar(TWIN_C, 10.0, 95.0),
}
TWIN_PIPES = [("S", "A"), ("A", "B"), ("A", "C"), ("B", "D"), ("C", "E")]
TWIN_ROUTE = ["S", "A", "B", "D", "B", "A", "C", "E", "C", "A", "B", "A", "C", "A", "S"]
TWIN_STUBS = {"S": (180.0,), "A": (90.0,), "B": (300.0,), "C": (315.0,), "D": (0.0,), "E": (160.0,)}
TWIN_MERGED = {"A": (heading(TWIN_A, TWIN_B), heading(TWIN_A, TWIN_C))}


def test_a_near_duplicate_junction_first_reached_by_a_shared_exit_is_a_new_node() -> None:
    observations = observe(TWINS, TWIN_PIPES, TWIN_ROUTE, stubs=TWIN_STUBS, merged=TWIN_MERGED)
    assert len(observations[1].exits_deg) == 3  # A seen with three exits for four pipes
    assert 0.5 <= math.dist(TWIN_B, TWIN_C) <= 1.0
    first_c = TWIN_ROUTE.index("C")
    result = identify.run(observations, config())
    correct, exact = synthetic.score_assignment(TWIN_ROUTE, result.assignment)
    assert exact, f"{len(TWIN_ROUTE) - correct} visits wrong: {result.assignment}"
    # The check that the test can fail: with the hidden pipe tried only below 0 and at -20
    # (the settings before), B scores +1.2 for C's first visit (exits and position alike,
    # length -3.8), the second pipe is never tried and C is merged into B.
    before = identify.run(observations, config(hidden_pipe_trigger=0.0, hidden_pipe_log_prior=-20.0))
    assert before.assignment[first_c] == before.assignment[TWIN_ROUTE.index("B")]
    assert 0.0 <= before.decisions[first_c].log_likelihood < config().hidden_pipe_trigger
