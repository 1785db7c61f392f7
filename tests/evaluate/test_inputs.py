"""Maps off the contract (section 4) are rejected up front, naming the node, visit or pipe."""

from __future__ import annotations

import copy
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from pipetopo.errors import MapError, TruthError
from pipetopo.evaluate.inputs import check_map_doc, load_map, load_truth, map_geometry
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
    (
        _set(lambda d: d["edges"][0], "heading_source_deg", float("nan")),
        r"edges\[0\]\.heading_source_deg: NaN",
    ),
    (_set(lambda d: d, "config", {"k": float("inf")}), r"config\.k: NaN or Infinity is not a JSON number"),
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


def test_headings_are_read_modulo_360() -> None:
    """Headings off [0, 360) are valid (validate takes them too) and evaluate to the same report."""
    from pipetopo.config import default_config
    from pipetopo.evaluate.core import evaluate

    doc = _doc()
    turned = copy.deepcopy(doc)
    for k, node in enumerate(turned["nodes"]):
        node["exits_deg"] = [h + (720.0 if k % 2 else -360.0) for h in node["exits_deg"]]
    for edge in turned["edges"]:
        edge["heading_source_deg"] -= 360.0
        edge["heading_target_deg"] += 1080.0
    check_map_doc(turned, PATH)
    settings = default_config().evaluate
    truth = list(handmade.SMALL_ROUTE)
    for with_truth in (truth, None):
        plain, shifted = (
            evaluate(doc, handmade.layout(), settings, with_truth),
            evaluate(turned, handmade.layout(), settings, with_truth),
        )
        assert shifted["metrics"] == plain["metrics"] and shifted["correspondence"] == plain["correspondence"]
        assert plain["metrics"]["exit_count_accuracy"] == 1.0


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


@pytest.mark.parametrize(
    ("spoil", "where"),
    [
        (_set(lambda d: d["nodes"][1], "kind", "tee"), "nodes[1].kind"),
        (_set(lambda d: d["edges"][0], "label", 0), "edges[0].label"),
        (
            _set(lambda d: d["nodes"][0], "exits", [{"heading_deg": 0.0, "pipe": "P99"}]),
            "nodes[0].exits[0].pipe",
        ),
    ],
)
def test_load_map_applies_the_rule_validate_applies(
    tmp_path: Path, spoil: Callable[[dict], None], where: str
) -> None:
    """What the schema or the references reject, evaluate rejects too, naming the same place."""
    from pipetopo.schemas import validate_file

    doc = _doc() | {"config": {}}
    path = tmp_path / "map.json"
    path.write_text(json.dumps(doc))
    assert load_map(path).doc == doc and validate_file(path).valid
    spoil(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(MapError, match=re.escape(where)):
        load_map(path)
    assert [p.where for p in validate_file(path).problems] == [where]
