"""Map files carry the judged exits (contract section 4); maps written before them still load."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from pipetopo.config import config_to_dict, default_config
from pipetopo.evaluate.inputs import load_map
from pipetopo.io.outputs import OutputFolder
from pipetopo.mapping import build_map, graph_io, identify
from pipetopo.schemas.validate import validate_file
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations
from tests.mapping.test_map_exits import pair_layout

CONFIG = default_config()
CONTRACT = {"heading_deg", "pipe", "confidence", "driven"}


def unexplored_map() -> build_map.TopoMap:
    """The pair layout with the pipe from C to its dead end never driven, and a wall mark at a
    visit of J: one counted undriven exit and one rejected detection."""
    layout = pair_layout(90.0)
    route = [s for s in route_explore(layout, 1) if s[0] != "D" and s[1] != "P4"]
    route = [s for k, s in enumerate(route) if k == 0 or route[k - 1][0] != s[0]]
    route = route[: max(k for k, s in enumerate(route) if s[0] == "C") + 1]  # ends at C: partial
    sim = simulate_observations(layout, route, SensorErrors(), 1)
    observations = list(sim.observations)
    k = [i for i, t in enumerate(sim.truth) if t == "J"][1]
    mark = (observations[k].exits_deg[0] + 180.0) % 360.0
    observations[k] = dataclasses.replace(
        observations[k], exits_deg=tuple(sorted((*observations[k].exits_deg, mark)))
    )
    confidences = [tuple(0.9 for _ in o.exits_deg) for o in observations]
    result = identify.run(tuple(observations), CONFIG.identify, sim.appearance)
    return build_map.run(result, tuple(observations), CONFIG.map, CONFIG.identify, "exits", confidences)


def written(tmp_path: Path) -> tuple[build_map.TopoMap, OutputFolder]:
    topomap = unexplored_map()
    out = OutputFolder(tmp_path / "out")
    graph_io.write_map(out, topomap, config_to_dict(CONFIG))
    return topomap, out


def test_every_map_file_gives_the_exits_and_the_unexplored_ones(tmp_path: Path) -> None:
    topomap, out = written(tmp_path)
    assert len(topomap.unexplored_exits) == 1
    assert sum(len(n.uncounted_exits) for n in topomap.nodes) == 1
    data = graph_io.read_map_json(out.map_json)
    for node in data["nodes"]:
        assert len(node["exits"]) == len(node["exits_deg"])
        assert all(set(e) >= CONTRACT for e in node["exits"] + node.get("uncounted_exits", []))
        assert [e["heading_deg"] for e in node["exits"]] == node["exits_deg"]
    ((node, heading, confidence),) = topomap.unexplored_exits
    assert data["unexplored_exits"] == [
        {"node": node, "heading_deg": round(heading, 6), "confidence": round(confidence, 6)}
    ]
    assert validate_file(out.map_json).valid
    graph = graph_io.read_graphml(out.map_graphml)
    assert json.loads(graph.graph["unexplored_exits"]) == data["unexplored_exits"]
    for record in data["nodes"]:
        assert graph.nodes[record["id"]]["exits"] == record["exits"]
        assert graph.nodes[record["id"]]["uncounted_exits"] == record.get("uncounted_exits", [])
    from_graphml = graph_io.map_doc_from_graphml(out.map_graphml)
    assert from_graphml["unexplored_exits"] == data["unexplored_exits"]
    assert [n["exits"] for n in from_graphml["nodes"]] == [n["exits"] for n in data["nodes"]]
    geojson = json.loads(out.map_geojson.read_text())
    assert geojson["unexplored_exits"] == data["unexplored_exits"]
    points = {f["id"]: f["properties"] for f in geojson["features"] if f["geometry"]["type"] == "Point"}
    assert all(points[n["id"]]["exits"] == n["exits"] for n in data["nodes"])


def test_a_map_written_before_judged_exits_still_loads(tmp_path: Path) -> None:
    _, out = written(tmp_path)
    data = json.loads(out.map_json.read_text())
    # The pipetopo.map/1 map of before: exits {heading_deg, pipe, seen}, nothing else.
    data.pop("unexplored_exits")
    for node in data["nodes"]:
        node.pop("uncounted_exits", None)
        node["exits"] = [
            {"heading_deg": e["heading_deg"], "pipe": e["pipe"], "seen": e["seen"]} for e in node["exits"]
        ]
    old = tmp_path / "old" / "map.json"
    old.parent.mkdir()
    old.write_text(json.dumps(data))
    assert graph_io.read_map_json(old)["nodes"][0]["exits"][0].keys() == {"heading_deg", "pipe", "seen"}
    assert load_map(old).doc["nodes"] == data["nodes"]
    assert validate_file(old).valid


def test_a_confidence_off_its_range_is_invalid(tmp_path: Path) -> None:
    _, out = written(tmp_path)
    data = json.loads(out.map_json.read_text())
    data["nodes"][0]["exits"][0]["confidence"] = 1.5
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    result = validate_file(bad, "map")
    assert not result.valid and "confidence" in result.problems[0].where
