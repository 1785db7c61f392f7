"""The map and the layout as arrays, for the registration (pipetopo.evaluate.registration)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class MapGeometry:
    """The parts of a map the registration needs, as arrays.

    Attributes
    ----------
    ids
        Map node ids, in map order.
    xy
        (n, 2) positions (m, mission frame; schematic when not ``metric``).
    exits
        Per node, its exit headings (deg, mission frame).
    edges
        (source index, target index, length_m or None, heading at source, heading at target).
    metric
        Whether the positions come from odometry.
    entry
        Index of the node the mission started at (the first visit's), or None.
    """

    ids: tuple[str, ...]
    xy: np.ndarray
    exits: tuple[np.ndarray, ...]
    edges: tuple[tuple[int, int, float | None, float | None, float | None], ...]
    metric: bool
    entry: int | None = None

    @property
    def degrees(self) -> np.ndarray:
        return np.array([len(e) for e in self.exits], dtype=np.int64)


@dataclass(frozen=True)
class LayoutGeometry:
    """A layout as arrays, centred: ``xy`` is the layout's coordinates less ``centroid``.

    ``exits[k]`` holds node k's exit headings (deg) and ``exit_to[k]`` the index of the node
    each exit leads to; ``pairs`` the pipe count between two node indices (either order).
    """

    ids: tuple[str, ...]
    xy: np.ndarray
    centroid: np.ndarray
    exits: tuple[np.ndarray, ...]
    exit_to: tuple[tuple[int, ...], ...]
    pairs: dict[tuple[int, int], int]
    median_pipe_m: float
    index: dict[str, int] = field(default_factory=dict)

    @property
    def degrees(self) -> np.ndarray:
        return np.array([len(e) for e in self.exits], dtype=np.int64)


def inside_hull(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Which of the (m, 2) ``queries`` lie inside (or on) the convex hull of the (n, 2) ``points``.

    All False when the points span no area (fewer than 3, or on one line). Same units for both.
    """
    from scipy.spatial import Delaunay, QhullError

    queries = np.asarray(queries, dtype=np.float64).reshape(-1, 2)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(points) < 3 or not len(queries):
        return np.zeros(len(queries), dtype=bool)
    centre = points.mean(axis=0)  # UTM-sized coordinates lose precision in qhull otherwise
    try:
        triangles = Delaunay(points - centre)
    except QhullError:
        return np.zeros(len(queries), dtype=bool)
    return triangles.find_simplex(queries - centre, tol=1e-9) >= 0
