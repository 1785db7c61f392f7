"""Hand-made missions for identification tests: exact exits and IMU, dead reckoning chosen per drive."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from pipetopo.mapping.observe import VisitObservation

Point = tuple[float, float]


def heading(a: Point, b: Point) -> float:
    """Direction (deg, counter-clockwise from +x) from ``a`` to ``b``."""
    return math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])) % 360.0


def observe(
    positions: Mapping[str, Point],
    pipes: Sequence[tuple[str, str]],
    route: Sequence[str],
    bias: Mapping[int, Point] | None = None,
    stubs: Mapping[str, Sequence[float]] | None = None,
    drift_deg_per_s: float = 0.0,
    merged: Mapping[str, tuple[float, float]] | None = None,
) -> list[VisitObservation]:
    """The observations of ``route`` over straight pipes, exits and headings exact.

    ``bias`` adds a dead-reckoning error (m) to the drive that reaches visit ``i``; ``stubs``
    gives a node more exits (deg) that lead nowhere the route goes. The robot drives at 0.2 m/s
    and stops 25 s at each junction. ``drift_deg_per_s`` turns every IMU heading (exits, body,
    travel, displacement) by that rate times the mission time; ``merged`` names, per node, two
    of its exit headings (deg) that every visit sees as one, at their mean.
    """
    bias = bias or {}
    stubs = stubs or {}
    exits: dict[str, list[float]] = {k: list(stubs.get(k, ())) for k in positions}
    for a, b in pipes:
        exits[a].append(heading(positions[a], positions[b]))
        exits[b].append(heading(positions[b], positions[a]))
    observations: list[VisitObservation] = []
    t = odometry = 0.0
    for i, node in enumerate(route):
        seen = list(exits[node])
        if merged and node in merged:
            pair = merged[node]
            kept = [e for e in seen if min(abs((e - p + 180.0) % 360.0 - 180.0) for p in pair) > 1e-6]
            mean = math.degrees(
                math.atan2(
                    sum(math.sin(math.radians(p)) for p in pair), sum(math.cos(math.radians(p)) for p in pair)
                )
            )
            seen = [*kept, mean % 360.0]
        if i == 0:
            found = tuple(sorted(seen))
            observations.append(
                VisitObservation("0000", 0, found, heading_deg=0.0, time_s=0.0, odometry_m=0.0)
            )
            continue
        a, b = positions[route[i - 1]], positions[node]
        if (route[i - 1], node) not in pipes and (node, route[i - 1]) not in pipes:
            raise ValueError(f"no pipe {route[i - 1]}-{node}")
        travel = heading(a, b)
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        t += 25.0 + length / 0.2
        odometry += length
        off = bias.get(i, (0.0, 0.0))
        turn = drift_deg_per_s * t
        dx, dy = b[0] - a[0] + off[0], b[1] - a[1] + off[1]
        c, s = math.cos(math.radians(turn)), math.sin(math.radians(turn))
        observations.append(
            VisitObservation(
                f"{i:04d}",
                i,
                tuple(sorted((e + turn) % 360.0 for e in seen)),
                heading_deg=travel + turn,
                time_s=t,
                distance_m=length,
                odometry_m=odometry,
                displacement_m=(c * dx - s * dy, s * dx + c * dy),
                leave_heading_deg=travel + turn,
                arrive_heading_deg=travel + turn,
            )
        )
    return observations
