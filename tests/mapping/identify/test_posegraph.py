"""The pose graph under the map: a loop's dead-reckoning error spread when the loop closes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from pipetopo.config import IdentifyConfig, default_config
from pipetopo.mapping import identify
from pipetopo.mapping.identify.posegraph import _normal_equations
from pipetopo.mapping.observe import VisitObservation

SIDE_M = 15.0
# Eight junctions round a 30 m square, each with a dead-end stub pointing outwards.
RING = [
    (0.0, 0.0),
    (15.0, 0.0),
    (30.0, 0.0),
    (30.0, 15.0),
    (30.0, 30.0),
    (15.0, 30.0),
    (0.0, 30.0),
    (0.0, 15.0),
]
CENTRE = (15.0, 15.0)


def config(**changes: object) -> IdentifyConfig:
    return dataclasses.replace(default_config().identify, **changes)


def heading(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])) % 360.0


def node_exits(k: int) -> tuple[float, ...]:
    here = RING[k]
    neighbours = (RING[(k - 1) % 8], RING[(k + 1) % 8])
    # The stub points away from the square's centre (at a corner, along the diagonal).
    stub = heading(CENTRE, here) if here != CENTRE else 0.0
    return tuple(sorted([*(heading(here, n) for n in neighbours), stub]))


def loop_mission(bias_per_leg: tuple[float, float]) -> tuple[list[VisitObservation], list[int]]:
    """Round the ring and on past the start; each drive's dead reckoning off by ``bias_per_leg``."""
    route = [*range(8), 0, 1, 2]
    observations = []
    for i, k in enumerate(route):
        if i == 0:
            observations.append(
                VisitObservation("0000", 0, node_exits(k), heading_deg=0.0, time_s=0.0, odometry_m=0.0)
            )
            continue
        a, b = RING[route[i - 1]], RING[k]
        travel = heading(a, b)
        displacement = (b[0] - a[0] + bias_per_leg[0], b[1] - a[1] + bias_per_leg[1])
        observations.append(
            VisitObservation(
                f"{i:04d}",
                i,
                node_exits(k),
                heading_deg=travel,
                time_s=100.0 * i,
                distance_m=SIDE_M,
                odometry_m=SIDE_M * i,
                displacement_m=displacement,
                leave_heading_deg=travel,
                arrive_heading_deg=travel,
            )
        )
    return observations, route


def position_errors(result: identify.Identification, route: list[int]) -> list[float]:
    """Distance (m) of each ring junction's mapped position from the truth."""
    nodes = {n.id: n for n in result.nodes}
    node_of = {k: result.decisions[i].node for i, k in reversed(list(enumerate(route)))}
    return [math.hypot(nodes[node_of[k]].x - RING[k][0], nodes[node_of[k]].y - RING[k][1]) for k in range(8)]


def test_a_loop_drifting_3_m_is_closed_and_its_positions_corrected() -> None:
    observations, route = loop_mission((3.0 / 8, 0.0))  # 3 m of drift round the loop
    for posegraph in (True, False):
        result = identify.run(observations, config(posegraph=posegraph))
        # The closure is found: the ninth visit is the first junction, and the drive goes on
        # along the mapped pipes; eight junctions, nine pipes driven once or twice.
        assert list(result.assignment) == [result.assignment[k] for k in route]
        assert len(result.nodes) == 8
        assert len(result.edges) == 8
        errors = position_errors(result, route)
        if posegraph:
            assert max(errors) < 0.3, errors
        else:
            # Without the pose graph the loop's last junctions keep the drift (the check that
            # this test can fail).
            assert max(errors) > 2.0, errors


def test_the_correction_keeps_the_start_and_spreads_the_error_evenly() -> None:
    observations, route = loop_mission((0.0, -3.0 / 8))
    result = identify.run(observations, config())
    errors = position_errors(result, route)
    assert errors[0] < 1e-6
    assert max(errors) < 0.3, errors
    # The pipe that closed the loop no longer carries the whole gap as slack.
    assert max(e.slack_m for e in result.edges) < 1.0


def _scipy_normal_equations(n, src, tgt, w, b, faint, here):  # type: ignore[no-untyped-def]
    """The normal equations by scipy's sparse products (how they were first assembled)."""
    from scipy.sparse import coo_matrix, identity

    m = len(src)
    rows = np.concatenate([np.flatnonzero(tgt >= 0), np.flatnonzero(src >= 0)])
    cols = np.concatenate([tgt[tgt >= 0], src[src >= 0]])
    signs = np.concatenate([np.ones(int((tgt >= 0).sum())), -np.ones(int((src >= 0).sum()))])
    jac = coo_matrix((signs, (rows, cols)), shape=(m, n)).tocsr()
    weighted = jac.T.multiply(w).tocsr()
    normal = (weighted @ jac + identity(n, format="csr") * faint).tocsc()
    normal.sort_indices()
    return normal, weighted @ b + faint * here


def test_the_normal_equations_equal_scipys_products_to_the_last_bit() -> None:
    rng = np.random.default_rng(11)
    for _ in range(40):
        n, m = int(rng.integers(2, 60)), int(rng.integers(1, 120))
        # Pipes between free columns or a fixed node (-1), parallel pipes included.
        src = rng.integers(-1, n, m)
        tgt = rng.integers(-1, n, m)
        tgt[tgt == src] = -1
        src[:3], tgt[:3] = 0, 1  # three parallel pipes: their order of summation matters
        w = rng.uniform(0.1, 50.0, m)
        b = rng.normal(0.0, 20.0, (m, 2))
        here = rng.normal(0.0, 100.0, (n, 2))
        faint = 1e-6 / 0.05**2
        ours, rhs = _normal_equations(n, src, tgt, w, b, faint, here)
        theirs, their_rhs = _scipy_normal_equations(n, src, tgt, w, b, faint, here)
        assert np.array_equal(ours.indptr, theirs.indptr)
        assert np.array_equal(ours.indices, theirs.indices)
        assert np.array_equal(ours.data, theirs.data)
        assert np.array_equal(rhs, their_rhs)
