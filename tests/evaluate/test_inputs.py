"""Maps off the contract (section 4) are rejected up front, naming the node, visit or pipe."""

from __future__ import annotations

import copy
import json
import os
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


def _listed_twice(doc: dict) -> None:
    doc["nodes"][1]["visits"].append(doc["nodes"][0]["visits"][0])


def _listed_elsewhere(doc: dict) -> None:
    name = doc["nodes"][0]["visits"].pop(0)
    doc["nodes"][1]["visits"].append(name)


def _unlisted(doc: dict) -> None:
    name = doc["visits"][0]["visit"]
    for node in doc["nodes"]:
        node["visits"] = [v for v in node["visits"] if v != name]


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
        _set(lambda d: d["edges"][0], "heading_target_deg", "north"),
        "'heading_target_deg' must be a number or null",
    ),
    (
        _set(lambda d: d["edges"][0], "heading_source_deg", float("nan")),
        r"edges\[0\]\.heading_source_deg: NaN",
    ),
    (_set(lambda d: d, "config", {"k": float("inf")}), r"config\.k: NaN or Infinity is not a JSON number"),
    (_dup_edge, "edge ids repeated"),
    (_no_visits, "which 'visits' does not hold"),
    # evaluate reads visits[].node, the GraphML form the nodes' lists: a map must not say both.
    (_listed_twice, r"nodes\[1\]\.visits: lists visit '.+', which node 'm0' lists too"),
    (_listed_elsewhere, r"nodes\[1\]\.visits: lists visit '.+', which visits\[\d+\] places at node"),
    (_unlisted, r"visits\[0\]: visit '.+' is at node '.+', whose 'visits' list does not hold it"),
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


def test_truth_visits_are_the_node_names_written_not_yaml_types(tmp_path: Path) -> None:
    """``visits: [0012, ...]`` (manhole numbers) was read as [10, ...] (YAML 1.1 octal): refused
    against the same survey as GeoJSON ("nodes the layout does not have: 10")."""
    from pipetopo.layout import load_layout

    text = TEE_LAYOUT
    for old, new in (("A", "0012"), ("B", "yes")):
        text = text.replace(f"id: {old},", f"id: {new},").replace(f"from: {old},", f"from: {new},")
        text = text.replace(f"to: {old},", f"to: {new},")
    (tmp_path / "layout.yaml").write_text(text)
    layout = load_layout(tmp_path / "layout.yaml")
    path = tmp_path / "truth.yaml"
    path.write_text(
        "format: pipetopo.truth/1\nlayout: layout.yaml\nvisits: [0012, yes, C, yes, 0012]\n"
        "visit_truth:\n  - {visit: '0000', arrive_via: null, leave_via: 007}\n"
    )
    truth = load_truth(path, layout, 5)
    assert truth.visits == ("0012", "yes", "C", "yes", "0012")
    assert truth.driven == ("007",)  # the layout's pipe "007", not the number 7


@pytest.mark.parametrize(
    ("records", "names", "why"),
    [
        ("[{visit: 0012}, {visit: yes}, {visit: '3'}]", ("0012", "yes", "3"), None),  # as written
        ("[{visit: a}, {visit: b}]", None, "2 visit_truth records for 3 visits"),
        ("[{visit: a}, {visit: b}, {visit: a}]", None, "visit_truth names visit 'a' twice"),
        ("[{visit: a}, {node: B}, {visit: c}]", None, "visit_truth[1] names no visit"),
        ("[{visit: a}, {visit: null}, {visit: c}]", None, "visit_truth[1] names no visit"),
        ("[{node: A}, {node: B}, {node: A}]", None, None),  # no names at all: nothing to say
        ("{visit: a}", None, None),
    ],
)
def test_truth_names_its_visits_only_where_every_record_names_its_own(
    tmp_path: Path, records: str, names: tuple[str, ...] | None, why: str | None
) -> None:
    path = tmp_path / "truth.yaml"
    path.write_text(f"format: pipetopo.truth/1\nvisits: [A, B, A]\nvisit_truth: {records}\n")
    truth = load_truth(path, handmade.layout(), 3)
    assert truth.names == names
    # Names that cannot pair by name say why (the report's warnings), not a silent fallback.
    if why is None:
        assert truth.names_note is None
    else:
        assert truth.names_note is not None and f"({why}): truth was paired by position" in truth.names_note


TEE_LAYOUT = """format: pipetopo.layout/1
nodes:
  - {id: A, x: 0.0, y: 0.0, kind: entry}
  - {id: B, x: 3.0, y: 0.0, kind: junction}
  - {id: C, x: 3.0, y: 4.0, kind: dead_end}
pipes:
  - {id: P1, from: A, to: B, diameter_m: 0.15}
  - {id: "007", from: B, to: C, diameter_m: 0.15}
"""


