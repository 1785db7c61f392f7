"""Hand-made map/layout pairs with known answers: every metric asserted at its exact value."""

from __future__ import annotations

import copy
import json

import pytest

from pipetopo.config import default_config
from pipetopo.evaluate.core import evaluate
from tests.evaluate import handmade

SETTINGS = default_config().evaluate
UTM = (512_345.678, 5_234_567.891)


def _perfect(report: dict) -> None:
    m = report["metrics"]
    for key in (
        "node_precision",
        "node_recall",
        "node_f1",
        "edge_precision",
        "edge_recall",
        "edge_f1",
        "exit_count_accuracy",
    ):
        assert m[key] == 1.0, key
    assert m["isomorphic"] is True
    assert m["graph_edit_distance"] == {"value": 0.0, "timed_out": False, "skipped": False}
    assert m["exit_heading_error_deg"] == {"median": 0.0, "p95": 0.0, "max": 0.0}
    assert m["length_error_m"] == {"median": 0.0, "p95": 0.0}
    assert m["position_rmse_m"] == 0.0
    assert report["missing_edges"] == []


def test_perfect_map_with_truth() -> None:
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE)
    report = evaluate(doc, lay, SETTINGS, truth=handmade.SMALL_ROUTE)
    _perfect(report)
    m = report["metrics"]
    assert m["visits_correct"] == 1.0 and m["exact"] is True and m["coverage"] == 1.0
    assert m["decisions"] == {
        "new_right": 7,
        "known_right": 6,
        "new_should_be_known": 0,
        "known_should_be_new": 0,
        "known_wrong_node": 0,
    }
    assert report["registration"]["method"] == "truth"
    assert report["correspondence"] == {f"m{k}": n for k, n in enumerate(dict.fromkeys(handmade.SMALL_ROUTE))}
    json.dumps(report, allow_nan=False)  # report.json must be plain JSON


def test_rotated_37_deg_into_utm_coordinates_survey_only() -> None:
    lay = handmade.layout(origin=UTM)
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=37.0, offset=UTM)
    report = evaluate(doc, lay, SETTINGS)
    reg = report["registration"]
    assert reg["method"] == "survey" and not reg["ambiguous"] and reg["confidence"] > 0.5
    assert reg["rotation_deg"] == pytest.approx(37.0, abs=1e-6)
    assert (reg["tx"], reg["ty"]) == (pytest.approx(UTM[0], abs=1e-5), pytest.approx(UTM[1], abs=1e-5))
    assert reg["inliers"] == 7 and reg["rmse_m"] == pytest.approx(0.0, abs=1e-6)
    _perfect(report)
    assert report["metrics"]["visits_correct"] is None and report["metrics"]["exact"] is None
    assert report["metrics"]["decisions"] is None
    assert report["correspondence"] == {f"m{k}": n for k, n in enumerate(dict.fromkeys(handmade.SMALL_ROUTE))}
    node = next(n for n in report["nodes"] if n["layout_node"] == "C")
    assert node["x_survey"] == pytest.approx(lay.node("C").x, abs=1e-5)


def test_one_exit_ten_degrees_off() -> None:
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=20.0, offset=(3.0, -2.0))
    node = next(n for n in doc["nodes"] if n["id"] == "m3")  # layout C: exits 0, 180, 270
    node["exits_deg"][0] += 10.0
    for survey_only in (False, True):
        report = evaluate(doc, lay, SETTINGS, truth=None if survey_only else handmade.SMALL_ROUTE)
        m = report["metrics"]
        assert m["exit_heading_error_deg"]["max"] == pytest.approx(10.0, abs=1e-6)
        assert m["exit_heading_error_deg"]["median"] == pytest.approx(0.0, abs=1e-6)
        assert m["exit_count_accuracy"] == 1.0
        errors = [x["error_deg"] for x in next(n for n in report["nodes"] if n["id"] == "m3")["exits"]]
        assert sorted(errors) == [pytest.approx(0.0, abs=1e-6)] * 2 + [pytest.approx(10.0, abs=1e-6)]


