"""Registration of a map to a surveyed layout from truth, and how well the truth fits. Pure.

The correspondence is given (from the true layout node of every visit); the transform is the
least-squares fit over it (:func:`pipetopo.evaluate.registration.fit_transform`). Its
confidence is the fraction of corresponding nodes the fit lays together
(:func:`truth_agreement`): the truth of another mission fits few of them.
"""

from __future__ import annotations

import numpy as np

from pipetopo.config import EvaluateConfig
from pipetopo.evaluate.assign import circular_error_deg
from pipetopo.evaluate.geometry import LayoutGeometry, MapGeometry
from pipetopo.evaluate.registration import (
    Registration,
    Transform,
    fit_transform,
    no_registration,
    rotation_from_exits,
    rotation_matrix,
    survey_gate_m,
)

# A registration from truth whose fit lays fewer than this fraction of the corresponding nodes
# together is reported as poor (chosen on held-out simulated missions: docs/evaluate.md).
TRUTH_MIN_AGREEMENT = 0.8
# ... a node lying within this many survey gates of its true layout node after the fit (the
# survey's first refinement round allows as much for drift).
TRUTH_GATE_FACTOR = 2.0
# A registration from the survey alone that lays fewer than this fraction of the map's nodes on a
# layout node, exits agreeing, is reported as poor: right surveys fit 0.90 or more, another
# layout 0.50 at most, on the choosing seeds; this is midway (docs/benchmarks.md).
SURVEY_MIN_FIT = 0.7


def register_truth(
    mapg: MapGeometry,
    layg: LayoutGeometry,
    correspondence: dict[int, int],
    rotation_deg: float | None = None,
    settings: EvaluateConfig | None = None,
) -> Registration:
    """The registration implied by a known correspondence (map index -> layout index).

    Rotation from the positions (two or more distinct matched nodes of a metric map), else
    from the exit headings; ``rotation_deg`` fixes it (a simulator's known mission frame).
    Confidence is the fraction of corresponding nodes the fit lays together
    (:func:`truth_agreement`, within :data:`TRUTH_GATE_FACTOR` survey gates of ``settings``); below
    :data:`TRUTH_MIN_AGREEMENT` a note says the truth fits poorly.
    """
    notes: list[str] = []
    pairs = sorted(correspondence.items())
    if not pairs:
        return no_registration(layg, "truth", False, "no map node corresponds to a layout node")
    a = mapg.xy[[i for i, _ in pairs]]
    b = layg.xy[[j for _, j in pairs]]
    spread = len(pairs) >= 2 and not np.allclose(a - a.mean(axis=0), 0.0)
    if rotation_deg is None and not (mapg.metric and spread):
        rotation_deg = rotation_from_exits([(mapg.exits[i], layg.exits[j]) for i, j in pairs])
        if rotation_deg is None:
            rotation_deg = 0.0
            notes.append("rotation unknown: too few distinct positions and no exits")
    rotation, t, scale = fit_transform(a, b, with_scale=not mapg.metric and spread, rotation_deg=rotation_deg)
    transform = Transform(rotation, float(t[0] + layg.centroid[0]), float(t[1] + layg.centroid[1]), scale)
    residual = scale * (a @ rotation_matrix(rotation).T) + t - b
    distances = np.sqrt(np.sum(residual**2, axis=1))
    rmse = float(np.sqrt(np.mean(distances**2))) if mapg.metric else None
    if settings is None:
        from pipetopo.config import default_config

        settings = default_config().evaluate
    gate = TRUTH_GATE_FACTOR * survey_gate_m(layg, settings)
    agree = truth_agreement(mapg, layg, pairs, rotation, distances, gate, settings.heading_gate_deg)
    confidence = float(np.mean(agree))
    if confidence < TRUTH_MIN_AGREEMENT:
        off = [f"{mapg.ids[i]} ({layg.ids[j]})" for (i, j), ok in zip(pairs, agree, strict=True) if not ok]
        notes.append(
            f"the truth fits the map poorly (confidence {confidence:.2f}): only {int(np.sum(agree))} "
            f"of {len(agree)} map nodes land within {gate:g} m of their true layout node with their "
            f"exits within {settings.heading_gate_deg:g}° of its"
            + ("" if rmse is None else f" (rmse {rmse:.2f} m)")
            + f"; off: {', '.join(off[:8])}{', ...' if len(off) > 8 else ''}. The truth of another "
            "mission or layout, or a map far off?"
        )
    return Registration(transform, dict(pairs), "truth", confidence, False, rmse, tuple(notes))


def truth_agreement(
    mapg: MapGeometry,
    layg: LayoutGeometry,
    pairs: list[tuple[int, int]],
    rotation_deg: float,
    distances: np.ndarray,
    gate_m: float,
    heading_gate_deg: float,
) -> np.ndarray:
    """Per corresponding (map, layout) node pair: whether the fit lays them together (bool, (n,)).

    Together means within ``gate_m`` after the fit (metric maps only: schematic positions say
    nothing) and every map exit, turned by ``rotation_deg``, within ``heading_gate_deg`` of one
    of the layout node's exits (where both have exits). ``distances``: (n,) residuals in metres.
    """
    agree = np.ones(len(pairs), dtype=bool)
    if mapg.metric:
        agree &= np.asarray(distances) <= gate_m
    for k, (i, j) in enumerate(pairs):
        exits, true = mapg.exits[i], layg.exits[j]
        if len(exits) and len(true):
            errors = circular_error_deg((exits + rotation_deg)[:, None], true[None, :]).min(axis=1)
            agree[k] &= bool(np.all(errors <= heading_gate_deg))
    return agree


def survey_fit(mapg: MapGeometry, layg: LayoutGeometry, reg: Registration, settings: EvaluateConfig) -> float:
    """The fraction of the map's nodes (0..1) that ``reg`` lays on a layout node, exits agreeing.

    As :func:`truth_agreement` judges a truth's pairs (within :data:`TRUTH_GATE_FACTOR` survey
    gates, every exit within ``heading_gate_deg``), over the registration's correspondence; a
    map node it leaves unmatched does not fit. The confidence of a survey registration is its
    margin over the next best one; this is how well the best one fits at all.
    """
    pairs = sorted(reg.correspondence.items())
    if not pairs or not len(mapg.ids):
        return 0.0
    laid = reg.transform.apply(mapg.xy[[i for i, _ in pairs]])
    true = layg.xy[[j for _, j in pairs]] + layg.centroid
    distances = np.sqrt(np.sum((laid - true) ** 2, axis=1))
    gate = TRUTH_GATE_FACTOR * survey_gate_m(layg, settings)
    rotation = reg.transform.rotation_deg
    agree = truth_agreement(mapg, layg, pairs, rotation, distances, gate, settings.heading_gate_deg)
    return float(np.sum(agree)) / len(mapg.ids)


def survey_fit_note(fit: float, n_nodes: int) -> str | None:
    """The warning for a survey registration that fits ``fit`` (:func:`survey_fit`) of the
    map's ``n_nodes`` nodes, or None where that is :data:`SURVEY_MIN_FIT` or more."""
    if fit >= SURVEY_MIN_FIT:
        return None
    return (
        f"the survey fits the map poorly: only {round(fit * n_nodes)} of {n_nodes} map nodes land on "
        f"a layout node with their exits (fit {fit:.2f}). The survey of another site, or a map "
        "far off? With --truth the report says which visits are wrong"
    )
