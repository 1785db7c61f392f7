"""GeoJSON layouts (contract section 2) and the one check of a survey's projected CRS.

:func:`parse_geojson` reads a FeatureCollection (metres, or lon/lat degrees projected into
``--crs``); :func:`layout_to_geojson` writes one. :func:`projected_crs` is the only place a CRS
is parsed and checked (projected, metre axes, an authority code the GIS files can name) and
:func:`check_crs_fits` the only check that a layout lies where that CRS is valid; the layout
reader and the evaluation's GIS files both use them. pyproj is the optional ``pipetopo[gis]``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pipetopo.errors import LayoutError
from pipetopo.layout_model import PIPE_KEYS, Layout, Node, direction_deg
from pipetopo.layout_records import build_layout, text_id
from pipetopo.schemas.files import finite_number, shown_number

GIS_HINT = "pip install 'pipetopo[gis]'"
# Beyond its area of use a CRS is still defined, but a zone is commonly used a little past its
# edges: allow this much (deg) before calling the layout out of area.
AREA_MARGIN_DEG = 1.0
# Largest scale error of the projection at the layout (fraction): UTM is 4e-4 at most in-zone;
# Web Mercator at 51 N is 0.59, which would make every length 59 % too long.
MAX_SCALE_ERROR = 0.01


def _pyproj(source: str | Path | None) -> Any:
    try:
        import pyproj
    except ImportError as err:
        raise LayoutError(f"--crs needs pyproj: {GIS_HINT}", source) from err
    return pyproj


def projected_crs(crs: str, source: str | Path | None = None) -> tuple[Any, str]:
    """The pyproj CRS ``crs`` names and its authority name (``"EPSG:32630"``).

    PROJ strings and WKT are accepted where they match an authority code (GIS files name their
    CRS by it: a GeoJSON ``crs`` member cannot carry a PROJ string).

    Raises
    ------
    LayoutError
        pyproj missing, an unknown CRS, one not projected in metres, or one no code matches.
    """
    pyproj = _pyproj(source)
    try:
        parsed = pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as err:
        raise LayoutError(f"--crs {crs}: unknown CRS ({err})", source) from err
    units = {axis.unit_name for axis in parsed.axis_info}
    if not parsed.is_projected or units - {"metre"}:
        raise LayoutError(
            f"--crs {crs} is not a projected CRS in metres ({parsed.name}); name the survey's "
            "projected CRS, e.g. a UTM zone or EPSG:27700",
            source,
        )
    authority = parsed.to_authority(min_confidence=70)
    if authority is None:
        raise LayoutError(
            f"--crs {crs}: no EPSG (or other authority) code matches it; give the code, "
            "e.g. EPSG:32630, so that the GIS files can name it",
            source,
        )
    name = ":".join(authority)
    return pyproj.CRS.from_user_input(name), name


def check_crs_fits(
    crs: Any, name: str, points: Sequence[tuple[float, float]], source: str | Path | None = None
) -> None:
    """Reject a layout (projected metres ``points``) lying outside ``crs``'s area of use, or where
    the projection's scale is off by more than :data:`MAX_SCALE_ERROR` (Web Mercator)."""
    pyproj = _pyproj(source)
    to_lonlat = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lonlat = [to_lonlat.transform(x, y) for x, y in points]
    if not all(math.isfinite(v) for p in lonlat for v in p):
        raise LayoutError(
            f"--crs {name}: the layout's coordinates are not valid {name} positions (a local "
            "site grid? then give no --crs)",
            source,
        )
    area = crs.area_of_use
    if area is not None:
        west, south, east, north = area.bounds
        m = AREA_MARGIN_DEG
        outside = [p for p in lonlat if not (west - m <= p[0] <= east + m and south - m <= p[1] <= north + m)]
        if outside:
            lon, lat = outside[0]
            raise LayoutError(
                f"--crs {name}: the layout lies outside its area of use (lon "
                f"{west:g}..{east:g}, lat {south:g}..{north:g}; a node at lon {lon:.4f}, "
                f"lat {lat:.4f}): the wrong CRS, or a local grid that needs no --crs",
                source,
            )
    lon = sum(p[0] for p in lonlat) / len(lonlat)
    lat = sum(p[1] for p in lonlat) / len(lonlat)
    factors = pyproj.Proj(crs).get_factors(lon, lat)
    scale = max(abs(factors.meridional_scale - 1.0), abs(factors.parallel_scale - 1.0))
    if not math.isfinite(scale) or scale > MAX_SCALE_ERROR:
        raise LayoutError(
            f"--crs {name} scales distances by {1 + scale:.3f} at the layout (lon {lon:.4f}, "
            f"lat {lat:.4f}): not a survey CRS here; name the local projected CRS",
            source,
        )