def test_missing_node_is_found_on_the_pipe_that_passed_it() -> None:
    lay = handmade.layout()
    route = ("A", "B", "C", "D", "C", "B", "A")
    doc = handmade.map_doc(lay, route)
    # Drop C: the robot drove B -> D without stopping; one map pipe of B-C + C-D's length.
    doc["nodes"] = [n for n in doc["nodes"] if n["id"] != "m2"]
    doc["visits"] = [v for v in doc["visits"] if v["node"] != "m2"]
    doc["edges"] = [doc["edges"][0], {**doc["edges"][1], "target": "m3", "length_m": 7.0 + 6.5}]
    for truth in ([t for t in route if t != "C"], None):
        report = evaluate(doc, lay, SETTINGS, truth=truth)
        m = report["metrics"]
        assert report["coverage"]["missing_nodes"] == ["C"]
        assert report["coverage"]["covered_nodes"] == ["A", "B", "D"]
        assert (m["node_precision"], m["node_recall"]) == (1.0, 0.75)
        assert (m["edge_precision"], m["edge_recall"]) == (0.5, pytest.approx(1 / 3, abs=1e-6))
        assert report["edges"][1]["layout_path"] == ["P3", "P6"] and report["edges"][1]["correct"] is False
        assert report["missing_edges"] == ["P3", "P6"]
        assert m["isomorphic"] is False
        assert m["graph_edit_distance"]["value"] == 2.0  # one node and one pipe to insert
        assert m["coverage"] == pytest.approx(3 / 7, abs=1e-6)
        assert (m["visits_correct"], m["exact"]) == ((1.0, False) if truth else (None, None))


def test_extra_pipe() -> None:
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE)
    doc["edges"].append(
        {
            "id": "P99",
            "source": "m2",
            "target": "m3",
            "label": 99,
            "length_m": 13.0,
            "heading_source_deg": 0.0,
            "heading_target_deg": 180.0,
            "traversals": 1,
        }
    )
    for truth in (handmade.SMALL_ROUTE, None):
        report = evaluate(doc, lay, SETTINGS, truth=truth)
        m = report["metrics"]
        assert m["edge_precision"] == pytest.approx(6 / 7, abs=1e-6) and m["edge_recall"] == 1.0
        assert m["node_precision"] == 1.0 and m["node_recall"] == 1.0
        assert m["isomorphic"] is False and m["graph_edit_distance"]["value"] == 1.0
        assert m["exact"] is (None if truth is None else False)
        assert [e["id"] for e in report["edges"] if not e["correct"]] == ["P99"]


def test_two_junctions_wrongly_merged() -> None:
    lay = handmade.layout()
    route = handmade.SMALL_ROUTE
    doc = handmade.map_doc(lay, route)
    # B (m1) and C (m3) merged into m1: C's visits, exits and pipes go to m1.
    merged = copy.deepcopy(doc)
    merged["nodes"] = [n for n in merged["nodes"] if n["id"] != "m3"]
    for node in merged["nodes"]:
        if node["id"] == "m1":
            node["visits"] = [v["visit"] for v in merged["visits"] if v["node"] in ("m1", "m3")]
    for visit in merged["visits"]:
        if visit["node"] == "m3":
            visit["node"], visit["decision"] = "m1", "known"
    merged["edges"] = [
        {
            **e,
            "source": "m1" if e["source"] == "m3" else e["source"],
            "target": "m1" if e["target"] == "m3" else e["target"],
        }
        for e in merged["edges"]
    ]
    merged["edges"] = [e for e in merged["edges"] if e["source"] != e["target"]]
    report = evaluate(merged, lay, SETTINGS, truth=route)
    m = report["metrics"]
    assert report["correspondence"]["m1"] == "B"  # three visits each: the earlier one wins
    assert report["coverage"]["missing_nodes"] == ["C"]
    assert m["visits_correct"] == pytest.approx(10 / 13, abs=1e-6)
    assert m["decisions"] == {
        "new_right": 6,
        "known_right": 4,
        "new_should_be_known": 0,
        "known_should_be_new": 1,
        "known_wrong_node": 2,
    }
    assert m["node_precision"] == pytest.approx(5 / 6, abs=1e-6)
    assert m["node_recall"] == pytest.approx(5 / 7, abs=1e-6)
    # A-B, B-E, F-G right; the merged node's pipes to D and F are not B's.
    assert [e["layout_pipe"] for e in report["edges"]] == ["P1", "P2", None, None, "P5"]
    assert (m["edge_precision"], m["edge_recall"]) == (0.6, 0.5)
    assert m["exact"] is False and m["isomorphic"] is False
    assert [n["correct"] for n in report["nodes"] if n["id"] == "m1"] == [False]


