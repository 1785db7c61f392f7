"""``pipetopo validate`` on real outputs (build-map of tree6, its evaluation) and hand-broken ones.

The build also checks build-map's stitch warnings: listed at -v, counted once at the end.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from tests.evaluate import handmade

REPO = Path(__file__).resolve().parents[2]
TREE6 = REPO / "sample_missions" / "tree6"


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict:
    if not TREE6.is_dir():
        pytest.skip("sample mission tree6 is not there")
    root = tmp_path_factory.mktemp("validate")
    runner = CliRunner()
    mapped = runner.invoke(cli, ["-v", "build-map", str(TREE6), "--out", str(root / "out")])
    assert mapped.exit_code == 0, mapped.output
    evaluated = runner.invoke(
        cli,
        [
            "-q",
            "evaluate",
            str(root / "out"),
            "--layout",
            str(TREE6 / "layout.yaml"),
            "--truth",
            str(TREE6 / "truth.yaml"),
            "--out",
            str(root / "eval"),
        ],
    )
    assert evaluated.exit_code == 0, evaluated.output
    return {"root": root, "out": root / "out", "report": root / "eval" / "report.json", "log": mapped.stderr}


def validate(*args: str) -> tuple[int, object]:
    result = CliRunner().invoke(cli, ["validate", *args, "--json"])
    return result.exit_code, json.loads(result.stdout)


def test_real_outputs_and_inputs_are_valid(built: dict) -> None:
    files = [
        built["out"],
        built["out"] / "map.json",
        built["report"],
        TREE6 / "layout.yaml",
        TREE6 / "truth.yaml",
        TREE6,
    ]
    code, results = validate(*map(str, files))
    assert code == 0, results
    assert [r["kind"] for r in results] == ["map", "map", "report", "layout", "truth", "mission"]
    assert all(r["valid"] and r["problems"] == [] for r in results)
    map_doc = json.loads((built["out"] / "map.json").read_text())
    assert results[0]["summary"]["nodes"] == len(map_doc["nodes"]) == 6


def test_hand_broken_outputs_fail_with_where_and_exit_2(built: dict, tmp_path: Path) -> None:
    doc = json.loads((built["out"] / "map.json").read_text())
    doc["edges"][0]["source"] = "N42"
    doc["visits"][3]["decision"] = "guess"
    (tmp_path / "map.json").write_text(json.dumps(doc))
    code, result = validate(str(tmp_path / "map.json"))
    assert code == 2 and not result["valid"]
    assert [p["where"] for p in result["problems"]] == ["visits[3].decision"]  # schema first
    doc["visits"][3]["decision"] = "known"
    (tmp_path / "map.json").write_text(json.dumps(doc))
    code, result = validate(str(tmp_path / "map.json"))
    assert code == 2 and [p["where"] for p in result["problems"]] == ["edges[0].source"]

    report = json.loads(built["report"].read_text())
    report["metrics"]["visits_correct"] = 1.5
    del report["registration"]["confidence"]
    (tmp_path / "report.json").write_text(json.dumps(report))
    code, result = validate(str(tmp_path / "report.json"))
    assert code == 2
    assert sorted(p["where"] for p in result["problems"]) == ["metrics.visits_correct", "registration"]


def test_broken_inputs_name_the_file_and_line(tmp_path: Path) -> None:
    (tmp_path / "layout.yaml").write_text((TREE6 / "layout.yaml").read_text().replace("nodes:", "nodez:", 1))
    code, result = validate(str(tmp_path / "layout.yaml"))
    assert code == 2 and str(tmp_path / "layout.yaml") in result["problems"][0]["where"]
    truth = (TREE6 / "truth.yaml").read_text()
    truth = truth.replace("layout: layout.yaml", f"layout: {TREE6 / 'layout.yaml'}")
    (tmp_path / "truth.yaml").write_text(truth.replace("visits: [", "visits: [NOWHERE, ", 1))
    code, result = validate(str(tmp_path / "truth.yaml"), "--kind", "truth")
    assert code == 2 and "NOWHERE" in result["problems"][0]["message"]
    plain = CliRunner().invoke(cli, ["validate", str(tmp_path / "missing.json")])
    assert plain.exit_code == 2 and plain.output.startswith("error: ")


def test_build_map_lists_stitch_warnings_at_v_and_counts_them_once(built: dict) -> None:
    records = [json.loads(p.read_text()) for p in sorted((built["out"] / "visits").glob("*.stitch.json"))]
    unreliable = sum("no reliable match" in w for r in records for w in r["warnings"])
    listed = [line for line in built["log"].splitlines() if ": stitch: " in line and "INFO" in line]
    assert len(listed) == sum(len(r["warnings"]) for r in records) > 0
    summaries = [line for line in built["log"].splitlines() if line.startswith("warning: stitch:")]
    assert len(summaries) == 1 and f"{unreliable} unreliable match" in summaries[0]


def test_geojson_states_its_frame_and_matches_the_map(built: dict) -> None:
    geojson = json.loads((built["out"] / "map.geojson").read_text())
    frame = geojson["frame"]
    assert frame["name"] == "mission" and frame["units"] == "m" and frame["geographic"] is False
    assert "not WGS84" in frame["description"]
    nodes = {n["id"]: [n["x"], n["y"]] for n in json.loads((built["out"] / "map.json").read_text())["nodes"]}
    points = {
        f["id"]: f["geometry"]["coordinates"] for f in geojson["features"] if f["geometry"]["type"] == "Point"
    }
    assert points == nodes
    assert (built["out"] / "map.svg").read_bytes().startswith(b"<?xml")


def test_the_maps_graphml_and_geojson_are_valid_maps(built: dict) -> None:
    out = built["out"]
    code, results = validate(
        str(out / "map.graphml"), str(out / "map.geojson"), str(built["report"].parent / "map.survey.geojson")
    )
    assert code == 0, results
    assert [(r["kind"], r["summary"]["form"], r["summary"]["nodes"]) for r in results] == [
        ("map", "graphml", 6),
        ("map", "geojson", 6),
        ("map", "geojson", 6),
    ]
    code, result = validate(str(out / "map.graphml"), "--kind", "map")
    assert code == 0 and result["valid"]
    code, result = validate(str(out / "map.geojson"), "--kind", "layout")
    assert code == 2 and "check it with --kind map" in result["problems"][-1]["message"]


def test_a_broken_map_geojson_names_the_feature(built: dict, tmp_path: Path) -> None:
    geojson = json.loads((built["out"] / "map.geojson").read_text())
    lines = [i for i, f in enumerate(geojson["features"]) if f["geometry"]["type"] == "LineString"]
    geojson["features"][lines[0]]["properties"]["target"] = "N42"
    geojson["features"][0]["properties"]["kind"] = 5  # any name is a kind, but a name it must be
    (tmp_path / "map.geojson").write_text(json.dumps(geojson))
    code, result = validate(str(tmp_path / "map.geojson"))
    assert code == 2 and [p["where"] for p in result["problems"]] == ["features[0].properties.kind"]
    geojson["features"][0]["properties"]["kind"] = "entry"
    (tmp_path / "map.geojson").write_text(json.dumps(geojson))
    code, result = validate(str(tmp_path / "map.geojson"))
    assert code == 2 and "'N42' is not a node" in result["problems"][0]["message"]


def test_a_map_of_no_nodes_is_invalid_as_evaluate_refuses_it(built: dict, tmp_path: Path) -> None:
    """usage.md: a valid map is one evaluate reads; validate once called these valid (nodes 0)."""
    import networkx as nx

    doc = json.loads((built["out"] / "map.json").read_text())
    doc.update(nodes=[], edges=[], visits=[], unexplored_exits=[])
    (tmp_path / "map.json").write_text(json.dumps(doc))
    nx.write_graphml(nx.MultiGraph(), tmp_path / "map.graphml")
    (tmp_path / "map.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": []}))
    for name in ("map.json", "map.graphml", "map.geojson"):
        code, result = validate(str(tmp_path / name), "--kind", "map")
        assert code == 2 and [p["message"] for p in result["problems"]] == ["the map has no nodes"], name
    for name in ("map.json", "map.graphml"):
        args = ["-q", "evaluate", str(tmp_path / name), "--layout", str(TREE6 / "layout.yaml")]
        evaluated = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "ev")])
        assert evaluated.exit_code == 2 and "the map has no nodes" in evaluated.stderr


def test_nan_is_rejected_where_evaluate_rejects_it(built: dict, tmp_path: Path) -> None:
    doc = json.loads((built["out"] / "map.json").read_text())
    doc["nodes"][0]["exits_deg"] = [float("nan")]
    (tmp_path / "map.json").write_text(json.dumps(doc))  # Python writes the non-JSON NaN
    code, result = validate(str(tmp_path / "map.json"))
    assert code == 2 and result["problems"][0]["where"] == "nodes[0].exits_deg[0]"
    assert "NaN" in result["problems"][0]["message"]
    report = json.loads(built["report"].read_text())
    report["metrics"]["position_rmse_m"] = float("inf")
    (tmp_path / "report.json").write_text(json.dumps(report))
    code, result = validate(str(tmp_path / "report.json"))
    assert code == 2 and [p["where"] for p in result["problems"]] == ["metrics.position_rmse_m"]


BEYOND = 10**400  # JSON and YAML allow it; math.isfinite() on it raised OverflowError (exit 3)


def _evaluate(map_path: Path, layout: Path, out: Path, truth: bool = False) -> tuple[int, str]:
    args = ["-q", "evaluate", str(map_path), "--layout", str(layout), "--out", str(out)]
    args += ["--truth", str(TREE6 / "truth.yaml")] if truth else []
    result = CliRunner().invoke(cli, args)
    return result.exit_code, result.stderr


def test_an_integer_beyond_a_double_is_exit_2_naming_file_and_field(built: dict, tmp_path: Path) -> None:
    doc = json.loads((built["out"] / "map.json").read_text())
    doc["edges"][1]["length_m"] = BEYOND
    (tmp_path / "big-len.json").write_text(json.dumps(doc))
    lines = (TREE6 / "layout.yaml").read_text().splitlines(keepends=True)
    x = next(k for k, line in enumerate(lines) if line.strip().startswith("x:"))
    lines[x] = lines[x].split("x:")[0] + f"x: {BEYOND}\n"
    (tmp_path / "lay-bigx.yaml").write_text("".join(lines))
    geojson = json.loads((built["out"] / "map.geojson").read_text())
    geojson["features"][0]["geometry"]["coordinates"][0] = BEYOND
    (tmp_path / "map.geojson").write_text(json.dumps(geojson))
    report = json.loads(built["report"].read_text())
    report["metrics"]["position_rmse_m"] = BEYOND
    (tmp_path / "report.json").write_text(json.dumps(report))
    beyond = "an integer beyond ±1.8e+308"
    for name, where in (
        ("big-len.json", "edges[1].length_m"),
        ("map.geojson", "features[0].geometry.coordinates[0]"),
        ("report.json", "metrics.position_rmse_m"),
    ):
        code, result = validate(str(tmp_path / name))
        assert code == 2 and result["problems"][0]["where"] == where, result
        assert result["problems"][0]["message"].startswith(beyond)
    code, result = validate(str(tmp_path / "lay-bigx.yaml"), "--kind", "layout")
    assert code == 2 and "'x' must be a finite number, got " + beyond in result["problems"][0]["message"]
    code, stderr = _evaluate(tmp_path / "big-len.json", TREE6 / "layout.yaml", tmp_path / "e1")
    assert code == 2 and "big-len.json: edges[1].length_m: " + beyond in stderr
    code, stderr = _evaluate(built["out"], tmp_path / "lay-bigx.yaml", tmp_path / "e2")
    assert code == 2 and "lay-bigx.yaml: node " in stderr and "'x' must be a finite number" in stderr


def test_nan_in_a_map_geojsons_properties_is_refused_as_in_every_json_file(
    built: dict, tmp_path: Path
) -> None:
    geojson = json.loads((built["out"] / "map.geojson").read_text())
    geojson["features"][0]["properties"]["exits_deg"][0] = float("nan")
    (tmp_path / "map.geojson").write_text(json.dumps(geojson))
    code, result = validate(str(tmp_path / "map.geojson"))
    assert code == 2 and result["problems"][0]["where"] == "features[0].properties.exits_deg[0]"


def test_ids_equal_as_text_are_refused_before_they_fold_in_report_json(built: dict, tmp_path: Path) -> None:
    """HU4 D6: 1 and "1" passed; report.json then held the key "1" twice (a reader keeps one)."""
    doc = json.loads((built["out"] / "map.json").read_text())
    handmade.one_and_text_one_ids(doc)
    (tmp_path / "mixids.json").write_text(json.dumps(doc))
    code, result = validate(str(tmp_path / "mixids.json"))
    assert code == 2 and "node ids repeated: 1 and '1'" in result["problems"][0]["message"]
    code, stderr = _evaluate(tmp_path / "mixids.json", TREE6 / "layout.yaml", tmp_path / "ev", truth=True)
    assert code == 2 and "mixids.json: node ids repeated: 1 and '1'" in stderr
    assert not (tmp_path / "ev").exists()


def test_visits_whose_names_do_not_sort_are_valid_and_their_evaluation_warns(
    built: dict, tmp_path: Path
) -> None:
    """HU4 D7: a reversed list gave exact: true silently. Another tool's names need not sort
    (REVFIX 2: MH31-0, MH76-1, ... were refused), so validate takes them. evaluate pairs truth
    by name where it names the visits (tree6's visit_truth[].visit) and says the orders differed;
    by position, with a doubt in its warnings, where it does not (the contract's own truth)."""
    doc = json.loads((built["out"] / "map.json").read_text())
    doc["visits"].reverse()
    (tmp_path / "visitorder.json").write_text(json.dumps(doc))
    code, result = validate(str(tmp_path / "visitorder.json"))
    assert code == 0, result
    code, _ = _evaluate(tmp_path / "visitorder.json", TREE6 / "layout.yaml", tmp_path / "ev", truth=True)
    report = json.loads((tmp_path / "ev" / "report.json").read_text())
    # Before: paired by position, each visit scored against another's truth, and a doubt.
    [order] = [w for w in report["warnings"] if "visit" in w]
    assert "visits[0] is '0010', the truth's visit 0 '0000'" in order and "by name" in order
    straight = json.loads(built["report"].read_text())
    assert sorted(report["visits"], key=lambda r: r["visit"]) == straight["visits"]
    assert report["metrics"] == straight["metrics"] and report["correspondence"] == straight["correspondence"]
    assert validate(str(tmp_path / "ev" / "report.json"))[0] == 0  # the contract's report schema
    unnamed = tmp_path / "truth.yaml"
    text = (TREE6 / "truth.yaml").read_text()
    unnamed.write_text(text[: text.index("visit_truth:")])
    args = ["-q", "evaluate", str(tmp_path / "visitorder.json"), "--layout", str(TREE6 / "layout.yaml")]
    result = CliRunner().invoke(cli, [*args, "--truth", str(unnamed), "--out", str(tmp_path / "ev1")])
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "ev1" / "report.json").read_text())
    assert any("visits[0] is '0010', visits[1] '0009'" in w for w in report["warnings"])
    doc = json.loads((built["out"] / "map.json").read_text())
    names = {v["visit"]: f"MH{97 - 7 * k}-{k}" for k, v in enumerate(doc["visits"])}
    for visit in doc["visits"]:
        visit["visit"] = names[visit["visit"]]
    for node in doc["nodes"]:
        node["visits"] = [names[v] for v in node["visits"]]
    (tmp_path / "other.json").write_text(json.dumps(doc))
    assert validate(str(tmp_path / "other.json"))[0] == 0
    code, _ = _evaluate(tmp_path / "other.json", TREE6 / "layout.yaml", tmp_path / "ev2", truth=False)
    assert code == 0
    report = json.loads((tmp_path / "ev2" / "report.json").read_text())
    assert not any("do not sort" in w for w in report["warnings"])  # no truth was paired


