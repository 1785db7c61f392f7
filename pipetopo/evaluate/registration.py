"""Registration of a map (mission frame) to a surveyed layout (its own frame). Pure.

The transform is ``p_layout = scale * R(rotation_deg) @ p_mission + [tx, ty]``, headings
``h_layout = h_mission + rotation_deg``. Two ways to find it:

* from truth (:mod:`pipetopo.evaluate.truth_registration`): the correspondence is given (from
  the true node of every visit) and the transform is the least-squares fit over it (2-D
  Procrustes; scale only for maps without metric positions), or from the exit headings where
  fewer than two nodes are apart.
* :func:`register_survey`: from the survey alone. Hypotheses pair an anchor map node (most
  exits first) with every layout node of its exit count, one rotation per cyclic pairing of
  their exits; each is scored by how many (spread-out) map nodes land within the gate of a layout
  node of their exit count (cKDTree), the best distinct ones are refined by rounds of optimal
  assignment (Hungarian, gated) and least squares over the matched nodes, and scored again by
  matched nodes of the right exit count plus map pipes that join matched nodes the layout joins
  too. Confidence grows with the margin of the best over the best clearly *different*
  registration (another correspondence); ambiguous when that one scores nearly as well: a
  symmetric grid comes out ambiguous. Maps without metric positions are
  registered by walking the topology from each hypothesis instead (pipe headings choose the
  next layout node), the similarity fit then placing the schematic positions.

Layout coordinates may be UTM-like (~5e5, ~5e6 m): everything here works on coordinates less
the layout centroid, and only the returned translation is in the layout's own frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from pipetopo.config import EvaluateConfig
from pipetopo.evaluate import topology
from pipetopo.evaluate.assign import circular_error_deg
from pipetopo.evaluate.geometry import LayoutGeometry, MapGeometry

__all__ = [
    "LayoutGeometry",
    "MapGeometry",
    "Registration",
    "Transform",
    "fit_transform",
    "register_survey",
    "rotation_from_exits",
]

# Confidence = 1 - exp(-margin / this), the margin in agreeing nodes + pipes over the best
# clearly different registration: 1 more agreeing element gives 0.28, 3 give 0.63, 10 give 0.96.
CONFIDENCE_MARGIN = 3.0


@dataclass(frozen=True)
class Transform:
    """``p_layout = scale * R(rotation_deg) p_mission + (tx, ty)`` in the layout's own frame."""

    rotation_deg: float
    tx: float
    ty: float
    scale: float = 1.0

    def apply(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) mission-frame points in the layout frame."""
        points = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return self.scale * (points @ rotation_matrix(self.rotation_deg).T) + [self.tx, self.ty]


@dataclass(frozen=True)
class Registration:
    """A registration and how far to trust it.

    Attributes
    ----------
    transform
        Mission frame -> layout frame.
    correspondence
        Map node index -> layout node index (one to one), unmatched map nodes left out.
    method
        ``truth`` or ``survey``.
    confidence
        0..1: ``1 - exp(-margin / CONFIDENCE_MARGIN)``, the margin being how many more nodes and
        pipes agree with the best registration than with the best clearly different one; from
        truth, the fraction of corresponding nodes the fit lays together
        (:func:`pipetopo.evaluate.truth_registration.truth_agreement`).
    ambiguous
        Another registration fits about as well (its score at least ``ambiguity_ratio`` of the best).
    rmse_m
        RMS distance of matched nodes after the transform (m), or None (< 1 match, non-metric).
    notes
        What the registration could not do, for the report's warnings.
    """

    transform: Transform
    correspondence: dict[int, int]
    method: str
    confidence: float
    ambiguous: bool
    rmse_m: float | None
    notes: tuple[str, ...] = ()


def no_registration(layg: LayoutGeometry, method: str, ambiguous: bool, note: str) -> Registration:
    """No correspondence at all: the map laid at the layout's centroid unturned, confidence 0,
    ``note`` saying why."""
    centre = Transform(0.0, float(layg.centroid[0]), float(layg.centroid[1]))
    return Registration(centre, {}, method, 0.0, ambiguous, None, (note,))


def rotation_matrix(angle_deg: float) -> np.ndarray:
    """The 2x2 matrix turning points by ``angle_deg`` counter-clockwise (apply as ``points @ R.T``)."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    return np.array([[c, -s], [s, c]])


