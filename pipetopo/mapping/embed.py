"""Node positions of a topological map by least squares over its pipes.

Each pipe says where its target lies from its source: the mean dead-reckoned displacement of its
traversals (odometry increments integrated along the drift-corrected IMU heading), or, without
one, its length along the direction its exits give. :func:`embed` finds the node positions that
agree best with all of them at once (weighted linear least squares, the first node fixed at the
origin), so a loop's accumulated dead-reckoning error is spread around the loop instead of
landing on its last pipe. Pure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, diags
from scipy.sparse.linalg import spsolve


@dataclass(frozen=True)
class Offset:
    """One pipe's measurement of where its target lies from its source.

    Attributes
    ----------
    source, target
        Node indices (0-based, into the positions being solved).
    dx, dy
        Displacement source -> target (m, map frame).
    sigma_m
        Its standard deviation (m), > 0.
    """

    source: int
    target: int
    dx: float
    dy: float
    sigma_m: float


@dataclass(frozen=True)
class Embedding:
    """Solved node positions.

    Attributes
    ----------
    xy
        Positions, shape (n_nodes, 2), metres, map frame; node 0 at the origin.
    residual_rms_m
        RMS of the pipe offsets' residuals after the fit (m), 0 without pipes.
    """

    xy: np.ndarray
    residual_rms_m: float


def embed(n_nodes: int, offsets: Sequence[Offset]) -> Embedding:
    """Weighted least-squares positions of ``n_nodes`` nodes from pipe offsets.

    Parameters
    ----------
    n_nodes
        Number of nodes (>= 1).
    offsets
        Pipe measurements; nodes that no offset reaches stay at the origin.

    Returns
    -------
    Embedding

    Raises
    ------
    ValueError
        If ``n_nodes`` < 1, an offset names a node out of range or has a non-positive sigma.
    """
    if n_nodes < 1:
        raise ValueError(f"n_nodes must be at least 1, got {n_nodes}")
    for offset in offsets:
        if not (0 <= offset.source < n_nodes and 0 <= offset.target < n_nodes):
            raise ValueError(f"offset {offset} names a node outside 0..{n_nodes - 1}")
        if not offset.sigma_m > 0.0:
            raise ValueError(f"offset {offset} must have a positive sigma_m")
    if n_nodes == 1 or not offsets:
        return Embedding(np.zeros((n_nodes, 2)), 0.0)
    m = len(offsets)
    rows = np.repeat(np.arange(m + 1), [2] * m + [1])
    cols = np.empty(2 * m + 1, dtype=np.int64)
    vals = np.empty(2 * m + 1)
    weights = np.array([1.0 / o.sigma_m for o in offsets])
    for k, offset in enumerate(offsets):
        cols[2 * k], cols[2 * k + 1] = offset.target, offset.source
        vals[2 * k], vals[2 * k + 1] = weights[k], -weights[k]
    # Node 0 is the origin of the map frame: a strong prior pins it there.
    cols[-1], vals[-1] = 0, 1e3 * float(weights.max())
    matrix = coo_matrix((vals, (rows, cols)), shape=(m + 1, n_nodes)).tocsr()
    # Nodes no offset reaches get a weak prior at the origin so the normal equations stay regular.
    normal = (matrix.T @ matrix).tocsc()
    lonely = np.flatnonzero(normal.diagonal() == 0.0)
    if lonely.size:
        normal = (normal + diags(np.isin(np.arange(n_nodes), lonely).astype(float))).tocsc()
    rhs = np.zeros((m + 1, 2))
    rhs[:m, 0] = [o.dx for o in offsets]
    rhs[:m, 1] = [o.dy for o in offsets]
    rhs[:m] *= weights[:, None]
    xy = np.asarray(spsolve(normal, matrix.T @ rhs)).reshape(n_nodes, 2)
    xy -= xy[0]
    src = np.array([o.source for o in offsets])
    dst = np.array([o.target for o in offsets])
    measured = np.array([[o.dx, o.dy] for o in offsets])
    residual = (xy[dst] - xy[src]) - measured
    rms = float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))
    return Embedding(xy, rms)
