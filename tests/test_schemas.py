"""The JSON Schemas of map.json and report.json: valid schemas, in sync with docs/, true to the writer."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator

from pipetopo.config import config_to_dict, default_config
from pipetopo.io.atomic import dumps_json
from pipetopo.mapping import build_map, graph_io, identify
from pipetopo.schemas import check_json, schema
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

REPO = Path(__file__).resolve().parents[1]
CONFIG = default_config()


@pytest.fixture(scope="module")
def map_doc() -> dict:
    layout = random_layout(9, 1, 4)
    sim = simulate_observations(layout, route_explore(layout, 4), SensorErrors(), 4, odometry=True)
    result = identify.run(sim.observations, CONFIG.identify, sim.appearance)
    topomap = build_map.run(result, sim.observations, CONFIG.map, CONFIG.identify, "schemas")
    # Through JSON, as a reader sees map.json.
    return json.loads(dumps_json(graph_io.map_to_dict(topomap, config_to_dict(CONFIG))))


@pytest.mark.parametrize("kind", ["map", "report"])
def test_schemas_are_valid_and_docs_hold_the_same_copy(kind: str) -> None:
    Draft202012Validator.check_schema(schema(kind))
    shipped = REPO / "pipetopo" / "schemas" / f"{kind}.schema.json"
    assert (REPO / "docs" / "schemas" / f"{kind}.schema.json").read_bytes() == shipped.read_bytes()


def test_the_writers_map_is_valid(map_doc: dict) -> None:
    assert check_json(map_doc, "map") == []


def _set(doc: dict, path: tuple, value: object) -> None:
    for key in path[:-1]:
        doc = doc[key]
    if value is KeyError:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


@pytest.mark.parametrize(
    ("path", "value", "where"),
    [
        (("format",), "pipetopo.map/2", "format"),
        (("nodes",), KeyError, ""),
        (("nodes", 1, "kind"), 5, "nodes[1].kind"),
        (("nodes", 0, "x"), "3.0", "nodes[0].x"),
        (("nodes", 0, "exits_deg", 0), "north", "nodes[0].exits_deg[0]"),
        (("nodes", 0, "exits_deg", 0), float("nan"), "nodes[0].exits_deg[0]"),
        (("visits", 0, "similarity"), float("inf"), "visits[0].similarity"),
        (("edges", 0, "length_m"), -1.0, "edges[0].length_m"),
        (("edges", 0, "traversals"), -1, "edges[0].traversals"),
        (("edges", 0, "heading_source_deg"), "north", "edges[0].heading_source_deg"),
        (("visits", 0, "heading_deg"), "north", "visits[0].heading_deg"),
        (("visits", 2, "decision"), "maybe", "visits[2].decision"),
        (("visits", 0, "heading_deg"), KeyError, "visits[0]"),
        (("edges", 0, "target"), "N999", "edges[0].target"),
        (("visits", 1, "node"), "N999", "visits[1].node"),
    ],
)
def test_hand_broken_maps_are_caught_where_they_break(
    map_doc: dict, path: tuple, value: object, where: str
) -> None:
    broken = copy.deepcopy(map_doc)
    _set(broken, path, value)
    problems = check_json(broken, "map")
    assert problems and where in [p.where for p in problems], problems


def test_headings_are_any_finite_number_read_modulo_360(map_doc: dict) -> None:
    """The contract gives headings no range; evaluate reads them modulo 360, so validate takes them."""
    turned = copy.deepcopy(map_doc)
    turned["nodes"][0]["exits_deg"] = [h + 720.0 for h in turned["nodes"][0]["exits_deg"]]
    turned["edges"][0]["heading_source_deg"] -= 400.0
    turned["visits"][0]["exits_deg"] = [-90.0]
    assert check_json(turned, "map") == []


def test_repeated_ids_are_caught(map_doc: dict) -> None:
    broken = copy.deepcopy(map_doc)
    broken["edges"].append(copy.deepcopy(broken["edges"][0]))
    assert [p.where for p in check_json(broken, "map")] == ["edges"]
