"""How right a map is against a surveyed layout, once registered: every number of report.json. Pure.

Given the correspondence (map node -> layout node, one to one) and the registration:

* nodes: a map node is *correct* when it corresponds to a layout node and, with truth, every
  visit assigned to it is of that node (without truth: its exit count is the layout node's);
  *reached* layout nodes are those the map holds, the truth's visited ones, and the layout nodes
  a map pipe passed without stopping (a map pipe between held nodes the layout does not join
  directly but through at most ``path_max_interior`` nodes, its length within
  ``path_length_tolerance``): the *missing* nodes. Precision = correct / map nodes, recall =
  correct / reached.
* pipes: a map pipe is correct when its ends correspond to layout nodes joined by a layout pipe
  (one layout pipe per map pipe, the closest length first). *Expected* pipes are the pipes the
  truth says were driven, else every layout pipe between reached nodes, plus those on the paths
  above; precision = correct / map pipes, recall = expected pipes matched / expected pipes.
* visits (with truth): right when new exactly when its junction was not visited before, else
  assigned the node of that junction's first visit (:func:`visit_correctness`).
* exits: each node's exits are paired with its layout node's by optimal assignment after the
  registration's rotation; the summary statistics use the nodes of the right exit count only
  (a missed or spurious exit counts in ``exit_count_accuracy``, not as a heading error).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import networkx as nx
import numpy as np

from pipetopo.config import EvaluateConfig
from pipetopo.evaluate.assign import assign_headings
from pipetopo.evaluate.registration import Transform
from pipetopo.layout import Layout, wrap_deg

DIGITS = 6


def rounded(value: float | None, digits: int = DIGITS) -> float | None:
    """A float rounded for report.json; None for None, NaN and inf."""
    if value is None or not math.isfinite(float(value)):
        return None
    return round(float(value), digits) + 0.0  # + 0.0: no "-0.0" in the report


def visit_correctness(truth: Sequence[str], assignment: Sequence[str]) -> list[bool]:
    """Per visit, whether its decision was right (see the module docstring)."""
    if len(truth) != len(assignment):
        raise ValueError(f"{len(truth)} truth visits but {len(assignment)} assigned")
    first_node_of: dict[str, str] = {}
    first_truth_of: dict[str, str] = {}
    result = []
    for true, node in zip(truth, assignment, strict=True):
        if true not in first_node_of and node not in first_truth_of:
            result.append(True)
        else:
            result.append(first_node_of.get(true) == node and first_truth_of.get(node) == true)
        first_node_of.setdefault(true, node)
        first_truth_of.setdefault(node, true)
    return result


def correspondence_from_truth(doc: dict[str, Any], truth: Sequence[str]) -> dict[str, str | None]:
    """Map node -> the layout node most of its visits were at (one to one; else None).

    A layout node claimed by several map nodes (a revisit made a second node) goes to the one
    holding most of its visits, ties to the earliest; the others correspond to nothing.
    """
    counts: dict[tuple[str, str], list[int]] = {}
    for k, (visit, true) in enumerate(zip(doc["visits"], truth, strict=True)):
        entry = counts.setdefault((visit["node"], true), [0, k])
        entry[0] += 1
    ranked = sorted(counts.items(), key=lambda item: (-item[1][0], item[1][1]))
    result: dict[str, str | None] = {n["id"]: None for n in doc["nodes"]}
    taken: set[str] = set()
    for (node, true), _ in ranked:
        if result.get(node) is None and true not in taken:
            result[node] = true
            taken.add(true)
    return result


def decisions(doc: dict[str, Any], truth: Sequence[str], correct: Sequence[bool]) -> dict[str, int]:
    """Confusion of the visit decisions against the truth (counts sum to the visits)."""
    found = dict.fromkeys(DECISION_KEYS, 0)
    seen: set[str] = set()
    for visit, true, ok in zip(doc["visits"], truth, correct, strict=True):
        new = visit["decision"] == "new"
        if ok:
            found["new_right" if new else "known_right"] += 1
        elif new:
            found["new_should_be_known"] += 1
        elif true not in seen:
            found["known_should_be_new"] += 1
        else:
            found["known_wrong_node"] += 1
        seen.add(true)
    return found


def _spread(
    values: Sequence[float], keys: tuple[str, ...] = ("median", "p95", "max")
) -> dict[str, float | None]:
    if not len(values):
        return dict.fromkeys(keys)
    array = np.asarray(values, dtype=np.float64)
    stats = {
        "median": float(np.median(array)),
        "p95": float(np.percentile(array, 95)),
        "max": float(array.max()),
    }
    return {k: rounded(stats[k]) for k in keys}


def _ratio(num: int, den: int) -> float | None:
    return rounded(num / den) if den else None


def _f1(p: float | None, r: float | None) -> float | None:
    if p is None or r is None:
        return None
    return rounded(2 * p * r / (p + r)) if p + r > 0 else 0.0


def match_edges(doc: dict[str, Any], layout: Layout, corr: dict[str, str | None]) -> dict[str, str | None]:
    """Map edge id -> the layout pipe it is (same end nodes, closest length first; one to one)."""
    pool: dict[frozenset, list[Any]] = {}
    for pipe in layout.pipes:
        pool.setdefault(frozenset((pipe.source, pipe.target)), []).append(pipe)
    result: dict[str, str | None] = {}
    for edge in doc["edges"]:
        a, b = corr.get(edge["source"]), corr.get(edge["target"])
        options = pool.get(frozenset((a, b)), []) if a is not None and b is not None and a != b else []
        if not options:
            result[edge["id"]] = None
            continue
        length = edge.get("length_m")
        best = min(options, key=lambda p: (abs(p.length_m - length) if length is not None else 0.0, p.id))
        options.remove(best)
        result[edge["id"]] = best.id
    return result


def passed_paths(
    doc: dict[str, Any],
    layout: Layout,
    corr: dict[str, str | None],
    matched: dict[str, str | None],
    settings: EvaluateConfig,
) -> dict[str, list[str]]:
    """Map edge id -> layout pipe ids of the path it drove without stopping (see the docstring)."""
    graph = nx.Graph()
    for pipe in layout.pipes:
        known = graph.get_edge_data(pipe.source, pipe.target)
        if known is None or known["length"] > pipe.length_m:
            graph.add_edge(pipe.source, pipe.target, length=pipe.length_m, pipe=pipe.id)
    result: dict[str, list[str]] = {}
    for edge in doc["edges"]:
        a, b = corr.get(edge["source"]), corr.get(edge["target"])
        if matched.get(edge["id"]) is not None or a is None or b is None or a == b:
            continue
        length = edge.get("length_m")
        try:
            if length is not None:
                cutoff = length * (1.0 + settings.path_length_tolerance)
                distance, path = nx.single_source_dijkstra(graph, a, b, cutoff=cutoff, weight="length")
                if distance < length * (1.0 - settings.path_length_tolerance):
                    continue
            else:
                path = nx.shortest_path(graph, a, b)
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            continue
        if 1 <= len(path) - 2 <= settings.path_max_interior:
            result[edge["id"]] = [graph[u][v]["pipe"] for u, v in itertools.pairwise(path)]
    return result


def node_rows(
    doc: dict[str, Any],
    layout: Layout,
    corr: dict[str, str | None],
    transform: Transform,
    truth_of_node: dict[str, set[str]] | None,
    metric: bool,
) -> list[dict[str, Any]]:
    """report.json ``nodes``: each map node in the survey frame, its layout node and exit errors."""
    rows = []
    for node in doc["nodes"]:
        target = corr.get(node["id"])
        has_xy = node.get("x") is not None and node.get("y") is not None
        xs, ys = transform.apply(np.array([[node["x"], node["y"]]]))[0] if has_xy else (None, None)
        layout_exits = np.array(layout.exits_deg(target)) if target is not None else np.zeros(0)
        surveyed = np.mod(np.asarray(node["exits_deg"], dtype=np.float64) + transform.rotation_deg, 360.0)
        rows_i, cols_i, errors = assign_headings(surveyed, layout_exits)
        paired = {
            int(r): (float(layout_exits[c]), float(e)) for r, c, e in zip(rows_i, cols_i, errors, strict=True)
        }
        exits = [
            {
                "heading_deg": rounded(h),
                "heading_survey_deg": rounded(wrap_deg(float(s))),
                "layout_heading_deg": rounded(paired[k][0]) if k in paired else None,
                "error_deg": rounded(paired[k][1]) if k in paired else None,
            }
            for k, (h, s) in enumerate(zip(node["exits_deg"], surveyed, strict=True))
        ]
        error = None
        if target is not None and has_xy and metric:
            true = layout.node(target)
            error = rounded(math.hypot(float(xs) - true.x, float(ys) - true.y))
        if target is None:
            correct = None if truth_of_node is None else False
        elif truth_of_node is not None:
            correct = truth_of_node.get(node["id"], set()) == {target}
        else:
            correct = len(node["exits_deg"]) == len(layout_exits)
        rows.append(
            {
                "id": node["id"],
                "layout_node": target,
                "correct": correct,
                "x_survey": None if xs is None else rounded(xs),
                "y_survey": None if ys is None else rounded(ys),
                "position_error_m": error,
                "exit_count": len(node["exits_deg"]),
                "layout_exit_count": len(layout_exits) if target is not None else None,
                "exits": exits,
            }
        )
    return rows


def edge_rows(
    doc: dict[str, Any], layout: Layout, matched: dict[str, str | None], paths: dict[str, list[str]]
) -> list[dict[str, Any]]:
    """report.json ``edges``: each map pipe, its layout pipe (or the path it passed) and length error."""
    rows = []
    for edge in doc["edges"]:
        pipe = matched.get(edge["id"])
        true = layout.pipe(pipe).length_m if pipe is not None else None
        length = edge.get("length_m")
        pct = 100.0 * abs(length - true) / true if pipe is not None and length is not None and true else None
        rows.append(
            {
                "id": edge["id"],
                "source": edge["source"],
                "target": edge["target"],
                "layout_pipe": pipe,
                "correct": pipe is not None,
                "length_m": rounded(length),
                "layout_length_m": rounded(true),
                "length_error_pct": rounded(pct),
                "layout_path": paths.get(edge["id"], []),
            }
        )
    return rows


def visit_rows(
    doc: dict[str, Any],
    layout: Layout,
    corr: dict[str, str | None],
    rotation_deg: float,
    truth: Sequence[str] | None,
    correct: Sequence[bool] | None,
) -> list[dict[str, Any]]:
    """report.json ``visits``: decision, true node, and the visit's own exit errors after registration."""
    rows = []
    for k, visit in enumerate(doc["visits"]):
        true = truth[k] if truth is not None else None
        target = true if true is not None else corr.get(visit["node"])
        errors: list[float] = []
        if target is not None and visit.get("exits_deg"):
            seen = np.mod(np.asarray(visit["exits_deg"], dtype=np.float64) + rotation_deg, 360.0)
            errors = [rounded(e) for e in assign_headings(seen, np.array(layout.exits_deg(target)))[2]]
        rows.append(
            {
                "visit": visit["visit"],
                "node": visit["node"],
                "decision": visit["decision"],
                "true_node": true,
                "correct": None if correct is None else bool(correct[k]),
                "similarity": rounded(visit.get("similarity")),
                "exit_errors_deg": errors,
            }
        )
    return rows


