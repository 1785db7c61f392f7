"""The surveyed layout: YAML and GeoJSON read alike, exits from headings, bad input named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from pipetopo.errors import LayoutError
from pipetopo.layout import dump_layout, layout_to_geojson, load_layout, parse_layout

TEE = """
format: pipetopo.layout/1
name: tee
nodes:
  - {id: A, x: 0.0, y: 0.0, kind: entry}
  - {id: B, x: 3.0, y: 0.0, kind: junction}
  - {id: C, x: 3.0, y: 4.0, kind: dead_end}
  - {id: D, x: 6.0, y: 0.0, kind: bend}
  - {id: E, x: 6.0, y: -2.0, kind: dead_end}
pipes:
  - {id: P1, from: A, to: B, diameter_m: 0.15}
  - {id: P2, from: B, to: C, diameter_m: 0.15}
  - {id: P3, from: B, to: D, diameter_m: 0.2, length_m: 3.5, heading_from_deg: 10.0, heading_to_deg: 170.0}
  - {id: P4, from: D, to: E, diameter_m: 0.2}
"""


def write(tmp_path: Path, text: str, name: str = "layout.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_exits_are_pipe_headings_from_coordinates_or_explicit(tmp_path: Path) -> None:
    layout = load_layout(write(tmp_path, TEE))
    assert layout.name == "tee"
    assert layout.entry.id == "A"
    # B: back to A (180), up to C (90), the curved P3 leaves at its explicit 10°.
    assert layout.exits_deg("B") == pytest.approx((10.0, 90.0, 180.0))
    assert layout.exits_deg("D") == pytest.approx((170.0, 270.0))
    assert layout.exits_deg("C") == pytest.approx((270.0,))
    assert layout.pipe("P2").length_m == pytest.approx(4.0)
    assert layout.pipe("P3").length_m == pytest.approx(3.5)
    assert layout.neighbours("B") == ("D", "C", "A")
    assert layout.independent_loops == 0


def test_yaml_and_geojson_round_trip_exactly(tmp_path: Path) -> None:
    layout = load_layout(write(tmp_path, TEE))
    again = load_layout(write(tmp_path, dump_layout(layout), "again.yaml"))
    assert again == layout
    geojson = write(tmp_path, json.dumps(layout_to_geojson(layout)), "layout.geojson")
    assert load_layout(geojson) == layout


def test_geojson_polyline_gives_curved_pipe_length_and_headings(tmp_path: Path) -> None:
    data = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "id": "A",
                "geometry": {"type": "Point", "coordinates": [0, 0]},
                "properties": {"kind": "entry"},
            },
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [2, 2]},
                "properties": {"id": "B", "kind": "dead_end"},
            },
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": [[0, 0], [2, 0], [2, 2]]},
                "properties": {"id": "P", "from": "A", "to": "B", "diameter_m": 0.3},
            },
        ],
    }
    layout = load_layout(write(tmp_path, json.dumps(data), "net.json"))
    pipe = layout.pipe("P")
    assert pipe.length_m == pytest.approx(4.0)
    assert pipe.heading_source_deg == pytest.approx(0.0)
    assert pipe.heading_target_deg == pytest.approx(270.0)
    assert layout.name == "net"


def test_parallel_pipes_make_a_multigraph() -> None:
    data = yaml.safe_load(TEE)
    data["pipes"].append(
        {
            "id": "P5",
            "from": "B",
            "to": "A",
            "diameter_m": 0.1,
            "length_m": 3.3,
            "heading_from_deg": 200.0,
            "heading_to_deg": 20.0,
        }
    )
    layout = parse_layout(data)
    assert layout.degree("A") == 2 and layout.degree("B") == 4
    assert layout.independent_loops == 1
    assert layout.graph().number_of_edges("A", "B") == 2


@pytest.mark.parametrize(
    ("change", "named"),
    [
        (lambda d: d["nodes"].append({"id": "B", "x": 9.0, "y": 9.0}), ["duplicate node", "B"]),
        (
            lambda d: d["pipes"].append({"id": "P2", "from": "A", "to": "C", "diameter_m": 0.1}),
            ["duplicate pipe", "P2"],
        ),
        (
            lambda d: d["pipes"].append({"id": "P9", "from": "C", "to": "Z", "diameter_m": 0.1}),
            ["unknown node", "P9", "Z"],
        ),
        (lambda d: d["pipes"].append({"id": "P7", "from": "C", "diameter_m": 0.1}), ["dangling", "P7"]),
        (lambda d: d["pipes"][1].update(length_m=0.0), ["zero", "P2"]),
        (
            lambda d: (
                d["nodes"].append({"id": "F", "x": 3.0, "y": 4.0, "kind": "dead_end"})
                or d["pipes"].append({"id": "P8", "from": "C", "to": "F", "diameter_m": 0.1})
            ),
            ["zero", "P8"],
        ),
        (lambda d: d["nodes"].append({"id": "G", "x": 20.0, "y": 0.0}), ["without any pipe", "G"]),
        (
            lambda d: d["pipes"].append(
                {"id": "P6", "from": "C", "to": "C", "diameter_m": 0.1, "length_m": 1.0}
            ),
            ["P6", "C"],
        ),
        (lambda d: d["nodes"][0].update(kind="valve"), ["kind", "A"]),
        (lambda d: d["pipes"][0].pop("diameter_m"), ["P1", "diameter_m"]),
        # Strict keys (config.check_keys): the key, where it is, every allowed key.
        (
            lambda d: d["nodes"][1].update(colour="red"),
            ["unknown key 'colour' in node B", "allowed keys: id, x, y, kind"],
        ),
        (
            lambda d: d["pipes"][2].update(material="pvc"),
            ["unknown key 'material' in pipe P3", "heading_to_deg"],
        ),
        (
            lambda d: d.update(author="me"),
            ["unknown key 'author' in the layout", "format, name, nodes, pipes"],
        ),
    ],
)
def test_bad_layouts_are_rejected_naming_the_ids(change, named: list[str]) -> None:
    data = yaml.safe_load(TEE)
    change(data)
    with pytest.raises(LayoutError) as caught:
        parse_layout(data, "bad.yaml")
    for word in named:
        assert word in str(caught.value)


def test_malformed_files_are_layout_errors(tmp_path: Path) -> None:
    with pytest.raises(LayoutError, match="malformed YAML"):
        load_layout(write(tmp_path, "nodes: [a, b\n"))
    with pytest.raises(LayoutError, match="cannot read"):
        load_layout(tmp_path / "missing.yaml")
    with pytest.raises(LayoutError, match="malformed JSON"):
        load_layout(write(tmp_path, "{not json", "x.geojson"))
    deep = '{"type": "FeatureCollection", "features": ' + "[" * 100_000 + "]" * 100_000 + "}"
    with pytest.raises(LayoutError, match=r"deep.geojson: JSON nested more than 64 levels deep"):
        load_layout(write(tmp_path, deep, "deep.geojson"))  # json's RecursionError, an input error


def test_zero_length_pump_between_coincident_nodes_can_be_merged() -> None:
    data = yaml.safe_load(TEE)
    data["nodes"].append({"id": "B2", "x": 3.0, "y": 0.0, "kind": "bend"})
    data["pipes"][2]["from"] = "B2"
    data["pipes"].append({"id": "PUMP", "from": "B", "to": "B2", "diameter_m": 0.2, "length_m": 0.0})
    with pytest.raises(LayoutError, match="PUMP"):
        parse_layout(data)
    merged = parse_layout(data, merge_zero_length=True)
    assert not merged.has_node("B2")
    assert merged.pipe("P3").source == "B"
    assert merged.degree("B") == 3


def test_coincident_nodes_joined_only_by_a_zero_length_pipe_are_named_as_such() -> None:
    """Folded, A would be left with no pipe: the message says why, not "nodes without any pipe: A"."""
    data = {
        "nodes": [{"id": "A", "x": 0.0, "y": 0.0}, {"id": "B", "x": 0.0, "y": 0.0}],
        "pipes": [{"id": "P1", "from": "A", "to": "B", "diameter_m": 0.15}],
    }
    with pytest.raises(LayoutError, match=r"node A: its only pipes are of zero length .*P1 \(A-B\)"):
        parse_layout(data, merge_zero_length=True)
    with pytest.raises(LayoutError, match="zero or invalid length: P1"):
        parse_layout(data)


def test_shared_epanet_layouts_load(shared_data: Path) -> None:
    expected = {"epanet-net1": (10, 12, 3), "epanet-anytown": (23, 42, 20), "epanet-net3": (81, 103, 23)}
    for stem, (nodes, pipes, loops) in expected.items():
        layout = load_layout(shared_data / "layouts" / f"{stem}.yaml")
        assert (len(layout.nodes), len(layout.pipes), layout.independent_loops) == (nodes, pipes, loops)
    # Net1's node 12: west to 11, east to 13, north to 2, south to 22.
    net1 = load_layout(shared_data / "layouts" / "epanet-net1.yaml")
    assert net1.exits_deg("12") == pytest.approx((0.0, 90.0, 180.0, 270.0))
    # ky4 joins a pump's two coincident ends by a zero-length pipe: one junction once merged.
    ky4_path = shared_data / "layouts" / "epanet-ky4.yaml"
    with pytest.raises(LayoutError, match="P0000"):
        load_layout(ky4_path)
    ky4 = load_layout(ky4_path, merge_zero_length=True)
    assert (len(ky4.nodes), len(ky4.pipes)) == (882, 1055)


def test_a_deeply_nested_layout_is_one_error_not_a_recursion(tmp_path: Path) -> None:
    path = tmp_path / "layout.yaml"
    path.write_text("format: pipetopo.layout/1\nnodes: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(LayoutError, match="nested more than"):
        load_layout(path)


def test_ids_and_name_are_read_as_written_not_as_yaml_types(tmp_path: Path) -> None:
    """Manhole numbers with leading zeros (the commonest survey ids) were YAML 1.1 octal
    (``0012`` node "10", ``0010`` node "8"), ``yes`` the name "True"; x/y stay numbers."""
    text = (
        TEE.replace("name: tee", "name: yes")
        .replace("id: A,", "id: 0012,")
        .replace("from: A,", "from: 0012,")
    )
    text = (
        text.replace("id: B,", "id: 0010,").replace("from: B,", "from: 0010,").replace("to: B,", "to: 0010,")
    )
    text = text.replace("id: P4,", "id: 1e3,").replace("to: E,", "to: on,").replace("id: E,", "id: on,")
    layout = load_layout(write(tmp_path, text))
    assert layout.name == "yes"
    assert [n.id for n in layout.nodes] == ["0012", "0010", "C", "D", "on"]
    assert (layout.pipes[0].id, layout.pipes[0].source, layout.pipes[0].target) == ("P1", "0012", "0010")
    assert layout.pipes[3].id == "1e3" and layout.pipes[3].target == "on"
    assert (layout.nodes[1].x, layout.nodes[1].y) == (3.0, 0.0)
    assert load_layout(write(tmp_path, dump_layout(layout), "again.yaml")) == layout  # round trip


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("name: tee", "name: [a, b]"), r"'name' must be text, got a list \['a', 'b'\]"),
        (("id: C,", "id: ~,"), r"node #3 id must be a non-empty name \(text\), got null"),
    ],
)
def test_a_name_that_is_no_text_is_refused_in_yaml_s_words(
    tmp_path: Path, change: tuple[str, str], message: str
) -> None:
    with pytest.raises(LayoutError, match=message):
        load_layout(write(tmp_path, TEE.replace(*change)))


@pytest.mark.parametrize("name", ["layout.geojson", "survey.txt"])
def test_a_geojson_layout_with_a_byte_order_mark_is_read(tmp_path: Path, name: str) -> None:
    """As Windows tools save it: refused before ('Unexpected UTF-8 BOM'), YAML with one was read."""
    expected = load_layout(write(tmp_path, TEE))
    text = json.dumps(layout_to_geojson(expected))
    (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    layout = load_layout(tmp_path / name)
    assert [n.id for n in layout.nodes] == [n.id for n in expected.nodes]
    assert [(p.id, p.source, p.target) for p in layout.pipes] == [
        (p.id, p.source, p.target) for p in expected.pipes
    ]


@pytest.mark.parametrize(
    ("line", "spoilt", "named"),
    [
        ("{id: B, x: 3.0,", "{id: B, x: 1" + "0" * 400 + ",", "node B: 'x' must be a finite number"),
        ("{id: C, x: 3.0, y: 4.0,", "{id: C, x: 3.0, y: -1" + "0" * 400 + ",", "node C: 'y'"),
        ("to: B, diameter_m: 0.15}", "to: B, diameter_m: 1" + "0" * 400 + "}", "pipe P1: 'diameter_m'"),
        ("length_m: 3.5,", "length_m: 1" + "0" * 400 + ",", "pipe P3: 'length_m'"),
        ("heading_from_deg: 10.0,", "heading_from_deg: 1" + "0" * 400 + ",", "pipe P3: 'heading_from_deg'"),
    ],
)
def test_a_yaml_integer_beyond_a_double_is_a_layout_error_naming_the_field(
    tmp_path: Path, line: str, spoilt: str, named: str
) -> None:
    """YAML reads 10**400 as an int, and math.isfinite() on it raised OverflowError (exit 3)."""
    assert line in TEE
    path = write(tmp_path, TEE.replace(line, spoilt, 1))
    with pytest.raises(LayoutError) as caught:
        load_layout(path)
    assert (
        str(caught.value)
        == f"{path}: {named}"
        + ("" if named.endswith("number") else " must be a finite number")
        + ", got an integer beyond ±1.8e+308"
    )