def _each(what: str, key: str, value: Any) -> Callable[[dict], None]:
    def spoil(doc: dict) -> None:
        for item in doc[what]:
            item[key] = value

    return spoil


def _schematic_one_without_xy(doc: dict) -> None:
    doc["metric"] = False
    doc["nodes"][1]["x"] = doc["nodes"][1]["y"] = None


def _integer_ids(doc: dict) -> None:
    number = {n["id"]: k for k, n in enumerate(doc["nodes"])}
    for node in doc["nodes"]:
        node["id"] = number[node["id"]]
    for edge in doc["edges"]:
        edge["source"], edge["target"] = number[edge["source"]], number[edge["target"]]
    for visit in doc["visits"]:
        visit["node"] = number[visit["node"]]


def _no_nodes(doc: dict) -> None:
    doc["nodes"], doc["edges"], doc["visits"] = [], [], []


def _repeat_node(doc: dict) -> None:
    doc["nodes"].append(copy.deepcopy(doc["nodes"][0]))


def _edge_one_and_text_one(doc: dict) -> None:
    doc["edges"][0]["id"], doc["edges"][1]["id"] = 7, "7"


def _reverse_visits(doc: dict) -> None:
    doc["visits"].reverse()


def _swap_visits(doc: dict) -> None:
    doc["visits"][3], doc["visits"][4] = doc["visits"][4], doc["visits"][3]


def _visit_twice(doc: dict) -> None:
    doc["visits"][4]["visit"] = doc["visits"][3]["visit"]


def _numbered_visits(prefix: str, width: int) -> Callable[[dict], None]:
    """Visits renamed ``prefix`` + their number, unpadded (``v9`` before ``v10``) or padded."""

    def spoil(doc: dict) -> None:
        new = {v["visit"]: f"{prefix}{k + 1:0{width}d}" for k, v in enumerate(doc["visits"])}
        for visit in doc["visits"]:
            visit["visit"] = new[visit["visit"]]
        for node in doc["nodes"]:
            node["visits"] = [new[v] for v in node["visits"]]

    return spoil


BEYOND = 10**400  # an integer JSON and YAML allow; math.isfinite() on it raises OverflowError
TOO_LARGE = "an integer beyond ±1.8e+308"

# Maps other tools write to contract section 4 (keys it defines typed as it says, the rest free).
ACCEPTED = {
    "kind manhole": _set(lambda d: d["nodes"][1], "kind", "manhole"),
    "kind unknown": _set(lambda d: d["nodes"][1], "kind", "unknown"),
    "kind tee": _set(lambda d: d["nodes"][0], "kind", "tee"),
    "x/y null, metric false": _schematic_one_without_xy,
    "label a string": _each("edges", "label", "first"),
    "label 0": _each("edges", "label", 0),
    "integer ids": _integer_ids,
    "traversals null": _each("edges", "traversals", None),
    "warnings objects": _set(lambda d: d, "warnings", [{"code": "drift", "text": "high"}]),
    "frame an object": _set(lambda d: d, "frame", {"x": "east", "units": "m"}),
    "metric yes": _set(lambda d: d, "metric", "yes"),
    # Visit order is name order, as text or by the names' numbers (another tool's v9, v10).
    "visits v1..v13": _numbered_visits("v", 1),
    "visits 1..13": _numbered_visits("", 1),
    "visits run-001..": _numbered_visits("run-", 3),
    # Another tool's visit names need not sort (contract section 4 says nothing of them); the
    # order doubt is a warning of the evaluation (tests/cli/test_validate.py), not a refusal.
    "visits reversed": _reverse_visits,
    "two visits swapped": _swap_visits,
    "an integer within a double": _set(lambda d: d["edges"][0], "length_m", 10**300),
}
REFUSED = {
    "ids 1 and '1'": (
        handmade.one_and_text_one_ids,
        r"node ids repeated: 1 and '1' \(ids are compared as text",
        "1 and '1'",
    ),
    "edge ids 7 and '7'": (_edge_one_and_text_one, "edge ids repeated: 7 and '7'", "7 and '7'"),
    "a visit twice": (_visit_twice, r"visit '0003' is listed twice \(visits\[3\] and visits\[4\]\)", "twice"),
    **{
        f"{where} 10**400": (spoil, re.escape(f"{where}: {TOO_LARGE}"), f"{where}: {TOO_LARGE}")
        for where, spoil in (
            ("nodes[1].x", _set(lambda d: d["nodes"][1], "x", BEYOND)),
            ("nodes[0].exits_deg[0]", _set(lambda d: d["nodes"][0], "exits_deg", [BEYOND])),
            ("edges[0].length_m", _set(lambda d: d["edges"][0], "length_m", BEYOND)),
            ("edges[0].heading_source_deg", _set(lambda d: d["edges"][0], "heading_source_deg", -BEYOND)),
            ("visits[2].similarity", _set(lambda d: d["visits"][2], "similarity", BEYOND)),
            ("visits[2].heading_deg", _set(lambda d: d["visits"][2], "heading_deg", BEYOND)),
            ("visits[2].exits_deg[0]", _set(lambda d: d["visits"][2], "exits_deg", [BEYOND])),
            ("edges[0].traversals", _set(lambda d: d["edges"][0], "traversals", BEYOND)),
        )
    },
    "a node id twice": (_repeat_node, "node ids repeated", "ids repeated"),
    "an edge naming no node": (
        _set(lambda d: d["edges"][0], "target", "nowhere"),
        "names unknown node 'nowhere'",
        "'nowhere' is not a node of the map",
    ),
    "NaN": (
        _set(lambda d: d["nodes"][0], "exits_deg", [float("nan")]),
        r"nodes\[0\]\.exits_deg\[0\]: NaN",
        "NaN or Infinity",
    ),
    # usage.md: "a valid map is one evaluate reads"; validate once called this one valid.
    "no nodes": (_no_nodes, "the map has no nodes", "the map has no nodes"),
}