# Every name --fail-under/--fail-over may use (nested ones dotted); tests keep it equal to summary()'s.
DECISION_KEYS = ("new_right", "known_right", "new_should_be_known", "known_should_be_new", "known_wrong_node")
METRIC_NAMES = tuple(
    sorted(
        (
            "visits_correct",
            "exact",
            *(f"decisions.{k}" for k in DECISION_KEYS),
            "node_precision",
            "node_recall",
            "node_f1",
            "edge_precision",
            "edge_recall",
            "edge_f1",
            "isomorphic",
            "graph_edit_distance.value",
            "graph_edit_distance.timed_out",
            "graph_edit_distance.skipped",
            "exit_count_accuracy",
            "exit_heading_error_deg.median",
            "exit_heading_error_deg.p95",
            "exit_heading_error_deg.max",
            "length_error_m.median",
            "length_error_m.p95",
            "length_error_pct.median",
            "length_error_pct.p95",
            "position_rmse_m",
            "coverage",
        )
    )
)


def right_count_nodes(nodes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Node rows matched to a layout node with its exit count (the heading statistics' nodes)."""
    return [n for n in nodes if n["layout_node"] is not None and n["exit_count"] == n["layout_exit_count"]]


def heading_errors(nodes: list[dict[str, Any]]) -> list[float]:
    """Exit heading errors (deg) of the right-count nodes (:func:`right_count_nodes`)."""
    return [
        x["error_deg"] for n in right_count_nodes(nodes) for x in n["exits"] if x["error_deg"] is not None
    ]


def length_errors(edges: list[dict[str, Any]]) -> list[tuple[float, float | None]]:
    """(|error| m, error %) of the matched pipe rows with a length."""
    return [
        (abs(e["length_m"] - e["layout_length_m"]), e["length_error_pct"])
        for e in edges
        if e["layout_pipe"] is not None and e["length_m"] is not None
    ]


def summary(
    doc: dict[str, Any],
    layout: Layout,
    nodes: list[dict[str, Any]],
    edges: list[dict[str, Any]],
    expected: set[str],
    reached: set[str],
    correct_visits: Sequence[bool] | None,
    metric: bool,
) -> dict[str, Any]:
    """report.json ``metrics`` but for isomorphism and graph edit distance."""
    right_nodes = sum(1 for n in nodes if n["correct"])
    node_p, node_r = _ratio(right_nodes, len(nodes)), _ratio(right_nodes, len(reached))
    matched = {e["layout_pipe"] for e in edges if e["layout_pipe"] is not None}
    edge_p = _ratio(sum(1 for e in edges if e["correct"]), len(edges))
    edge_r = _ratio(len(matched & expected), len(expected))
    judged = [n for n in nodes if n["layout_node"] is not None]
    lengths = length_errors(edges)
    positions = [n["position_error_m"] for n in judged if n["position_error_m"] is not None]
    visits_ok = None if correct_visits is None else _ratio(sum(correct_visits), len(correct_visits))
    exact = None
    if correct_visits is not None:
        exact = bool(
            all(correct_visits)
            and all(e["correct"] for e in edges)
            and expected <= matched
            and all(n["correct"] for n in nodes)
        )
    return {
        "visits_correct": visits_ok,
        "exact": exact,
        "decisions": None,
        "node_precision": node_p,
        "node_recall": node_r,
        "node_f1": _f1(node_p, node_r),
        "edge_precision": edge_p,
        "edge_recall": edge_r,
        "edge_f1": _f1(edge_p, edge_r),
        "isomorphic": None,
        "graph_edit_distance": {"value": None, "timed_out": False, "skipped": True},
        # Of all map nodes (contract section 5): an unmatched node's exits are not right.
        "exit_count_accuracy": _ratio(len(right_count_nodes(nodes)), len(nodes)),
        "exit_heading_error_deg": _spread(heading_errors(nodes)),
        "length_error_m": _spread([a for a, _ in lengths], ("median", "p95")),
        "length_error_pct": _spread([p for _, p in lengths if p is not None], ("median", "p95")),
        "position_rmse_m": rounded(math.sqrt(sum(p * p for p in positions) / len(positions)))
        if positions and metric
        else None,
        "coverage": _ratio(len({n["layout_node"] for n in judged}), len(layout.nodes)),
    }
