"""Random planar pipe networks for simulated missions.

:func:`random_layout` grows a tree of straight pipes from an entry node, each new pipe leaving
its node on a 45° lattice of directions (so dead ends, 90° and 45° bends, tees, Y-branches,
crosses and 5-way manholes arise, and many junctions share one exit pattern up to rotation:
look-alikes that only their texture tells apart), then closes independent loops with straight
pipes between nearby nodes. Every pipe keeps clear of the others (no crossings, no near
misses) and the exits at each node are at least ``min_angle_deg`` apart.

Pure: no I/O; the same arguments give the same layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipetopo.layout import Layout, Node, Pipe, direction_deg, make_layout, straight_pipe, wrap_deg

LATTICE_STEP_DEG = 45.0
# Target exit counts of new nodes and how often each is drawn (dead end .. 5-way manhole).
EXIT_COUNTS = (1, 2, 3, 4, 5)
EXIT_WEIGHTS = (0.22, 0.22, 0.32, 0.16, 0.08)
# A node's first two exits are 90° or 135° apart (a 90° or 45° bend), never straight through.
BEND_SEPARATIONS_DEG = (90.0, 135.0)
MAX_EXITS = 5
ATTEMPTS = 60


@dataclass(frozen=True)
class _Segment:
    a: int
    b: int


def _angle_gap_deg(a: float, b: float) -> float:
    """Smallest angle between two directions (deg), in [0, 180]."""
    d = abs(wrap_deg(a - b))
    return min(d, 360.0 - d)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` (n, 2) to segments ``a``-``b`` ((n, 2) each, or broadcast)."""
    ab = b - a
    denominator = np.maximum(np.sum(ab * ab, axis=-1), 1e-12)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / denominator, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


