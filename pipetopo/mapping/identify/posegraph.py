"""A pose graph under the map: node positions corrected when a loop closes.

Every pipe driven is a constraint between the positions of its two ends (its mean dead-reckoned
displacement, map frame, with a standard deviation growing with its length, as the position
evidence's); a loop closure adds one more pipe between two nodes already placed, and the
positions are then re-solved by least squares so that the loop's accumulated dead-reckoning
error is spread over its pipes instead of being carried by the pipe that closed it. The next
candidates are then judged against corrected positions (docs/posegraph.md).

The headings are fixed here (the drift is estimated by the search, :mod:`.updates`), which makes
the problem linear: one sparse normal-equation solve, exact, the same answer an iterative
non-linear solver (GTSAM) reaches on the same factors. Only the nodes nearest the closure move
(by map path: within twice the loop's length, at most ``posegraph_max_nodes``); the nodes
around them are held fixed, so a correction costs what that neighbourhood holds, not what the
map holds.

Pure: the committed map and a hypothesis's overlay in, the moved records out.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.committed import CommittedMap
from pipetopo.mapping.identify.state import NO_PIPE, EdgeState, Hypothesis, NodeState

__all__ = ["Correction", "correct_loop"]


# A node moved less than this keeps its record: no score tells such a move apart (m).
_SMALLEST_MOVE_M = 0.01


@dataclass(frozen=True)
class Correction:
    """What one loop-closure correction moved.

    Attributes
    ----------
    nodes
        The nodes whose position changed (new records), by id.
    edges
        The pipes whose loop slack changed (new records), by id.
    moved_m
        Largest position change (m).
    """

    nodes: dict[int, NodeState]
    edges: dict[int, EdgeState]
    moved_m: float


def _node(base: CommittedMap, nodes: dict[int, NodeState], node_id: int) -> NodeState:
    found = nodes.get(node_id)
    return found if found is not None else base.nodes[node_id]


def _slackened(edge: EdgeState, slack_m: float) -> EdgeState:
    """The pipe with loop slack ``slack_m`` (m)."""
    return EdgeState(
        edge.id,
        edge.source,
        edge.target,
        edge.source_exit,
        edge.target_exit,
        edge.length_sum,
        edge.length_count,
        edge.dx_sum,
        edge.dy_sum,
        edge.displacement_count,
        edge.leave_heading_deg,
        edge.arrive_heading_deg,
        edge.traversals,
        slack_m,
    )


def _weights(edges: list[EdgeState], config: IdentifyConfig) -> list[float]:
    """Per pipe, 1 / variance (1/m²) of its mean displacement, per axis: the standard
    deviation grows with its length (its displacement's where unknown) like the position
    evidence's, and shrinks with the square root of the displacements averaged."""
    sigma_m, sigma_per_m = config.position_sigma_m, config.position_sigma_per_m
    weights = []
    for edge in edges:
        # EdgeState.length_m written out (a correction weighs a few hundred pipes).
        count = edge.length_count
        length = edge.length_sum / count if count else None
        if length is None:
            length = math.hypot(edge.dx_sum, edge.dy_sum) / max(edge.displacement_count, 1)
        sigma = (sigma_m + sigma_per_m * length) / math.sqrt(max(edge.displacement_count, 1))
        weights.append(1.0 / sigma**2)
    return weights


def _region(
    base: CommittedMap,
    nodes: dict[int, NodeState],
    edges: dict[int, EdgeState],
    closing: EdgeState,
    limit: int,
    reach_m: float,
) -> tuple[list[int], set[int]]:
    """The nodes nearest the closing pipe's ends by map path (at most ``limit``, within
    ``reach_m``), and their pipes.

    Returns (node ids in the order reached, ids of the pipes met).
    """
    seen: dict[int, float] = {}
    heap = [(0.0, closing.source), (0.0, closing.target)]
    # The shortest length pushed per node: a longer push would only pop after it, unused
    # (each node's first pop, hence the order, is the same without them).
    best = {closing.source: 0.0, closing.target: 0.0}
    pipes: set[int] = {closing.id}
    order: list[int] = []
    base_nodes, base_edges = base.nodes, base.edges
    pop, push, inf = heapq.heappop, heapq.heappush, math.inf
    while heap and len(order) < limit:
        dist, node_id = pop(heap)
        if node_id in seen:
            continue
        seen[node_id] = dist
        order.append(node_id)
        node = nodes.get(node_id)
        for pipe in (node if node is not None else base_nodes[node_id]).exit_pipe:
            if pipe == NO_PIPE:
                continue
            pipes.add(pipe)
            edge = edges.get(pipe)
            if edge is None:
                edge = base_edges[pipe]
            other = edge.target if edge.source == node_id else edge.source
            # EdgeState.length_m written out (the loop runs per pipe of up to 200 nodes).
            count = edge.length_count
            mean = edge.length_sum / count if count else 0.0
            further = dist + (mean or 1.0)  # a pipe of no known length counts 1 m
            if other not in seen and further <= reach_m and further < best.get(other, inf):
                best[other] = further
                push(heap, (further, other))
    return order, pipes


def _normal_equations(
    n: int, src: np.ndarray, tgt: np.ndarray, w: np.ndarray, b: np.ndarray, faint: float, here: np.ndarray
) -> tuple[Any, np.ndarray]:
    """J^T W J + faint I (CSC, n x n) and J^T W b + faint * here (n x 2) of the pipes' residuals
    p_target - p_source - b (J: +1 at a free target column, -1 at a free source column, -1 = fixed).

    Assembled straight from the arrays, each entry summed over the pipes in pipe order, as
    scipy's sparse products sum them (the same matrix to the last bit, so the same solve), at a
    fraction of their cost (tests/mapping/identify/test_posegraph.py checks it against them).
    """
    from scipy.sparse import csc_matrix

    ends = np.stack([tgt, src], axis=1).ravel()  # per pipe: its target column, then its source's
    kept = ends >= 0
    weights = np.repeat(w, 2)[kept]
    signs = np.tile([1.0, -1.0], len(w))[kept]
    diagonal = np.zeros(n)
    np.add.at(diagonal, ends[kept], weights)  # in order: each node's pipes summed in pipe order
    rhs = np.zeros((n, 2))
    np.add.at(rhs, ends[kept], signs[:, None] * (weights[:, None] * np.repeat(b, 2, axis=0)[kept]))
    rhs = rhs + faint * here
    both = (src >= 0) & (tgt >= 0)
    s, t, v = src[both], tgt[both], -w[both]
    # Both orientations of each pipe, pipe by pipe, keyed column-major (CSC order).
    rows = np.stack([s, t], axis=1).ravel()
    cols = np.stack([t, s], axis=1).ravel()
    keys, where = np.unique(cols * n + rows, return_inverse=True)
    values = np.zeros(len(keys))
    np.add.at(values, where, np.repeat(v, 2))
    rows = np.concatenate([keys % n, np.arange(n)])
    cols = np.concatenate([keys // n, np.arange(n)])
    data = np.concatenate([values, diagonal + faint])
    order = np.lexsort((rows, cols))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])
    normal = csc_matrix((data[order], rows[order].astype(np.int32), indptr.astype(np.int32)), shape=(n, n))
    return normal, rhs


def _least_squares(
    base: CommittedMap,
    nodes: dict[int, NodeState],
    free: list[int],
    constraints: list[tuple[EdgeState, int, int]],
    config: IdentifyConfig,
) -> np.ndarray:
    """The free nodes' positions (n x 2, m, mission frame) that best fit the pipes' displacements.

    ``constraints`` holds (pipe, source column or -1, target column or -1): -1 is a node held fixed.
    """
    # Imported here: scipy.sparse costs 0.2 to 0.3 s of every build-map's start-up (docs/speed.md).
    from scipy.sparse.linalg import spsolve

    n = len(free)
    m = len(constraints)
    src = np.array([si for _, si, _ in constraints], dtype=np.int64)
    tgt = np.array([ti for _, _, ti in constraints], dtype=np.int64)
    w = np.array(_weights([e for e, _, _ in constraints], config))
    # A fixed end's position moves to the right-hand side: b = d + p_source(fixed) - p_target(fixed),
    # d the pipe's mean displacement (summed in that order, as floats).
    rhs_rows = []
    for edge, si, ti in constraints:
        bx, by = edge.dx_sum / edge.displacement_count, edge.dy_sum / edge.displacement_count
        if si < 0:
            fixed = _node(base, nodes, edge.source)
            bx, by = bx + fixed.x, by + fixed.y
        if ti < 0:
            fixed = _node(base, nodes, edge.target)
            bx, by = bx - fixed.x, by - fixed.y
        rhs_rows.append((bx, by))
    b = np.array(rhs_rows, dtype=np.float64).reshape(m, 2)
    # A faint prior on every node's present position keeps a part no pipe ties down in place.
    faint = 1e-6 / config.position_sigma_m**2
    here = np.array([(node.x, node.y) for node in (_node(base, nodes, k) for k in free)])
    normal, rhs = _normal_equations(n, src, tgt, w, b.reshape(m, 2), faint, here)
    solved = np.asarray(spsolve(normal, rhs)).reshape(n, 2)
    return solved


def correct_loop(
    base: CommittedMap,
    h: Hypothesis,
    nodes: dict[int, NodeState],
    edges: dict[int, EdgeState],
    closing: EdgeState,
    loop_m: float,
    config: IdentifyConfig,
) -> Correction:
    """Positions re-solved after ``closing`` (a pipe between two placed nodes) joined the map.

    Parameters
    ----------
    base, h
        The committed map and the hypothesis the closure is applied to (``h`` is unused apart
        from documenting where ``nodes`` / ``edges`` come from).
    nodes, edges
        The hypothesis's overlay after the visit (the closing pipe included).
    closing
        The pipe that closed the loop.
    loop_m
        The loop's length (m): the map path between the pipe's ends plus the pipe, or inf when
        the path search did not reach. Nodes up to twice that from either end move: the whole
        loop, and the pipes hanging off it with it.
    config
        ``position_sigma_m``, ``position_sigma_per_m`` (the constraints' spread) and
        ``posegraph_max_nodes`` (the most nodes one correction moves).

    Returns
    -------
    Correction
        Empty when nothing can move (no displacement, fewer than two placed nodes).
    """
    del h
    empty = Correction({}, {}, 0.0)
    if not closing.displacement_count or closing.slack_m < _SMALLEST_MOVE_M:
        return empty
    order, pipes = _region(base, nodes, edges, closing, config.posegraph_max_nodes, 2.0 * loop_m)
    # The records as the overlay sees them, looked up inline (records are never falsy).
    overlay, committed = nodes.get, base.nodes
    placed = {k for k in order if not math.isnan((overlay(k) or committed[k]).x)}
    free = [k for k in order if k in placed]
    if len(free) < 2:
        return empty
    index = {k: i for i, k in enumerate(free)}
    constraints = _constraints(base, nodes, edges, sorted(pipes), placed, index)
    if not any(si < 0 or ti < 0 for _, si, ti in constraints):
        # Nothing outside the region holds it: the oldest node stays where it is (the gauge).
        anchor = min(free)
        free.remove(anchor)
        index = {k: i for i, k in enumerate(free)}
        constraints = [(e, index.get(e.source, -1), index.get(e.target, -1)) for e, _, _ in constraints]
    if not free:
        return empty
    solved = _least_squares(base, nodes, free, constraints, config)
    if not np.all(np.isfinite(solved)):
        return empty
    return _applied(base, nodes, closing, free, solved.tolist(), constraints)


def _constraints(
    base: CommittedMap,
    nodes: dict[int, NodeState],
    edges: dict[int, EdgeState],
    pipes: list[int],
    placed: set[int],
    index: dict[int, int],
) -> list[tuple[EdgeState, int, int]]:
    """Per pipe of ``pipes`` with a measured displacement between two distinct placed nodes,
    in that order: (pipe, its source's column in ``index`` or -1 outside, its target's)."""
    # The records as the overlay sees them, looked up inline (records are never falsy).
    overlay, committed = nodes.get, base.nodes
    overlay_edges, committed_edges = edges.get, base.edges
    found = []
    for pipe in pipes:
        edge = overlay_edges(pipe) or committed_edges[pipe]
        source, target = edge.source, edge.target
        if not edge.displacement_count or source == target:
            continue
        if source not in placed and math.isnan((overlay(source) or committed[source]).x):
            continue
        if target not in placed and math.isnan((overlay(target) or committed[target]).x):
            continue
        found.append((edge, index.get(source, -1), index.get(target, -1)))
    return found


def _applied(
    base: CommittedMap,
    nodes: dict[int, NodeState],
    closing: EdgeState,
    free: list[int],
    solved: list[list[float]],
    constraints: list[tuple[EdgeState, int, int]],
) -> Correction:
    """The nodes of ``free`` moved to ``solved`` (m, map frame; moves under ``_SMALLEST_MOVE_M``
    dropped) and the slack of the closing pipe and of pipes that had slack, as the residual
    of their mean displacement between the moved ends."""
    overlay, committed = nodes.get, base.nodes
    moved: dict[int, NodeState] = {}
    largest = 0.0
    for k, (x, y) in zip(free, solved, strict=True):
        node = overlay(k) or committed[k]
        shift = math.hypot(x - node.x, y - node.y)
        if shift > _SMALLEST_MOVE_M:
            moved[k] = node.with_same_exits(node.exit_pipe, x, y)
            largest = max(largest, shift)
    slack: dict[int, EdgeState] = {}
    for edge, _, _ in constraints:
        s = moved.get(edge.source) or overlay(edge.source) or committed[edge.source]
        t = moved.get(edge.target) or overlay(edge.target) or committed[edge.target]
        residual = math.hypot(
            t.x - s.x - edge.dx_sum / edge.displacement_count,
            t.y - s.y - edge.dy_sum / edge.displacement_count,
        )
        if (edge.id == closing.id or edge.slack_m > 0.0) and abs(residual - edge.slack_m) > 1e-9:
            slack[edge.id] = _slackened(edge, residual)
    return Correction(moved, slack, largest)
