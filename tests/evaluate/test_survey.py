"""map.survey.geojson / .wgs84.geojson / .gpkg: the map in the survey's frame, read back by GDAL."""

from __future__ import annotations

import json

import pytest

from pipetopo.errors import EvaluationError
from pipetopo.evaluate.survey import survey_files
from tests.evaluate.report_fixture import make_case


def _points(document: dict) -> dict[str, list[float]]:
    return {f["id"]: f["geometry"]["coordinates"] for f in document["features"]
            if f["geometry"]["type"] == "Point"}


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
