"""One evaluation, in memory: a map (map.json's dict) and a layout in, report.json's dict out. Pure.

:func:`evaluate` registers the map (from the truth's visits, or from the survey alone), takes
the correspondence, and computes every metric (:mod:`pipetopo.evaluate.metrics`), the whole-graph
comparisons (:mod:`pipetopo.evaluate.graphs`) and the thesis's own comparison. The keys are
documented in docs/evaluate.md; :mod:`pipetopo.evaluate.run` adds the paths and timings and
writes the files.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from pipetopo.config import EvaluateConfig
from pipetopo.errors import EvaluationError
from pipetopo.evaluate import graphs, metrics
from pipetopo.evaluate.geometry import inside_hull
from pipetopo.evaluate.inputs import layout_geometry, map_geometry
from pipetopo.evaluate.metrics import rounded
from pipetopo.evaluate.registration import Registration, register_survey
from pipetopo.evaluate.truth_registration import register_truth, survey_fit, survey_fit_note
from pipetopo.layout import Layout
from pipetopo.schemas.references import pairs_by_name, truth_pairing_notes

REPORT_FORMAT = "pipetopo.report/1"
# The thesis's own figures (MPhil, Leeds 2024), for the comparison table.
THESIS_EXIT_COUNT = "100 % (simulation, chapter 4)"
THESIS_ANGLE = "within ±9.5° in simulation, ±10° on the real robot (2 junctions, trees only; chapter 4)"
THESIS_RECOGNITION = "image-set NCC, known above 0.36 (chapter 3); no figure on whole missions"


def _registration_dict(reg: Registration, inliers: int) -> dict[str, Any]:
    t = reg.transform
    return {
        "rotation_deg": rounded(t.rotation_deg % 360.0),
        "tx": rounded(t.tx),
        "ty": rounded(t.ty),
        "scale": rounded(t.scale),
        "method": reg.method,
        "confidence": rounded(reg.confidence),
        "ambiguous": reg.ambiguous,
        "inliers": inliers,
        "rmse_m": rounded(reg.rmse_m),
    }


def thesis_comparison(summary: dict[str, Any]) -> list[dict[str, str]]:
    """Rows setting this map's exit count accuracy and angle error beside the thesis's."""
    count = summary["exit_count_accuracy"]
    errors = summary["exit_heading_error_deg"]
    visits = summary["visits_correct"]
    angle = (
        "n/a"
        if errors["max"] is None
        else (f"within ±{errors['max']:.1f}° (median {errors['median']:.2f}°, p95 {errors['p95']:.2f}°)")
    )
    return [
        {
            "measure": "exit count accuracy",
            "thesis": THESIS_EXIT_COUNT,
            "pipetopo": "n/a" if count is None else f"{100 * count:.1f} %",
        },
        {"measure": "exit angle error", "thesis": THESIS_ANGLE, "pipetopo": angle},
        {
            "measure": "visits identified correctly",
            "thesis": THESIS_RECOGNITION,
            "pipetopo": "n/a (no truth)" if visits is None else f"{100 * visits:.1f} %",
        },
    ]


def check_entry(layout: Layout, entry: str, source: Any = None) -> str:
    """The layout node ``--entry`` names (folded ids resolved); EvaluationError naming the layout."""
    entry_id = layout.folded.get(entry, entry)
    if not layout.has_node(entry_id):
        ids = sorted(n.id for n in layout.nodes)
        shown = ", ".join(ids[:8]) + (", ..." if len(ids) > 8 else "")
        raise EvaluationError(f"--entry {entry}: the layout has no such node (it has {shown})", source)
    return entry_id


def unreached_inside(layout: Layout, held: set[str], reached: set[str]) -> list[str]:
    """Layout nodes not reached that lie inside the convex hull of the nodes the map holds, sorted."""
    others = sorted(n.id for n in layout.nodes if n.id not in reached)
    if not others:
        return []
    points = np.array([(layout.node(n).x, layout.node(n).y) for n in sorted(held)]).reshape(-1, 2)
    queries = np.array([(layout.node(n).x, layout.node(n).y) for n in others])
    return [n for n, inside in zip(others, inside_hull(points, queries), strict=True) if inside]


def _register(
    doc: dict[str, Any],
    layout: Layout,
    settings: EvaluateConfig,
    truth: Sequence[str] | None,
    entry: str | None,
    rotation_deg: float | None,
) -> tuple[Registration, dict[str, str | None]]:
    mapg, layg = map_geometry(doc), layout_geometry(layout)
    ids = [n["id"] for n in doc["nodes"]]
    if truth is not None:
        corr = metrics.correspondence_from_truth(doc, truth)
        index = {m: k for k, m in enumerate(ids)}
        reg = register_truth(
            mapg,
            layg,
            {index[m]: layg.index[v] for m, v in corr.items() if v is not None},
            rotation_deg,
            settings,
        )
        return reg, corr
    entry_index = None if entry is None else layg.index[check_entry(layout, entry)]
    reg = register_survey(mapg, layg, settings, entry_index)
    note = survey_fit_note(survey_fit(mapg, layg, reg, settings), len(ids))
    if note is not None:
        reg = replace(reg, notes=(*reg.notes, note))
    corr = {m: None for m in ids} | {ids[i]: layg.ids[j] for i, j in reg.correspondence.items()}
    return reg, corr


def evaluate(
    doc: dict[str, Any],
    layout: Layout,
    settings: EvaluateConfig,
    truth: Sequence[str] | None = None,
    driven: Sequence[str] | None = None,
    entry: str | None = None,
    rotation_deg: float | None = None,
    truth_names: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The report of one map against its layout (report.json without paths and timings).

    Parameters
    ----------
    doc
        The map, map.json's shape (contract section 4).
    layout
        The surveyed layout (its own frame; folded ids in ``layout.folded``).
    settings
        The ``evaluate`` configuration.
    truth
        Layout node of every visit, or None (survey-only registration).
    driven
        Layout pipes the route drove, where known (else the pipes between reached nodes).
    entry
        Layout node the mission started at (anchors the survey-only registration).
    rotation_deg
        Known mission-to-layout rotation (a simulator's), used with truth instead of the fit.
    truth_names
        The visit name of each of ``truth`` (a simulator's ``visit_truth[].visit``), or None:
        where they are the map's visit names, truth pairs with the visits by name, else by
        position (:func:`paired_truth`).
    """
    timings: dict[str, float] = {}
    pairing: list[str] = []
    if truth is not None:
        truth, pairing = paired_truth(doc, truth, truth_names)
    start = time.perf_counter()
    reg, corr = _register(doc, layout, settings, truth, entry, rotation_deg)
    timings["register"] = time.perf_counter() - start
    start = time.perf_counter()
    assignment = [v["node"] for v in doc["visits"]]
    correct = metrics.visit_correctness(truth, assignment) if truth is not None else None
    truth_of_node: dict[str, set[str]] | None = None
    if truth is not None:
        truth_of_node = {}
        for node, true in zip(assignment, truth, strict=True):
            truth_of_node.setdefault(node, set()).add(true)
    matched = metrics.match_edges(doc, layout, corr)
    paths = metrics.passed_paths(doc, layout, corr, matched, settings)
    held, reached, expected = _reached(layout, corr, paths, truth, driven)
    metric = map_geometry(doc).metric
    nodes = metrics.node_rows(doc, layout, corr, reg.transform, truth_of_node, metric)
    edges = metrics.edge_rows(doc, layout, matched, paths)
    visits = metrics.visit_rows(doc, layout, corr, reg.transform.rotation_deg, truth, correct)
    summary = metrics.summary(doc, layout, nodes, edges, expected, reached, correct, metric)
    if truth is not None and correct is not None:
        summary["decisions"] = metrics.decisions(doc, truth, correct)
    matched_pipes = {p for p in matched.values() if p is not None}
    witness = (
        all(n["correct"] for n in nodes)
        and all(e["correct"] for e in edges)
        and matched_pipes == expected
        and held == reached
    )
    mg, cg = graphs.map_graph(doc), graphs.covered_graph(layout, reached, expected)
    summary["isomorphic"] = graphs.isomorphic(mg, cg, witness)
    summary["graph_edit_distance"] = graphs.edit_distance(
        mg, cg, settings.ged_max_nodes, settings.ged_timeout_s, bool(summary["isomorphic"])
    )
    timings["metrics"] = time.perf_counter() - start
    coverage = _coverage(layout, held, reached, matched_pipes, expected)
    return {
        "format": REPORT_FORMAT,
        "map": None,
        "layout": None,
        "truth": None,
        "mission": doc.get("mission"),
        "metrics": summary,
        "correspondence": corr,
        "registration": _registration_dict(reg, len(reg.correspondence)),
        "folded": dict(sorted(layout.folded.items())),
        "coverage": coverage,
        "nodes": nodes,
        "edges": edges,
        "missing_edges": sorted(expected - matched_pipes),
        "visits": visits,
        "thesis_comparison": thesis_comparison(summary),
        "warnings": _warnings(reg, coverage["unreached_inside_nodes"], truth is not None, pairing),
        "timings_s": {k: round(v, 4) for k, v in timings.items()},
    }


