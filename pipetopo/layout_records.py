"""Layout records (a node's, a pipe's mapping, as ``layout.yaml`` and GeoJSON give them) into
a checked :class:`pipetopo.layout_model.Layout`, every problem one ``LayoutError`` naming the ids.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

from pipetopo.angles import wrap360 as wrap_deg
from pipetopo.config import check_keys
from pipetopo.config.strict_yaml import shown
from pipetopo.errors import LayoutError
from pipetopo.layout_model import (
    NODE_KEYS,
    PIPE_KEYS,
    Layout,
    Node,
    Pipe,
    direction_deg,
    fold_zero_length_pipes,
    id_listing,
    make_layout,
)
from pipetopo.schemas.files import finite_number, shown_number


def text_id(value: Any, what: str, source: str | Path | None) -> str:
    """An id (node, pipe, pipe end) as text: YAML's are read as written (layout.TEXT_KEYS), a
    JSON integer is its digits; anything else (null, a boolean, a list) is refused."""
    if isinstance(value, bool) or not isinstance(value, (str, int)) or str(value).strip() == "":
        raise LayoutError(f"{what} must be a non-empty name (text), got {shown(value)}", source)
    return str(value)


def optional_float(record: dict[str, Any], key: str, what: str, source: str | Path | None) -> float | None:
    """``record[key]`` as a finite float, or None when absent or null."""
    value = record.get(key)
    if value is None:
        return None
    if not finite_number(value):
        raise LayoutError(f"{what}: '{key}' must be a finite number, got {shown_number(value)}", source)
    return float(value)


def parse_node(record: Any, index: int, source: str | Path | None) -> Node:
    if not isinstance(record, dict):
        raise LayoutError(f"node #{index + 1} must be a mapping, got {record!r}", source)
    if "id" not in record:
        raise LayoutError(f"node #{index + 1} has no 'id'", source)
    node_id = text_id(record["id"], f"node #{index + 1} id", source)
    check_keys(record, NODE_KEYS, f"node {node_id}", LayoutError, source)
    coordinates = []
    for key in ("x", "y"):
        value = optional_float(record, key, f"node {node_id}", source)
        if value is None:
            raise LayoutError(f"node {node_id} has no '{key}'", source)
        coordinates.append(value)
    kind = record.get("kind", "junction")
    if not isinstance(kind, str):
        raise LayoutError(f"node {node_id}: 'kind' must be text, got {kind!r}", source)
    return Node(node_id, coordinates[0], coordinates[1], kind)


def parse_pipe(record: Any, index: int, nodes: dict[str, Node], source: str | Path | None) -> Pipe:
    if not isinstance(record, dict):
        raise LayoutError(f"pipe #{index + 1} must be a mapping, got {record!r}", source)
    if "id" not in record:
        raise LayoutError(f"pipe #{index + 1} has no 'id'", source)
    pipe_id = text_id(record["id"], f"pipe #{index + 1} id", source)
    check_keys(record, PIPE_KEYS, f"pipe {pipe_id}", LayoutError, source)
    ends = []
    for key in ("from", "to"):
        if record.get(key) is None:
            raise LayoutError(f"pipe {pipe_id} has a dangling end: no '{key}' node", source)
        ends.append(text_id(record[key], f"pipe {pipe_id} '{key}'", source))
    a_id, b_id = ends
    for end in ends:
        if end not in nodes:
            raise LayoutError(f"pipes to unknown nodes: {pipe_id} -> {end}", source)
    a, b = nodes[a_id], nodes[b_id]
    diameter = optional_float(record, "diameter_m", f"pipe {pipe_id}", source)
    if diameter is None:
        raise LayoutError(f"pipe {pipe_id} has no 'diameter_m'", source)
    straight = math.hypot(b.x - a.x, b.y - a.y)
    length = optional_float(record, "length_m", f"pipe {pipe_id}", source)
    heading_from = optional_float(record, "heading_from_deg", f"pipe {pipe_id}", source)
    heading_to = optional_float(record, "heading_to_deg", f"pipe {pipe_id}", source)
    if (heading_from is None or heading_to is None) and straight == 0.0 and a_id != b_id and length:
        raise LayoutError(
            f"pipe {pipe_id}: its ends {a_id} and {b_id} coincide, so it needs heading_from_deg "
            "and heading_to_deg",
            source,
        )
    line = direction_deg(b.x - a.x, b.y - a.y)
    return Pipe(
        id=pipe_id,
        source=a_id,
        target=b_id,
        diameter_m=diameter,
        length_m=straight if length is None else length,
        heading_source_deg=line if heading_from is None else wrap_deg(heading_from),
        heading_target_deg=wrap_deg(line + 180.0) if heading_to is None else wrap_deg(heading_to),
    )


def build_layout(
    name: str,
    nodes: list[Node],
    raw_pipes: list[Any],
    source: str | Path | None,
    merge_zero_length: bool = False,
) -> Layout:
    duplicates = sorted(i for i, count in Counter(n.id for n in nodes).items() if count > 1)
    if duplicates:
        raise LayoutError(f"duplicate node ids: {id_listing(duplicates)}", source)
    index = {n.id: n for n in nodes}
    pipe_ids = [
        str(r["id"]) for r in raw_pipes if isinstance(r, dict) and isinstance(r.get("id"), (str, int))
    ]
    duplicates = sorted(i for i, count in Counter(pipe_ids).items() if count > 1)
    if duplicates:
        raise LayoutError(f"duplicate pipe ids: {id_listing(duplicates)}", source)
    dangling = [
        str(r.get("id", f"#{i + 1}"))
        for i, r in enumerate(raw_pipes)
        if isinstance(r, dict) and (r.get("from") is None or r.get("to") is None)
    ]
    if dangling:
        raise LayoutError(
            f"pipes with a dangling end (no 'from' or 'to' node): {id_listing(dangling)}", source
        )
    unknown = [
        f"{r['id']} -> {r[key]}"
        for r in raw_pipes
        if isinstance(r, dict) and "id" in r
        for key in ("from", "to")
        if str(r[key]) not in index
    ]
    if unknown:
        raise LayoutError(f"pipes to unknown nodes: {id_listing(unknown)}", source)
    pipes = [parse_pipe(r, i, index, source) for i, r in enumerate(raw_pipes)]
    folded: dict[str, str] = {}
    if merge_zero_length:
        before = pipes
        nodes, pipes, folded = fold_zero_length_pipes(nodes, pipes)
        _check_folded_ends(nodes, before, pipes, folded, source)
    return make_layout(name, nodes, pipes, source, folded)


def _check_folded_ends(
    nodes: list[Node],
    before: list[Pipe],
    after: list[Pipe],
    folded: dict[str, str],
    source: str | Path | None,
) -> None:
    """Name the zero-length pipes that left a node without any pipe once folded (else make_layout
    would only say "nodes without any pipe", of a node that had one in the file)."""
    used = {end for p in after for end in (p.source, p.target)}
    lonely = [n.id for n in nodes if n.id not in used and n.id in folded.values()]
    if lonely:
        gone = {p.id for p in before} - {p.id for p in after}
        pipes = [
            f"{p.id} ({p.source}-{p.target})"
            for p in before
            if p.id in gone and folded.get(p.source, p.source) in lonely
        ]
        raise LayoutError(
            f"node {id_listing(lonely)}: its only pipes are of zero length between coincident nodes "
            f"({id_listing(pipes)}), folded into one node; a layout needs a pipe of positive length "
            "at every node",
            source,
        )
