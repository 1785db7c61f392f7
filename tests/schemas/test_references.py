"""A report's correspondence against a map whose node ids are integers (contract section 4
does not type ids; JSON object keys are always strings)."""

from __future__ import annotations

from pipetopo.schemas.references import (
    map_references,
    report_map_ids,
    report_references,
    truth_pairing_notes,
)


def _report(corr: dict, rows: list | None) -> dict:
    return {"correspondence": corr} | ({"nodes": rows} if rows is not None else {})


def test_integer_map_ids_are_the_reports_string_keys() -> None:
    corr = {"0": "S", "1": "T1", "2": None}
    rows = [{"id": 0, "layout_node": "S"}, {"id": 1, "layout_node": "T1"}, {"id": 2, "layout_node": None}]
    assert report_map_ids(_report(corr, rows)) == ["0", "1", "2"]
    assert report_references(_report(corr, rows), [0, 1, 2], {"S", "T1"}) == []
    assert report_references(_report(corr, None), [0, 1, 2], {"S", "T1"}) == []


def test_a_missing_or_disagreeing_integer_node_is_named() -> None:
    rows = [{"id": 0, "layout_node": "S"}, {"id": 1, "layout_node": "B2"}]
    problems = report_references(_report({"0": "S", "1": "T1"}, rows), [0, 1, 7], {"S", "T1", "B2"})
    assert [(p.where, p.message) for p in problems] == [
        (
            "correspondence",
            "no entry for map node(s) 7: every map node needs one (null where none corresponds)",
        ),
        ("correspondence.1", "'T1' but nodes[1].layout_node says 'B2'"),
    ]
    assert report_map_ids(_report({}, [{"id": True}])) is None  # a bool is not an id


def test_an_unlocated_feature_is_a_node_without_position_or_a_pipe() -> None:
    """evaluate writes a map node without x/y as a feature with a null geometry (RFC 7946 3.2)."""
    from pipetopo.schemas.references import geojson_records

    collection = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [1.0, 2.0]},
                "properties": {"id": "A"},
            },
            {"type": "Feature", "geometry": None, "properties": {"id": "B", "exits_deg": [0.0]}},
            {"type": "Feature", "geometry": None, "properties": {"id": "P1", "source": "A", "target": "B"}},
            {"type": "Feature", "geometry": 7, "properties": {"id": "C"}},
        ],
    }
    nodes, edges, problems, wheres = geojson_records(collection)
    assert nodes == [{"id": "A", "x": 1.0, "y": 2.0}, {"id": "B", "exits_deg": [0.0], "x": None, "y": None}]
    assert edges == [{"id": "P1", "source": "A", "target": "B"}]
    assert wheres == ["features[0]", "features[1]", "features[2]"]
    assert [p.where for p in problems] == ["features[3]"]


def test_truth_pairing_notes_say_how_truth_met_the_visits() -> None:
    listed = ["0000", "0002", "0001"]
    assert truth_pairing_notes(["0000", "0001"], ["0000", "0001"]) == []  # by name, same order
    [order] = truth_pairing_notes(listed, ["0000", "0001", "0002"])
    assert "visits[1] is '0002', the truth's visit 1 '0001'" in order and "by name" in order
    [doubt] = truth_pairing_notes(listed, None)  # the contract's truth: by position, doubted
    assert "do not sort" in doubt
    extra, doubt2 = truth_pairing_notes(listed, ["0000", "0001", "x"])
    assert "(the truth names x, the map does not)" in extra and "by position" in extra
    assert doubt2 == doubt
    [lacking] = truth_pairing_notes(["v9", "v10"], ["v9"])
    assert "(the map holds v10, the truth does not)" in lacking


def test_the_nodes_visit_lists_must_agree_with_the_visits() -> None:
    def doc(lists: dict[str, list[str]]) -> dict:
        nodes = [{"id": n, "visits": v} for n, v in lists.items()]
        visits = [
            {"visit": "0000", "node": "N0"},
            {"visit": "0001", "node": "N1"},
            {"visit": "0002", "node": "N0"},
        ]
        return {"nodes": nodes, "edges": [], "visits": visits}

    def geojson(lists: dict[str, list[str]]) -> dict:
        return {"nodes": doc(lists)["nodes"], "edges": []}  # a GeoJSON map: no visit records

    assert map_references(doc({"N0": ["0000", "0002"], "N1": ["0001"]})) == []
    elsewhere = map_references(doc({"N0": ["0000", "0002", "0001"], "N1": []}))
    assert [(p.where, "visits[1] places at node 'N1'" in p.message) for p in elsewhere] == [
        ("nodes[0].visits", True)
    ]
    missing = map_references(doc({"N0": ["0000"], "N1": ["0001"]}))
    assert [p.where for p in missing] == ["visits[2]"]
    # Listed twice, by one node or by two, in either form.
    for lists, words in (
        ({"N0": ["0000", "0002", "0000"], "N1": ["0001"]}, "lists visit '0000' twice"),
        ({"N0": ["0000", "0002"], "N1": ["0001", "0002"]}, "lists visit '0002', which node 'N0' lists too"),
    ):
        for form in (doc, geojson):
            (problem,) = map_references(form(lists))
            assert words in problem.message
    # Lists all empty are not given (the visits kept in visits[] alone); a GeoJSON map's lists
    # have no records to agree with.
    assert map_references(doc({"N0": [], "N1": []})) == []
    assert map_references(geojson({"N0": ["0000"], "N1": []})) == []
