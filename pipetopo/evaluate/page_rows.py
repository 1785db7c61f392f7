"""What both report pages show, as text: the metrics, registration and coverage, the listings of
what is wrong or missing, and the node and visit tables.

Pure: the report dict (contract section 5) and the map (map.json's shape) in, strings and rows
of strings out. Every value may be null and every list empty: a null reads ``n/a``.
:mod:`pipetopo.evaluate.pages` lays the rows out as report.md and report.html.
"""

from __future__ import annotations

import math
from typing import Any

# Metrics in the order the pages list them: (key under metrics, label, kind).
METRIC_ROWS = (
    ("visits_correct", "visits correct", "fraction"),
    ("exact", "exact (topology and every visit)", "bool"),
    ("node_precision", "node precision", "fraction"),
    ("node_recall", "node recall", "fraction"),
    ("node_f1", "node F1", "fraction"),
    ("edge_precision", "pipe precision", "fraction"),
    ("edge_recall", "pipe recall", "fraction"),
    ("edge_f1", "pipe F1", "fraction"),
    ("isomorphic", "isomorphic to the covered layout", "bool"),
    ("graph_edit_distance", "graph edit distance", "ged"),
    ("exit_count_accuracy", "exit count accuracy", "fraction"),
    ("exit_heading_error_deg", "exit heading error (deg)", "spread"),
    ("length_error_m", "pipe length error (m)", "spread_m"),
    ("length_error_pct", "pipe length error (%)", "spread"),
    ("position_rmse_m", "node position RMSE (m)", "number"),
    ("coverage", "coverage of the layout", "fraction"),
)
DECISION_ROWS = (
    ("new_right", "new, rightly"),
    ("known_right", "known, rightly"),
    ("new_should_be_known", "new, but it was a known node"),
    ("known_should_be_new", "known, but it was a new node"),
    ("known_wrong_node", "known, but the wrong node"),
)
NA = "n/a"
# At most this many rows of a listing (wrong nodes, pipes, visits) go on a page.
MAX_LIST_ROWS = 50
# report.html lists every node and every visit (with its evidence) up to this many of them; the
# plots show all of them whatever their number.
TABLE_MAX_VISITS = 200


def _number(value: Any, digits: int = 3) -> str:
    if value is None or isinstance(value, bool):
        return NA if value is None else str(value).lower()
    value = float(value)
    if not math.isfinite(value):
        return NA
    return f"{value:.{digits}f}"


def format_metric(value: Any, kind: str) -> str:
    """One metric as page text (``n/a`` for null)."""
    if value is None:
        return NA
    if kind == "fraction":
        if not isinstance(value, (int, float)):
            return NA
        return f"{float(value):.3f} ({100 * float(value):.1f} %)"
    if kind == "bool":
        return "yes" if value else "no"
    if kind in ("spread", "spread_m") and isinstance(value, dict):
        digits = 3 if kind == "spread_m" else 2  # metres to the millimetre; degrees and % to 0.01
        parts = [f"{k} {_number(value.get(k), digits)}" for k in ("median", "p95", "max") if k in value]
        return ", ".join(parts) or NA
    if kind == "ged" and isinstance(value, dict):
        if value.get("skipped"):
            return "not computed (graph too large)"
        text = _number(value.get("value"), 1)
        return text + (" (time limit reached: an upper bound)" if value.get("timed_out") else "")
    return _number(value)