def _segments_cross(p1: np.ndarray, p2: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether segment p1-p2 properly intersects each segment a-b ((n, 2) arrays)."""

    def orient(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (
            w[..., 0] - u[..., 0]
        )

    d1 = orient(a, b, p1)
    d2 = orient(a, b, p2)
    d3 = orient(p1, p2, a)
    d4 = orient(p1, p2, b)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


class _Network:
    """The growing network: positions, exit directions and segments (mutable, private)."""

    def __init__(self, clearance_m: float, min_angle_deg: float):
        self.xy: list[tuple[float, float]] = []
        self.exits: list[list[float]] = []
        self.segments: list[_Segment] = []
        self.lengths: list[float] = []
        self.clearance = clearance_m
        self.min_angle = min_angle_deg

    def add_node(self, x: float, y: float) -> int:
        self.xy.append((x, y))
        self.exits.append([])
        return len(self.xy) - 1

    def direction_free(self, node: int, heading: float) -> bool:
        return all(_angle_gap_deg(heading, h) >= self.min_angle for h in self.exits[node])

    def clear(self, p: tuple[float, float], q: tuple[float, float], ends: tuple[int, ...]) -> bool:
        """Whether a new straight pipe p-q keeps clear of every node and pipe it does not meet."""
        p_arr, q_arr = np.array(p), np.array(q)
        xy = np.array(self.xy)
        others = np.ones(len(self.xy), dtype=bool)
        others[list(ends)] = False
        if others.any():
            distance = _point_segment_distance(xy[others], p_arr[None, :], q_arr[None, :])
            if np.any(distance < self.clearance):
                return False
        if not self.segments:
            return True
        a = xy[[s.a for s in self.segments]]
        b = xy[[s.b for s in self.segments]]
        touching = np.array([s.a in ends or s.b in ends for s in self.segments])
        if np.any(_segments_cross(p_arr, q_arr, a, b)):
            return False
        far = ~touching
        if far.any():
            # Two disjoint segments are as close as the closest endpoint to the other segment.
            a_far, b_far = a[far], b[far]
            gaps = np.minimum.reduce(
                [
                    _point_segment_distance(a_far, p_arr[None, :], q_arr[None, :]),
                    _point_segment_distance(b_far, p_arr[None, :], q_arr[None, :]),
                    _point_segment_distance(np.broadcast_to(p_arr, a_far.shape), a_far, b_far),
                    _point_segment_distance(np.broadcast_to(q_arr, a_far.shape), a_far, b_far),
                ]
            )
            if np.any(gaps < self.clearance):
                return False
        return True

    def connect(self, a: int, b: int) -> None:
        (xa, ya), (xb, yb) = self.xy[a], self.xy[b]
        heading = direction_deg(xb - xa, yb - ya)
        self.exits[a].append(heading)
        self.exits[b].append(wrap_deg(heading + 180.0))
        self.segments.append(_Segment(a, b))
        self.lengths.append(math.hypot(xb - xa, yb - ya))


def _grow_tree(
    junctions: int, rng: np.random.Generator, length_range: tuple[float, float], network: _Network
) -> bool:
    """Grow a tree of ``junctions`` nodes; False when the geometry left no room."""
    lattice = np.arange(0.0, 360.0, LATTICE_STEP_DEG)
    network.add_node(0.0, 0.0)
    targets = [1]
    open_nodes = [0]
    failures = 0
    while len(network.xy) < junctions:
        if not open_nodes:
            # Every node reached its target: let one more grow (a junction gains an exit).
            candidates = [i for i in range(1, len(network.xy)) if len(network.exits[i]) < MAX_EXITS]
            if not candidates:
                return False
            chosen = int(rng.choice(candidates))
            targets[chosen] = len(network.exits[chosen]) + 1
            open_nodes.append(chosen)
        node = open_nodes[int(rng.integers(len(open_nodes)))]
        headings = [h for h in lattice if network.direction_free(node, h)]
        if len(network.exits[node]) == 1:
            # The second exit never runs straight through (that would be a coupling).
            incoming = network.exits[node][0]
            headings = [
                h
                for h in headings
                if any(abs(_angle_gap_deg(h, incoming) - s) < 1e-6 for s in BEND_SEPARATIONS_DEG)
            ]
        placed = False
        for heading in rng.permutation(headings):
            length = float(np.round(rng.uniform(*length_range), 2))
            x0, y0 = network.xy[node]
            p = (x0 + length * math.cos(math.radians(heading)), y0 + length * math.sin(math.radians(heading)))
            if network.clear((x0, y0), p, (node,)):
                child = network.add_node(*p)
                network.connect(node, child)
                targets.append(int(rng.choice(EXIT_COUNTS, p=EXIT_WEIGHTS)))
                if targets[child] > 1:
                    open_nodes.append(child)
                placed = True
                break
        if not placed or len(network.exits[node]) >= targets[node]:
            open_nodes.remove(node)
            if not placed:
                failures += 1
                if failures > 20 * junctions:
                    return False
    return True


def _close_loops(
    loops: int, rng: np.random.Generator, length_range: tuple[float, float], network: _Network
) -> bool:
    """Add ``loops`` pipes between nearby nodes; False when no more fit."""
    xy = np.array(network.xy)
    longest = 1.5 * length_range[1]
    pairs = [
        (i, j)
        for i in range(len(xy))
        for j in range(i + 1, len(xy))
        if length_range[0] <= math.dist(xy[i], xy[j]) <= longest
    ]
    order = rng.permutation(len(pairs))
    added = 0
    linked = {(s.a, s.b) for s in network.segments} | {(s.b, s.a) for s in network.segments}
    for index in order:
        if added == loops:
            break
        i, j = pairs[int(index)]
        if (i, j) in linked or len(network.exits[i]) >= MAX_EXITS or len(network.exits[j]) >= MAX_EXITS:
            continue
        (xi, yi), (xj, yj) = network.xy[i], network.xy[j]
        heading = direction_deg(xj - xi, yj - yi)
        back = wrap_deg(heading + 180.0)
        if not (network.direction_free(i, heading) and network.direction_free(j, back)):
            continue
        # No straight-through two-exit node: it would be a coupling, not a junction.
        straight = 180.0 - network.min_angle
        if any(
            len(network.exits[n]) == 1 and _angle_gap_deg(network.exits[n][0], h) > straight
            for n, h in ((i, heading), (j, back))
        ):
            continue
        if not network.clear(network.xy[i], network.xy[j], (i, j)):
            continue
        network.connect(i, j)
        linked |= {(i, j), (j, i)}
        added += 1
    return added == loops


def _kind(index: int, exits: list[float]) -> str:
    if index == 0:
        return "entry"
    if len(exits) == 1:
        return "dead_end"
    if len(exits) == 2:
        return "bend"
    if len(exits) == MAX_EXITS:
        return "manhole"
    return "junction"


def _check_arguments(
    junctions: int, loops: int, pipe_length_m: tuple[float, float], min_angle_deg: float, clearance_m: float
) -> None:
    """Reject arguments of :func:`random_layout` out of range (ValueError)."""
    if junctions < 2:
        raise ValueError(f"junctions must be at least 2, got {junctions}")
    if loops < 0:
        raise ValueError(f"loops must be non-negative, got {loops}")
    if not 0.0 < pipe_length_m[0] <= pipe_length_m[1]:
        raise ValueError(f"pipe_length_m must be an increasing positive range, got {pipe_length_m}")
    if not 0.0 < min_angle_deg <= LATTICE_STEP_DEG:
        raise ValueError(f"min_angle_deg must be in (0, {LATTICE_STEP_DEG:g}], got {min_angle_deg}")
    if clearance_m >= pipe_length_m[0]:
        raise ValueError(f"clearance_m ({clearance_m}) must be below the shortest pipe ({pipe_length_m[0]})")
    if loops > 2 * junctions - 5 and junctions >= 3:
        # A planar simple graph has at most 3V - 6 edges: cycle rank at most 2V - 5.
        raise ValueError(f"{loops} loops do not fit in a planar network of {junctions} nodes")


def _to_layout(network: _Network, junctions: int, diameter_m: float, name: str) -> Layout:
    """The grown network as a Layout: nodes ``N00..`` (zero-padded to the largest id), pipes ``P00..``."""
    width = max(2, len(str(junctions - 1)))
    nodes = [
        Node(f"N{i:0{width}d}", float(x), float(y), _kind(i, network.exits[i]))
        for i, (x, y) in enumerate(network.xy)
    ]
    pipe_width = max(2, len(str(len(network.segments) - 1)))
    pipes: list[Pipe] = [
        straight_pipe(f"P{k:0{pipe_width}d}", nodes[s.a], nodes[s.b], diameter_m)
        for k, s in enumerate(network.segments)
    ]
    return make_layout(name, nodes, pipes)


def random_layout(
    junctions: int,
    loops: int = 0,
    seed: int = 0,
    *,
    pipe_length_m: tuple[float, float] = (2.0, 5.0),
    diameter_m: float = 0.2,
    min_angle_deg: float = 40.0,
    clearance_m: float = 1.0,
    name: str | None = None,
) -> Layout:
    """A random planar pipe network of straight pipes.

    Parameters
    ----------
    junctions
        Number of nodes (junctions, bends, dead ends and the entry), >= 2.
    loops
        Number of independent loops (cycle rank): the layout has ``junctions - 1 + loops``
        pipes.
    seed
        Seed of the random generator; the same arguments give the same layout.
    pipe_length_m
        Range of the tree pipes' lengths (m); loop-closing pipes are up to 1.5 times the
        longest.
    diameter_m
        Diameter of every pipe (m).
    min_angle_deg
        Smallest angle between two exits of one node (deg), at most 45 (the lattice step).
    clearance_m
        Smallest distance between a pipe and a node or pipe it does not meet (m).
    name
        Layout name; default ``random-N<junctions>-L<loops>-S<seed>``.

    Returns
    -------
    Layout
        Node ``N00`` is the entry (one exit); nodes of one exit are dead ends, of two bends
        (45° or 90°), of five manholes. Positions in metres, the entry at the origin.

    Raises
    ------
    ValueError
        If the arguments are out of range, or no layout fits after many attempts (too many
        loops for the nodes).
    """
    _check_arguments(junctions, loops, pipe_length_m, min_angle_deg, clearance_m)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x1A70]))
    for _attempt in range(ATTEMPTS):
        network = _Network(clearance_m, min_angle_deg)
        if not _grow_tree(junctions, rng, pipe_length_m, network):
            continue
        if not _close_loops(loops, rng, pipe_length_m, network):
            continue
        if any(len(e) == 2 and _angle_gap_deg(*e) > 180.0 - min_angle_deg for e in network.exits):
            continue
        return _to_layout(network, junctions, diameter_m, name or f"random-N{junctions}-L{loops}-S{seed}")
    raise ValueError(
        f"no planar layout of {junctions} nodes with {loops} loops found in {ATTEMPTS} attempts; "
        "ask for fewer loops or longer pipes"
    )


def exit_pattern(layout: Layout, node_id: str, resolution_deg: float = 1.0) -> tuple[int, ...]:
    """The exit pattern of a node up to rotation: the canonical cyclic sequence of gaps.

    Two nodes with the same pattern have the same geometry (exit count and angles between
    exits), so only their look can tell them apart.

    Parameters
    ----------
    resolution_deg
        Gaps are rounded to this (deg) before comparing.

    Returns
    -------
    tuple of int
        The gaps between consecutive exits (counter-clockwise, in units of ``resolution_deg``),
        rotated to the lexicographically smallest sequence.
    """
    headings = sorted(layout.exits_deg(node_id))
    gaps = [
        round(wrap_deg(headings[(i + 1) % len(headings)] - headings[i]) / resolution_deg)
        for i in range(len(headings))
    ]
    if len(headings) == 1:
        gaps = [round(360.0 / resolution_deg)]
    rotations = [tuple(gaps[i:] + gaps[:i]) for i in range(len(gaps))]
    return min(rotations)