def test_mission_that_explored_60_percent() -> None:
    lay = handmade.layout(tuple(handmade.XY), origin=UTM)
    route = ("A", "B", "E", "B", "C", "F", "G", "F", "C", "B", "A")
    doc = handmade.map_doc(lay, route, rotation_deg=-63.0, offset=(UTM[0] + 4.0, UTM[1] - 9.0))
    for truth in (route, None):
        report = evaluate(doc, lay, SETTINGS, truth=truth)
        m = report["metrics"]
        assert m["coverage"] == 0.6
        assert report["coverage"]["covered_nodes"] == ["A", "B", "C", "E", "F", "G"]
        assert report["coverage"]["uncovered_nodes"] == ["D", "H", "I", "J"]
        assert report["coverage"]["covered_pipes"] == ["P1", "P2", "P3", "P4", "P5"]
        assert report["coverage"]["uncovered_pipes"] == ["P6", "P7", "P8", "P9"]
        _perfect(report)
        assert report["registration"]["rotation_deg"] == pytest.approx(297.0, abs=1e-6)
        assert not report["registration"]["ambiguous"]


def test_symmetric_grid_is_ambiguous() -> None:
    lay = handmade.grid()
    route = ("G00", "G10", "G20", "G21", "G11", "G01", "G02", "G12", "G22")
    doc = handmade.map_doc(lay, route, rotation_deg=90.0, offset=(2.0, 1.0))
    # Close the grid: every layout pipe is in the map.
    report = evaluate(doc, lay, SETTINGS)
    assert report["registration"]["ambiguous"] is True
    assert report["registration"]["confidence"] < 0.2
    # The same route on the asymmetric tree layout is not ambiguous.
    tree = handmade.layout()
    clear = evaluate(handmade.map_doc(tree, handmade.SMALL_ROUTE, 90.0, (2.0, 1.0)), tree, SETTINGS)
    assert clear["registration"]["ambiguous"] is False and clear["registration"]["confidence"] > 0.5


def test_schematic_map_is_registered_by_its_topology() -> None:
    lay = handmade.layout(origin=UTM)
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=150.0, offset=UTM, metric=False)
    for node in doc["nodes"]:  # schematic positions: distorted, not to scale
        node["x"], node["y"] = node["x"] * 0.3 + 0.1 * len(node["id"]), node["y"] * 0.25
    report = evaluate(doc, lay, SETTINGS)
    assert report["correspondence"] == {f"m{k}": n for k, n in enumerate(dict.fromkeys(handmade.SMALL_ROUTE))}
    assert report["registration"]["rotation_deg"] == pytest.approx(150.0, abs=1e-6)
    assert report["metrics"]["position_rmse_m"] is None
    assert report["metrics"]["exit_heading_error_deg"]["max"] == pytest.approx(0.0, abs=1e-6)


def test_entry_anchors_the_registration() -> None:
    lay = handmade.grid()
    route = ("G00", "G10", "G20", "G21", "G11", "G01", "G02", "G12", "G22")
    doc = handmade.map_doc(lay, route, rotation_deg=90.0, offset=(2.0, 1.0))
    report = evaluate(doc, lay, SETTINGS, entry="G00")
    assert report["correspondence"]["m0"] == "G00"
    assert report["correspondence"] == {f"m{k}": n for k, n in enumerate(route)}


def test_report_is_deterministic() -> None:
    lay = handmade.layout(origin=UTM)
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=37.0, offset=UTM)
    first, second = (evaluate(doc, lay, SETTINGS) for _ in range(2))
    for report in (first, second):
        report.pop("timings_s")
    assert json.dumps(first) == json.dumps(second)


