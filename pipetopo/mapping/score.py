"""How right a map is, against the surveyed layout and the true node of every visit.

Used by the tests and benchmarks/mapping.py. Pure.

* visits: a visit is right when its decision is (new exactly when its junction had not been
  visited before; otherwise the node of that junction's first visit);
* topology: the map's pipes, mapped to layout nodes through the visits, are exactly the layout
  pipes the route drove (as a multiset of node pairs), and every visit is right;
* exit headings: each map node's exits against its layout node's, after the rotation from the
  layout's world frame to the mission frame (given, or estimated as the mean difference);
* pipe lengths: map pipe length against its layout pipe's;
* positions: RMS distance after the best rigid fit of map positions onto layout positions.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipetopo.layout import Layout
from pipetopo.mapping.build_map import TopoMap, circular_mean_deg
from pipetopo.mapping.identify import wrap180


@dataclass(frozen=True)
class MapScore:
    """Errors of one map.

    Attributes
    ----------
    visits, visits_correct
        Visits in the mission and how many were identified right.
    exact
        Topology and every visit right.
    exit_errors_deg
        |error| of every matched exit heading (deg); exits of the wrong count are not matched.
    exit_count_correct, nodes
        Map nodes whose exit count equals their layout node's, and map nodes.
    length_errors_m
        |error| of every map pipe length matched to a layout pipe (m).
    position_rmse_m
        RMS position error after a rigid fit (m), NaN with fewer than 2 nodes.
    """

    visits: int
    visits_correct: int
    exact: bool
    exit_errors_deg: tuple[float, ...]
    exit_count_correct: int
    nodes: int
    length_errors_m: tuple[float, ...]
    position_rmse_m: float


def visit_correctness(truth: Sequence[str], assignment: Sequence[str]) -> list[bool]:
    """Per visit, whether its decision was right (see the module docstring)."""
    if len(truth) != len(assignment):
        raise ValueError(f"{len(truth)} truth visits but {len(assignment)} assigned")
    first_node_of: dict[str, str] = {}
    first_truth_of: dict[str, str] = {}
    result = []
    for true, node in zip(truth, assignment, strict=True):
        if true not in first_node_of and node not in first_truth_of:
            result.append(True)
        else:
            result.append(first_node_of.get(true) == node and first_truth_of.get(node) == true)
        first_node_of.setdefault(true, node)
        first_truth_of.setdefault(node, true)
    return result


def _rigid_rmse(a: np.ndarray, b: np.ndarray) -> float:
    """RMS of |R a + t - b| for the best rotation R and translation t (2-D Procrustes)."""
    if len(a) < 2:
        return math.nan
    ca, cb = a - a.mean(axis=0), b - b.mean(axis=0)
    u, _, vt = np.linalg.svd(ca.T @ cb)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    rotation = u @ np.diag([1.0, d]) @ vt
    residual = ca @ rotation - cb
    return float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))


def _estimate_rotation(pairs: Sequence[tuple[Sequence[float], Sequence[float]]]) -> float:
    """World-to-mission rotation (deg) that best lays mapped exits onto the true ones.

    A grid search over the whole circle (each exit's error capped, so a few wrong nodes cannot
    pull it), refined by the circular mean of the nearest-exit offsets at the best grid angle.
    """
    mapped = [m for mapped_exits, true in pairs for m in mapped_exits if true]
    if not mapped:
        return 0.0
    width = max(len(true) for _, true in pairs)
    true_of = np.full((len(mapped), width), np.nan)
    row = 0
    for mapped_exits, true in pairs:
        if not true:
            continue
        for _ in mapped_exits:
            true_of[row, : len(true)] = true
            row += 1
    grid = np.arange(0.0, 360.0, 0.25)
    cost = np.empty(grid.size)
    mapped_array = np.asarray(mapped)[None, :, None]
    for start in range(0, grid.size, 48):  # in chunks: (angles, exits, width) stays small
        angles = grid[start:start + 48]
        # diff[g, i, j] = mapped_i - (true_ij - rotation_g), wrapped to [-180, 180).
        diff = (mapped_array - true_of[None] + angles[:, None, None] + 180.0) % 360.0 - 180.0
        cost[start:start + angles.size] = np.minimum(np.nanmin(np.abs(diff), axis=2), 15.0).sum(axis=1)
    best = float(grid[int(np.argmin(cost))])
    offsets = []
    for i, m in enumerate(mapped):
        candidates = true_of[i][~np.isnan(true_of[i])] - best
        nearest_true = min(candidates, key=lambda t, m=m: abs(wrap180(m - t)))
        offsets.append(wrap180(nearest_true - m))
    return best + wrap180(circular_mean_deg(offsets))


def score_map(topomap: TopoMap, layout: Layout, truth: Sequence[str],
              world_to_mission_deg: float | None = None,
              driven_pipes: Sequence[str] | None = None) -> MapScore:
    """Score a map against its layout and the true node of every visit.

    Parameters
    ----------
    topomap
        The map.
    layout
        The surveyed network (world frame).
    truth
        Layout node id of every visit, in visit order.
    world_to_mission_deg
        Heading of the mission frame's x axis in the world frame (mission = world - this), or
        None to estimate it from the exits.
    driven_pipes
        Ids of the layout pipes the route drove (default: every pipe between visited nodes).

    Returns
    -------
    MapScore
    """
    assignment = [v.node for v in topomap.visits]
    correct = visit_correctness(truth, assignment)
    node_truth: dict[str, str] = {}
    for true, node in zip(truth, assignment, strict=True):
        node_truth.setdefault(node, true)
    # Topology: driven layout pipes vs map pipes, as multisets of node pairs.
    visited = set(truth)
    if driven_pipes is not None:
        chosen = [layout.pipe(p) for p in dict.fromkeys(driven_pipes)]
    else:
        chosen = [p for p in layout.pipes if p.source in visited and p.target in visited]
    layout_pairs = Counter(frozenset((p.source, p.target)) for p in chosen)
    map_pairs = Counter(frozenset((node_truth.get(e.source, "?"), node_truth.get(e.target, "?")))
                        for e in topomap.edges)
    exact = all(correct) and map_pairs == layout_pairs
    # Exit headings.
    count_ok = 0
    pairs: list[tuple[float, float]] = []
    for node in topomap.nodes:
        true_exits = layout.exits_deg(node_truth[node.id])
        if len(true_exits) == len(node.exits):
            count_ok += 1
            pairs.append((node.exits_deg, true_exits))  # type: ignore[arg-type]
    rotation = _estimate_rotation(pairs) if world_to_mission_deg is None else world_to_mission_deg
    errors: list[float] = []
    for mapped, true in pairs:
        in_mission = [t - rotation for t in true]
        used: set[int] = set()
        for m in mapped:
            best = min((k for k in range(len(in_mission)) if k not in used),
                       key=lambda k, m=m: abs(wrap180(m - in_mission[k])))
            used.add(best)
            errors.append(abs(wrap180(m - in_mission[best])))
    # Pipe lengths: match each map pipe to a layout pipe between the same nodes (closest length).
    length_errors: list[float] = []
    pool: dict[frozenset, list[float]] = {}
    for p in layout.pipes:
        pool.setdefault(frozenset((p.source, p.target)), []).append(p.length_m)
    for e in topomap.edges:
        key = frozenset((node_truth.get(e.source, "?"), node_truth.get(e.target, "?")))
        if e.length_m is None or not pool.get(key):
            continue
        best = min(pool[key], key=lambda length, e=e: abs(length - e.length_m))  # type: ignore[operator]
        pool[key].remove(best)
        length_errors.append(abs(e.length_m - best))
    # Positions.
    a = np.array([[n.x, n.y] for n in topomap.nodes])
    b = np.array([[layout.node(node_truth[n.id]).x, layout.node(node_truth[n.id]).y] for n in topomap.nodes])
    rmse = _rigid_rmse(a, b) if topomap.metric else math.nan
    return MapScore(len(truth), sum(correct), exact, tuple(errors), count_ok, len(topomap.nodes),
                    tuple(length_errors), rmse)
