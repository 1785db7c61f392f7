"""Map files (contract section 4): map.json, map.graphml, map.geojson; writing and reading.

The ``*_text`` / ``*_dict`` functions are pure (a map in, text or plain data out); the ``write_*``
functions write through :mod:`pipetopo.io.atomic`; :func:`write_map` writes every map file of an
output folder so that a failure leaves no half-written map: all contents are produced in memory
first, and ``map.json``, the file that says a map is there, is renamed into place last.

GraphML has no list type: list attributes (exit headings, visit names, exit pipes) are JSON
strings, and attributes that are None are left out. :func:`read_graphml` undoes both.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import networkx as nx

from pipetopo.errors import MapError
from pipetopo.io.atomic import dumps_json, write_bytes, write_text
from pipetopo.io.json_read import loads_json
from pipetopo.io.outputs import OutputFolder
from pipetopo.mapping.topomap import MAP_FORMAT, MapEdge, MapExit, TopoMap
from pipetopo.schemas.files import shown_number

LIST_NODE_ATTRIBUTES = ("exits_deg", "exit_pipes", "visits", "exits", "uncounted_exits")
NODE_KEYS = ("id", "kind", "exits_deg", "x", "y", "visits")
EDGE_KEYS = (
    "id",
    "source",
    "target",
    "label",
    "length_m",
    "heading_source_deg",
    "heading_target_deg",
    "traversals",
)
VISIT_KEYS = ("visit", "node", "decision", "similarity", "heading_deg", "exits_deg")
DIGITS = 6


def _round(value: float | None) -> float | None:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None
    return round(float(value), DIGITS)


def _plain(value: Any) -> Any:
    """Evidence values made JSON-safe and rounded (NaN and inf become None)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float):
        return _round(value)
    return value


def exit_records(exits: Sequence[MapExit]) -> list[dict[str, Any]]:
    """A node's exits as map.json gives them (contract section 4; ``seen`` is an extra key)."""
    return [
        {
            "heading_deg": _round(e.heading_deg),
            "pipe": e.pipe,
            "confidence": _round(e.confidence),
            "driven": bool(e.driven),
            "seen": e.seen,
        }
        for e in exits
    ]


def edge_record(e: MapEdge) -> dict[str, Any]:
    """A pipe of the map under contract section 4's keys (map.json ``edges``, GeoJSON properties)."""
    return {
        "id": e.id,
        "source": e.source,
        "target": e.target,
        "label": e.label,
        "length_m": _round(e.length_m),
        "heading_source_deg": _round(e.heading_source_deg),
        "heading_target_deg": _round(e.heading_target_deg),
        "traversals": e.traversals,
    }


def unexplored_records(topomap: TopoMap) -> list[dict[str, Any]]:
    """map.json ``unexplored_exits``: exits detected confidently but never driven, in node then
    heading order."""
    return [
        {"node": node, "heading_deg": _round(heading), "confidence": _round(confidence)}
        for node, heading, confidence in topomap.unexplored_exits
    ]


