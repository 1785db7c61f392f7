"""Matching decided by the topology where positions cannot decide it. Pure.

Used by :mod:`pipetopo.evaluate.registration`: :func:`untangle` swaps matches between
near-coincident layout nodes, :func:`extend` matches map nodes that drift took past the gate,
:func:`walk` matches a map without metric positions by following its pipes' headings.
Indices are into the map's and the layout's node lists; positions in the centred layout frame.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.spatial import cKDTree

from pipetopo.evaluate.assign import circular_error_deg
from pipetopo.evaluate.geometry import LayoutGeometry, MapGeometry


def untangle(
    mapg: MapGeometry,
    layg: LayoutGeometry,
    tree: cKDTree,
    match: dict[int, int],
    gate: float,
    passes: int = 3,
) -> dict[int, int]:
    """Swap (or move) matches between layout nodes within the gate of each other where that makes
    more map pipes join nodes the layout joins: near-coincident nodes (KY4 has pipes of 2 cm) are
    decided by the topology, which the positions cannot do."""
    match = dict(match)
    neighbours: dict[int, list[int]] = {}
    for i, j, *_ in mapg.edges:
        neighbours.setdefault(i, []).append(j)
        neighbours.setdefault(j, []).append(i)
    degrees_m, degrees_l = mapg.degrees, layg.degrees

    def local(nodes: set[int]) -> int:
        total = 0
        for i in nodes:
            if i in match:
                total += 2 * int(degrees_m[i] == degrees_l[match[i]])
                total += sum(
                    1
                    for k in neighbours.get(i, ())
                    if k in match
                    and layg.pairs.get((min(match[i], match[k]), max(match[i], match[k])), 0) > 0
                )
        return total

    for _ in range(passes):
        changed = False
        owner = {j: i for i, j in match.items()}
        for i in sorted(match):
            j = match[i]
            near = [k for k in neighbours.get(i, ()) if k in match]
            if all(layg.pairs.get((min(j, match[k]), max(j, match[k])), 0) > 0 for k in near):
                continue
            for other in sorted(tree.query_ball_point(layg.xy[j], r=gate)):
                if other == j:
                    continue
                partner = owner.get(other)
                touched = {i, *neighbours.get(i, ())}
                if partner is not None:
                    touched |= {partner, *neighbours.get(partner, ())}
                before = local(touched)
                match[i] = other
                if partner is not None:
                    match[partner] = j
                if local(touched) > before:
                    owner = {jj: ii for ii, jj in match.items()}
                    changed = True
                    break
                match[i] = j
                if partner is not None:
                    match[partner] = other
        if not changed:
            break
    return match


def extend(
    mapg: MapGeometry,
    layg: LayoutGeometry,
    moved: np.ndarray,
    rotation_deg: float,
    match: dict[int, int],
    gate: float,
    gate_deg: float,
) -> dict[int, int]:
    """Match map nodes left unmatched (drift took them past the gate) by the topology: a map pipe
    from a matched node follows the layout exit nearest its rotated heading to a free layout node
    of the same exit count, within three gates of where the transform puts the map node (``moved``:
    (n, 2) map positions in the centred layout frame)."""
    match = dict(match)
    used = set(match.values())
    degrees_m, degrees_l = mapg.degrees, layg.degrees
    changed = True
    while changed:
        changed = False
        for i, j, _, hs, ht in mapg.edges:
            for known, free, heading in ((i, j, hs), (j, i, ht)):
                if known not in match or free in match or heading is None:
                    continue
                exits = layg.exits[match[known]]
                if not len(exits):
                    continue
                errors = circular_error_deg(heading + rotation_deg, exits)
                best = int(np.argmin(errors))
                target = layg.exit_to[match[known]][best]
                if (
                    errors[best] <= gate_deg
                    and target not in used
                    and degrees_m[free] == degrees_l[target]
                    and float(np.hypot(*(moved[free] - layg.xy[target]))) <= 3.0 * gate
                ):
                    match[free] = target
                    used.add(target)
                    changed = True
    return match


def walk(
    mapg: MapGeometry, layg: LayoutGeometry, anchor: tuple[int, int], rotation_deg: float, gate_deg: float
) -> dict[int, int]:
    """Topological matching from an anchor pair (map index, layout index): each map pipe leaving a
    matched node follows the layout exit nearest its rotated heading (within the gate) to the next
    layout node."""
    a, j = anchor
    match, used = {a: j}, {j}
    incident: dict[int, list[tuple[int, float]]] = {}
    for i, k, _, hs, ht in mapg.edges:
        if hs is not None:
            incident.setdefault(i, []).append((k, hs))
        if ht is not None:
            incident.setdefault(k, []).append((i, ht))
    queue = deque([a])
    while queue:
        u = queue.popleft()
        exits, to = layg.exits[match[u]], layg.exit_to[match[u]]
        if not len(exits):
            continue
        for v, heading in incident.get(u, []):
            errors = circular_error_deg(heading + rotation_deg, exits)
            best = int(np.argmin(errors))
            target = to[best]
            if errors[best] > gate_deg or v in match or target in used:
                continue
            match[v] = target
            used.add(target)
            queue.append(v)
    return match
