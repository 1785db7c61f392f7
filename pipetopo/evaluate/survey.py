"""The map in the survey's frame, as GIS files: map.survey.geojson, .wgs84.geojson, .gpkg.

:func:`survey_files` moves the map's nodes and pipes into the layout's frame with the report's
registration (``p_layout = scale * R(rotation_deg) @ p_mission + [tx, ty]``; headings gain
``rotation_deg``) and returns the files' bytes; nothing is written here. A GeoJSON in projected
metres is not RFC 7946 (GDAL takes bare coordinates for WGS84 degrees), so with the survey's
projected CRS named (``"EPSG:27700"``) it also gives the map in lon/lat (RFC 7946, via pyproj) and
as a GeoPackage that carries the projected CRS (via pyogrio, i.e. GDAL). pyproj and pyogrio are
the optional extra ``pipetopo[gis]`` and are imported only when a CRS is given.
"""

from __future__ import annotations

import json
import math
import struct
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from pipetopo.errors import EvaluationError
from pipetopo.layout import Layout, wrap_deg

SURVEY_GEOJSON = "map.survey.geojson"
WGS84_GEOJSON = "map.survey.wgs84.geojson"
GEOPACKAGE = "map.survey.gpkg"
# Coordinates kept to 1e-6 of their unit: a micrometre in metres, ~0.1 m in degrees would be too
# coarse, so lon/lat keep 9 decimals (~0.1 mm).
METRE_DIGITS = 6
DEGREE_DIGITS = 9
# GeoPackage stores a last-change time; a fixed one keeps the file byte-identical run to run.
FIXED_DATE = "2000-01-01T00:00:00.000Z"
GIS_HINT = "pip install 'pipetopo[gis]'"


def _num(value: Any, digits: int = METRE_DIGITS) -> float | None:
    if value is None:
        return None
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


def _transform(report: dict[str, Any]) -> tuple[float, float, float, float]:
    """(rotation_deg, tx, ty, scale) of the report's registration (EvaluationError when absent)."""
    registration = report.get("registration") or {}
    rotation, tx, ty = (registration.get(k) for k in ("rotation_deg", "tx", "ty"))
    if rotation is None or tx is None or ty is None:
        raise EvaluationError("the map could not be registered to the layout: no survey-frame map to write")
    scale = registration.get("scale")
    return float(rotation), float(tx), float(ty), 1.0 if scale is None else float(scale)