def fit_transform(
    a: np.ndarray, b: np.ndarray, with_scale: bool = False, rotation_deg: float | None = None
) -> tuple[float, np.ndarray, float]:
    """Least-squares (rotation_deg, t, scale) with ``scale R a + t ~ b`` (2-D Procrustes).

    ``a``, ``b``: (n, 2), n >= 1. With ``rotation_deg`` given only t (and scale) are fitted.
    Rotation needs two distinct points; with fewer it is 0 unless given.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    da, db = a - ca, b - cb
    if rotation_deg is None:
        if len(a) < 2 or np.allclose(da, 0.0):
            rotation_deg = 0.0
        else:
            cross = float(np.sum(da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]))
            dot = float(np.sum(da[:, 0] * db[:, 0] + da[:, 1] * db[:, 1]))
            rotation_deg = math.degrees(math.atan2(cross, dot))
    rotated = da @ rotation_matrix(rotation_deg).T
    scale = 1.0
    if with_scale and float(np.sum(rotated * rotated)) > 0.0:
        scale = max(float(np.sum(rotated * db)) / float(np.sum(rotated * rotated)), 1e-9)
    t = cb - scale * (ca @ rotation_matrix(rotation_deg).T)
    return float(rotation_deg) % 360.0, t, scale


def rotation_from_exits(pairs: list[tuple[np.ndarray, np.ndarray]], cap_deg: float = 15.0) -> float | None:
    """Rotation (deg) that best lays map exits (mission frame) onto layout exits (layout frame).

    ``pairs``: (map exits, layout exits) of corresponding nodes. A grid search over the circle
    of the capped nearest-exit error (so a few wrong nodes cannot pull it), refined by the
    circular mean of the nearest-exit offsets. None without exits.
    """
    rows = [(m, t) for m, t in pairs if len(m) and len(t)]
    if not rows:
        return None
    mapped = np.concatenate([m for m, _ in rows])
    width = max(len(t) for _, t in rows)
    true_of = np.full((mapped.size, width), np.nan)
    k = 0
    for m, t in rows:
        true_of[k : k + len(m), : len(t)] = t
        k += len(m)
    grid = np.arange(0.0, 360.0, 0.25)
    cost = np.empty(grid.size)
    for start in range(0, grid.size, 48):  # in chunks: (angles, exits, width) stays small
        angles = grid[start : start + 48]
        diff = circular_error_deg(mapped[None, :, None] + angles[:, None, None], true_of[None])
        cost[start : start + angles.size] = np.minimum(np.nanmin(diff, axis=2), cap_deg).sum(axis=1)
    best = float(grid[int(np.argmin(cost))])
    offsets = _nearest_offsets(mapped + best, true_of)
    return float(
        (
            best
            + math.degrees(math.atan2(np.sin(np.radians(offsets)).sum(), np.cos(np.radians(offsets)).sum()))
        )
        % 360.0
    )


def _nearest_offsets(mapped: np.ndarray, true_of: np.ndarray) -> np.ndarray:
    """Signed offset (deg) from each mapped heading to its nearest true one."""
    diff = np.mod(true_of - mapped[:, None] + 180.0, 360.0) - 180.0
    diff = np.where(np.isnan(diff), np.inf, diff)
    return diff[np.arange(len(mapped)), np.argmin(np.abs(diff), axis=1)]


# ---------------------------------------------------------------------------------------------
# Survey-only registration
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Hypothesis:
    rotation_deg: float
    t: np.ndarray  # centred layout frame
    scale: float
    anchor: tuple[int, int]


def _edge_headings_at(mapg: MapGeometry, node: int) -> np.ndarray:
    found = [
        h for i, j, _, hs, ht in mapg.edges for end, h in ((i, hs), (j, ht)) if end == node and h is not None
    ]
    return np.array(found, dtype=np.float64)


def _rotations(map_exits: np.ndarray, layout_exits: np.ndarray, gate_deg: float) -> list[float]:
    """Rotations (deg) laying the map exits onto the layout exits, one per cyclic pairing."""
    k = len(map_exits)
    if k == 0 or k != len(layout_exits):
        return []
    m, t = np.sort(np.mod(map_exits, 360.0)), np.sort(np.mod(layout_exits, 360.0))
    found = []
    for shift in range(k):
        offsets = np.radians(np.roll(t, -shift) - m)
        angle = math.degrees(math.atan2(float(np.sin(offsets).sum()), float(np.cos(offsets).sum())))
        if float(np.max(circular_error_deg(m + angle, np.roll(t, -shift)))) <= gate_deg:
            found.append(angle % 360.0)
    return found


def _hypotheses(
    mapg: MapGeometry, layg: LayoutGeometry, settings: EvaluateConfig, entry: int | None
) -> list[_Hypothesis]:
    degrees_l = layg.degrees
    if entry is not None and mapg.entry is not None:
        anchors, targets = [mapg.entry], {mapg.entry: [entry]}
    else:
        order = sorted(range(len(mapg.ids)), key=lambda i: (-len(mapg.exits[i]), i))
        anchors = order[: settings.anchors]
        targets = {}
        for a in anchors:
            same = np.flatnonzero(degrees_l == len(mapg.exits[a]))
            targets[a] = [int(j) for j in same] if same.size else list(range(len(layg.ids)))
    found = []
    for a in anchors:
        headings = mapg.exits[a] if len(mapg.exits[a]) else _edge_headings_at(mapg, a)
        for j in targets[a]:
            layout_exits = layg.exits[j]
            if len(headings) != len(layout_exits):
                # The entry a crew names may show a different count; pair it on its pipes anyway.
                rotations = [float(r) for r in np.arange(0.0, 360.0, 15.0)] if entry is not None else []
            else:
                rotations = _rotations(headings, layout_exits, settings.heading_gate_deg)
            for rotation in rotations:
                t = layg.xy[j] - mapg.xy[a] @ rotation_matrix(rotation).T
                found.append(_Hypothesis(rotation, t, 1.0, (a, j)))
    return found


def _spread_sample(n: int, most: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, most)).round().astype(np.int64))


def _quick_scores(
    hyps: list[_Hypothesis],
    mapg: MapGeometry,
    layg: LayoutGeometry,
    tree: cKDTree,
    gate: float,
    settings: EvaluateConfig,
) -> np.ndarray:
    """Per hypothesis: sampled map nodes landing within the gate (1 with the right exit count, else 0.5)."""
    sample = _spread_sample(len(mapg.ids), settings.quick_sample)
    points, degrees_m, degrees_l = mapg.xy[sample], mapg.degrees[sample], layg.degrees
    scores = np.zeros(len(hyps))
    for start in range(0, len(hyps), 512):
        chunk = hyps[start : start + 512]
        angles = np.radians([h.rotation_deg for h in chunk])
        c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
        t = np.array([h.t for h in chunk])
        moved = np.stack(
            [c * points[:, 0] - s * points[:, 1] + t[:, :1], s * points[:, 0] + c * points[:, 1] + t[:, 1:]],
            axis=-1,
        )
        dist, idx = tree.query(moved.reshape(-1, 2), distance_upper_bound=gate)
        hit = np.isfinite(dist).reshape(len(chunk), -1)
        same = np.zeros_like(hit)
        ok = idx < len(degrees_l)
        same.reshape(-1)[ok] = degrees_l[idx[ok]] == np.tile(degrees_m, len(chunk))[ok]
        scores[start : start + len(chunk)] = np.sum(np.where(hit, np.where(same, 1.0, 0.5), 0.0), axis=1)
    return scores


def _assign(
    mapg: MapGeometry, layg: LayoutGeometry, tree: cKDTree, hyp: _Hypothesis, gate: float
) -> dict[int, int]:
    """Optimal one-to-one matching of moved map nodes to layout nodes within the gate.

    Cost: distance, plus half a gate where the exit counts differ; only pairs within the gate
    (cKDTree) enter the dense problem, the rest cost more than any gated pair.
    """
    moved = hyp.scale * (mapg.xy @ rotation_matrix(hyp.rotation_deg).T) + hyp.t
    near = tree.query_ball_point(moved, r=gate)
    rows = [i for i, found in enumerate(near) if found]
    if not rows:
        return {}
    cols = sorted({j for i in rows for j in near[i]})
    col_of = {j: k for k, j in enumerate(cols)}
    big = 4.0 * gate + 1.0
    cost = np.full((len(rows), len(cols)), big)
    degrees_m, degrees_l = mapg.degrees, layg.degrees
    for r, i in enumerate(rows):
        for j in near[i]:
            d = float(np.hypot(*(moved[i] - layg.xy[j])))
            cost[r, col_of[j]] = d + (0.5 * gate if degrees_m[i] != degrees_l[j] else 0.0)
    r_idx, c_idx = linear_sum_assignment(cost)
    return {rows[r]: cols[c] for r, c in zip(r_idx, c_idx, strict=True) if cost[r, c] < big}


def _score(mapg: MapGeometry, layg: LayoutGeometry, match: dict[int, int]) -> float:
    """Matched nodes of the right exit count plus map pipes joining nodes the layout joins."""
    degrees_m, degrees_l = mapg.degrees, layg.degrees
    nodes = sum(1 for i, j in match.items() if degrees_m[i] == degrees_l[j])
    pipes = sum(
        1
        for i, j, *_ in mapg.edges
        if i in match
        and j in match
        and layg.pairs.get((min(match[i], match[j]), max(match[i], match[j])), 0) > 0
    )
    return float(nodes + pipes)


def _refine(
    mapg: MapGeometry,
    layg: LayoutGeometry,
    tree: cKDTree,
    hyp: _Hypothesis,
    gate: float,
    settings: EvaluateConfig,
) -> tuple[_Hypothesis, dict[int, int]]:
    """Rounds of gated assignment and least squares; the first round with a doubled gate (drift)."""
    match: dict[int, int] = {}
    for k in range(settings.refine_iterations):
        found = _assign(mapg, layg, tree, hyp, gate * (2.0 if k == 0 else 1.0))
        if len(found) < 2 or found == match:
            match = found or match
            break
        match = found
        pairs = sorted(match.items())
        rotation, t, scale = fit_transform(
            mapg.xy[[i for i, _ in pairs]], layg.xy[[j for _, j in pairs]], with_scale=not mapg.metric
        )
        hyp = _Hypothesis(rotation, t, scale, hyp.anchor)
    match = _assign(mapg, layg, tree, hyp, gate) if mapg.metric else match
    match = topology.untangle(mapg, layg, tree, match, gate)
    moved = hyp.scale * (mapg.xy @ rotation_matrix(hyp.rotation_deg).T) + hyp.t
    return hyp, topology.extend(mapg, layg, moved, hyp.rotation_deg, match, gate, settings.heading_gate_deg)


def _different(a: dict[int, int], b: dict[int, int]) -> bool:
    """Whether two correspondences are clearly different (agree on under half of the first)."""
    if not a:
        return bool(b)
    same = sum(1 for i, j in a.items() if b.get(i) == j)
    return same < 0.5 * len(a)


def register_survey(
    mapg: MapGeometry, layg: LayoutGeometry, settings: EvaluateConfig, entry: int | None = None
) -> Registration:
    """Register a map to a layout from the survey alone (module docstring).

    Parameters
    ----------
    mapg, layg
        The map and the (centred) layout.
    settings
        The ``evaluate`` configuration (gates, anchors, sample sizes, ambiguity ratio).
    entry
        Layout node index the mission's first node is known to be (``--entry``), or None. The
        map is registered without it too: where that fits better, the entry is doubted (a
        note, ``ambiguous``, confidence 0) rather than trusted silently.
    """
    registration, score = _register_survey(mapg, layg, settings, entry)
    if entry is None:
        return registration
    free, free_score = _register_survey(mapg, layg, settings, None)
    if free_score <= score:
        return registration
    start = free.correspondence.get(mapg.entry) if mapg.entry is not None else None
    where = "elsewhere" if start is None else f"at {layg.ids[start]}"
    note = (
        f"--entry {layg.ids[entry]} is doubtful: the map fits the layout better with its first node "
        f"{where} (score {free_score:g} against {score:g}); check the entry"
    )
    return replace(registration, confidence=0.0, ambiguous=True, notes=(*registration.notes, note))


def survey_gate_m(layg: LayoutGeometry, settings: EvaluateConfig) -> float:
    """The distance (m) within which a map node may be matched to a layout node:
    ``evaluate.gate_m``, or ``evaluate.gate_pipe_fraction`` of the layout's median pipe if more."""
    return max(settings.gate_m, settings.gate_pipe_fraction * layg.median_pipe_m)


