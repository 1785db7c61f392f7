"""Writing a simulated mission: byte-identical for a seed, atomic, loadable; the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.errors import MissionError
from pipetopo.layout import Layout, load_layout, parse_layout
from pipetopo.mission import load_mission
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission
from tests.conftest import REPO
from tests.simulate.conftest import TINY_SETS, config_with, stand_in_render

CHAIN = """
format: pipetopo.layout/1
name: chain
nodes:
  - {id: A, x: 0.0, y: 0.0, kind: entry}
  - {id: B, x: 2.0, y: 0.0, kind: bend}
  - {id: C, x: 2.0, y: 2.0, kind: dead_end}
pipes:
  - {id: P1, from: A, to: B, diameter_m: 0.2}
  - {id: P2, from: B, to: C, diameter_m: 0.2}
"""


def files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def chain() -> Layout:
    return parse_layout(yaml.safe_load(CHAIN))


def test_rendered_mission_is_byte_identical_for_a_seed(chain: Layout, tmp_path: Path) -> None:
    config = config_with("simulate.output.image_format=jpeg")
    write_mission(simulate(chain, config, 4), tmp_path / "one")
    write_mission(simulate(chain, config, 4), tmp_path / "two")
    first, second = files(tmp_path / "one"), files(tmp_path / "two")
    assert first == second
    assert sum(name.endswith(".jpg") for name in first) == 5 * 6
    write_mission(simulate(chain, config, 5), tmp_path / "three")
    assert files(tmp_path / "three")["imu.csv"] != first["imu.csv"]
    mission = load_mission(tmp_path / "one")
    image = mission.visits[1].frames[0].load("uint8", mission.camera)
    assert image.shape == (48, 64) and image.std() > 1.0


def test_a_failure_leaves_no_half_mission(chain: Layout, tmp_path: Path) -> None:
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("renderer crashed")
        return stand_in_render(*args, **kwargs)

    out = tmp_path / "mission"
    with pytest.raises(RuntimeError, match="crashed"):
        write_mission(simulate(chain, config_with(), 1, renderer=failing), out)
    assert list(tmp_path.iterdir()) == []


def test_existing_output_is_replaced_only_when_asked(chain: Layout, tmp_path: Path) -> None:
    out = tmp_path / "mission"
    write_mission(simulate(chain, config_with(), 1, renderer=stand_in_render), out)
    with pytest.raises(MissionError, match="exists"):
        write_mission(simulate(chain, config_with(), 2, renderer=stand_in_render), out)
    summary = write_mission(simulate(chain, config_with(), 2, renderer=stand_in_render), out, overwrite=True)
    assert summary.visits == 5 and summary.images == 30
    assert yaml.safe_load((out / "truth.yaml").read_text())["seed"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mission"]


def test_overwrite_replaces_only_a_mission(chain: Layout, tmp_path: Path) -> None:
    # Before: --overwrite replaced any folder, a user's thesis with it (HU4 D1).
    precious = tmp_path / "precious"
    (precious / "sub").mkdir(parents=True)
    (precious / "thesis.txt").write_text("my thesis")
    with pytest.raises(MissionError, match="not a mission"):
        write_mission(simulate(chain, config_with(), 1, renderer=stand_in_render), precious, overwrite=True)
    assert (precious / "thesis.txt").read_text() == "my thesis" and (precious / "sub").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious"]  # no staging left


@pytest.mark.parametrize("form", ["folder", "rosbag2"])
def test_the_folder_holding_the_layout_is_never_replaced(tmp_path: Path, form: str) -> None:
    # Before: exit 0 and the layout's folder (notes.txt with it) replaced by the mission (HU4 D1).
    # A mission.yaml beside the layout makes the folder a mission: the layout still protects it.
    site = tmp_path / "site"
    site.mkdir()
    (site / "layout.yaml").write_text(CHAIN)
    (site / "mission.yaml").write_text("name: old\n")
    (site / "notes.txt").write_text("notes")
    before = files(site)
    args = ["simulate", str(site / "layout.yaml"), "--format", form, "--overwrite", *TINY_SETS]
    for out in (site, tmp_path):
        result = CliRunner().invoke(cli, [*args, "--out", str(out)])
        assert result.exit_code == 2, result.output
        assert "must not be the input layout or hold it" in result.stderr
    assert files(site) == before and sorted(p.name for p in tmp_path.iterdir()) == ["site"]


def test_cli_overwrite_of_a_folder_not_a_mission_exits_2(tmp_path: Path) -> None:
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.txt").write_text("my thesis")
    args = ["simulate", "--random-layout", "--junctions", "2", "--overwrite", *TINY_SETS]
    result = CliRunner().invoke(cli, [*args, "--out", str(precious)])
    assert result.exit_code == 2, result.output
    assert "--overwrite replaces only a mission" in result.stderr
    assert (precious / "thesis.txt").read_text() == "my thesis"
    mission = tmp_path / "mission"
    assert CliRunner().invoke(cli, [*args, "--out", str(mission)]).exit_code == 0
    assert CliRunner().invoke(cli, [*args, "--out", str(mission), "--seed", "3"]).exit_code == 0
    assert yaml.safe_load((mission / "truth.yaml").read_text())["seed"] == 3


def test_cli_simulates_a_random_layout(tmp_path: Path) -> None:
    out = tmp_path / "mission"
    result = CliRunner().invoke(
        cli,
        [
            "simulate",
            "--random-layout",
            "--junctions",
            "3",
            "--seed",
            "2",
            "--out",
            str(out),
            "--json",
            *TINY_SETS,
        ],
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["visits"] == 5 and report["nodes"] == 3 and report["loops"] == 0
    layout = load_layout(out / "layout.yaml")
    assert len(layout.nodes) == 3
    assert len(load_mission(out).visits) == 5


def test_cli_names_the_bad_ids_and_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(CHAIN.replace("to: C", "to: Z"))
    result = CliRunner().invoke(cli, ["simulate", str(bad), "--out", str(tmp_path / "m")])
    assert result.exit_code == 2
    assert "P2" in result.output and "Z" in result.output
    both = CliRunner().invoke(cli, ["simulate", str(bad), "--random-layout", "--out", str(tmp_path / "m")])
    assert both.exit_code == 2 and "either" in both.output


def test_separate_processes_write_the_same_bytes(tmp_path: Path) -> None:
    # Hash randomisation and import order differ between processes; the mission must not.
    script = (
        "import sys, yaml\n"
        "from pipetopo.layout import parse_layout\n"
        "from pipetopo.simulate.run import simulate\n"
        "from pipetopo.simulate.write import write_mission\n"
        "from tests.simulate.conftest import config_with\n"
        "from tests.simulate.test_write import CHAIN\n"
        "write_mission(simulate(parse_layout(yaml.safe_load(CHAIN)), config_with(), 9), sys.argv[1])\n"
    )
    for index, hash_seed in enumerate(("1", "2")):
        environment = {**os.environ, "PYTHONHASHSEED": hash_seed}
        subprocess.run(
            [sys.executable, "-c", script, str(tmp_path / f"m{index}")], check=True, cwd=REPO, env=environment
        )
    assert files(tmp_path / "m0") == files(tmp_path / "m1")


def test_a_marker_does_not_make_a_folder_of_other_things_a_mission(tmp_path: Path) -> None:
    # Before: any folder holding a metadata.yaml was replaced whole, data.csv with it (REVFIX 1).
    folder = tmp_path / "survey"
    folder.mkdir()
    (folder / "metadata.yaml").write_text("owner: me\n")
    (folder / "data.csv").write_text("1,2\n")
    args = ["simulate", "--random-layout", "--junctions", "2", "--overwrite", *TINY_SETS]
    result = CliRunner().invoke(cli, [*args, "--out", str(folder)])
    assert result.exit_code == 2, result.output
    assert "holds what a mission does not (data.csv)" in result.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["data.csv", "metadata.yaml"]


@pytest.mark.parametrize("first", ["folder", "mcap", "rosbag2"])
def test_every_form_simulate_writes_can_be_simulated_over(tmp_path: Path, first: str) -> None:
    args = ["simulate", "--random-layout", "--junctions", "2", "--out", str(tmp_path / "m"), *TINY_SETS]
    assert CliRunner().invoke(cli, [*args, "--format", first]).exit_code == 0
    for form in ("folder", "mcap", "rosbag2"):
        result = CliRunner().invoke(cli, [*args, "--format", form, "--overwrite"])
        assert result.exit_code == 0, result.output


def test_json_names_the_mission_as_the_other_commands_do(tmp_path: Path) -> None:
    # Before: "mission" was the folder's path, where build-map, inspect and convert give
    # mission.yaml's name (REVFIX, after HU4 L3).
    out = tmp_path / "m"
    result = CliRunner().invoke(
        cli, ["simulate", "--random-layout", "--junctions", "2", "--out", str(out), "--json", *TINY_SETS]
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["mission"] == yaml.safe_load((out / "mission.yaml").read_text())["name"]
    assert report["root"] == str(out)


def test_a_stray_file_among_the_visits_keeps_a_mission_from_being_replaced(tmp_path: Path) -> None:
    # Before: only the top level was checked; junctions/notes.txt went with the mission (RFINAL F4).
    args = ["simulate", "--random-layout", "--junctions", "2", "--out", str(tmp_path / "m"), *TINY_SETS]
    assert CliRunner().invoke(cli, args).exit_code == 0
    visit = next(p for p in sorted((tmp_path / "m" / "junctions").iterdir()))
    for stray in (tmp_path / "m" / "junctions" / "notes.txt", visit / "notes.txt"):
        stray.write_text("hi")
        result = CliRunner().invoke(cli, [*args, "--overwrite"])
        assert result.exit_code == 2, result.output
        assert f"({stray.relative_to(tmp_path / 'm').as_posix()})" in result.stderr
        assert stray.read_text() == "hi"
        stray.unlink()
    assert CliRunner().invoke(cli, [*args, "--overwrite"]).exit_code == 0