def map_to_dict(topomap: TopoMap, config: dict[str, Any]) -> dict[str, Any]:
    """The content of map.json.

    Parameters
    ----------
    topomap
        The map.
    config
        The full configuration as plain data (:func:`pipetopo.config.config_to_dict`).
    """
    return {
        "format": MAP_FORMAT,
        "mission": topomap.mission,
        "method": topomap.method,
        "metric": topomap.metric,
        "frame": "mission: x along the robot's heading at the mission start, metres, headings in "
        "degrees counter-clockwise",
        "config": config,
        "nodes": [
            {
                "id": n.id,
                "kind": n.kind,
                "exits_deg": [_round(h) for h in n.exits_deg],
                "x": _round(n.x),
                "y": _round(n.y),
                "visits": list(n.visits),
                "exits": exit_records(n.exits),
                # Detections that do not count as exits (wall marks): kept so a reader can see why.
                **({"uncounted_exits": exit_records(n.uncounted_exits)} if n.uncounted_exits else {}),
            }
            for n in topomap.nodes
        ],
        "edges": [edge_record(e) for e in topomap.edges],
        "visits": [
            {
                "visit": v.visit,
                "node": v.node,
                "decision": v.decision,
                "similarity": _round(v.similarity),
                "heading_deg": _round(v.heading_deg),
                "exits_deg": [_round(h) for h in v.exits_deg],
                "drift_deg": _round(topomap.drift_deg[k]) if k < len(topomap.drift_deg) else None,
                "evidence": _plain(v.evidence),
                # Only where the burst is not fully trusted: maps of good missions stay unchanged.
                **(
                    {"weight": _round(v.weight), "closes_circle": v.closes_circle}
                    if v.weight != 1.0 or not v.closes_circle
                    else {}
                ),
            }
            for k, v in enumerate(topomap.visits)
        ],
        "unexplored_exits": unexplored_records(topomap),
        "embedding_rms_m": _round(topomap.embedding_rms_m),
        "warnings": list(topomap.warnings),
    }


def graphml_text(topomap: TopoMap) -> str:
    """map.graphml: the map as GraphML (list attributes as JSON strings, None left out)."""
    graph = nx.MultiGraph()
    graph.graph.update(
        {
            "format": MAP_FORMAT,
            "mission": topomap.mission,
            "method": topomap.method,
            "unexplored_exits": json.dumps(unexplored_records(topomap)),
        }
    )
    for n in topomap.nodes:
        graph.add_node(
            n.id,
            kind=n.kind,
            x=_round(n.x),
            y=_round(n.y),
            exits_deg=json.dumps([_round(h) for h in n.exits_deg]),
            exit_pipes=json.dumps([e.pipe for e in n.exits]),
            visits=json.dumps(list(n.visits)),
            exits=json.dumps(exit_records(n.exits)),
            uncounted_exits=json.dumps(exit_records(n.uncounted_exits)),
        )
    for e in topomap.edges:
        attributes: dict[str, Any] = {
            "id": e.id,
            "source": e.source,
            "target": e.target,
            "label": e.label,
            "heading_source_deg": _round(e.heading_source_deg),
            "heading_target_deg": _round(e.heading_target_deg),
            "traversals": e.traversals,
        }
        if e.length_m is not None:
            attributes["length_m"] = _round(e.length_m)
        graph.add_edge(e.source, e.target, key=e.id, **attributes)
    buffer = io.BytesIO()
    nx.write_graphml(graph, buffer, encoding="utf-8", prettyprint=True, named_key_ids=True)
    return buffer.getvalue().decode("utf-8")


# map.geojson says its frame in the file (a foreign member, RFC 7946 section 6.1): GIS tools
# take a GeoJSON without one for WGS84 lon/lat, which these coordinates are not.
MISSION_FRAME = {
    "name": "mission",
    "units": "m",
    "geographic": False,
    "description": "x, y in metres of the mission frame (x along the robot's heading at the mission "
    "start, headings counter-clockwise), not WGS84 longitude/latitude; for GIS use "
    "map.survey.geojson or map.survey.wgs84.geojson written by `pipetopo evaluate`",
}