def _projector(crs: str, source: str | Path | None) -> Any:
    """A function (lon, lat) -> (x, y) metres of the projected ``crs`` (:func:`projected_crs`)."""
    pyproj = _pyproj(source)
    target, _ = projected_crs(crs, source)
    transformer = pyproj.Transformer.from_crs("EPSG:4326", target, always_xy=True)
    return lambda lon, lat: tuple(float(v) for v in transformer.transform(lon, lat))


def _polyline_length(points: list[tuple[float, float]]) -> float:
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(points))


def _xy(value: Any, what: str, source: str | Path | None) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) < 2 or not all(finite_number(v) for v in value[:2]):
        listed = isinstance(value, list | tuple)
        shown = f"[{', '.join(shown_number(v) for v in value)}]" if listed else repr(value)
        raise LayoutError(f"{what}: coordinates must be [x, y], finite numbers, got {shown}", source)
    return float(value[0]), float(value[1])


def _declared_crs(data: dict[str, Any]) -> str | None:
    """The name in a GeoJSON's (pre-RFC 7946) ``crs`` member, or None."""
    member = data.get("crs")
    if isinstance(member, dict) and isinstance(member.get("properties"), dict):
        name = member["properties"].get("name")
        return str(name) if name is not None else None
    return None


def _looks_lonlat(
    data: dict[str, Any],
    points: list[tuple[float, float]],
    raw_pipes: list[dict[str, Any]],
    lines: dict[int, list[tuple[float, float]]],
) -> bool:
    """Whether a FeatureCollection's coordinates are lon/lat degrees rather than metres.

    A declared ``crs`` decides (CRS84 / EPSG:4326 are degrees). Without one: every coordinate
    within lon/lat bounds and pipes shorter, in file units, than their own diameters (a network
    of 2 cm pipes 15 cm wide is not metres; in degrees it is a 2 km network).
    """
    declared = _declared_crs(data)
    if declared is not None:
        return declared.upper().replace("::", ":").endswith(("CRS84", "EPSG:4326", "EPSG:4258"))
    if not points or not all(-180.0 <= x <= 180.0 and -90.0 <= y <= 90.0 for x, y in points):
        return False
    spans = sorted(math.hypot(p[-1][0] - p[0][0], p[-1][1] - p[0][1]) for p in lines.values())
    diameters = sorted(
        float(d)
        for d in (r.get("diameter_m") for r in raw_pipes)
        if isinstance(d, (int, float)) and not isinstance(d, bool)
    )
    if not spans:
        return False
    return spans[len(spans) // 2] < (diameters[len(diameters) // 2] if diameters else 0.1)


def parse_geojson(
    data: dict[str, Any],
    source: str | Path | None = None,
    default_name: str = "layout",
    merge_zero_length: bool = False,
    crs: str | None = None,
) -> Layout:
    """Build a layout from a GeoJSON FeatureCollection (contract section 2).

    Point features are nodes (``id`` from the feature's ``id`` member or property, ``kind``
    property); LineString features are pipes (``from``, ``to``, ``diameter_m`` properties and
    optionally ``length_m``, ``heading_from_deg``, ``heading_to_deg``). A LineString of more
    than two points is a curved pipe: its length and end headings default to the polyline's.
    Coordinates are metres in a projected frame, or lon/lat degrees (RFC 7946, recognised by
    :func:`_looks_lonlat`), which are projected into ``crs`` and rejected without one.
    """
    features = data.get("features")
    if not isinstance(features, list):
        raise LayoutError("a GeoJSON FeatureCollection needs a 'features' list", source)
    nodes: list[Node] = []
    raw_pipes: list[dict[str, Any]] = []
    lines: dict[int, list[tuple[float, float]]] = {}
    for i, feature in enumerate(features):
        if not isinstance(feature, dict) or not isinstance(feature.get("geometry"), dict):
            raise LayoutError(f"feature #{i + 1} has no geometry", source)
        geometry = feature["geometry"]
        properties = feature.get("properties") or {}
        if not isinstance(properties, dict):
            raise LayoutError(f"feature #{i + 1}: 'properties' must be a mapping", source)
        feature_id = properties.get("id", feature.get("id"))
        kind = geometry.get("type")
        if kind == "Point":
            if feature_id is None:
                raise LayoutError(f"Point feature #{i + 1} has no 'id'", source)
            node_id = text_id(feature_id, f"Point feature #{i + 1} id", source)
            x, y = _xy(geometry.get("coordinates"), f"node {node_id}", source)
            node_kind = properties.get("kind", "junction")
            if not isinstance(node_kind, str):
                raise LayoutError(f"node {node_id}: 'kind' must be text, got {node_kind!r}", source)
            nodes.append(Node(node_id, x, y, node_kind))
        elif kind == "LineString":
            if feature_id is None:
                # The contract's pipes need only from and to: named by their place in the file.
                feature_id = f"#{i + 1}"
            coordinates = geometry.get("coordinates")
            if not isinstance(coordinates, list) or len(coordinates) < 2:
                raise LayoutError(f"pipe {feature_id}: a LineString needs two or more points", source)
            record = {k: properties[k] for k in PIPE_KEYS if k in properties}
            record["id"] = feature_id
            lines[len(raw_pipes)] = [_xy(c, f"pipe {feature_id}", source) for c in coordinates]
            raw_pipes.append(record)
        elif kind == "MultiLineString":
            # The contract's pipes are LineStrings; QGIS exports lines as multi-part by default.
            raise LayoutError(
                f"feature #{i + 1} (pipe {feature_id}): geometry 'MultiLineString'; a layout's pipes "
                "are LineString features (contract section 2): export single-part lines (QGIS: "
                "Processing 'Merge lines', then 'Multipart to singleparts', one pipe per feature)",
                source,
            )
        else:
            raise LayoutError(
                f"feature #{i + 1}: geometry {kind!r} is neither a Point nor a LineString", source
            )
    if not nodes:
        raise LayoutError("the FeatureCollection has no Point features (nodes)", source)
    if _looks_lonlat(data, [(n.x, n.y) for n in nodes], raw_pipes, lines):
        if crs is None:
            raise LayoutError(
                "coordinates are lon/lat degrees (RFC 7946): give --crs EPSG:NNNN naming "
                "the projected CRS (metres) to put them in",
                source,
            )
        project = _projector(crs, source)
        nodes = [dataclasses.replace(n, x=xy[0], y=xy[1]) for n in nodes for xy in [project(n.x, n.y)]]
        lines = {k: [project(*point) for point in points] for k, points in lines.items()}
    # A polyline of more than two points says how the pipe runs: use it where not given.
    for index, points in lines.items():
        record = raw_pipes[index]
        if len(points) > 2:
            record.setdefault("length_m", _polyline_length(points))
            first = (points[1][0] - points[0][0], points[1][1] - points[0][1])
            last = (points[-2][0] - points[-1][0], points[-2][1] - points[-1][1])
            record.setdefault("heading_from_deg", direction_deg(*first))
            record.setdefault("heading_to_deg", direction_deg(*last))
    name = data.get("name", (data.get("properties") or {}).get("name", default_name))
    return build_layout(str(name), nodes, raw_pipes, source, merge_zero_length)


def layout_to_geojson(layout: Layout) -> dict[str, Any]:
    """The layout as a GeoJSON FeatureCollection (straight LineStrings, explicit headings)."""
    features: list[dict[str, Any]] = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [n.x, n.y]},
            "properties": {"id": n.id, "kind": n.kind},
        }
        for n in layout.nodes
    ]
    for p in layout.pipes:
        a, b = layout.node(p.source), layout.node(p.target)
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": [[a.x, a.y], [b.x, b.y]]},
                "properties": p.record(),
            }
        )
    return {"type": "FeatureCollection", "name": layout.name, "features": features}
