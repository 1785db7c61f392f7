"""Maps off the contract (section 4) are rejected up front, naming the node, visit or pipe."""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from pipetopo.errors import MapError, TruthError
from pipetopo.evaluate.inputs import check_map_doc, load_truth, map_geometry
from tests.evaluate import handmade

PATH = Path("map.json")


def _doc() -> dict[str, Any]:
    return handmade.map_doc(handmade.layout(), handmade.SMALL_ROUTE, rotation_deg=37.0, offset=(5.0, 2.0))


def _set(getter: Callable[[dict], dict], key: str, value: Any) -> Callable[[dict], None]:
    def spoil(doc: dict) -> None:
        getter(doc)[key] = value

    return spoil


def _null_xy(doc: dict) -> None:
    doc["nodes"][0]["x"] = doc["nodes"][0]["y"] = None


def _dup_edge(doc: dict) -> None:
    doc["edges"][1]["id"] = doc["edges"][0]["id"]


def _no_visits(doc: dict) -> None:
    doc["visits"] = []


CASES = [
    (_null_xy, "no x/y in a metric map"),
    (_set(lambda d: d["nodes"][1], "x", 1e300), "'x' must be a number within"),
    (_set(lambda d: d["visits"][0], "similarity", "high"), "'similarity' must be a number or null"),
    (_set(lambda d: d["visits"][0], "exits_deg", ["a"]), "exits_deg must be a list of numbers"),
    (_set(lambda d: d["nodes"][0], "exits_deg", ["a"]), "exits_deg must be a list of numbers"),
    (_set(lambda d: d["visits"][0], "decision", "maybe"), "decision must be 'new' or 'known'"),
    (_set(lambda d: d["visits"][0], "heading_deg", "north"), "'heading_deg' must be a number"),
    (_set(lambda d: d["edges"][0], "length_m", -1.0), "length_m must be a number >= 0"),
    (_dup_edge, "duplicate edge id"),
    (_no_visits, "which 'visits' does not hold"),
]


@pytest.mark.parametrize(("spoil", "message"), CASES, ids=[m for _, m in CASES])
def test_off_contract_maps_are_rejected(spoil: Callable[[dict], None], message: str) -> None:
    doc = _doc()
    check_map_doc(copy.deepcopy(doc), PATH)  # the unspoiled map passes
    spoil(doc)
    with pytest.raises(MapError, match=message):
        check_map_doc(doc, PATH)


def test_schematic_map_may_lack_positions_and_keeps_none() -> None:
    doc = _doc()
    doc["metric"] = False
    _null_xy(doc)
    check_map_doc(doc, PATH)
    for node in doc["nodes"]:
        node["x"] = node["y"] = None
    doc["metric"] = True  # no node has a position: schematic however it is labelled
    check_map_doc(doc, PATH)
    assert map_geometry(doc).metric is False


def test_a_deeply_nested_truth_is_one_error_not_a_recursion(tmp_path: Path) -> None:
    path = tmp_path / "truth.yaml"
    path.write_text("format: pipetopo.truth/1\nvisits: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(TruthError, match="nested more than"):
        load_truth(path, handmade.layout(), 1)
