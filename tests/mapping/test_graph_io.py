"""Map files: GraphML round trip through networkx, map.json and GeoJSON content, atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import networkx as nx
import pytest

from pipetopo.config import config_to_dict, default_config
from pipetopo.errors import MapError
from pipetopo.io.outputs import OutputFolder
from pipetopo.mapping import build_map, graph_io, identify, plot
from pipetopo.mapping.build_map import TopoMap
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

CONFIG = default_config()


def a_map(seed: int = 5, odometry: bool = True) -> TopoMap:
    layout = random_layout(12, 2, seed)
    sim = simulate_observations(layout, route_explore(layout, seed), SensorErrors(), seed, odometry=odometry)
    result = identify.run(sim.observations, CONFIG.identify, sim.appearance)
    return build_map.run(result, sim.observations, CONFIG.map, CONFIG.identify, "round-trip")


def write(tmp_path: Path, topomap: TopoMap) -> OutputFolder:
    out = OutputFolder(tmp_path / "out")
    graph_io.write_map(out, topomap, config_to_dict(CONFIG), plot.render_png(topomap, CONFIG.map))
    return out


def test_graphml_round_trips_through_networkx(tmp_path: Path) -> None:
    topomap = a_map()
    out = write(tmp_path, topomap)
    graph = graph_io.read_graphml(out.map_graphml)
    assert isinstance(graph, nx.MultiGraph)
    assert graph.graph["format"] == "pipetopo.map/1" and graph.graph["mission"] == "round-trip"
    assert sorted(graph.nodes) == sorted(n.id for n in topomap.nodes)
    for node in topomap.nodes:
        data = graph.nodes[node.id]
        assert data["kind"] == node.kind
        assert data["exits_deg"] == pytest.approx(list(node.exits_deg), abs=1e-6)
        assert data["exit_pipes"] == [e.pipe for e in node.exits]
        assert data["visits"] == list(node.visits)
        assert (data["x"], data["y"]) == pytest.approx((node.x, node.y), abs=1e-6)
    edges = {key: data for _, _, key, data in graph.edges(keys=True, data=True)}
    assert sorted(edges) == sorted(e.id for e in topomap.edges)
    for edge in topomap.edges:
        data = edges[edge.id]
        assert (data["source"], data["target"], data["label"], data["traversals"]) == (
            edge.source,
            edge.target,
            edge.label,
            edge.traversals,
        )
        assert data["length_m"] == pytest.approx(edge.length_m, abs=1e-6)
        assert data["heading_source_deg"] == pytest.approx(edge.heading_source_deg, abs=1e-6)
    # Plain networkx reads it too (the JSON strings stay strings there).
    plain = nx.read_graphml(out.map_graphml, force_multigraph=True)
    assert nx.is_isomorphic(plain, topomap.graph())


def test_map_json_has_the_contract_keys(tmp_path: Path) -> None:
    topomap = a_map()
    out = write(tmp_path, topomap)
    data = graph_io.read_map_json(out.map_json)
    assert data["format"] == "pipetopo.map/1" and data["mission"] == "round-trip"
    assert data["config"] == json.loads(json.dumps(config_to_dict(CONFIG)))
    assert [n["id"] for n in data["nodes"]] == [n.id for n in topomap.nodes]
    assert len(data["edges"]) == len(topomap.edges)
    assert [v["visit"] for v in data["visits"]] == [v.visit for v in topomap.visits]
    assert {v["decision"] for v in data["visits"]} == {"new", "known"}
    assert all("evidence" in v for v in data["visits"])


def test_geojson_points_and_lines(tmp_path: Path) -> None:
    topomap = a_map()
    out = write(tmp_path, topomap)
    data = json.loads(out.map_geojson.read_text())
    assert data["type"] == "FeatureCollection"
    points = [f for f in data["features"] if f["geometry"]["type"] == "Point"]
    lines = [f for f in data["features"] if f["geometry"]["type"] == "LineString"]
    assert len(points) == len(topomap.nodes) and len(lines) == len(topomap.edges)
    where = {f["properties"]["id"]: f["geometry"]["coordinates"] for f in points}
    for line in lines:
        assert line["geometry"]["coordinates"] == [
            where[line["properties"]["from"]],
            where[line["properties"]["to"]],
        ]


def test_outputs_are_byte_identical(tmp_path: Path) -> None:
    first = write(tmp_path / "a", a_map())
    second = write(tmp_path / "b", a_map())
    for name in ("map.json", "map.graphml", "map.geojson", "map.png"):
        assert (first.root / name).read_bytes() == (second.root / name).read_bytes(), name
    assert (first.root / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_maps_without_lengths_write_and_read(tmp_path: Path) -> None:
    topomap = a_map(odometry=False)
    out = write(tmp_path, topomap)
    data = graph_io.read_map_json(out.map_json)
    assert all(e["length_m"] is None for e in data["edges"]) and data["metric"] is False
    graph = graph_io.read_graphml(out.map_graphml)
    assert all("length_m" not in d for _, _, d in graph.edges(data=True))


def test_a_failure_leaves_no_half_written_map(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = OutputFolder(tmp_path / "out")

    def broken(*_: object) -> dict:
        raise RuntimeError("disk full")

    monkeypatch.setattr(graph_io, "map_to_dict", broken)
    with pytest.raises(RuntimeError):
        graph_io.write_map(out, a_map(), {}, None)
    assert not out.root.exists() or not any(out.root.iterdir())


@pytest.mark.parametrize(
    "text, message",
    [
        ("not json", "malformed JSON"),
        ('{"format": "other/1"}', "format must be"),
        (
            '{"format": "pipetopo.map/1", "mission": "m", "config": {}, "nodes": [], "edges": []}',
            "missing key",
        ),
        (
            '{"format": "pipetopo.map/1", "mission": "m", "config": {}, "nodes": [{"id": "N0"}], "edges": [],'
            ' "visits": []}',
            "lacks",
        ),
        (
            '{"format": "pipetopo.map/1", "mission": "m", "config": {}, "nodes": [], "edges": [{"id": "P1",'
            ' "source": "N0", "target": "N1", "label": 1, "length_m": 1, "heading_source_deg": 0,'
            ' "heading_target_deg": 180, "traversals": 1}], "visits": []}',
            "unknown node",
        ),
    ],
)
def test_bad_map_json_is_rejected(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "map.json"
    path.write_text(text)
    with pytest.raises(MapError, match=message):
        graph_io.read_map_json(path)


def test_bad_graphml_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "map.graphml"
    path.write_text("<graphml><broken")
    with pytest.raises(MapError):
        graph_io.read_graphml(path)
    with pytest.raises(MapError):
        graph_io.read_graphml(tmp_path / "missing.graphml")


@pytest.mark.parametrize(
    ("key", "value", "shown"),
    [
        ("x", "nan", "nan"),
        ("y", "-INF", "-inf"),
        ("x", "1" + "0" * 400, "inf"),  # a GraphML double: float() of it is inf
        ("exits_deg", "[NaN]", "nan"),  # a JSON list attribute: Python's json takes NaN
        ("exits_deg", "[1" + "0" * 400 + "]", "an integer beyond ±1.8e+308"),
    ],
)
def test_a_graphml_number_that_is_not_finite_is_named_in_graphml_terms(
    tmp_path: Path, key: str, value: str, shown: str
) -> None:
    """Not "NaN or Infinity is not a JSON number (RFC 8259)": GraphML has its NaN and INF."""
    import re

    out = write(tmp_path, a_map())
    text = out.map_graphml.read_text()
    first = re.search(rf'<node id="([^"]+)">(?:(?!</node>).)*?<data key="{key}">[^<]*</data>', text, re.S)
    assert first is not None
    node = first.group(1)
    start, end = first.span()
    spoilt = re.sub(rf'<data key="{key}">[^<]*</data>', f'<data key="{key}">{value}</data>', text[start:end])
    out.map_graphml.write_text(text[:start] + spoilt + text[end:])
    with pytest.raises(MapError) as caught:
        graph_io.map_doc_from_graphml(out.map_graphml)
    message = caught.value.message
    assert message.startswith(f"node {node} {key}: {shown} is not a finite number")
    assert "JSON" not in message and "GraphML" in message