def test_a_report_must_answer_for_every_map_node(built: dict, tmp_path: Path) -> None:
    report = json.loads(built["report"].read_text())
    report["correspondence"] = {"N0": "ZZZ"}
    (tmp_path / "report.json").write_text(json.dumps(report))
    code, result = validate(str(tmp_path / "report.json"))
    messages = " | ".join(p["message"] for p in result["problems"])
    assert code == 2
    assert "no entry for map node(s) N1, N2, N3, N4, N5" in messages
    assert "the layout does not have: ZZZ" in messages  # the layout the report names, read
    del report["nodes"]  # another tool's report, without per-node rows: the map it names is read
    (tmp_path / "report.json").write_text(json.dumps(report))
    code, result = validate(str(tmp_path / "report.json"))
    assert code == 2 and "no entry for map node(s) N1, N2, N3, N4, N5" in result["problems"][0]["message"]


def test_a_reports_relative_layout_is_never_looked_for_in_the_working_directory(
    built: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """evaluate records paths as given (relative to where it ran): another cwd's layout.yaml,
    here loop5's, must not turn a valid report invalid; beside the report it is checked."""
    loop5 = REPO / "sample_missions" / "loop5" / "layout.yaml"
    if not loop5.is_file():
        pytest.skip("sample mission loop5 is not there")
    report = json.loads(built["report"].read_text()) | {"layout": "layout.yaml"}
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "report.json").write_text(json.dumps(report))
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "layout.yaml").write_text(loop5.read_text())
    monkeypatch.chdir(tmp_path / "elsewhere")
    code, result = validate("../eval/report.json")
    assert code == 0 and result["valid"], result
    assert result["summary"]["notes"] == [
        "correspondence not checked against the layout it names "
        "(layout.yaml: a relative path, not beside the report)"
    ]
    (tmp_path / "eval" / "layout.yaml").write_text(loop5.read_text())  # beside it: read, and wrong
    code, result = validate("../eval/report.json")
    assert code == 2 and "the layout does not have" in result["problems"][0]["message"]
    (tmp_path / "eval" / "layout.yaml").write_text((TREE6 / "layout.yaml").read_text())
    code, result = validate("../eval/report.json")
    assert code == 0 and "notes" not in result["summary"]