def _register_survey(
    mapg: MapGeometry, layg: LayoutGeometry, settings: EvaluateConfig, entry: int | None
) -> tuple[Registration, float]:
    """:func:`register_survey` with ``entry`` taken as given, and the best hypothesis's score."""
    gate = survey_gate_m(layg, settings)
    hyps = _hypotheses(mapg, layg, settings, entry)
    if not hyps:
        note = "no registration hypothesis: no map node's exits pair with a layout node's"
        return no_registration(layg, "survey", True, note), 0.0
    tree = cKDTree(layg.xy)
    results: list[tuple[float, float, int, _Hypothesis, dict[int, int]]] = []
    if mapg.metric:
        quick = _quick_scores(hyps, mapg, layg, tree, gate, settings)
        order = sorted(range(len(hyps)), key=lambda k: (-quick[k], k))
        chosen: list[_Hypothesis] = []
        for k in order:  # distinct transforms only: many anchors give the same one
            h = hyps[k]
            if all(
                abs(((h.rotation_deg - c.rotation_deg + 180.0) % 360.0) - 180.0) > 5.0
                or float(np.hypot(*(h.t - c.t))) > gate
                for c in chosen
            ):
                chosen.append(h)
            if len(chosen) >= settings.refine_top:
                break
        for k, h in enumerate(chosen):
            refined, match = _refine(mapg, layg, tree, h, gate, settings)
            results.append((_score(mapg, layg, match), _rmse(mapg, layg, refined, match), k, refined, match))
    else:
        for k, h in enumerate(hyps):
            match = topology.walk(mapg, layg, h.anchor, h.rotation_deg, settings.heading_gate_deg)
            results.append((_score(mapg, layg, match), 0.0, k, h, match))
    results.sort(key=lambda r: (-r[0], r[1], r[2]))
    best_score, _, _, best, match = results[0]
    if not mapg.metric and len(match) >= 1:
        pairs = sorted(match.items())
        rotation, t, scale = fit_transform(
            mapg.xy[[i for i, _ in pairs]],
            layg.xy[[j for _, j in pairs]],
            with_scale=True,
            rotation_deg=best.rotation_deg,
        )
        best = _Hypothesis(rotation, t, scale, best.anchor)
    second = next((r[0] for r in results[1:] if _different(match, r[4])), 0.0)
    ratio = second / best_score if best_score > 0 else 1.0
    # The margin counts nodes and pipes that agree with the best and not with the runner-up.
    confidence = 1.0 - math.exp(-(best_score - second) / CONFIDENCE_MARGIN)
    transform = Transform(
        best.rotation_deg % 360.0,
        float(best.t[0] + layg.centroid[0]),
        float(best.t[1] + layg.centroid[1]),
        best.scale,
    )
    return Registration(
        transform,
        dict(sorted(match.items())),
        "survey",
        float(np.clip(confidence, 0.0, 1.0)),
        bool(best_score <= 0 or ratio >= settings.ambiguity_ratio),
        _rmse(mapg, layg, best, match) if mapg.metric else None,
    ), float(best_score)


def _rmse(mapg: MapGeometry, layg: LayoutGeometry, hyp: _Hypothesis, match: dict[int, int]) -> float | None:
    if not match:
        return None
    pairs = sorted(match.items())
    moved = hyp.scale * (mapg.xy[[i for i, _ in pairs]] @ rotation_matrix(hyp.rotation_deg).T) + hyp.t
    return float(np.sqrt(np.mean(np.sum((moved - layg.xy[[j for _, j in pairs]]) ** 2, axis=1))))
