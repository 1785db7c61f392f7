"""What a JSON Schema cannot say about a map or a report: references between their parts.

A map's edges and visits name its nodes, ids are unique (as text), exits name edges, no visit
is listed twice; a report's
``correspondence`` has one key per map node (contract section 5: null where none) and agrees
with its own per-node rows; a map's GeoJSON form (section 4) holds Point nodes and LineString
pipes whose properties are map.json's. Pure: parsed documents in, :class:`Problem` lists out.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pipetopo.schemas.files import finite_number


@dataclass(frozen=True)
class Problem:
    """One thing wrong: where (a JSON path like ``nodes[3].kind``, or ``file:line``) and what."""

    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.where}: {self.message}" if self.where else self.message


def listing(ids: list[Any], most: int = 8) -> str:
    return ", ".join(map(str, ids[:most])) + (f" (and {len(ids) - most} more)" if len(ids) > most else "")


def repeated_ids(ids: list[Any]) -> list[str]:
    """The ids given more than once, compared as text, sorted: ``N1``, or ``1 and '1'`` where
    they differ only in type. Text is how they end up: report.json's ``correspondence`` keys
    (JSON object keys) and GraphML's ids, where ``1`` and ``"1"`` become one."""
    forms: dict[str, list[str]] = {}
    for i in ids:
        forms.setdefault(str(i), []).append(repr(i))
    return [
        key if len(set(given)) == 1 else " and ".join(dict.fromkeys(given))
        for key, given in sorted(forms.items())
        if len(given) > 1
    ]


def repeated_ids_message(what: str, repeated: list[str]) -> str:
    """The message for :func:`repeated_ids` of ``what`` (``node``, ``edge``)."""
    mixed = any(" and " in r for r in repeated)
    why = " (ids are compared as text: report.json's keys and GraphML's ids are text)" if mixed else ""
    return f"{what} ids repeated: {listing(repeated)}{why}; give each {what} its own id"


def _natural(name: str) -> tuple[Any, ...]:
    """``v10`` as ``("v", 10, "")``: the runs of digits as numbers, so ``v9`` sorts before it."""
    return tuple(int(part) if k % 2 else part for k, part in enumerate(re.split(r"([0-9]+)", name)))


def repeated_visit_problem(names: list[str]) -> str | None:
    """Why a map's visit names (as text, in list order) are not each a visit of their own, or None."""
    first: dict[str, int] = {}
    for k, name in enumerate(names):
        if name in first:
            return f"visit {name!r} is listed twice (visits[{first[name]}] and visits[{k}])"
        first[name] = k
    return None


def visit_order_doubt(names: list[str]) -> str | None:
    """Why a map's visit names (in list order) suggest the list is not in visit order, or None.

    Contract section 4 lists the map's visits in visit order and truth pairs with them by
    position (unless the truth names its visits: :func:`truth_pairing_notes`), but says
    nothing about their names: another tool's (``MH31-0``) need not sort. So this is a doubt
    for a warning, not a refusal: names sorting as text or by their numbers (``v9`` before
    ``v10``) raise none.
    """
    pairs = list(itertools.pairwise(names))
    if all(a < b for a, b in pairs) or all(_natural(a) < _natural(b) for a, b in pairs):
        return None
    k, (a, b) = next((k, p) for k, p in enumerate(pairs) if not p[0] < p[1])
    return (
        f"the map's visit names do not sort in list order (visits[{k}] is {a!r}, visits[{k + 1}] "
        f"{b!r}): truth is paired with the visits by position (contract section 4 lists them in "
        "visit order); if the list is reordered, every visit is scored against another's truth"
    )


def pairs_by_name(listed: Sequence[str], names: Sequence[str]) -> bool:
    """Whether truth pairs with a map's visits by name: its visit names (``names``) are the
    map's (``listed``) as a set (both without repeats: checked where they are loaded)."""
    return sorted(names) == sorted(listed)


def truth_pairing_notes(listed: list[str], names: Sequence[str] | None) -> list[str]:
    """How truth pairs with a map's visits (``listed``: their names in list order), as warnings.

    ``names``: the truth's own visit names (a simulator's ``visit_truth[].visit``), or None.
    Where they are ``listed`` as a set, pairing is by name and certain: a note only where the
    orders differ. Otherwise it is by position, with :func:`visit_order_doubt`'s doubt, and a
    note where the truth names visits the map does not hold.
    """
    if names is not None and pairs_by_name(listed, names):
        k = next((k for k, (a, b) in enumerate(zip(listed, names, strict=True)) if a != b), None)
        if k is None:
            return []
        return [
            f"the map lists its visits in another order than the truth (visits[{k}] is "
            f"{listed[k]!r}, the truth's visit {k} {names[k]!r}): truth was paired with them by "
            "name (visit_truth[].visit), not by position"
        ]
    notes = []
    if names is not None:
        extra, lacking = set(names) - set(listed), set(listed) - set(names)
        only = listing(sorted(extra or lacking, key=_natural), 4)
        which = (
            f"the truth names {only}, the map does not"
            if extra
            else f"the map holds {only}, the truth does not"
        )
        notes.append(
            f"the truth's visit names (visit_truth[].visit) are not the map's ({which}): truth was "
            "paired with the visits by position"
        )
    doubt = visit_order_doubt(listed)
    return [*notes, doubt] if doubt else notes


