"""What an evaluation reads: the map (map.json, map.graphml or their folder) and truth.yaml.

:func:`load_map` and :func:`load_truth` read and check files, raising one-line errors that name
the file and the problem; :func:`map_geometry` and :func:`layout_geometry` turn the checked
inputs into the arrays of :mod:`pipetopo.evaluate.geometry` (pure).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipetopo.config import parse_yaml
from pipetopo.errors import MapError, TruthError
from pipetopo.evaluate.geometry import LayoutGeometry, MapGeometry
from pipetopo.layout import Layout
from pipetopo.mapping.graph_io import map_doc_from_graphml, read_map_json
from pipetopo.schemas.files import (
    MAX_JSON_BYTES,
    MAX_TRUTH_BYTES,
    check_regular,
    finite_number,
    non_finite,
    read_regular_text,
)
from pipetopo.schemas.references import (
    repeated_ids,
    repeated_ids_message,
    repeated_visit_problem,
    visit_list_problem,
)

TRUTH_FORMAT = "pipetopo.truth/1"
# truth.yaml's names (contract section 3: layout node ids, the layout's path; a simulator's
# per-visit pipe ids): read as written, as the layout's ids are (``0012`` is not the number 10).
TRUTH_TEXT_KEYS = (
    "layout",
    "visits[]",
    "visit_truth[].visit",
    "visit_truth[].arrive_via",
    "visit_truth[].leave_via",
)


@dataclass(frozen=True)
class LoadedMap:
    """A map as map.json's plain dict, where it came from, and the folder of its records.

    ``folder`` holds panoramas/ and visits/ (None when the map file has neither beside it).
    """

    doc: dict[str, Any]
    path: Path
    folder: Path | None


@dataclass(frozen=True)
class Truth:
    """The true layout node of every visit, and the layout pipes driven where the truth says.

    ``driven`` comes from a simulator's ``visit_truth`` records (``arrive_via``/``leave_via``,
    keys beyond the contract's), else None. ``names``: the visit name of each of ``visits``
    (``visit_truth[k].visit``, the simulator's), where every record names one and no two the
    same; else None, and visits pair with the map's by position (contract section 4), with
    ``names_note`` saying why where the records name some visits.
    """

    visits: tuple[str, ...]
    driven: tuple[str, ...] | None
    path: Path
    names: tuple[str, ...] | None = None
    names_note: str | None = None


# Mission-frame coordinates beyond this (10 000 km) are a corrupt map, not a pipe network.
MAX_COORD_M = 1e7
DECISIONS = ("new", "known")


def _check_nodes(doc: dict[str, Any], path: Path) -> None:
    with_xy = []
    for node in doc["nodes"]:
        exits = node.get("exits_deg")
        if not isinstance(exits, list) or not all(finite_number(h) for h in exits):
            raise MapError(f"node {node.get('id')}: exits_deg must be a list of numbers", path)
        for key in ("x", "y"):
            if node.get(key) is not None and not (finite_number(node[key]) and abs(node[key]) <= MAX_COORD_M):
                raise MapError(
                    f"node {node.get('id')}: '{key}' must be a number within ±{MAX_COORD_M:g} m", path
                )
        with_xy.append(node.get("x") is not None and node.get("y") is not None)
        if not isinstance(node.get("visits"), list):
            raise MapError(f"node {node.get('id')}: 'visits' must be a list", path)
    # A metric map's positions are all or nothing: one node without them would move the rest.
    if doc.get("metric", True) and any(with_xy) and not all(with_xy):
        lacking = [n.get("id") for n, has in zip(doc["nodes"], with_xy, strict=True) if not has]
        raise MapError(
            f"node {lacking[0]}: no x/y in a metric map whose other nodes have them "
            f"({len(lacking)} such node(s)); give every node x and y, or set metric: false",
            path,
        )
    repeated = repeated_ids([n["id"] for n in doc["nodes"]])
    if repeated:
        raise MapError(repeated_ids_message("node", repeated), path)


def check_map_doc(doc: dict[str, Any], path: Path) -> None:
    """Reject a map whose values are off the contract (section 4), naming the first problem.

    NaN, Infinity and integers beyond a double are rejected anywhere; headings may be any finite
    number, read modulo 360. A map of no nodes is refused: there is nothing to register. Ids are
    unique as text (``1`` and ``"1"`` are one report key); no visit is listed twice.
    """
    found = non_finite(doc)
    if found is not None:
        raise MapError(f"{found[0]}: {found[1]}", path)
    if not doc["nodes"]:
        raise MapError("the map has no nodes", path)
    _check_nodes(doc, path)
    known = {n["id"] for n in doc["nodes"]}
    names = []
    for visit in doc["visits"]:
        name = visit.get("visit")
        if visit.get("node") not in known:
            raise MapError(f"visit {name} names unknown node {visit.get('node')!r}", path)
        exits = visit.get("exits_deg", [])
        if not isinstance(exits, list) or not all(finite_number(h) for h in exits):
            raise MapError(f"visit {name}: exits_deg must be a list of numbers", path)
        if visit.get("decision") not in DECISIONS:
            raise MapError(
                f"visit {name}: decision must be 'new' or 'known', got {visit.get('decision')!r}", path
            )
        for key in ("similarity", "heading_deg"):
            if visit.get(key) is not None and not finite_number(visit[key]):
                raise MapError(f"visit {name}: '{key}' must be a number or null", path)
        names.append(str(name))
    repeated_visit = repeated_visit_problem(names)
    if repeated_visit is not None:
        raise MapError(repeated_visit, path)
    # evaluate reads visits[].node, a GraphML map its nodes' lists: they must say the same.
    disagreement = visit_list_problem(doc["nodes"], doc["visits"])
    if disagreement is not None:
        raise MapError(f"{disagreement.where}: {disagreement.message}", path)
    repeated = repeated_ids([e.get("id") for e in doc["edges"]])
    if repeated:
        raise MapError(repeated_ids_message("edge", repeated), path)
    for edge in doc["edges"]:
        length = edge.get("length_m")
        if length is not None and not (finite_number(length) and length >= 0):
            raise MapError(f"edge {edge.get('id')}: length_m must be a number >= 0 or null", path)
        for key in ("heading_source_deg", "heading_target_deg"):
            if edge.get(key) is not None and not finite_number(edge[key]):
                raise MapError(f"edge {edge.get('id')}: '{key}' must be a number or null", path)


def load_map(path: str | Path) -> LoadedMap:
    """Read MAP: a build-map output folder (its map.json, else map.graphml), a map.json or a map.graphml.

    Raises
    ------
    MapError
        If nothing readable is there, or the map is off the contract where evaluate needs it
        (:func:`check_map_doc`). Keys evaluate does not use are not checked: ``pipetopo
        validate`` also checks their types against the map's JSON Schema.
    """
    path = Path(path)
    if path.is_dir():
        for name in ("map.json", "map.graphml"):
            if (path / name).exists():
                return load_map(path / name)
        raise MapError("no map.json or map.graphml in this folder (a build-map output folder?)", path)
    if not path.exists():
        raise MapError("no such map file or folder", path)
    check_regular(path, "map", MapError, MAX_JSON_BYTES)  # a FIFO or device is refused unopened
    doc = map_doc_from_graphml(path) if path.suffix.lower() == ".graphml" else read_map_json(path)
    check_map_doc(doc, path)
    folder = path.parent if any((path.parent / d).is_dir() for d in ("panoramas", "visits")) else None
    return LoadedMap(doc, path, folder)


def read_truth_yaml(path: Path) -> Any:
    """truth.yaml parsed: a regular file (a FIFO or device is refused unopened) of bounded size."""
    text = read_regular_text(path, "truth", TruthError, MAX_TRUTH_BYTES)
    return parse_yaml(text, path, TruthError, TRUTH_TEXT_KEYS)


def load_truth(path: str | Path, layout: Layout, n_visits: int) -> Truth:
    """Read truth.yaml (contract section 3) and check it against the layout and the map.

    Node ids folded away by the layout (``layout.folded``) are read as the node they were
    folded into.

    Raises
    ------
    TruthError
        Unreadable, another format, no visit list, unknown layout nodes (named), or a visit
        count other than the map's.
    """
    path = Path(path)
    data = read_truth_yaml(path)
    if not isinstance(data, dict):
        raise TruthError("truth must be a mapping with 'visits'", path)
    if data.get("format", TRUTH_FORMAT) != TRUTH_FORMAT:
        raise TruthError(f"format must be '{TRUTH_FORMAT}', got {data.get('format')!r}", path)
    raw = data.get("visits")
    if not isinstance(raw, list) or not raw:
        raise TruthError("'visits' must be a non-empty list of layout node ids", path)
    visits = tuple(layout.folded.get(str(v), str(v)) for v in raw)
    unknown = sorted({v for v in visits if not layout.has_node(v)})
    if unknown:
        shown = ", ".join(unknown[:8]) + (f" (and {len(unknown) - 8} more)" if len(unknown) > 8 else "")
        raise TruthError(f"visits name nodes the layout does not have: {shown}", path)
    if len(visits) != n_visits:
        raise TruthError(f"{len(visits)} visits in the truth but {n_visits} in the map", path)
    records = data.get("visit_truth")
    names, note = _visit_names(records, len(visits))
    return Truth(visits, _driven(records, layout), path, names, note)


def _visit_names(records: Any, count: int) -> tuple[tuple[str, ...] | None, str | None]:
    """The ``visit`` name of each of a simulator's ``count`` per-visit records, and why they
    cannot pair truth with the map's visits by name (None where they can, or name none)."""
    if not isinstance(records, list) or not any(isinstance(r, dict) and "visit" in r for r in records):
        return None, None  # no names (the contract's truth): pairing by position, nothing to say
    names = [r.get("visit") if isinstance(r, dict) else None for r in records]
    why = None
    if len(records) != count:
        why = f"{len(records)} visit_truth records for {count} visits"
    elif (k := next((k for k, n in enumerate(names) if not isinstance(n, str)), None)) is not None:
        why = f"visit_truth[{k}] names no visit"
    elif len(set(names)) != count:
        twice = next(n for k, n in enumerate(names) if n in names[:k])
        why = f"visit_truth names visit {twice!r} twice"
    if why:
        note = f"the truth's visit names cannot pair it with the map's visits ({why})"
        return None, f"{note}: truth was paired by position"
    return tuple(names), None  # type: ignore[arg-type]


def _driven(records: Any, layout: Layout) -> tuple[str, ...] | None:
    """Pipes named by a simulator's per-visit ``arrive_via``/``leave_via``, or None."""
    if not isinstance(records, list):
        return None
    pipes = []
    for record in records:
        if not isinstance(record, dict):
            return None
        for key in ("arrive_via", "leave_via"):
            pipe = record.get(key)
            if pipe is not None:
                if str(pipe) not in {p.id for p in layout.pipes}:
                    return None  # a pipe folded away or unknown: fall back to the covered nodes
                pipes.append(str(pipe))
    return tuple(sorted(set(pipes)))


def map_geometry(doc: dict[str, Any]) -> MapGeometry:
    """The registration's view of a map: positions, exits, pipes (indices into ``doc['nodes']``).

    Positions are trusted only when ``doc['metric']`` is true (default true) and every node has them.
    """
    nodes = doc["nodes"]
    index = {n["id"]: k for k, n in enumerate(nodes)}
    has_xy = all(n.get("x") is not None and n.get("y") is not None for n in nodes)
    xy = np.array([[float(n["x"]), float(n["y"])] if has_xy else [0.0, 0.0] for n in nodes], dtype=np.float64)
    edges = tuple(
        (
            index[e["source"]],
            index[e["target"]],
            e.get("length_m"),
            e.get("heading_source_deg"),
            e.get("heading_target_deg"),
        )
        for e in doc["edges"]
    )
    first = doc["visits"][0]["node"] if doc["visits"] else None
    return MapGeometry(
        tuple(index),
        xy.reshape(-1, 2),
        tuple(np.array(n["exits_deg"], dtype=np.float64) for n in nodes),
        edges,
        bool(doc.get("metric", True)) and has_xy,
        index.get(first),
    )


def layout_geometry(layout: Layout) -> LayoutGeometry:
    """The registration's view of a layout: centred positions, exits, pipe counts between nodes."""
    ids = tuple(n.id for n in layout.nodes)
    index = {node_id: k for k, node_id in enumerate(ids)}
    xy = np.array([[n.x, n.y] for n in layout.nodes], dtype=np.float64)
    centroid = xy.mean(axis=0)
    pairs: dict[tuple[int, int], int] = {}
    for pipe in layout.pipes:
        key = tuple(sorted((index[pipe.source], index[pipe.target])))
        pairs[key] = pairs.get(key, 0) + 1  # type: ignore[index]
    lengths = sorted(p.length_m for p in layout.pipes)
    return LayoutGeometry(
        ids,
        xy - centroid,
        centroid,
        tuple(np.array(layout.exits_deg(i), dtype=np.float64) for i in ids),
        tuple(tuple(index[e.to] for e in layout.exits(i)) for i in ids),
        pairs,
        float(lengths[len(lengths) // 2]) if lengths else 1.0,
        index,
    )
