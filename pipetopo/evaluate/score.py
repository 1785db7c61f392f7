"""The evaluation of an in-memory map with truth, as the benchmarks and tests count it. Pure.

:func:`score_map` runs :func:`pipetopo.evaluate.core.evaluate` (the one scorer) on a
:class:`~pipetopo.mapping.build_map.TopoMap` and the true node of every visit, and returns the
raw error lists the benchmarks pool over many missions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pipetopo.config import EvaluateConfig, default_config
from pipetopo.evaluate import metrics
from pipetopo.evaluate.core import evaluate
from pipetopo.evaluate.metrics import visit_correctness
from pipetopo.layout import Layout
from pipetopo.mapping.build_map import TopoMap
from pipetopo.mapping.graph_io import map_to_dict

__all__ = ["MapScore", "score_map", "visit_correctness"]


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
        |error| of every exit heading of the nodes whose exit count is right (deg).
    exit_count_correct, nodes
        Map nodes whose exit count equals their layout node's, and map nodes.
    length_errors_m
        |error| of every map pipe length matched to a layout pipe (m).
    position_rmse_m
        RMS position error after the registration (m), NaN without metric positions.
    report
        The whole report (report.json's dict).
    """

    visits: int
    visits_correct: int
    exact: bool
    exit_errors_deg: tuple[float, ...]
    exit_count_correct: int
    nodes: int
    length_errors_m: tuple[float, ...]
    position_rmse_m: float
    report: dict[str, Any]


def score_map(
    topomap: TopoMap,
    layout: Layout,
    truth: Sequence[str],
    world_to_mission_deg: float | None = None,
    driven_pipes: Sequence[str] | None = None,
    settings: EvaluateConfig | None = None,
) -> MapScore:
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
        Heading of the mission frame's x axis in the world frame (the registration's rotation),
        or None to fit it.
    driven_pipes
        Ids of the layout pipes the route drove (default: every pipe between reached nodes).
    settings
        The ``evaluate`` configuration (default: configs/default.yaml's).
    """
    doc = map_to_dict(topomap, {})
    report = evaluate(
        doc,
        layout,
        settings or default_config().evaluate,
        truth=list(truth),
        driven=driven_pipes,
        rotation_deg=world_to_mission_deg,
    )
    nodes = report["nodes"]
    right_count = metrics.right_count_nodes(nodes)
    errors = tuple(metrics.heading_errors(nodes))
    lengths = tuple(m for m, _ in metrics.length_errors(report["edges"]))
    rmse = report["metrics"]["position_rmse_m"]
    correct = sum(1 for v in report["visits"] if v["correct"])
    return MapScore(
        len(truth),
        correct,
        bool(report["metrics"]["exact"]),
        errors,
        len(right_count),
        len(nodes),
        lengths,
        math.nan if rmse is None else float(rmse),
        report,
    )