def test_exit_count_accuracy_is_a_fraction_of_all_map_nodes() -> None:
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE)
    # The last revisit made a second node of its junction: that node corresponds to nothing.
    visit = next(v for v in reversed(doc["visits"]) if v["decision"] == "known")
    twin = copy.deepcopy(next(n for n in doc["nodes"] if n["id"] == visit["node"]))
    for node in doc["nodes"]:
        if node["id"] == visit["node"]:
            node["visits"].remove(visit["visit"])
    twin.update(id="twin", visits=[visit["visit"]])
    doc["nodes"].append(twin)
    visit.update(node="twin", decision="new")
    report = evaluate(doc, lay, SETTINGS, truth=handmade.SMALL_ROUTE)
    assert report["correspondence"]["twin"] is None
    right = sum(
        1
        for n in report["nodes"]
        if n["layout_node"] is not None and n["exit_count"] == n["layout_exit_count"]
    )
    assert right == len(lay.nodes)
    assert report["metrics"]["exit_count_accuracy"] == pytest.approx(right / len(doc["nodes"]), abs=1e-6)


def test_metric_names_are_every_numeric_metric() -> None:
    from pipetopo.evaluate.metrics import METRIC_NAMES
    from pipetopo.evaluate.run import metric_names

    lay = handmade.layout()
    report = evaluate(handmade.map_doc(lay, handmade.SMALL_ROUTE), lay, SETTINGS, truth=handmade.SMALL_ROUTE)
    assert tuple(metric_names(report["metrics"])) == METRIC_NAMES


def test_a_wrong_entry_is_doubted_not_trusted() -> None:
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=37.0, offset=(5.0, 2.0))
    right = evaluate(doc, lay, SETTINGS, entry=handmade.SMALL_ROUTE[0])
    assert not right["registration"]["ambiguous"] and right["registration"]["confidence"] > 0.5
    assert right["warnings"] == []
    wrong_entry = next(n.id for n in lay.nodes if n.kind == "dead_end" and n.id != handmade.SMALL_ROUTE[0])
    wrong = evaluate(doc, lay, SETTINGS, entry=wrong_entry)
    assert wrong["registration"]["ambiguous"] is True and wrong["registration"]["confidence"] == 0.0
    assert any(
        f"--entry {wrong_entry} is doubtful" in w and f"at {handmade.SMALL_ROUTE[0]}" in w
        for w in wrong["warnings"]
    )


def test_a_node_inside_the_mapped_area_but_not_reached_is_named() -> None:
    lay = handmade.grid()  # 3 x 3: G11 in the middle
    route = ("G00", "G10", "G20", "G21", "G22", "G12", "G02", "G01", "G00")
    doc = handmade.map_doc(lay, route, rotation_deg=20.0, offset=(3.0, -1.0))
    report = evaluate(doc, lay, SETTINGS, entry="G00")
    assert report["coverage"]["unreached_inside_nodes"] == ["G11"]
    assert report["metrics"]["node_recall"] == 1.0  # the definition: it was not reached
    assert any("G11" in w and "inside the area the map covers" in w for w in report["warnings"])
    # A mission that stopped early leaves nothing inside its area.
    lay = handmade.layout(tuple(handmade.XY))
    route = ("A", "B", "E", "B", "C", "F", "G", "F", "C", "B", "A")
    report = evaluate(handmade.map_doc(lay, route), lay, SETTINGS)
    assert report["coverage"]["unreached_inside_nodes"] == [] and report["warnings"] == []


def _poor_fit_warnings(report: dict) -> list[str]:
    return [w for w in report["warnings"] if "the truth fits the map poorly" in w]


def test_a_truth_that_fits_is_trusted_and_a_wrong_one_is_flagged() -> None:
    """Confidence from truth is the fraction of corresponding nodes the fit lays together."""
    from pipetopo.evaluate.truth_registration import TRUTH_MIN_AGREEMENT

    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=37.0, offset=(5.0, 2.0))
    right = evaluate(doc, lay, SETTINGS, truth=handmade.SMALL_ROUTE)
    assert right["registration"]["confidence"] == 1.0 and _poor_fit_warnings(right) == []
    # Dead ends E and G exchanged (tree6's B1/B2 case): 5 of the 7 map nodes still fit.
    swap = {"E": "G", "G": "E"}
    swapped = evaluate(doc, lay, SETTINGS, truth=[swap.get(v, v) for v in handmade.SMALL_ROUTE])
    confidence = swapped["registration"]["confidence"]
    assert confidence == pytest.approx(5 / 7, abs=1e-6) and confidence < TRUTH_MIN_AGREEMENT
    (note,) = _poor_fit_warnings(swapped)
    node_of = {n: f"m{k}" for k, n in enumerate(dict.fromkeys(handmade.SMALL_ROUTE))}
    assert "only 5 of 7 map nodes" in note and f"{node_of['E']} (G), {node_of['G']} (E)" in note
    # The truth of another network with the same names (every pipe twice as long): nothing fits.
    other = evaluate(doc, handmade.layout(spacing=2.0), SETTINGS, truth=handmade.SMALL_ROUTE)
    assert other["registration"]["confidence"] < 0.5 and len(_poor_fit_warnings(other)) == 1