def geojson_dict(topomap: TopoMap) -> dict[str, Any]:
    """map.geojson: nodes as Points, pipes as straight LineStrings, metres of the mission frame."""
    position = {n.id: [_round(n.x), _round(n.y)] for n in topomap.nodes}
    features: list[dict[str, Any]] = []
    for n in topomap.nodes:
        features.append(
            {
                "type": "Feature",
                "id": n.id,
                "geometry": {"type": "Point", "coordinates": position[n.id]},
                "properties": {
                    "id": n.id,
                    "kind": n.kind,
                    "exits_deg": [_round(h) for h in n.exits_deg],
                    "exit_pipes": [e.pipe for e in n.exits],
                    "visits": list(n.visits),
                    "exits": exit_records(n.exits),
                    "uncounted_exits": exit_records(n.uncounted_exits),
                },
            }
        )
    for e in topomap.edges:
        features.append(
            {
                "type": "Feature",
                "id": e.id,
                "geometry": {"type": "LineString", "coordinates": [position[e.source], position[e.target]]},
                # from/to as a layout GeoJSON names a pipe's ends, beside the map's source/target.
                "properties": {"id": e.id, "from": e.source, "to": e.target, **edge_record(e)},
            }
        )
    return {
        "type": "FeatureCollection",
        "name": topomap.mission or "map",
        "frame": MISSION_FRAME,
        "unexplored_exits": unexplored_records(topomap),
        "features": features,
    }


def write_map(
    out: OutputFolder,
    topomap: TopoMap,
    config: dict[str, Any],
    png: bytes | None = None,
    svg: bytes | None = None,
) -> None:
    """Write map.graphml, map.geojson, map.png and map.svg (if given) and map.json, each atomically.

    Every content is made before anything is written, and map.json goes last, so a failure
    leaves either the previous map or the whole new one (up to the files renamed before it).
    """
    contents = [
        (out.map_graphml, graphml_text(topomap).encode("utf-8")),
        (out.map_geojson, dumps_json(geojson_dict(topomap)).encode("utf-8")),
    ]
    if png is not None:
        contents.append((out.map_png, png))
    if svg is not None:
        contents.append((out.map_svg, svg))
    json_text = dumps_json(map_to_dict(topomap, config))
    for path, data in contents:
        write_bytes(path, data)
    write_text(out.map_json, json_text)


def read_graphml(path: str | Path) -> nx.MultiGraph:
    """Read a map.graphml back into a MultiGraph, list attributes decoded from JSON.

    Raises
    ------
    MapError
        If the file cannot be read or parsed, or a list attribute is not valid JSON.
    """
    path = Path(path)
    try:
        graph = nx.read_graphml(path, force_multigraph=True)
    except (OSError, nx.NetworkXError, SyntaxError, ValueError) as err:
        raise MapError(f"cannot read GraphML: {err}", path) from err
    if not isinstance(graph, nx.MultiGraph) or graph.is_directed():
        graph = nx.MultiGraph(graph)
    for node, data in graph.nodes(data=True):
        for key in LIST_NODE_ATTRIBUTES:
            if key in data and isinstance(data[key], str):
                try:
                    data[key] = loads_json(data[key], path, MapError)
                except MapError as err:
                    raise MapError(f"node {node}: attribute '{key}': {err.message}", path) from err
    return graph