def test_a_fifo_named_as_a_map_is_not_opened(tmp_path: Path) -> None:
    fifo = tmp_path / "map.json"
    os.mkfifo(fifo)
    done = threading.Event()

    def unblock() -> None:  # should validate open it after all, the test fails rather than hangs
        if not done.wait(5.0):
            with open(fifo, "w") as stream:
                stream.write("{}")

    threading.Thread(target=unblock, daemon=True).start()
    code, result = validate(str(fifo))
    done.set()
    assert code == 2 and result["kind"] == "map" and "not a regular file" in result["problems"][0]["message"]


def test_a_layout_is_read_as_evaluate_reads_it(tmp_path: Path) -> None:
    """Zero-length pipes between coincident nodes are folded by evaluate, so validate takes them."""
    text = (TREE6 / "layout.yaml").read_text()
    text = text.replace(
        "- id: T1\n  x: 3.0", "- id: T1b\n  x: 3.0\n  y: 0.0\n  kind: bend\n- id: T1\n  x: 3.0", 1
    )
    text += "- {id: PUMP, from: T1, to: T1b, diameter_m: 0.2, length_m: 0.0}\n"
    (tmp_path / "layout.yaml").write_text(text)
    code, result = validate(str(tmp_path / "layout.yaml"))
    assert code == 0 and result["summary"]["folded"] == 1 and result["summary"]["nodes"] == 6


