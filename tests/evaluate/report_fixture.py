"""Hand-made evaluation inputs for the page and GIS tests: a layout in projected survey
coordinates, a map of it in a rotated, shifted mission frame, and a report dict in the agreed
schema (contract section 5) whose registration is the exact inverse of that move.

The layout (British-National-Grid-like coordinates, ~5e5 m; F is never explored)::

        C
        |
    A - B - D - E
            |
            F
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pipetopo.layout import Layout, Node, make_layout, straight_pipe, wrap_deg

ORIGIN = (530_120.25, 181_340.75)  # metres, EPSG:27700-like
CRS = "EPSG:27700"
LAYOUT_XY = {
    "A": (0.0, 0.0),
    "B": (6.0, 0.0),
    "C": (6.0, 5.0),
    "D": (13.0, 0.0),
    "E": (19.0, 0.0),
    "F": (13.0, -4.5),
}
KINDS = {"A": "entry", "B": "junction", "C": "dead_end", "D": "junction", "E": "dead_end", "F": "dead_end"}
PIPES = (("P1", "A", "B"), ("P2", "B", "C"), ("P3", "B", "D"), ("P4", "D", "E"), ("P5", "D", "F"))
# The mission's route through the covered part: A B C B D E D B A (F never visited).
ROUTE = ("A", "B", "C", "B", "D", "E", "D", "B", "A")


def survey_layout() -> Layout:
    """The layout above, in survey coordinates."""
    nodes = [Node(k, ORIGIN[0] + x, ORIGIN[1] + y, KINDS[k]) for k, (x, y) in LAYOUT_XY.items()]
    index = {n.id: n for n in nodes}
    pipes = [straight_pipe(pid, index[a], index[b], 0.15) for pid, a, b in PIPES]
    return make_layout("fixture-survey", nodes, pipes)


def _to_mission(x: float, y: float, rotation_deg: float, tx: float, ty: float) -> tuple[float, float]:
    """Inverse of p_layout = R(rotation) p_mission + t."""
    c, s = math.cos(math.radians(rotation_deg)), math.sin(math.radians(rotation_deg))
    dx, dy = x - tx, y - ty
    return c * dx + s * dy, -s * dx + c * dy


def make_case(
    rotation_deg: float = 37.0,
    n_visits: int | None = None,
    wrong_node: bool = True,
    ambiguous: bool = False,
    truth: bool = True,
    layout: Layout | None = None,
) -> tuple[dict[str, Any], dict[str, Any], Layout]:
    """(report, map_doc, layout) for a perfectly registered map of A..E.

    ``wrong_node`` marks map node m3 (layout D) wrong and one pipe wrong, so the pages have
    something to flag; ``n_visits`` repeats the route to that many visits (a long mission);
    ``truth`` False gives the survey-only shape (visit correctness and decisions null);
    ``layout``: the same network read another way (e.g. from a lon/lat GeoJSON), else
    :func:`survey_layout`.
    """
    layout = layout or survey_layout()
    tx, ty = layout.node("A").x, layout.node("A").y
    covered = ["A", "B", "C", "D", "E"]
    map_id = {lid: f"m{k}" for k, lid in enumerate(covered)}
    route = list(ROUTE)
    if n_visits is not None:
        # Back and forth along the route (each step is still a pipe of the layout).
        cycle = list(ROUTE) + list(ROUTE[-2:0:-1])
        route = [cycle[k % len(cycle)] for k in range(n_visits)]
    visits = []
    seen: set[str] = set()
    for k, lid in enumerate(route):
        exits = [wrap_deg(h - rotation_deg) for h in layout.exits_deg(lid)]
        decision = "known" if lid in seen else "new"
        seen.add(lid)
        visits.append(
            {
                "visit": f"{k:04d}",
                "node": map_id[lid],
                "decision": decision,
                "similarity": None if decision == "new" else round(0.6 + 0.3 * ((k * 7) % 10) / 10, 3),
                "heading_deg": round(wrap_deg(20.0 * k), 3),
                "exits_deg": exits,
            }
        )
    nodes = []
    for lid in covered:
        node = layout.node(lid)
        x, y = _to_mission(node.x, node.y, rotation_deg, tx, ty)
        nodes.append(
            {
                "id": map_id[lid],
                "kind": node.kind if lid != "A" else "entry",
                "x": x,
                "y": y,
                "exits_deg": [wrap_deg(h - rotation_deg) for h in layout.exits_deg(lid)]
                if lid != "D"
                else [wrap_deg(h - rotation_deg) for h in layout.exits_deg(lid)][:2],
                "visits": [v["visit"] for v in visits if v["node"] == map_id[lid]],
            }
        )
    edges = []
    for k, (pid, a, b) in enumerate(p for p in PIPES if p[0] != "P5"):
        pipe = layout.pipe(pid)
        edges.append(
            {
                "id": f"e{k}",
                "source": map_id[a],
                "target": map_id[b],
                "label": str(k),
                "length_m": pipe.length_m * (1.1 if pid == "P4" else 1.0),
                "heading_source_deg": wrap_deg(pipe.heading_source_deg - rotation_deg),
                "heading_target_deg": wrap_deg(pipe.heading_target_deg - rotation_deg),
                "traversals": 2,
            }
        )
    map_doc = {
        "format": "pipetopo.map/1",
        "mission": "fixture",
        "nodes": nodes,
        "edges": edges,
        "visits": visits,
    }
    report = _report(layout, map_doc, map_id, route, rotation_deg, (tx, ty), wrong_node, ambiguous, truth)
    return report, map_doc, layout


def _report(
    layout: Layout,
    map_doc: dict[str, Any],
    map_id: dict[str, str],
    route: list[str],
    rotation_deg: float,
    t: tuple[float, float],
    wrong_node: bool,
    ambiguous: bool,
    truth: bool,
) -> dict[str, Any]:
    back = {m: lid for lid, m in map_id.items()}
    node_rows = []
    for node in map_doc["nodes"]:
        lid = back[node["id"]]
        lnode = layout.node(lid)
        exits = []
        for h in node["exits_deg"]:
            hs = wrap_deg(h + rotation_deg)
            err = 10.0 if (lid == "B" and abs(hs - 90.0) < 1e-6) else 0.0
            exits.append(
                {
                    "heading_deg": h,
                    "heading_survey_deg": wrap_deg(hs + err),
                    "layout_heading_deg": hs,
                    "error_deg": err,
                }
            )
        node_rows.append(
            {
                "id": node["id"],
                "layout_node": lid,
                "correct": not (wrong_node and lid == "D"),
                "x_survey": lnode.x,
                "y_survey": lnode.y,
                "position_error_m": 0.0,
                "exit_count": len(node["exits_deg"]),
                "layout_exit_count": layout.degree(lid),
                "exits": exits,
            }
        )
    edge_rows = []
    for edge, (pid, _a, _b) in zip(map_doc["edges"], [p for p in PIPES if p[0] != "P5"], strict=True):
        lay_len = layout.pipe(pid).length_m
        edge_rows.append(
            {
                "id": edge["id"],
                "source": edge["source"],
                "target": edge["target"],
                "layout_pipe": pid,
                "correct": not (wrong_node and pid == "P4"),
                "length_m": edge["length_m"],
                "layout_length_m": lay_len,
                "length_error_pct": 100.0 * (edge["length_m"] - lay_len) / lay_len,
            }
        )
    visit_rows = []
    for k, v in enumerate(map_doc["visits"]):
        ok = not (wrong_node and route[k] == "D" and k % 2 == 0)
        visit_rows.append(
            {
                "visit": v["visit"],
                "node": v["node"],
                "decision": v["decision"],
                "true_node": route[k] if truth else None,
                "correct": ok if truth else None,
                "similarity": v["similarity"],
                "exit_errors_deg": [
                    10.0 if route[k] == "B" and j == 1 else 0.0 for j in range(len(v["exits_deg"]))
                ],
            }
        )
    n_ok = sum(1 for v in visit_rows if v["correct"])
    metrics = {
        "visits_correct": n_ok / len(visit_rows) if truth else None,
        "exact": (n_ok == len(visit_rows)) if truth else None,
        "decisions": (
            {
                "new_right": 5,
                "known_right": n_ok - 5,
                "new_should_be_known": 0,
                "known_should_be_new": 0,
                "known_wrong_node": len(visit_rows) - n_ok,
            }
            if truth
            else None
        ),
        "node_precision": 1.0,
        "node_recall": 1.0,
        "node_f1": 1.0,
        "edge_precision": 0.75 if wrong_node else 1.0,
        "edge_recall": 0.75 if wrong_node else 1.0,
        "edge_f1": 0.75 if wrong_node else 1.0,
        "isomorphic": not wrong_node,
        "graph_edit_distance": {"value": 2.0 if wrong_node else 0.0, "timed_out": False, "skipped": False},
        "exit_count_accuracy": 0.8,
        "exit_heading_error_deg": {"median": 0.0, "p95": 10.0, "max": 10.0},
        "length_error_m": {"median": 0.0, "p95": 0.6},
        "length_error_pct": {"median": 0.0, "p95": 10.0},
        "position_rmse_m": 0.0,
        "coverage": 5 / 6,
    }
    return {
        "format": "pipetopo.report/1",
        "map": "/data/fixture/map.json",
        "layout": "/data/layout.yaml",
        "truth": "/data/truth.yaml" if truth else None,
        "mission": "fixture",
        "metrics": metrics,
        "correspondence": {m: lid for lid, m in map_id.items()},
        "registration": {
            "rotation_deg": rotation_deg,
            "tx": t[0],
            "ty": t[1],
            "scale": 1.0,
            "method": "truth" if truth else "survey",
            "confidence": 0.4 if ambiguous else 0.97,
            "ambiguous": ambiguous,
            "inliers": 5,
            "rmse_m": 0.0,
        },
        "folded": {},
        "coverage": {
            "layout_nodes": 6,
            "covered_nodes": ["A", "B", "C", "D", "E"],
            "uncovered_nodes": ["F"],
            "layout_pipes": 5,
            "covered_pipes": ["P1", "P2", "P3", "P4"],
            "uncovered_pipes": ["P5"],
        },
        "nodes": node_rows,
        "edges": edge_rows,
        "missing_edges": [],
        "visits": visit_rows,
        "thesis_comparison": [
            {"measure": "exit count accuracy", "thesis": "92 %", "pipetopo": "80.0 %"},
            {"measure": "exit angle error", "thesis": "±5°", "pipetopo": "±10.0° (max)"},
        ],
        "timings_s": {"registration": 0.01, "metrics": 0.02},
    }


def empty_case() -> tuple[dict[str, Any], dict[str, Any], Layout]:
    """A report where everything that may be null is null and every list is empty."""
    layout = survey_layout()
    report = {
        "format": "pipetopo.report/1",
        "map": None,
        "layout": None,
        "truth": None,
        "mission": "",
        "metrics": {
            "visits_correct": None,
            "exact": None,
            "decisions": None,
            "graph_edit_distance": {"value": None, "timed_out": True, "skipped": False},
            "exit_heading_error_deg": {"median": None, "p95": None, "max": None},
            "coverage": 0.0,
        },
        "correspondence": {},
        "registration": {
            "rotation_deg": 0.0,
            "tx": 0.0,
            "ty": 0.0,
            "scale": 1.0,
            "method": "survey",
            "confidence": 0.0,
            "ambiguous": True,
            "inliers": 0,
            "rmse_m": None,
        },
        "folded": {},
        "coverage": {},
        "nodes": [],
        "edges": [],
        "missing_edges": [],
        "visits": [],
        "thesis_comparison": [],
        "timings_s": {},
    }
    map_doc = {"format": "pipetopo.map/1", "mission": "", "nodes": [], "edges": [], "visits": []}
    return report, map_doc, layout


def drift_deg(k: int) -> float:
    """Heading drift (deg) the map removed from visit k (a few distinct values, so a long
    mission's panoramas repeat)."""
    return 3.0 * (k % 5)


def write_map_folder(folder: Path, map_doc: dict[str, Any], width: int = 720, height: int = 180) -> Path:
    """A build-map-like folder for map_doc's visits: panoramas/<visit>.png (grey + alpha, dark
    blobs at each visit's exits) and visits/<visit>.stitch.json / .exits.json records.

    As in build-map, the records are in each visit's raw heading frame, DRIFT_DEG(k) away from
    the map's: raw = map - drift.
    """
    (folder / "panoramas").mkdir(parents=True, exist_ok=True)
    (folder / "visits").mkdir(parents=True, exist_ok=True)
    px_per_deg = width / 360.0
    encoded: dict[tuple[float, ...], bytes] = {}  # one PNG per distinct picture (a long mission repeats)
    for k, visit in enumerate(map_doc["visits"]):
        left = (37.0 * (k % 7)) % 360.0
        raw = [wrap_deg(h - drift_deg(k)) for h in visit["exits_deg"]]
        key = (left, *raw)
        if key not in encoded:
            grey = np.empty((height, width), dtype=np.uint8)
            grey[:, :] = (120 + 60 * np.sin(np.linspace(0, 6 * np.pi, width)))[None, :].astype(np.uint8)
            for h in raw:
                column = ((left - h) % 360.0) * px_per_deg
                cv2.circle(grey, (int(round(column)), height // 2), height // 5, 15, -1)
            alpha = np.full_like(grey, 255)
            alpha[-height // 10 :, :] = 0  # rows no image covered, as build-map writes them
            grey[-height // 10 :, :] = 0
            bgra = np.dstack([grey, grey, grey, alpha])
            encoded[key] = cv2.imencode(".png", bgra)[1].tobytes()
        (folder / "panoramas" / f"{visit['visit']}.png").write_bytes(encoded[key])
        stitch = {
            "format": "pipetopo.stitch/1",
            "visit": visit["visit"],
            "status": "ok",
            "error": None,
            "width": width,
            "height": height,
            "px_per_deg": px_per_deg,
            "heading_left_deg": left,
            "heading_deg": wrap_deg(visit["heading_deg"] - drift_deg(k)),
        }
        exits = {
            "format": "pipetopo.exits/1",
            "visit": visit["visit"],
            "status": "ok",
            "error": None,
            "exits": [{"heading_deg": h, "confidence": 0.9} for h in raw],
        }
        (folder / "visits" / f"{visit['visit']}.stitch.json").write_text(json.dumps(stitch), encoding="utf-8")
        (folder / "visits" / f"{visit['visit']}.exits.json").write_text(json.dumps(exits), encoding="utf-8")
    return folder
