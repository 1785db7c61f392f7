"""Heading corrections of a whole mission, for the map: drift left per visit, node frames.

:func:`estimate_drift` removes the IMU heading drift identification left, by least squares over
all revisits at once; :func:`align_node_frames` ties the node frames of a mission without an
IMU together along its pipes. Pure. (Moved from :mod:`pipetopo.mapping.build_map`, which
re-exports both.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.linalg import spsolve

from pipetopo.angles import wrap180, wrap360
from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify import NO_PIPE, EdgeState, Identification, align_exits
from pipetopo.mapping.observe import VisitObservation

__all__ = ["align_node_frames", "estimate_drift"]


def estimate_drift(
    identification: Identification, observations: Sequence[VisitObservation], config: IdentifyConfig
) -> np.ndarray:
    """Heading drift left after identification's online correction, per visit (deg).

    Unknowns: the drift e_k of every visit (e_0 = 0). Each pair of consecutive visits (j, k) of
    one node gives e_k - e_j = -(rotation aligning k's exits onto j's); consecutive visits in time
    give e_k - e_j = 0 with the random-walk variance of the time between them.

    Returns
    -------
    ndarray, shape (n_visits,)
        Degrees to subtract from the online-corrected headings; zeros without an IMU.
    """
    n = len(observations)
    decisions = identification.decisions
    if n < 2 or not all(o.has_imu for o in observations):
        return np.zeros(n)
    corrected = [
        tuple(wrap360(e + d.drift_deg) for e in o.exits_deg)
        for o, d in zip(observations, decisions, strict=True)
    ]
    times = [o.time_s for o in observations]
    rows: list[tuple[int, int, float, float]] = []  # (k, j, value, sigma): e_k - e_j = value
    for k in range(1, n):
        dt = (times[k] - times[k - 1]) if times[k] is not None and times[k - 1] is not None else 60.0
        sigma = math.sqrt(config.drift_walk_deg_per_sqrt_s**2 * max(dt, 1e-3) + 1e-4)
        rows.append((k, k - 1, 0.0, sigma))
    # Each revisit against the node's first visit: the longest baseline, so the drift between
    # them stands out most from the exit noise.
    first_visit: dict[int, int] = {}
    for k, decision in enumerate(decisions):
        j = first_visit.setdefault(decision.node, k)
        if j == k or not corrected[k] or not corrected[j]:
            continue
        rotation, pairs, _, _ = align_exits(corrected[k], corrected[j], 0.0, 30.0, config)
        if pairs:
            sigma = config.exit_sigma_deg / math.sqrt(len(pairs))
            weight = min(observations[k].weight, observations[j].weight)
            if weight != 1.0:  # an open burst's exits say less about the drift too
                sigma /= math.sqrt(weight)
            rows.append((k, j, -rotation, sigma))
    m = len(rows)
    r_index = np.repeat(np.arange(m + 1), [2] * m + [1])
    c_index = np.empty(2 * m + 1, dtype=np.int64)
    values = np.empty(2 * m + 1)
    rhs = np.zeros(m + 1)
    for i, (k, j, value, sigma) in enumerate(rows):
        c_index[2 * i], c_index[2 * i + 1] = k, j
        values[2 * i], values[2 * i + 1] = 1.0 / sigma, -1.0 / sigma
        rhs[i] = value / sigma
    c_index[-1], values[-1] = 0, 1e3
    matrix = coo_matrix((values, (r_index, c_index)), shape=(m + 1, n)).tocsr()
    drift = np.asarray(spsolve((matrix.T @ matrix).tocsc(), matrix.T @ rhs)).reshape(n)
    return drift - drift[0]


def align_node_frames(
    node_ids: Sequence[int], edges: Sequence[EdgeState], exit_heading: dict[tuple[int, int], float], root: int
) -> dict[int, float]:
    """Rotation (deg) of each node's heading frame into the root node's, from the pipes.

    A pipe leaves its source by one exit and enters its target by another; in one frame the
    two headings differ by 180° (straight pipes). Breadth first from ``root`` over pipes whose
    both exits are known, in id order; nodes no such pipe reaches keep rotation 0.
    """
    frame = {root: 0.0}
    links: dict[int, list[tuple[int, float]]] = {n: [] for n in node_ids}
    for e in sorted(edges, key=lambda e: e.id):
        if e.source == e.target or e.source_exit == NO_PIPE or e.target_exit == NO_PIPE:
            continue
        h_source = exit_heading[(e.source, e.source_exit)]
        h_target = exit_heading[(e.target, e.target_exit)]
        turn = wrap180(h_source + 180.0 - h_target)  # target frame -> source frame
        links[e.source].append((e.target, turn))
        links[e.target].append((e.source, -turn))
    queue = [root]
    while queue:
        node = queue.pop(0)
        for other, turn in links.get(node, ()):
            if other not in frame:
                frame[other] = frame[node] + turn
                queue.append(other)
    return {n: frame.get(n, 0.0) for n in node_ids}