def visit_list_problem(nodes: list[dict[str, Any]], visits: list[dict[str, Any]] | None) -> Problem | None:
    """The first disagreement between the nodes' ``visits`` lists and ``visits[].node`` (ids and
    names as text), or None: no visit listed twice, by one node or two, and, where the map lists
    visits at its nodes at all, each visit listed by its own node. Lists all empty are taken as
    not given (a tool may keep the visits in ``visits`` alone); ``visits`` None: a form of the
    map without visit records (GeoJSON), whose lists have nothing to agree with."""
    lister: dict[str, int] = {}
    for i, node in enumerate(nodes):
        for name in (str(v) for v in node["visits"]):
            if name in lister:
                other = nodes[lister[name]]["id"]
                what = "twice" if lister[name] == i else f"which node {other!r} lists too"
                return Problem(
                    f"nodes[{i}].visits", f"lists visit {name!r}{'' if lister[name] == i else ','} {what}"
                )
            lister[name] = i
    if visits is None or not lister:
        return None
    at = {str(v["visit"]): (k, str(v["node"])) for k, v in enumerate(visits)}
    for name, i in lister.items():
        if name not in at:
            return Problem(f"nodes[{i}].visits", f"lists visit {name!r}, which 'visits' does not hold")
        k, owner = at[name]
        if owner != str(nodes[i]["id"]):
            return Problem(
                f"nodes[{i}].visits", f"lists visit {name!r}, which visits[{k}] places at node {owner!r}"
            )
    for name, (k, owner) in at.items():
        if name not in lister:
            return Problem(
                f"visits[{k}]", f"visit {name!r} is at node {owner!r}, whose 'visits' list does not hold it"
            )
    return None


def map_references(data: dict[str, Any]) -> list[Problem]:
    """Ids unique (as text), edges and visits naming nodes of the map, exits naming its edges,
    no visit listed twice (:func:`repeated_visit_problem`), the nodes' visit lists agreeing with
    the visits (:func:`visit_list_problem`, where the map lists visits); of a schema-valid map."""
    problems = []
    nodes = [n["id"] for n in data["nodes"]]
    edges = [e["id"] for e in data["edges"]]
    for what, key, ids in (("node", "nodes", nodes), ("edge", "edges", edges)):
        repeated = repeated_ids(ids)
        if repeated:
            problems.append(Problem(key, repeated_ids_message(what, repeated)))
    records = data.get("visits")  # None: a GeoJSON map's nodes and pipes alone
    repeated_visit = repeated_visit_problem([str(v["visit"]) for v in records or []])
    if repeated_visit is not None:
        problems.append(Problem("visits", repeated_visit))
    known_nodes, known_edges = set(nodes), set(edges)
    for i, edge in enumerate(data["edges"]):
        for end in ("source", "target"):
            if edge[end] not in known_nodes:
                problems.append(Problem(f"edges[{i}].{end}", f"{edge[end]!r} is not a node of the map"))
    for i, visit in enumerate(records or []):
        if visit["node"] not in known_nodes:
            problems.append(Problem(f"visits[{i}].node", f"{visit['node']!r} is not a node of the map"))
    for i, node in enumerate(data["nodes"]):
        for j, exit_ in enumerate(node.get("exits", [])):
            if exit_["pipe"] is not None and exit_["pipe"] not in known_edges:
                problems.append(Problem(f"nodes[{i}].exits[{j}].pipe", f"{exit_['pipe']!r} is not an edge"))
    if repeated_visit is None and not problems:
        disagreement = visit_list_problem(data["nodes"], records)
        if disagreement is not None:
            problems.append(disagreement)
    return problems


