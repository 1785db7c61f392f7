"""``pipetopo convert`` and ``simulate --format``: every form maps to the same map."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.mission import load_mission
from tests.conftest import REPO, TINY_MISSION
from tests.mission.test_mcap_roundtrip import assert_same_mission
from tests.simulate.conftest import TINY

TREE6 = REPO / "sample_missions" / "tree6"
# Fields of map.json that name where the run read or wrote, not what it found.
PATH_FIELDS = ("mission_path", "out", "root")


def _run(*args: str) -> dict:
    result = CliRunner().invoke(cli, [*args, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def _map(path: Path) -> dict:
    data = json.loads((path / "map.json").read_text())
    for key in PATH_FIELDS:
        data.pop(key, None)
    return data


def test_build_map_gives_the_same_map_from_all_three_forms(tmp_path: Path) -> None:
    bag = _run("convert", str(TREE6), str(tmp_path / "bag"), "--to", "rosbag2")
    assert bag["form"] == "rosbag2" and bag["visits"] == 11
    # Before: "mission": the path given (HU4 L3); mission.yaml's name, as build-map says it.
    assert bag["mission"] == _run("inspect", str(TREE6))["mission"] == "sim-tree6-s1"
    assert bag["root"] == str(TREE6)
    _run(
        "convert",
        str(tmp_path / "bag"),
        str(tmp_path / "tree6.mcap"),
        "--to",
        "mcap",
        "--compression",
        "none",
    )
    maps = []
    for name, source in (("folder", TREE6), ("rosbag2", tmp_path / "bag"), ("mcap", tmp_path / "tree6.mcap")):
        _run("build-map", str(source), "--out", str(tmp_path / f"map-{name}"))
        maps.append(_map(tmp_path / f"map-{name}"))
    assert maps[0]["visits"] and maps[0] == maps[1] == maps[2]


def test_convert_back_to_a_folder_and_its_messages(tmp_path: Path) -> None:
    _run("convert", str(TREE6), str(tmp_path / "m"), "--to", "mcap")
    back = _run("convert", str(tmp_path / "m"), str(tmp_path / "back"), "--to", "folder")
    assert back["form"] == "folder" and back["images"] == 132
    assert_same_mission(load_mission(TREE6), load_mission(tmp_path / "back"))
    table = CliRunner().invoke(cli, ["inspect", str(tmp_path / "m")])
    assert table.exit_code == 0 and "form     mcap-folder  (1 file)" in table.stdout
    assert any(
        line.split()[:2] == ["/imu", "sensor_msgs/msg/Imu"] and line.split()[-1] == "imu"
        for line in table.stdout.splitlines()
    )
    inspect = _run("inspect", str(tmp_path / "m"))
    assert inspect["form"] == "mcap-folder"
    assert {t["topic"]: t["messages"] for t in inspect["topics"]}["/camera/image/compressed"] == 132
    again = CliRunner().invoke(cli, ["convert", str(TREE6), str(tmp_path / "m"), "--to", "mcap"])
    assert again.exit_code == 2 and "--overwrite" in again.stderr
    refused = CliRunner().invoke(
        cli, ["convert", str(TINY_MISSION), str(tmp_path / "t.mcap"), "--to", "mcap"]
    )
    assert refused.exit_code == 2
    assert refused.stderr.count("\n") == 1 and "no capture times" in refused.stderr
    assert not (tmp_path / "t.mcap").exists()


@pytest.mark.parametrize("form", ["mcap", "rosbag2"])
def test_simulate_writes_a_bag(tmp_path: Path, form: str) -> None:
    sets = [arg for item in TINY for arg in ("--set", item)]
    report = _run(
        "simulate",
        "--random-layout",
        "--junctions",
        "3",
        "--seed",
        "2",
        "--format",
        form,
        "--out",
        str(tmp_path / "sim"),
        *sets,
    )
    mission = load_mission(tmp_path / "sim")
    assert mission.form == ("mcap-folder" if form == "mcap" else "rosbag2")
    assert len(mission.visits) == report["visits"] == 5
    assert mission.truth_path is not None and (tmp_path / "sim" / "layout.yaml").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]


def test_convert_warns_of_what_the_mission_lost(tmp_path: Path) -> None:
    # A bag cut short loses its last visits; the converted copy must not pass that off silently.
    _run("convert", str(TREE6), str(tmp_path / "t6.mcap"), "--to", "mcap", "--compression", "none")
    data = (tmp_path / "t6.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    args = [str(tmp_path / "cut.mcap"), "--to", "rosbag2"]
    result = CliRunner().invoke(cli, ["convert", args[0], str(tmp_path / "out"), *args[1:]])
    assert result.exit_code == 0, result.output
    kept = len(load_mission(tmp_path / "out").visits)
    assert 0 < kept < 11
    assert f"the {kept} complete visits before it are read" in result.stderr
    quiet = CliRunner().invoke(cli, ["-q", "convert", args[0], str(tmp_path / "o2"), *args[1:]])
    assert quiet.exit_code == 0 and "warning" not in quiet.stderr


def test_out_dot_inside_a_mission_is_refused_leaving_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Before: exit 2 "Device or resource busy", and an empty "..*.old" folder left in the mission.
    here = tmp_path / "m"
    _run("convert", str(TREE6), str(here), "--to", "folder")
    names = sorted(p.name for p in here.iterdir())
    monkeypatch.chdir(here)
    sets = [arg for item in TINY for arg in ("--set", item)]
    for args in (
        ["convert", str(TREE6), ".", "--to", "folder", "--overwrite"],
        ["convert", str(TREE6), ".", "--to", "rosbag2", "--overwrite"],
        ["simulate", "--random-layout", "--junctions", "4", "--out", ".", "--overwrite", *sets],
        ["simulate", "--random-layout", "--junctions", "4", "--out", ".", *sets],
    ):
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 2, result.output
        assert result.output.startswith("error: .: the output is the working directory"), result.output
        assert sorted(p.name for p in here.iterdir()) == names
        assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]