def _reached(
    layout: Layout,
    corr: dict[str, str | None],
    paths: dict[str, list[str]],
    truth: Sequence[str] | None,
    driven: Sequence[str] | None,
) -> tuple[set[str], set[str], set[str]]:
    """(held, reached layout nodes, expected layout pipes): see :mod:`pipetopo.evaluate.metrics`."""
    held = {v for v in corr.values() if v is not None}
    passed = {
        p
        for path in paths.values()
        for pipe_id in path
        for p in (layout.pipe(pipe_id).source, layout.pipe(pipe_id).target)
    }
    reached = held | passed | set(truth or ())
    if driven is not None:
        expected = set(driven)
    else:
        expected = {p.id for p in layout.pipes if p.source in reached and p.target in reached}
    expected |= {pipe_id for path in paths.values() for pipe_id in path}
    return held, reached, expected


def _coverage(
    layout: Layout, held: set[str], reached: set[str], matched_pipes: set[str], expected: set[str]
) -> dict[str, Any]:
    """report.json ``coverage``."""
    all_nodes, all_pipes = {n.id for n in layout.nodes}, {p.id for p in layout.pipes}
    return {
        "layout_nodes": len(all_nodes),
        "covered_nodes": sorted(held),
        "uncovered_nodes": sorted(all_nodes - reached),
        "missing_nodes": sorted(reached - held),
        "layout_pipes": len(all_pipes),
        "covered_pipes": sorted(matched_pipes),
        "uncovered_pipes": sorted(all_pipes - matched_pipes - expected),
        "unreached_inside_nodes": unreached_inside(layout, held, reached),
    }