def metric_rows(report: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(label, value text, key) of every metric the pages show: the known ones in order, then
    any other plain-valued metric the report holds, under its key."""
    metrics = report.get("metrics") or {}
    rows = [(label, format_metric(metrics.get(key), kind), key) for key, label, kind in METRIC_ROWS]
    known = {key for key, _, _ in METRIC_ROWS} | {"decisions"}
    for key, value in metrics.items():
        if key not in known and (value is None or isinstance(value, (bool, int, float))):
            rows.append(
                (
                    str(key).replace("_", " "),
                    format_metric(value, "bool" if isinstance(value, bool) else "number"),
                    str(key),
                )
            )
    return rows


METRIC_HEADER = ("metric", "value", "key")
METRIC_NOTE = (
    "key: the name --fail-under / --fail-over take (nested parts with a dot, e.g. "
    "exit_heading_error_deg.p95)."
)


def registration_rows(report: dict[str, Any]) -> list[tuple[str, str]]:
    """(label, value text) of the registration."""
    reg = report.get("registration") or {}
    method = reg.get("method")
    method = {"truth": "from the truth's visits", "survey": "from the survey alone"}.get(
        str(method), NA if method is None else str(method)
    )
    return [
        ("method", method),
        ("rotation (deg)", _number(reg.get("rotation_deg"), 3)),
        ("offset tx, ty (m)", f"{_number(reg.get('tx'), 3)}, {_number(reg.get('ty'), 3)}"),
        ("scale", _number(reg.get("scale"), 4)),
        ("confidence", _number(reg.get("confidence"), 3)),
        (
            "ambiguous",
            NA
            if reg.get("ambiguous") is None
            else ("YES: another registration fits about as well" if reg.get("ambiguous") else "no"),
        ),
        ("inliers (nodes)", _number(reg.get("inliers"), 0)),
        ("residual RMSE (m)", _number(reg.get("rmse_m"), 3)),
    ]


def coverage_text(report: dict[str, Any]) -> str:
    """One sentence: how much of the layout the mission covered."""
    cov = report.get("coverage") or {}
    nodes, pipes = cov.get("layout_nodes"), cov.get("layout_pipes")
    covered_n, covered_p = len(cov.get("covered_nodes") or []), len(cov.get("covered_pipes") or [])
    if not nodes:
        return "Coverage: not known."
    text = f"The mission covered {covered_n} of {nodes} layout nodes"
    if pipes:
        text += f" and {covered_p} of {pipes} pipes"
    return text + "."


def wrong_nodes(report: dict[str, Any]) -> list[dict[str, Any]]:
    """Report node rows that are wrong (``correct`` false) or have no layout node."""
    return [n for n in report.get("nodes") or [] if n.get("correct") is False or n.get("layout_node") is None]


def wrong_node_reason(node: dict[str, Any], report: dict[str, Any]) -> str:
    """Why a map node is listed as wrong, in a few words."""
    if node.get("layout_node") is None:
        return "no layout node (a second node of one junction, or off the layout)"
    if node.get("exit_count") != node.get("layout_exit_count"):
        return "exit count differs from its layout node's"
    true = sorted(
        {
            str(v["true_node"])
            for v in report.get("visits") or []
            if v.get("node") == node.get("id") and v.get("true_node") is not None
        }
    )
    if true and true != [str(node["layout_node"])]:
        return "its visits were at " + ", ".join(true) + " (truth)"
    return "judged wrong"


def wrong_edges(report: dict[str, Any]) -> list[dict[str, Any]]:
    """Report edge rows that are wrong."""
    return [e for e in report.get("edges") or [] if e.get("correct") is False]


def wrong_visits(report: dict[str, Any]) -> list[dict[str, Any]]:
    """Report visit rows decided wrongly (only known with truth)."""
    return [v for v in report.get("visits") or [] if v.get("correct") is False]


def _pipe_text(edge: dict[str, Any]) -> str:
    if edge.get("layout_pipe"):
        return str(edge["layout_pipe"])
    path = edge.get("layout_path") or []
    return ("passes " + " - ".join(str(p) for p in path)) if path else "none"


def listings(report: dict[str, Any]) -> list[tuple[str, tuple[str, ...], list[tuple[str, ...]]]]:
    """The listings both pages show: [(title with the count, header, rows)], rows capped at
    MAX_LIST_ROWS; empty listings left out."""
    cov = report.get("coverage") or {}
    found: list[tuple[str, tuple[str, ...], list[Any], Any]] = [
        (
            "Wrong or unmatched map nodes",
            ("map node", "layout node", "position error (m)", "exits map / layout", "why"),
            wrong_nodes(report),
            lambda n: (
                str(n.get("id")),
                str(n.get("layout_node") or "none"),
                _number(n.get("position_error_m"), 3),
                f"{_number(n.get('exit_count'), 0)} / {_number(n.get('layout_exit_count'), 0)}",
                wrong_node_reason(n, report),
            ),
        ),
        (
            "Wrong map pipes",
            ("map pipe", "between", "layout pipe", "length error (%)"),
            wrong_edges(report),
            lambda e: (
                str(e.get("id")),
                f"{e.get('source')} - {e.get('target')}",
                _pipe_text(e),
                _number(e.get("length_error_pct"), 1),
            ),
        ),
        (
            "Layout pipes between reached nodes that the map lacks",
            ("layout pipe",),
            list(report.get("missing_edges") or []),
            lambda p: (str(p),),
        ),
        (
            "Layout nodes the mission reached that the map lacks",
            ("layout node",),
            list(cov.get("missing_nodes") or []),
            lambda n: (str(n),),
        ),
        (
            "Visits decided wrongly",
            ("visit", "decision", "map node", "true node", "similarity"),
            wrong_visits(report),
            lambda v: (
                str(v.get("visit")),
                str(v.get("decision")),
                str(v.get("node")),
                str(v.get("true_node")),
                _number(v.get("similarity"), 3),
            ),
        ),
        (
            "Coincident layout nodes folded together",
            ("layout node", "folded into"),
            sorted((report.get("folded") or {}).items()),
            lambda kv: (str(kv[0]), str(kv[1])),
        ),
        (
            "Layout nodes the mission did not reach",
            ("layout node",),
            list(cov.get("uncovered_nodes") or []),
            lambda n: (str(n),),
        ),
    ]
    out = []
    for title, header, items, row in found:
        if items:
            more = f"first {MAX_LIST_ROWS} of {len(items)}" if len(items) > MAX_LIST_ROWS else str(len(items))
            out.append((f"{title} ({more})", header, [row(item) for item in items[:MAX_LIST_ROWS]]))
    return out


def ambiguity_reason(report: dict[str, Any]) -> str:
    """Why the registration is ambiguous, as far as the report tells: a poor fit (fewer than half the
    map nodes right where placed) or a symmetric one."""
    rows = report.get("nodes") or []
    right, nodes = sum(1 for n in rows if n.get("correct") is True), len(rows)
    if nodes and 2 * right < nodes:
        return (
            f"the layout fits the map poorly (only {right} of {nodes} map nodes right where placed): "
            "a map of another network, a wrong --entry, or a map too far off"
        )
    return "another placement of the map on the layout fits about as well (a symmetric layout?)"


def evidence_text(map_visit: dict[str, Any] | None, node_ids: list[str] | None = None) -> str:
    """The decision's evidence in a few words: the best alternatives' log-likelihoods.

    An alternative's ``node`` is an index into the map's nodes: named by ``node_ids`` where given.
    """
    evidence = (map_visit or {}).get("evidence") or {}
    alternatives = [a for a in evidence.get("alternatives") or [] if a.get("log_likelihood") is not None]
    alternatives.sort(key=lambda a: -float(a["log_likelihood"]))
    ids = node_ids or []

    def name(node: Any) -> str:
        if node is None:
            return "new"
        if isinstance(node, int) and not isinstance(node, bool) and 0 <= node < len(ids):
            return ids[node]
        return f"node #{node}"

    words = [f"{name(a.get('node'))} {float(a['log_likelihood']):.1f}" for a in alternatives[:3]]
    return ("log-likelihood: " + ", ".join(words)) if words else ""


def verdict_text(correct: Any) -> str:
    """``right`` / ``WRONG`` / ``n/a`` (not judged) of a row's ``correct``."""
    return "right" if correct is True else "WRONG" if correct is False else NA


def node_table(report: dict[str, Any]) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:
    """Every map node with its layout node, position error and exit errors (deg)."""
    rows = []
    for row in report.get("nodes") or []:
        errors = [
            f"{float(e['error_deg']):.1f}" for e in row.get("exits") or [] if e.get("error_deg") is not None
        ]
        layout_node = "none" if row.get("layout_node") is None else str(row["layout_node"])
        rows.append(
            (
                str(row.get("id")),
                layout_node,
                verdict_text(row.get("correct")),
                _number(row.get("position_error_m"), 3),
                f"{_number(row.get('exit_count'), 0)} / {_number(row.get('layout_exit_count'), 0)}",
                " ".join(errors),
            )
        )
    return (
        "map node",
        "layout node",
        "verdict",
        "position error (m)",
        "exits map / layout",
        "exit errors (deg)",
    ), rows


def visit_table(
    report: dict[str, Any], map_doc: dict[str, Any]
) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:
    """Every visit (for missions up to TABLE_MAX_VISITS) with its decision and evidence."""
    by_name = {str(v.get("visit")): v for v in map_doc.get("visits") or []}
    node_ids = [str(n.get("id")) for n in map_doc.get("nodes") or []]
    rows = []
    for row in report.get("visits") or []:
        errors = [f"{float(e):.1f}" for e in row.get("exit_errors_deg") or [] if e is not None]
        verdict = verdict_text(row.get("correct"))
        rows.append(
            (
                str(row.get("visit")),
                str(row.get("decision")),
                str(row.get("node")),
                "n/a" if row.get("true_node") is None else str(row.get("true_node")),
                verdict,
                _number(row.get("similarity"), 3),
                " ".join(errors),
                evidence_text(by_name.get(str(row.get("visit"))), node_ids),
            )
        )
    return (
        "visit",
        "decision",
        "map node",
        "true node",
        "verdict",
        "similarity",
        "exit errors (deg)",
        "evidence",
    ), rows
