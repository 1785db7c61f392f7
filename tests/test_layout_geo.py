"""GeoJSON layouts in lon/lat degrees: recognised, rejected without a CRS, projected with one."""

from __future__ import annotations

import pytest

from pipetopo.errors import LayoutError
from pipetopo.layout import layout_to_geojson, parse_layout
from tests.evaluate import handmade


def _lonlat(data: dict, declared: str | None) -> dict:
    """The hand-made layout placed near 0.1 deg E, 51.5 deg N (straight pipes, no lengths given)."""
    for feature in data["features"]:
        geometry = feature["geometry"]
        points = [geometry["coordinates"]] if geometry["type"] == "Point" else geometry["coordinates"]
        for point in points:
            point[0], point[1] = 0.1 + point[0] * 1e-5, 51.5 + point[1] * 1e-5
        for key in ("length_m", "heading_from_deg", "heading_to_deg"):
            feature["properties"].pop(key, None)
    if declared:
        data["crs"] = {"type": "name", "properties": {"name": declared}}
    return data


@pytest.mark.parametrize("declared", [None, "urn:ogc:def:crs:OGC:1.3:CRS84", "EPSG:4326"])
def test_lonlat_without_crs_is_rejected(declared: str | None) -> None:
    data = _lonlat(layout_to_geojson(handmade.layout()), declared)
    with pytest.raises(LayoutError, match=r"lon/lat degrees.*--crs"):
        parse_layout(data, "survey.geojson")


def test_metres_are_not_taken_for_degrees() -> None:
    # A small site grid in metres lies within lon/lat bounds too; its pipes are longer than wide.
    layout = parse_layout(layout_to_geojson(handmade.layout()), "site.geojson", crs="EPSG:27700")
    assert layout.node("C").x == 11.0


def test_lonlat_is_projected_and_a_geographic_crs_refused() -> None:
    pytest.importorskip("pyproj")
    data = _lonlat(layout_to_geojson(handmade.layout()), None)
    projected = parse_layout(data, "survey.geojson", crs="EPSG:27700")
    a, b = projected.node("A"), projected.node("B")
    # 4e-5 deg of longitude at 51.5 N is about 2.77 m; British National Grid is near-conformal here.
    assert 2.6 < abs(b.x - a.x) < 2.9 and 5e5 < a.x < 6e5 and 1e5 < a.y < 2e5
    assert projected.pipe("P1").length_m == pytest.approx(((b.x - a.x) ** 2 + (b.y - a.y) ** 2) ** 0.5)
    with pytest.raises(LayoutError, match="not a projected CRS"):
        parse_layout(data, "survey.geojson", crs="EPSG:4326")
    with pytest.raises(LayoutError, match="unknown CRS"):
        parse_layout(data, "survey.geojson", crs="EPSG:99999999")


def test_a_proj_string_is_named_by_its_code_and_an_unnamed_one_refused() -> None:
    pytest.importorskip("pyproj")
    from pipetopo.layout_geo import projected_crs

    assert projected_crs("+proj=utm +zone=30 +datum=WGS84")[1] == "EPSG:32630"
    assert projected_crs("EPSG:27700")[1] == "EPSG:27700"
    with pytest.raises(LayoutError, match="no EPSG"):
        projected_crs("+proj=tmerc +lat_0=12.3 +lon_0=-3.21 +k=0.9991 +x_0=1234 +datum=WGS84 +units=m")


def test_a_layout_outside_the_crs_or_badly_scaled_is_refused() -> None:
    pyproj = pytest.importorskip("pyproj")
    from pipetopo.layout_geo import check_crs_fits, projected_crs

    def placed(crs: str, lon: float, lat: float) -> list[tuple[float, float]]:
        x, y = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(lon, lat)
        return [(x + n.x, y + n.y) for n in handmade.layout().nodes]

    utm, name = projected_crs("EPSG:32630")
    check_crs_fits(utm, name, placed(name, -3.0, 51.45))  # in zone 30N: fine
    with pytest.raises(LayoutError, match="outside its area of use"):
        check_crs_fits(utm, name, [(n.x, n.y) for n in handmade.layout().nodes])  # a local site grid
    swiss, name = projected_crs("EPSG:2056")
    with pytest.raises(LayoutError, match="outside its area of use"):
        check_crs_fits(swiss, name, placed("EPSG:32630", -3.0, 51.45))
    mercator, name = projected_crs("EPSG:3857")
    with pytest.raises(LayoutError, match=r"scales distances by 1\.6"):
        check_crs_fits(mercator, name, placed(name, -3.0, 51.45))
    check_crs_fits(mercator, name, placed(name, 10.0, 0.2))  # at the equator Web Mercator is true


def test_a_geojson_that_is_not_a_feature_collection_is_named() -> None:
    with pytest.raises(LayoutError, match="must be a FeatureCollection, got type 'Feature'"):
        parse_layout({"type": "Feature"}, "survey.geojson")


def test_a_multilinestring_pipe_is_refused_saying_how_to_export_it() -> None:
    data = layout_to_geojson(handmade.layout())
    line = next(f for f in data["features"] if f["geometry"]["type"] == "LineString")
    line["geometry"] = {"type": "MultiLineString", "coordinates": [line["geometry"]["coordinates"]]}
    with pytest.raises(LayoutError, match=r"pipe P1\): geometry 'MultiLineString'.*LineString.*single-part"):
        parse_layout(data, "survey.geojson")


def test_a_pipe_feature_without_an_id_is_named_by_its_place() -> None:
    # The contract's GeoJSON pipes are LineStrings with from and to; an id is not required.
    data = layout_to_geojson(handmade.layout())
    lines = [k for k, f in enumerate(data["features"]) if f["geometry"]["type"] == "LineString"]
    for k in lines:
        data["features"][k]["properties"].pop("id")
        data["features"][k].pop("id", None)
    layout = parse_layout(data, "site.geojson")
    assert sorted(p.id for p in layout.pipes) == sorted(f"#{k + 1}" for k in lines)
    assert {(p.source, p.target) for p in layout.pipes} == {
        (p.source, p.target) for p in handmade.layout().pipes
    }