def survey_positions(report: dict[str, Any], map_doc: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """Map node positions in the layout frame (m), for the GIS files and the plots alike.

    The report's ``x_survey``/``y_survey`` (moved by the unrounded registration), else, for a
    report without them, the report's registration applied (:meth:`Transform.apply`); nodes
    without a position are left out.
    """
    from pipetopo.evaluate.registration import Transform

    rows = {str(n.get("id")): n for n in report.get("nodes") or []}
    reg = report.get("registration") or {}
    transform = None
    if all(reg.get(k) is not None for k in ("rotation_deg", "tx", "ty")):
        scale = reg.get("scale")
        transform = Transform(
            float(reg["rotation_deg"]),
            float(reg["tx"]),
            float(reg["ty"]),
            1.0 if scale is None else float(scale),
        )
    out: dict[str, tuple[float, float]] = {}
    for node in map_doc.get("nodes") or []:
        node_id = str(node["id"])
        row = rows.get(node_id, {})
        if row.get("x_survey") is not None and row.get("y_survey") is not None:
            out[node_id] = (float(row["x_survey"]), float(row["y_survey"]))
        elif transform is not None and _num(node.get("x")) is not None and _num(node.get("y")) is not None:
            x, y = transform.apply(np.array([[float(node["x"]), float(node["y"])]]))[0]
            out[node_id] = (float(x), float(y))
    return out


def _heading(value: Any, rotation: float) -> float | None:
    return None if value is None else _num(wrap_deg(float(value) + rotation))


def survey_features(map_doc: dict[str, Any], report: dict[str, Any]) -> list[dict[str, Any]]:
    """GeoJSON features (nodes as Points, pipes as straight LineStrings) in the layout's frame.

    Properties are map.json's, headings turned into the layout frame, plus ``layout_node`` /
    ``layout_pipe`` (the correspondence; null where none) and ``correct`` (from the report).
    """
    rotation = _transform(report)[0]
    moved = survey_positions(report, map_doc)
    correspondence = report.get("correspondence") or {}
    node_rows = {str(n.get("id")): n for n in report.get("nodes") or []}
    edge_rows = {str(e.get("id")): e for e in report.get("edges") or []}
    position: dict[str, list[float | None] | None] = {}
    features: list[dict[str, Any]] = []
    for node in map_doc.get("nodes") or []:
        node_id = str(node["id"])
        position[node_id] = None
        if node_id in moved:
            position[node_id] = [_num(moved[node_id][0]), _num(moved[node_id][1])]
        row = node_rows.get(node_id, {})
        features.append(
            {
                "type": "Feature",
                "id": node_id,
                # A node without a position (not in any contract map, but cheap to bear) has no geometry.
                "geometry": None
                if position[node_id] is None
                else {"type": "Point", "coordinates": position[node_id]},
                "properties": {
                    "id": node_id,
                    "kind": node.get("kind"),
                    "exits_deg": [_heading(h, rotation) for h in node.get("exits_deg") or []],
                    "visits": list(node.get("visits") or []),
                    "layout_node": correspondence.get(node_id),
                    "correct": row.get("correct"),
                    "position_error_m": _num(row.get("position_error_m")),
                },
            }
        )
    for edge in map_doc.get("edges") or []:
        source, target = str(edge["source"]), str(edge["target"])
        if position.get(source) is None or position.get(target) is None:
            continue
        row = edge_rows.get(str(edge["id"]), {})
        features.append(
            {
                "type": "Feature",
                "id": str(edge["id"]),
                "geometry": {"type": "LineString", "coordinates": [position[source], position[target]]},
                "properties": {
                    "id": str(edge["id"]),
                    "from": source,
                    "to": target,
                    "source": source,
                    "target": target,
                    "label": edge.get("label"),
                    "length_m": _num(edge.get("length_m")),
                    "heading_source_deg": _heading(edge.get("heading_source_deg"), rotation),
                    "heading_target_deg": _heading(edge.get("heading_target_deg"), rotation),
                    "traversals": edge.get("traversals"),
                    "layout_pipe": row.get("layout_pipe"),
                    "correct": row.get("correct"),
                },
            }
        )
    return features


def _frame_text(report: dict[str, Any], crs: str | None) -> str:
    rotation, tx, ty, scale = _transform(report)
    where = f"the survey's projected CRS {crs}" if crs else "the layout's own coordinates"
    return (
        f"layout: {where}, metres, headings in degrees counter-clockwise; moved from the mission "
        f"frame by the registration rotation {rotation:.6f} deg, scale {scale:.6f}, "
        f"offset ({tx:.6f}, {ty:.6f}) m"
    )


def _dumps(document: dict[str, Any]) -> bytes:
    return (json.dumps(document, indent=1, sort_keys=False, allow_nan=False) + "\n").encode("utf-8")


def survey_geojson(map_doc: dict[str, Any], report: dict[str, Any], crs: str | None) -> dict[str, Any]:
    """map.survey.geojson as a dict: the map in the layout's coordinates; with ``crs``, a named
    ``crs`` member (GeoJSON 2008 form, which GDAL reads) so GIS tools place it right."""
    document: dict[str, Any] = {
        "type": "FeatureCollection",
        "name": str(map_doc.get("mission") or "map"),
        "frame": _frame_text(report, crs),
    }
    if crs:
        authority, _, code = crs.partition(":")
        document["crs"] = {"type": "name", "properties": {"name": f"urn:ogc:def:crs:{authority}::{code}"}}
    document["features"] = survey_features(map_doc, report)
    return document


def survey_files(
    map_doc: dict[str, Any], report: dict[str, Any], layout: Layout, crs: str | None
) -> dict[str, bytes]:
    """The GIS files of an evaluation: ``{file name: bytes}``.

    Parameters
    ----------
    map_doc
        The map in map.json's shape (contract section 4), mission frame.
    report
        The report dict (contract section 5): its ``registration``, ``correspondence``,
        ``nodes`` and ``edges`` are used.
    layout
        The surveyed layout (its frame is the output frame).
    crs
        The survey's projected CRS (``"EPSG:27700"``), or None.

    Returns
    -------
    ``{"map.survey.geojson": ...}``, and with ``crs`` also ``"map.survey.wgs84.geojson"`` (RFC 7946
    lon/lat) and ``"map.survey.gpkg"`` (layers ``nodes`` and ``pipes`` in ``crs``).

    Raises
    ------
    EvaluationError
        With ``crs`` and pyproj or pyogrio missing (naming ``pipetopo[gis]``), or a CRS pyproj
        does not know or that is not projected in metres, or a report without a registration.
    """
    del layout  # the frame is the layout's by construction; kept for the agreed signature
    files = {SURVEY_GEOJSON: _dumps(survey_geojson(map_doc, report, crs))}
    if crs:
        pyproj, pyogrio = _gis_modules()
        projected = _projected_crs(pyproj, crs)
        features = survey_features(map_doc, report)
        name = str(map_doc.get("mission") or "map")
        files[WGS84_GEOJSON] = _dumps(wgs84_geojson(pyproj, features, name, projected))
        files[GEOPACKAGE] = geopackage(pyogrio, features, projected)
    return files


# ---------------------------------------------------------------------------------------------
# With a CRS: lon/lat GeoJSON (pyproj) and GeoPackage (pyogrio); both optional.
# ---------------------------------------------------------------------------------------------


def _gis_modules() -> tuple[Any, Any]:
    try:
        import pyogrio
        import pyogrio.raw
        import pyproj
    except ImportError as err:
        raise EvaluationError(f"--crs needs pyproj and pyogrio ({err.name} is missing): {GIS_HINT}") from err
    return pyproj, pyogrio


def _projected_crs(pyproj: Any, crs: str) -> Any:
    """The pyproj CRS ``crs`` names, by the one CRS check (:func:`pipetopo.layout_geo.projected_crs`)."""
    del pyproj
    from pipetopo.errors import LayoutError
    from pipetopo.layout_geo import projected_crs

    try:
        return projected_crs(crs)[0]
    except LayoutError as err:
        raise EvaluationError(err.message) from err


def wgs84_geojson(pyproj: Any, features: list[dict[str, Any]], name: str, crs: Any) -> dict[str, Any]:
    """The features in RFC 7946 form: lon/lat degrees (WGS84), no ``crs`` member."""
    transformer = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)

    def lonlat(point: list[float | None]) -> list[float | None]:
        lon, lat = transformer.transform(point[0], point[1])
        return [_num(lon, DEGREE_DIGITS), _num(lat, DEGREE_DIGITS)]

    moved = []
    for feature in features:
        geometry = feature["geometry"]
        if geometry is None:
            moved.append(feature)
            continue
        if geometry["type"] == "Point":
            coordinates: Any = lonlat(geometry["coordinates"])
        else:
            coordinates = [lonlat(p) for p in geometry["coordinates"]]
        moved.append({**feature, "geometry": {"type": geometry["type"], "coordinates": coordinates}})
    return {
        "type": "FeatureCollection",
        "name": name,
        "frame": "WGS84 longitude, latitude (degrees, RFC 7946); headings in the properties are "
        f"degrees counter-clockwise from grid east of {crs.to_string()}",
        "features": moved,
    }