def _write(tmp_path: Path, doc: dict) -> Path:
    path = tmp_path / "map.json"
    path.write_text(json.dumps(doc | {"config": {}}))
    return path


@pytest.mark.parametrize("spoil", ACCEPTED.values(), ids=ACCEPTED.keys())
def test_maps_other_tools_write_are_accepted_by_evaluate_and_validate(
    tmp_path: Path, spoil: Callable[[dict], None]
) -> None:
    """The contract is the rule: what it does not define or type, neither command refuses."""
    from pipetopo.schemas import validate_file

    doc = _doc()
    spoil(doc)
    path = _write(tmp_path, doc)
    assert load_map(path).doc == doc | {"config": {}}
    assert validate_file(path).problems == ()


def test_a_networkx_graphml_without_positions_or_labels_is_accepted(tmp_path: Path) -> None:
    import networkx as nx

    from pipetopo.schemas import validate_file

    doc, graph = _doc(), nx.MultiGraph()
    for node in doc["nodes"]:
        graph.add_node(
            node["id"],
            kind="manhole",
            exits_deg=json.dumps(node["exits_deg"]),
            visits=json.dumps(node["visits"]),
        )
    for edge in doc["edges"]:
        graph.add_edge(edge["source"], edge["target"], key=edge["id"], length_m=edge["length_m"])
    path = tmp_path / "map.graphml"
    nx.write_graphml(graph, path)
    loaded = load_map(path).doc
    assert [(n["x"], n["y"], n["kind"]) for n in loaded["nodes"]] == [(None, None, "manhole")] * len(
        doc["nodes"]
    )
    assert {e["label"] for e in loaded["edges"]} == {None}
    assert validate_file(path).problems == ()


@pytest.mark.parametrize(("spoil", "evaluate_says", "validate_says"), REFUSED.values(), ids=REFUSED.keys())
def test_real_errors_are_refused_by_evaluate_and_validate(
    tmp_path: Path, spoil: Callable[[dict], None], evaluate_says: str, validate_says: str
) -> None:
    from pipetopo.schemas import validate_file

    doc = _doc()
    spoil(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(MapError, match=evaluate_says):
        load_map(path)
    problems = validate_file(path).problems
    assert problems and validate_says in str(problems[0])


def test_a_fifo_map_is_refused_by_its_type_unopened(tmp_path: Path) -> None:
    """Not 'no such map file': the path is there, and is refused as layouts and truths are."""
    fifo = tmp_path / "map.json"
    os.mkfifo(fifo)
    for given in (fifo, tmp_path):
        with pytest.raises(
            MapError, match=r"map is not a regular file \(a FIFO, device or socket\); not read"
        ):
            load_map(given)
    with pytest.raises(MapError, match="no such map file or folder"):
        load_map(tmp_path / "absent.json")


def test_a_deeply_nested_map_is_one_error_for_evaluate_and_validate(tmp_path: Path) -> None:
    """json recurses per level: 100 000 brackets were a RecursionError (an internal error)."""
    import networkx as nx

    from pipetopo.schemas import validate_file

    nested = "[" * 100_000 + "]" * 100_000
    deep = "JSON nested more than 64 levels deep; not a pipetopo file"
    path = _write(tmp_path, _doc())
    path.write_text(path.read_text()[:-1] + f', "extra": {nested}}}')
    graph = nx.MultiGraph()
    graph.add_node("N0", exits_deg=nested, visits="[]")
    graphml = tmp_path / "map.graphml"
    nx.write_graphml(graph, graphml)
    for given, says in ((path, deep), (graphml, f"node N0: attribute 'exits_deg': {deep}")):
        with pytest.raises(MapError) as caught:
            load_map(given)
        assert str(caught.value) == f"{given}: {says}"
        assert [str(p) for p in validate_file(given).problems] == [f"{given}: {says}"]
