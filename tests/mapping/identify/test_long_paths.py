"""The position evidence of a revisit far back in the route reads the map path, not the driven one."""

from __future__ import annotations

import dataclasses
import math

from pipetopo.config import IdentifyConfig, default_config
from pipetopo.mapping import identify
from tests.mapping.identify.handmade import observe

# A ring of 12 junctions 25 m apart (300 m round), and a 200 m dead end off R6.
N, CHORD, SPUR_M = 12, 25.0, 200.0
RADIUS = CHORD / (2.0 * math.sin(math.pi / N))


def config(**changes: object) -> IdentifyConfig:
    return dataclasses.replace(default_config().identify, **changes)


def long_loop_mission(trips: int):
    """Round the ring from R0 to R11, driving the dead end off R6 ``trips`` times there and
    back on the way, then R11 -> R0 by the one ring pipe not driven yet: a loop closure onto
    R0 whose map path (R11 back round the ring, 275 m) is far shorter than the path driven
    since R0's only visit (275 m + 400 m a trip)."""
    names = {
        f"R{k}": (RADIUS * math.cos(2 * math.pi * k / N), RADIUS * math.sin(2 * math.pi * k / N))
        for k in range(N)
    }
    angle = 2 * math.pi * 6 / N
    names["S"] = ((RADIUS + SPUR_M) * math.cos(angle), (RADIUS + SPUR_M) * math.sin(angle))
    pipes = [(f"R{k}", f"R{(k + 1) % N}") for k in range(N)] + [("R6", "S")]
    route = [f"R{k}" for k in range(7)] + ["S", "R6"] * trips + [f"R{k}" for k in range(7, N)] + ["R0"]
    return observe(names, pipes, route), route


def _right(result: identify.Identification, route: list[str]) -> bool:
    first = {name: route.index(name) for name in route}
    return list(result.assignment) == [result.assignment[first[name]] for name in route]


def test_a_revisit_far_back_in_the_route_is_closed_by_its_map_path() -> None:
    observations, route = long_loop_mission(trips=12)
    assert _right(identify.run(observations, config()), route)
    # The check that the test can fail: with the map path searched to 200 m only, R0 is out of
    # its reach and the position evidence takes the 5 km driven since R0's visit (sigma 150 m),
    # which makes the closure score below a new junction.
    short = identify.run(observations, config(path_search_m=200.0))
    assert not _right(short, route)
    assert short.assignment[-1] != short.assignment[0]
