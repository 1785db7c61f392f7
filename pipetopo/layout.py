"""The surveyed layout of a pipe network (contract section 2): nodes, pipes and their exits.

A layout is a multigraph: two nodes may be joined by several pipes (EPANET networks have
parallel mains), and a pipe may be curved, in which case its direction leaving each end and its
length are given explicitly. Positions are metres in any fixed frame (the "world" frame);
headings are degrees, counter-clockwise seen from above, in [0, 360).

:func:`parse_layout` builds a :class:`Layout` from already-read data (pure);
:func:`load_layout` reads ``layout.yaml`` or a GeoJSON FeatureCollection; :func:`dump_layout`
writes the YAML form back, so that a layout round-trips exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from pipetopo.config import check_keys, parse_yaml
from pipetopo.config.strict_yaml import shown
from pipetopo.errors import LayoutError
from pipetopo.io.json_read import BOM, loads_json
from pipetopo.layout_geo import layout_to_geojson, parse_geojson
from pipetopo.layout_model import (
    COINCIDENT_M,
    GEOJSON_SUFFIXES,
    LAYOUT_FORMAT,
    NODE_KEYS,
    NODE_KINDS,
    PIPE_KEYS,
    SAME_DIRECTION_DEG,
    Exit,
    Layout,
    Node,
    Pipe,
    direction_deg,
    fold_zero_length_pipes,
    make_layout,
    merge_zero_length_pipes,
    straight_pipe,
    wrap_deg,
)
from pipetopo.layout_records import build_layout, parse_node
from pipetopo.schemas.files import MAX_LAYOUT_BYTES, non_finite, read_regular_text

__all__ = [
    "COINCIDENT_M",
    "GEOJSON_SUFFIXES",
    "LAYOUT_FORMAT",
    "NODE_KEYS",
    "NODE_KINDS",
    "PIPE_KEYS",
    "SAME_DIRECTION_DEG",
    "Exit",
    "Layout",
    "Node",
    "Pipe",
    "direction_deg",
    "dump_layout",
    "fold_zero_length_pipes",
    "layout_to_dict",
    "layout_to_geojson",
    "load_layout",
    "make_layout",
    "merge_zero_length_pipes",
    "parse_geojson",
    "parse_layout",
    "straight_pipe",
    "wrap_deg",
]

# The layout's names (contract section 2): read as written, so that manhole ``0012`` stays
# "0012" (YAML 1.1 would read the octal number 10) and ``yes`` stays "yes", not True.
TEXT_KEYS = ("name", "nodes[].id", "pipes[].id", "pipes[].from", "pipes[].to")


def parse_layout(
    data: Any,
    source: str | Path | None = None,
    default_name: str = "layout",
    merge_zero_length: bool = False,
    crs: str | None = None,
) -> Layout:
    """Build a layout from parsed ``layout.yaml`` data (contract section 2).

    Parameters
    ----------
    data
        The mapping read from YAML (``format``, ``name``, ``nodes``, ``pipes``).
    source
        The file, for messages.
    default_name
        Name when the data give none.
    merge_zero_length
        Fold zero-length pipes between coincident nodes (EPANET pumps, valves) into one node
        (:func:`merge_zero_length_pipes`) instead of rejecting them.
    crs
        The projected CRS (``EPSG:NNNN``, metres) of the layout; a GeoJSON in lon/lat degrees
        is projected into it (:func:`parse_geojson`). Coordinates already in metres are kept.

    Raises
    ------
    LayoutError
        On a malformed record, or any inconsistency :func:`make_layout` rejects.
    """
    if not isinstance(data, dict):
        raise LayoutError("a layout must be a mapping with 'nodes' and 'pipes'", source)
    if data.get("type") == "FeatureCollection":
        return parse_geojson(data, source, default_name, merge_zero_length, crs)
    if "type" in data:  # a GeoJSON object, but not the FeatureCollection a layout is
        raise LayoutError(f"a GeoJSON layout must be a FeatureCollection, got type {data['type']!r}", source)
    check_keys(data, ("format", "name", "nodes", "pipes"), "the layout", LayoutError, source)
    fmt = data.get("format", LAYOUT_FORMAT)
    if fmt != LAYOUT_FORMAT:
        raise LayoutError(f"unsupported format {fmt!r}; this reader knows {LAYOUT_FORMAT!r}", source)
    raw_nodes, raw_pipes = data.get("nodes"), data.get("pipes")
    if not isinstance(raw_nodes, list) or not raw_nodes:
        raise LayoutError("'nodes' must be a non-empty list", source)
    if not isinstance(raw_pipes, list):
        raise LayoutError("'pipes' must be a list", source)
    nodes = [parse_node(r, i, source) for i, r in enumerate(raw_nodes)]
    name = data.get("name")  # text as written (TEXT_KEYS); null: as if not given
    if isinstance(name, bool) or not isinstance(name, (str, int, float, type(None))):
        raise LayoutError(f"the layout's 'name' must be text, got {shown(name)}", source)
    return build_layout(
        default_name if name is None else str(name), nodes, raw_pipes, source, merge_zero_length
    )


def load_layout(path: str | Path, merge_zero_length: bool = False, crs: str | None = None) -> Layout:
    """Read a surveyed layout: ``layout.yaml`` or a GeoJSON FeatureCollection.

    Parameters
    ----------
    path
        The file. GeoJSON is recognised by its content (``"type": "FeatureCollection"``),
        whatever the suffix.
    merge_zero_length
        Fold zero-length pipes between coincident nodes into one node instead of rejecting
        them (``epanet-ky4.yaml`` has a pump modelled so).
    crs
        Projected CRS to put a lon/lat GeoJSON into (see :func:`parse_layout`).

    Raises
    ------
    LayoutError
        If the file cannot be read or parsed (a FIFO or device is refused unopened, a file over
        ``MAX_LAYOUT_BYTES`` unread, NaN in JSON rejected), or the layout is inconsistent (the
        offending ids are named).
    """
    path = Path(path)
    text = read_regular_text(path, "layout", LayoutError, MAX_LAYOUT_BYTES)
    if path.suffix.lower() in GEOJSON_SUFFIXES or text.lstrip(BOM + " \t\r\n").startswith("{"):
        data = loads_json(text, path, LayoutError)
        found = non_finite(data)
        if found is not None:
            raise LayoutError(f"{found[0]}: {found[1]}", path)
    else:
        data = parse_yaml(text, path, LayoutError, TEXT_KEYS)
    return parse_layout(data, path, default_name=path.stem, merge_zero_length=merge_zero_length, crs=crs)


def layout_to_dict(layout: Layout) -> dict[str, Any]:
    """The YAML-ready mapping of a layout (contract section 2), every field explicit."""
    return {
        "format": LAYOUT_FORMAT,
        "name": layout.name,
        "nodes": [{"id": n.id, "x": n.x, "y": n.y, "kind": n.kind} for n in layout.nodes],
        "pipes": [p.record() for p in layout.pipes],
    }


def dump_layout(layout: Layout) -> str:
    """The layout as ``layout.yaml`` text; :func:`load_layout` reads it back exactly."""
    return yaml.safe_dump(layout_to_dict(layout), sort_keys=False, allow_unicode=True, width=100)
