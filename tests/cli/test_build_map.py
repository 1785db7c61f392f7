"""``pipetopo build-map`` end to end on seeded simulated missions, checked against truth.yaml."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.config import load_config
from pipetopo.evaluate.score import score_map
from pipetopo.layout import load_layout
from pipetopo.mapping import graph_io
from pipetopo.mapping.build_map import MapEdge, MapExit, MapNode, MapVisit, TopoMap
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_missions"
MAP_FILES = ("map.json", "map.graphml", "map.geojson", "map.png", "map.svg")


def build(mission: Path, out: Path | None, *extra: str) -> dict:
    where = ["--out", str(out)] if out is not None else []
    result = CliRunner().invoke(cli, ["-q", "build-map", str(mission), *where, "--json", *extra])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def map_from_json(data: dict) -> TopoMap:
    """Just enough of a TopoMap from map.json to score it."""
    nodes = tuple(
        MapNode(
            n["id"],
            n["kind"],
            tuple(MapExit(e["heading_deg"], e["pipe"], e["seen"]) for e in n["exits"]),
            n["x"],
            n["y"],
            tuple(n["visits"]),
        )
        for n in data["nodes"]
    )
    edges = tuple(
        MapEdge(
            e["id"],
            e["source"],
            e["target"],
            e["label"],
            e["length_m"],
            e["heading_source_deg"],
            e["heading_target_deg"],
            e["traversals"],
        )
        for e in data["edges"]
    )
    visits = tuple(
        MapVisit(
            v["visit"], v["node"], v["decision"], v["similarity"], v["heading_deg"], tuple(v["exits_deg"]), {}
        )
        for v in data["visits"]
    )
    return TopoMap(data["mission"], data["method"], nodes, edges, visits, data["metric"], (), 0.0, ())


def check_against_truth(mission: Path, out: Path) -> None:
    truth = yaml.safe_load((mission / "truth.yaml").read_text())
    layout = load_layout(mission / truth["layout"])
    data = graph_io.read_map_json(out / "map.json")
    score = score_map(map_from_json(data), layout, truth["visits"], truth["mission_frame"]["heading_deg"])
    assert score.visits_correct == score.visits, [v["node"] for v in data["visits"]]
    assert score.exact
    assert score.exit_count_correct == score.nodes
    assert max(score.exit_errors_deg) < 6.0
    assert score.position_rmse_m < 0.3


@pytest.mark.parametrize("name", ["tree6", "loop5"])
def test_sample_missions_map_exactly(tmp_path: Path, name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    mission = SAMPLES / name
    if not mission.is_dir():
        pytest.skip(f"sample mission {name} is not there")
    # Without --out the map goes to ./pipetopo-out/<mission folder's name>/.
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    summary = build(mission, None)
    (tmp_path / "out").symlink_to(tmp_path / "work" / "pipetopo-out" / name)
    assert Path(summary["out"]) == tmp_path / "work" / "pipetopo-out" / name
    assert summary["visits"] == summary["new"] + summary["known"]
    for file in (*MAP_FILES, "run.json", "reports/build_map.json"):
        assert (tmp_path / "out" / file).is_file(), file
    assert len(list((tmp_path / "out" / "panoramas").glob("*.png"))) == summary["visits"]
    check_against_truth(mission, tmp_path / "out")
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert {"config", "versions", "timings_s"} <= set(run) and "identify" in run["timings_s"]


def test_generated_loop_mission_and_determinism(tmp_path: Path) -> None:
    config = load_config(
        ["sim-realistic"],
        [
            "simulate.capture.images=8",
            "simulate.capture.yaw_step_deg=45",
            "simulate.camera.width=160",
            "simulate.camera.height=120",
        ],
    )
    layout = random_layout(7, 2, 31)
    write_mission(simulate(layout, config, seed=31), tmp_path / "mission")
    first = build(tmp_path / "mission", tmp_path / "a")
    second = build(tmp_path / "mission", tmp_path / "b")
    check_against_truth(tmp_path / "mission", tmp_path / "a")
    for name in MAP_FILES:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert first["nodes"] == len(layout.nodes) and first["edges"] == len(layout.pipes)
    # Run again into the same folder: geometry is resumed, the map is the same.
    build(tmp_path / "mission", tmp_path / "a")
    assert (tmp_path / "a" / "map.json").read_bytes() == (tmp_path / "b" / "map.json").read_bytes()
    assert second["method"] == "fused"


def test_baselines_are_selectable(tmp_path: Path) -> None:
    mission = SAMPLES / "loop5"
    if not mission.is_dir():
        pytest.skip("sample mission loop5 is not there")
    summary = build(mission, tmp_path / "out", "--set", "identify.method=thesis-ch4")
    assert summary["method"] == "thesis-ch4"
    data = json.loads((tmp_path / "out" / "map.json").read_text())
    assert data["config"]["identify"]["method"] == "thesis-ch4"


def test_bad_input_is_one_line_and_exit_code_2(tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(cli, ["build-map", str(tmp_path / "missing"), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "mission folder not found" in result.output
    assert not (tmp_path / "o" / "map.json").exists()
    result = runner.invoke(
        cli,
        ["build-map", str(SAMPLES / "tree6"), "--out", str(tmp_path / "o"), "--set", "identify.method=magic"],
    )
    assert result.exit_code == 2 and "identify.method" in result.output


def test_default_out_inside_the_mission_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    mission = tmp_path / "mission"
    mission.mkdir()
    (mission / "mission.yaml").write_text("not read: the output folder is checked first\n")
    monkeypatch.chdir(mission)
    result = CliRunner().invoke(cli, ["build-map", ".", "--json"])
    assert result.exit_code == 2, result.output
    error = json.loads(result.output)
    assert error["exit_code"] == 2 and "inside the mission" in error["error"] and "--out" in error["error"]
    assert sorted(p.name for p in mission.iterdir()) == ["mission.yaml"]
    result = CliRunner().invoke(cli, ["build-map", "."])
    assert result.exit_code == 2 and result.output.startswith("error: ")
    assert len(result.output.splitlines()) == 1


@pytest.mark.parametrize("where", ["inside", "parent"])
def test_a_folder_that_is_no_mission_is_said_so_before_the_default_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    folder = tmp_path / "nm"
    (folder / "photos").mkdir(parents=True)  # something, but no mission.yaml and no bag
    monkeypatch.chdir(folder if where == "inside" else tmp_path)
    given = "." if where == "inside" else "nm"
    for extra in ([], ["--json"], ["--out", str(tmp_path / "out")]):
        result = CliRunner().invoke(cli, ["build-map", given, *extra])
        # Before, from inside: "the default output folder ./pipetopo-out/nm would lie inside the mission".
        text = json.loads(result.output)["error"] if extra == ["--json"] else result.output
        assert result.exit_code == 2 and "this is not a mission folder" in text, text
        assert "mission.yaml" in text and "inside" not in text
    assert sorted(p.name for p in folder.iterdir()) == ["photos"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["nm"]


@pytest.mark.parametrize("given", ["nonexist", "../tree66", "ABSOLUTE", "dangling"])
def test_a_mistyped_mission_is_not_found_whatever_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, given: str
) -> None:
    clean = tmp_path / "clean"
    clean.mkdir()
    (clean / "dangling").symlink_to(tmp_path / "gone")
    monkeypatch.chdir(clean)
    mission = str(tmp_path / "tree66") if given == "ABSOLUTE" else given
    for extra in ([], ["--json"], ["--out", str(tmp_path / "out")]):
        result = CliRunner().invoke(cli, ["build-map", mission, *extra])
        # Before: "the default output folder ... would lie inside the mission" without --out.
        text = json.loads(result.output)["error"] if extra == ["--json"] else result.output
        assert result.exit_code == 2 and "mission folder not found" in text and mission in text, text
        assert "inside" not in text
    assert sorted(p.name for p in clean.iterdir()) == ["dangling"]