def paired_truth(
    doc: dict[str, Any], truth: Sequence[str], names: Sequence[str] | None
) -> tuple[list[str], list[str]]:
    """``truth`` (the layout node of each truth visit) in the order of ``doc``'s visits, and
    the warnings about how they were paired.

    Where ``names`` (each truth visit's name) are the map's visit names, as a set, the pairing
    is by name: certain, so the only warning says the orders differed. Otherwise by position,
    as contract section 4 has it (:func:`pipetopo.schemas.references.truth_pairing_notes`).
    """
    listed = [str(v["visit"]) for v in doc["visits"]]
    if names is not None and pairs_by_name(listed, names):
        node_of = dict(zip(names, truth, strict=True))
        return [node_of[name] for name in listed], truth_pairing_notes(listed, names)
    return list(truth), truth_pairing_notes(listed, names)


def _warnings(reg: Registration, inside: list[str], with_truth: bool, pairing: list[str]) -> list[str]:
    """The report's warnings: the registration's, how truth was paired with the visits
    (:func:`paired_truth`), and (without truth) layout nodes inside the map's area not reached."""
    notes = [*reg.notes, *pairing]
    if inside and not with_truth:
        notes.append(
            f"{len(inside)} layout node(s) inside the area the map covers were not reached "
            f"({', '.join(inside[:8])}{', ...' if len(inside) > 8 else ''}): a branch the map "
            "lost, or one the mission did not drive; recall cannot tell without --truth"
        )
    return sorted(notes)