def _wkb(geometry: dict[str, Any]) -> bytes:
    """ISO WKB (little-endian) of a 2D Point or LineString."""
    if geometry["type"] == "Point":
        x, y = geometry["coordinates"]
        return struct.pack("<BIdd", 1, 1, x, y)
    points = geometry["coordinates"]
    return struct.pack("<BII", 1, 2, len(points)) + b"".join(struct.pack("<dd", x, y) for x, y in points)


def _field_value(value: Any) -> Any:
    """A property as a GeoPackage column holds it: lists as JSON text, None as empty text."""
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


def _layer_columns(features: list[dict[str, Any]]) -> tuple[list[str], list[Any]]:
    """Column names and numpy arrays (object dtype for text, float for numbers, int for counts)."""
    names = list(features[0]["properties"])
    arrays = []
    for name in names:
        values = [_field_value(f["properties"].get(name)) for f in features]
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            arrays.append(np.array(["" if v is None else str(v).lower() for v in values], dtype=object))
        elif (
            present
            and all(isinstance(v, int) and not isinstance(v, bool) for v in present)
            and len(present) == len(values)
        ):
            arrays.append(np.array(values, dtype=np.int64))
        elif present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            arrays.append(np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64))
        else:
            arrays.append(np.array(["" if v is None else str(v) for v in values], dtype=object))
    return names, arrays


def geopackage(pyogrio: Any, features: list[dict[str, Any]], crs: Any) -> bytes:
    """map.survey.gpkg bytes: layers ``nodes`` (Point) and ``pipes`` (LineString) in ``crs``.

    GDAL writes files, not buffers, so it goes through a temporary folder that is removed after.
    """
    layers = {
        "nodes": [f for f in features if "from" not in f["properties"]],
        "pipes": [f for f in features if "from" in f["properties"]],
    }
    wkt = crs.to_wkt()
    before = pyogrio.get_gdal_config_option("OGR_CURRENT_DATE")
    pyogrio.set_gdal_config_options({"OGR_CURRENT_DATE": FIXED_DATE})
    try:
        return _write_geopackage(pyogrio, layers, wkt)
    finally:
        pyogrio.set_gdal_config_options({"OGR_CURRENT_DATE": before})


def _write_geopackage(pyogrio: Any, layers: dict[str, list[dict[str, Any]]], wkt: str) -> bytes:
    with tempfile.TemporaryDirectory(prefix="pipetopo-gpkg-") as folder:
        path = Path(folder) / GEOPACKAGE
        for layer, rows in layers.items():
            if not rows:
                continue
            names, arrays = _layer_columns(rows)
            geometry = np.array(
                [None if f["geometry"] is None else _wkb(f["geometry"]) for f in rows], dtype=object
            )
            pyogrio.raw.write(
                str(path),
                geometry,
                arrays,
                names,
                layer=layer,
                driver="GPKG",
                geometry_type="Point" if layer == "nodes" else "LineString",
                crs=wkt,
                append=path.exists(),
            )
        if not path.exists():
            raise EvaluationError("the map has no nodes: no GeoPackage to write")
        return path.read_bytes()