def report_references(
    data: dict[str, Any], map_ids: list[str] | None, layout_ids: set[str] | None
) -> list[Problem]:
    """A schema-valid report's ``correspondence`` against the map's nodes and the layout's.

    ``map_ids``: the map's node ids (from the map file, else the report's own ``nodes`` rows),
    None where neither is there; ``layout_ids``: the layout's node ids (folded ids included), or None.
    Ids are compared as text: a map's integer id 3 is the report's key "3" (JSON keys are strings).
    """
    problems = []
    corr = data["correspondence"]
    rows = data.get("nodes")
    if map_ids is not None:
        map_ids = [str(m) for m in map_ids]
        missing = [m for m in map_ids if m not in corr]
        if missing:
            problems.append(
                Problem(
                    "correspondence",
                    f"no entry for map node(s) {listing(missing)}: every map node needs one "
                    "(null where none corresponds)",
                )
            )
        extra = sorted(set(corr) - set(map_ids))
        if extra:
            problems.append(
                Problem("correspondence", f"names node(s) the map does not have: {listing(extra)}")
            )
    if isinstance(rows, list):
        for i, row in enumerate(rows):
            key = str(row.get("id")) if isinstance(row, dict) else None
            if key in corr and "layout_node" in row and corr[key] != row["layout_node"]:
                problems.append(
                    Problem(
                        f"correspondence.{key}",
                        f"{corr[key]!r} but nodes[{i}].layout_node says {row['layout_node']!r}",
                    )
                )
    if layout_ids is not None:
        unknown = sorted({v for v in corr.values() if v is not None and v not in layout_ids}, key=str)
        if unknown:
            problems.append(
                Problem("correspondence", f"names node(s) the layout does not have: {listing(unknown)}")
            )
    return problems


def report_map_ids(data: dict[str, Any]) -> list[str] | None:
    """The map node ids a report's own per-node rows name (pipetopo writes one per map node), as
    text, or None."""
    rows = data.get("nodes")
    if not isinstance(rows, list) or not all(
        isinstance(r, dict) and isinstance(r.get("id"), str | int) and not isinstance(r["id"], bool)
        for r in rows
    ):
        return None
    return [str(r["id"]) for r in rows]


def looks_like_map_geojson(data: Any) -> bool:
    """Whether a FeatureCollection is a map's GeoJSON (nodes with ``exits_deg``, pipes with
    ``source``/``target``, or build-map's ``frame`` member) rather than a surveyed layout."""
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        return False
    if isinstance(data.get("frame"), dict | str):
        return True
    for feature in data.get("features") or []:
        props = feature.get("properties") if isinstance(feature, dict) else None
        if isinstance(props, dict) and ("exits_deg" in props or {"source", "target"} <= props.keys()):
            return True
    return False


def _point(value: Any) -> bool:
    return isinstance(value, list) and len(value) >= 2 and all(finite_number(v) for v in value[:2])


def geojson_records(data: Any) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[Problem], list[str]]:
    """A map's GeoJSON as (node records, edge records, problems, where each record came from).

    Node records are a Point's properties with ``x``, ``y`` from its coordinates (map.json's
    node shape); edge records a LineString's properties. A feature with a null geometry (RFC 7946
    section 3.2: unlocated, as a map node without a position is) is an edge where its properties
    name ``source`` and ``target``, else a node with null ``x``, ``y``. ``where`` is
    ``features[i]`` per record, nodes first, for messages.
    """
    problems: list[Problem] = []
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        return [], [], [Problem("type", "a map's GeoJSON must be a FeatureCollection")], []
    features = data.get("features")
    if not isinstance(features, list):
        return [], [], [Problem("features", "must be a list")], []
    nodes: list[tuple[str, dict[str, Any]]] = []
    edges: list[tuple[str, dict[str, Any]]] = []
    for i, feature in enumerate(features):
        where = f"features[{i}]"
        geometry = feature.get("geometry", {}) if isinstance(feature, dict) else None
        props = feature.get("properties") if isinstance(feature, dict) else None
        if not isinstance(geometry, dict | None) or not isinstance(props, dict):
            problems.append(
                Problem(where, "a feature needs a 'geometry' (or null) and a 'properties' object")
            )
            continue
        if geometry is None:
            if {"source", "target"} <= props.keys():
                edges.append((where, props))
            else:
                nodes.append((where, {**props, "x": None, "y": None}))
            continue
        kind, coords = geometry.get("type"), geometry.get("coordinates")
        if kind == "Point":
            if not _point(coords):
                problems.append(Problem(f"{where}.geometry.coordinates", "must be [x, y], finite numbers"))
                continue
            nodes.append((where, {**props, "x": coords[0], "y": coords[1]}))
        elif kind == "LineString":
            if not isinstance(coords, list) or len(coords) < 2 or not all(_point(c) for c in coords):
                problems.append(
                    Problem(f"{where}.geometry.coordinates", "a LineString needs two or more [x, y] points")
                )
                continue
            edges.append((where, props))
        else:
            problems.append(
                Problem(
                    f"{where}.geometry.type",
                    f"{kind!r}: a map's GeoJSON holds Point nodes and LineString pipes",
                )
            )
    return [r for _, r in nodes], [r for _, r in edges], problems, [w for w, _ in nodes + edges]
