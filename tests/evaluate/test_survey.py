"""map.survey.geojson / .wgs84.geojson / .gpkg: the map in the survey's frame, read back by GDAL."""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path

import pytest

from pipetopo.errors import EvaluationError
from pipetopo.evaluate.survey import survey_files
from pipetopo.layout import layout_to_geojson, parse_geojson
from tests.evaluate.report_fixture import CRS, make_case, survey_layout


def _points(document: dict) -> dict[str, list[float]]:
    return {
        f["id"]: f["geometry"]["coordinates"]
        for f in document["features"]
        if f["geometry"]["type"] == "Point"
    }


def test_survey_geojson_puts_each_node_on_its_layout_node() -> None:
    report, map_doc, layout = make_case(rotation_deg=37.0)
    files = survey_files(map_doc, report, layout, None)
    assert set(files) == {"map.survey.geojson"}
    document = json.loads(files["map.survey.geojson"])
    assert "crs" not in document and "layout" in document["frame"]
    points = _points(document)
    assert len(points) == len(map_doc["nodes"])
    for node_id, (x, y) in points.items():
        true = layout.node(report["correspondence"][node_id])
        assert abs(x - true.x) < 1e-5 and abs(y - true.y) < 1e-5
    props = {f["id"]: f["properties"] for f in document["features"]}
    assert props["m3"]["layout_node"] == "D" and props["m3"]["correct"] is False
    # Headings turn with the map: m1 (B) has exits east, north, west in the survey.
    assert sorted(round(h) for h in props["m1"]["exits_deg"]) == [0, 90, 180]
    lines = [f for f in document["features"] if f["geometry"]["type"] == "LineString"]
    assert len(lines) == len(map_doc["edges"]) and lines[0]["properties"]["layout_pipe"] == "P1"


def test_survey_files_are_deterministic() -> None:
    report, map_doc, layout = make_case()
    assert survey_files(map_doc, report, layout, None) == survey_files(map_doc, report, layout, None)


def test_no_registration_is_an_evaluation_error() -> None:
    report, map_doc, layout = make_case()
    report["registration"] = {"rotation_deg": None, "tx": None, "ty": None}
    with pytest.raises(EvaluationError, match="registered"):
        survey_files(map_doc, report, layout, None)


def _gis():
    pyproj = pytest.importorskip("pyproj", reason="pyproj (pipetopo[gis]) is not installed")
    pyogrio = pytest.importorskip("pyogrio", reason="pyogrio (pipetopo[gis]) is not installed")
    return pyproj, pyogrio


def test_gdal_reads_the_geopackage_and_wgs84_geojson_with_the_right_crs_within_a_centimetre(
    tmp_path: Path,
) -> None:
    pyproj, pyogrio = _gis()
    raw = pytest.importorskip("pyogrio.raw")
    report, map_doc, layout = make_case(rotation_deg=37.0)
    files = survey_files(map_doc, report, layout, CRS)
    assert set(files) == {"map.survey.geojson", "map.survey.wgs84.geojson", "map.survey.gpkg"}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    truth = {m: layout.node(lid) for m, lid in report["correspondence"].items()}

    info = pyogrio.read_info(tmp_path / "map.survey.gpkg", layer="nodes")
    assert pyproj.CRS.from_user_input(info["crs"]).to_epsg() == 27700
    assert info["features"] == len(map_doc["nodes"]) and info["geometry_type"] == "Point"
    assert pyogrio.read_info(tmp_path / "map.survey.gpkg", layer="pipes")["features"] == len(map_doc["edges"])
    _, _, geometry, fields = raw.read(tmp_path / "map.survey.gpkg", layer="nodes")
    names = list(pyogrio.read_info(tmp_path / "map.survey.gpkg", layer="nodes")["fields"])
    ids = fields[names.index("id")]
    for node_id, wkb in zip(ids, geometry, strict=True):
        x, y = struct.unpack("<dd", bytes(wkb)[5:21])
        assert math.hypot(x - truth[node_id].x, y - truth[node_id].y) < 0.01

    info = pyogrio.read_info(tmp_path / "map.survey.wgs84.geojson")
    assert pyproj.CRS.from_user_input(info["crs"]).to_epsg() == 4326
    back = pyproj.Transformer.from_crs("EPSG:4326", CRS, always_xy=True)
    _, _, geometry, fields = raw.read(tmp_path / "map.survey.wgs84.geojson")
    names = list(info["fields"])
    points = [
        (i, bytes(g)) for i, g in zip(fields[names.index("id")], geometry, strict=True) if bytes(g)[1] == 1
    ]
    assert len(points) == len(map_doc["nodes"])
    for node_id, wkb in points:
        lon, lat = struct.unpack("<dd", wkb[5:21])
        assert -8.0 < lon < 2.0 and 49.0 < lat < 61.0  # Great Britain
        x, y = back.transform(lon, lat)
        assert math.hypot(x - truth[node_id].x, y - truth[node_id].y) < 0.01
    # The projected GeoJSON names its CRS too, so GDAL does not take metres for degrees.
    info = pyogrio.read_info(tmp_path / "map.survey.geojson")
    assert pyproj.CRS.from_user_input(info["crs"]).to_epsg() == 27700


