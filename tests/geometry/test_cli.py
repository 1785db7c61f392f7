"""pipetopo stitch / exits: outputs and exit codes."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner
from pipetopo.cli.main import cli

from tests.geometry.conftest import write_mission


def test_stitch_and_exits_commands(rendered_mission: tuple[Path, dict], tmp_path: Path) -> None:
    root, _ = rendered_mission
    runner = CliRunner()
    result = runner.invoke(cli, ["stitch", str(root), "--out", str(tmp_path / "out")])
    # One visit of the mission is a single image: reported, the others written, exit code 1.
    assert result.exit_code == 1, result.output
    assert "visit 0002" in result.output
    assert (tmp_path / "out" / "panoramas" / "0000.png").is_file()
    result = runner.invoke(cli, ["exits", str(root), "--out", str(tmp_path / "out"), "--json"])
    assert result.exit_code == 1
    data = json.loads(result.stdout)
    assert [d["status"] for d in data] == ["ok", "ok", "error"]
    assert data[0]["count"] == 2 and data[1]["count"] == 3


def test_clean_mission_exits_zero(tmp_path: Path) -> None:
    root = tmp_path / "mission"
    write_mission(root, visits=1, bad_visit=False)
    result = CliRunner().invoke(cli, ["exits", str(root)])
    assert result.exit_code == 0, result.output
    assert "0000" in result.output


def test_bad_input_exits_two(tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(cli, ["exits", str(tmp_path / "missing")])
    assert result.exit_code == 2
    assert "error:" in result.output
    arguments = ["stitch", str(tmp_path), "--out", str(tmp_path / "o"), "--set", "stitch.nope=1"]
    result = runner.invoke(cli, arguments)
    assert result.exit_code == 2