def read_map_json(path: str | Path) -> dict[str, Any]:
    """Read and check a map.json (contract section 4).

    Raises
    ------
    MapError
        If it is missing, not JSON, of another format, or lacks a required key.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise MapError(f"cannot read map: {err}", path) from err
    data = loads_json(text, path, MapError)
    if not isinstance(data, dict):
        raise MapError("a map must be a JSON object", path)
    if data.get("format") != MAP_FORMAT:
        raise MapError(f"format must be '{MAP_FORMAT}', got {data.get('format')!r}", path)
    for key in ("mission", "config", "nodes", "edges", "visits"):
        if key not in data:
            raise MapError(f"missing key '{key}'", path)
    for what, keys in (("nodes", NODE_KEYS), ("edges", EDGE_KEYS), ("visits", VISIT_KEYS)):
        if not isinstance(data[what], list):
            raise MapError(f"'{what}' must be a list", path)
        for k, item in enumerate(data[what]):
            if not isinstance(item, dict):
                raise MapError(f"{what}[{k}] must be an object", path)
            missing = [key for key in keys if key not in item]
            if missing:
                raise MapError(f"{what}[{k}] lacks '{missing[0]}'", path)
    node_ids = {n["id"] for n in data["nodes"]}
    for edge in data["edges"]:
        for end in ("source", "target"):
            if edge[end] not in node_ids:
                raise MapError(f"edge {edge['id']} names unknown node {edge[end]!r}", path)
    return data


def _graphml_number(value: Any, what: str, path: Path) -> float | None:
    """A GraphML attribute (a double, a long, or text) as a finite float, or None when absent."""
    if value is None:
        return None
    try:
        number = float(value)
    except OverflowError:  # a long beyond a double
        number = math.inf
    except (TypeError, ValueError) as err:
        raise MapError(f"{what} must be a number, got {value!r}", path) from err
    if not math.isfinite(number):
        raise MapError(
            f"{what}: {shown_number(value)} is not a finite number, as a map's positions, lengths "
            "and headings are (GraphML takes NaN and INF for doubles); leave it out where not known",
            path,
        )
    return number


def map_doc_from_graphml(path: str | Path) -> dict[str, Any]:
    """A map.graphml as a plain dict in map.json's shape (contract section 4).

    GraphML holds the graph but not the per-visit records: the visits are rebuilt from the
    nodes' visit lists in name order (visit folders sort in time order, contract section 1a),
    each node's first visit ``new`` and the rest ``known``, without similarity, heading or
    exits. ``metric`` is taken to be true (GraphML does not say).

    Raises
    ------
    MapError
        If the file cannot be read, or a node or edge lacks what a map needs.
    """
    path = Path(path)
    graph = read_graphml(path)
    nodes, owner = [], {}
    for node_id, data in graph.nodes(data=True):
        exits = data.get("exits_deg", [])
        visits = data.get("visits", [])
        if not isinstance(exits, list) or not isinstance(visits, list):
            raise MapError(f"node {node_id}: exits_deg and visits must be JSON lists", path)
        nodes.append(
            {
                "id": str(node_id),
                "kind": str(data.get("kind", "junction")),
                "exits_deg": [_graphml_number(h, f"node {node_id} exits_deg", path) for h in exits],
                "x": _graphml_number(data.get("x"), f"node {node_id} x", path),
                "y": _graphml_number(data.get("y"), f"node {node_id} y", path),
                "visits": [str(v) for v in visits],
                # Maps before issue 16 have no exit records in GraphML: leave the key out then.
                **({"exits": data["exits"]} if isinstance(data.get("exits"), list) else {}),
            }
        )
        for visit in visits:
            owner[str(visit)] = str(node_id)
    edges = []
    for source, target, key, data in graph.edges(keys=True, data=True):
        # The edge's own source/target say the direction first driven; the graph's may be swapped.
        first = str(data.get("source", source))
        other = str(data.get("target", target if first == str(source) else source))
        number = {
            k: _graphml_number(data.get(k), f"edge {key} {k}", path)
            for k in ("length_m", "heading_source_deg", "heading_target_deg")
        }
        edges.append(
            {
                "id": str(data.get("id", key)),
                "source": first,
                "target": other,
                "label": data.get("label"),
                **number,
                "traversals": data.get("traversals", 1),
            }
        )
    seen: set[str] = set()
    visits = []
    for visit in sorted(owner):
        node = owner[visit]
        visits.append(
            {
                "visit": visit,
                "node": node,
                "decision": "known" if node in seen else "new",
                "similarity": None,
                "heading_deg": None,
                "exits_deg": [],
            }
        )
        seen.add(node)
    doc = {
        "format": MAP_FORMAT,
        "mission": str(graph.graph.get("mission", path.parent.name)),
        "method": graph.graph.get("method"),
        "metric": True,
        "nodes": nodes,
        "edges": edges,
        "visits": visits,
    }
    unexplored = graph.graph.get("unexplored_exits")
    if isinstance(unexplored, str):
        try:
            doc["unexplored_exits"] = loads_json(unexplored, path, MapError)
        except MapError as err:
            raise MapError(f"graph attribute 'unexplored_exits': {err.message}", path) from err
    return doc