def test_gis_files_are_byte_identical_run_to_run() -> None:
    _gis()
    report, map_doc, layout = make_case()
    assert survey_files(map_doc, report, layout, CRS) == survey_files(map_doc, report, layout, CRS)


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:999999", "not a crs"])
def test_a_crs_that_is_not_projected_metres_is_named(crs: str) -> None:
    _gis()
    report, map_doc, layout = make_case()
    with pytest.raises(EvaluationError, match="--crs"):
        survey_files(map_doc, report, layout, crs)


def test_missing_gis_extra_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    report, map_doc, layout = make_case()
    monkeypatch.setitem(sys.modules, "pyogrio", None)  # import now raises ImportError
    with pytest.raises(EvaluationError, match=r"pipetopo\[gis\]"):
        survey_files(map_doc, report, layout, CRS)
    # Without a CRS the extra is not needed.
    assert set(survey_files(map_doc, report, layout, None)) == {"map.survey.geojson"}


def test_a_node_without_position_has_no_geometry_and_its_pipes_are_left_out() -> None:
    report, map_doc, layout = make_case()
    map_doc["nodes"][4]["x"] = None  # m4 (layout E), the end of pipe e3
    row = next(n for n in report["nodes"] if n["id"] == "m4")
    row["x_survey"] = row["y_survey"] = None  # as the evaluation of that map reports it
    document = json.loads(survey_files(map_doc, report, layout, None)["map.survey.geojson"])
    by_id = {f["id"]: f for f in document["features"]}
    assert by_id["m4"]["geometry"] is None and by_id["m4"]["properties"]["layout_node"] == "E"
    assert "e3" not in by_id and "e2" in by_id


def test_a_lonlat_survey_goes_round_to_the_same_lonlat_within_a_centimetre() -> None:
    """GIS export in lon/lat -> layout projected with --crs -> map registered -> wgs84 file."""
    pyproj, _ = _gis()
    to_lonlat = pyproj.Transformer.from_crs(CRS, "EPSG:4326", always_xy=True)
    exported = layout_to_geojson(survey_layout())
    lonlat = {}
    for feature in exported["features"]:
        feature["properties"] = {
            k: v
            for k, v in feature["properties"].items()
            if k not in ("length_m", "heading_from_deg", "heading_to_deg")
        }
        coordinates = [
            list(to_lonlat.transform(x, y))
            for x, y in (
                [feature["geometry"]["coordinates"]]
                if feature["geometry"]["type"] == "Point"
                else feature["geometry"]["coordinates"]
            )
        ]
        if feature["geometry"]["type"] == "Point":
            feature["geometry"]["coordinates"] = coordinates[0]
            lonlat[feature["properties"]["id"]] = coordinates[0]
        else:
            feature["geometry"]["coordinates"] = coordinates
    layout = parse_geojson(exported, crs=CRS)
    report, map_doc, layout = make_case(rotation_deg=-123.0, layout=layout)
    document = json.loads(survey_files(map_doc, report, layout, CRS)["map.survey.wgs84.geojson"])
    geod = pyproj.Geod(ellps="WGS84")
    points = _points(document)
    assert len(points) == len(map_doc["nodes"])
    for node_id, (lon, lat) in points.items():
        want = lonlat[report["correspondence"][node_id]]
        assert geod.inv(lon, lat, want[0], want[1])[2] < 0.01


def test_gis_files_place_nodes_where_the_report_does() -> None:
    # One transform application: the report's x_survey (unrounded registration) is the GIS position.
    report, map_doc, layout = make_case()
    row = report["nodes"][2]
    row["x_survey"], row["y_survey"] = row["x_survey"] + 0.25, row["y_survey"] - 0.5
    document = json.loads(survey_files(map_doc, report, layout, None)["map.survey.geojson"])
    point = next(f for f in document["features"] if f["id"] == row["id"])["geometry"]["coordinates"]
    assert point == [pytest.approx(row["x_survey"], abs=1e-6), pytest.approx(row["y_survey"], abs=1e-6)]