def test_a_valid_missions_warnings_are_shown(tiny_mission: Path) -> None:
    """A mission's warnings (here an image frames.csv leaves out) reach validate's plain output."""
    (tiny_mission / "junctions" / "0001" / "preview.png").write_bytes(
        (tiny_mission / "junctions" / "0001" / "000.png").read_bytes()
    )
    shown = CliRunner().invoke(cli, ["validate", str(tiny_mission)])
    assert shown.exit_code == 0 and "valid mission" in shown.stdout
    assert (
        f"warning: {tiny_mission}: junctions/0001: frames.csv lists 4 of the 5 images; left out: preview.png"
        in (shown.stderr)
    )
    quiet = CliRunner().invoke(cli, ["-q", "validate", str(tiny_mission)])
    assert quiet.exit_code == 0 and "warning" not in quiet.stderr


def test_a_mission_is_judged_with_the_mission_settings_build_map_is_given(
    tiny_mission: Path, tmp_path: Path
) -> None:
    """validate had no --config/--set, so it judged every mission with the defaults."""
    code, result = validate(str(tiny_mission))
    assert code == 0 and result["valid"]
    code, result = validate(str(tiny_mission), "--set", "mission.max_image_pixels=100")
    assert code == 2 and "exceeds mission.max_image_pixels (100)" in result["problems"][0]["message"]
    small = tmp_path / "small.yaml"
    small.write_text("mission:\n  max_image_pixels: 100\n")
    code, result = validate(str(tiny_mission), "--config", str(small))
    assert code == 2 and "exceeds mission.max_image_pixels (100)" in result["problems"][0]["message"]
    wrong = CliRunner().invoke(cli, ["validate", str(tiny_mission), "--set", "mission.nope=1"])
    assert wrong.exit_code == 2 and "unknown key 'mission.nope'" in wrong.stderr
    assert wrong.stderr.count("\n") == 1