def test_a_survey_that_does_not_fit_is_flagged_without_truth() -> None:
    """Survey-only confidence is a margin over the next registration; the fit is checked apart."""
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=37.0, offset=(5.0, 2.0))
    assert [w for w in evaluate(doc, lay, SETTINGS)["warnings"] if "survey fits" in w] == []
    # Another network with the same shape, every pipe twice as long: the map lies on no part of it.
    other = evaluate(doc, handmade.layout(spacing=2.0), SETTINGS)
    (note,) = [w for w in other["warnings"] if "the survey fits the map poorly" in w]
    assert "of 7 map nodes" in note


def test_a_truth_naming_no_map_node_gives_no_confidence() -> None:
    from pipetopo.evaluate.inputs import layout_geometry, map_geometry
    from pipetopo.evaluate.truth_registration import register_truth

    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE)
    reg = register_truth(map_geometry(doc), layout_geometry(lay), {}, None, SETTINGS)
    assert reg.confidence == 0.0 and reg.notes == ("no map node corresponds to a layout node",)


def _names(doc: dict) -> list[str]:
    return [v["visit"] for v in doc["visits"]]


def test_truth_that_names_its_visits_pairs_with_them_by_name() -> None:
    # Before: paired by position whatever the names said; a map listing two visits the other
    # way round was scored against each other's truth, with only a doubt in the warnings.
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE)
    names = _names(doc)
    straight = evaluate(doc, lay, SETTINGS, truth=handmade.SMALL_ROUTE, truth_names=names)
    assert straight["warnings"] == evaluate(doc, lay, SETTINGS, truth=handmade.SMALL_ROUTE)["warnings"]
    assert not any("visit" in w for w in straight["warnings"])  # same order: nothing to say
    swapped = copy.deepcopy(doc)
    swapped["visits"][1], swapped["visits"][2] = swapped["visits"][2], swapped["visits"][1]  # B, E
    by_name = evaluate(swapped, lay, SETTINGS, truth=handmade.SMALL_ROUTE, truth_names=names)
    by_position = evaluate(swapped, lay, SETTINGS, truth=handmade.SMALL_ROUTE)
    rows = {r["visit"]: r for r in straight["visits"]}
    assert {r["visit"]: r for r in by_name["visits"]} == rows  # each visit against its own truth
    assert by_name["correspondence"] == straight["correspondence"]
    assert by_name["metrics"]["visits_correct"] == 1.0
    assert by_position["visits"] != by_name["visits"]
    assert by_position["metrics"]["visits_correct"] < 1.0
    [order] = [w for w in by_name["warnings"] if "visit" in w]
    assert "visits[1] is '0002', the truth's visit 1 '0001'" in order and "by name" in order
    assert not any("do not sort" in w for w in by_name["warnings"])  # certain, not a doubt
    assert any("do not sort" in w for w in by_position["warnings"])


def test_truth_names_that_are_not_the_maps_leave_the_pairing_by_position() -> None:
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE)
    other = [f"run2-{n}" for n in _names(doc)]
    report = evaluate(doc, lay, SETTINGS, truth=handmade.SMALL_ROUTE, truth_names=other)
    alone = evaluate(doc, lay, SETTINGS, truth=handmade.SMALL_ROUTE)
    assert report["visits"] == alone["visits"] and report["metrics"] == alone["metrics"]
    [note] = [w for w in report["warnings"] if w not in alone["warnings"]]
    assert "the truth names run2-0000, run2-0001, run2-0002, run2-0003 (and 9 more), the map" in note
    assert note.endswith("paired with the visits by position")
