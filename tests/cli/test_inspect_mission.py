"""``pipetopo inspect`` on the tiny fixture: the right numbers, as a table and as JSON."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner
from pipetopo.cli.main import cli

from tests.conftest import FIXTURES, TINY_MISSION

GOLDEN = FIXTURES / "tiny_mission.inspect.json"


def _inspect_json(path: Path) -> dict:
    result = CliRunner().invoke(cli, ["inspect", str(path), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    data["root"] = "<root>"
    return data


def test_inspect_json_matches_golden() -> None:
    assert _inspect_json(TINY_MISSION) == json.loads(GOLDEN.read_text())


def test_inspect_json_hand_computed_values() -> None:
    data = _inspect_json(TINY_MISSION)
    visits = {v["name"]: v for v in data["visits"]}
    assert visits["0001"]["heading_deg"] == 42.97183463481174  # degrees(0.75)
    assert visits["0001"]["distance_m"] == 1.5
    assert visits["0000"]["duration_s"] == 1.5
    assert visits["0002"]["start_s"] is None
    logs = {log["name"]: log for log in data["logs"]}
    assert logs["imu"]["samples"] == 6 and logs["imu"]["rate_hz"] == 0.5


def test_inspect_table() -> None:
    result = CliRunner().invoke(cli, ["inspect", str(TINY_MISSION)])
    assert result.exit_code == 0
    row = next(line for line in result.output.splitlines() if line.startswith("0001"))
    assert row.split() == ["0001", "4", "32x24", "5.00", "1.50", "42.97", "1.500"]
    # Load warnings go to stderr as every command's do: stdout is the table alone.
    assert "warning: visit 0002: no capture times" in result.stderr
    assert "warning" not in result.stdout


def test_inspect_quiet_silences_the_warnings_json_keeps_them() -> None:
    quiet = CliRunner().invoke(cli, ["-q", "inspect", str(TINY_MISSION)])
    assert quiet.exit_code == 0 and quiet.stderr == "" and "0001" in quiet.stdout
    as_json = CliRunner().invoke(cli, ["inspect", str(TINY_MISSION), "--json"])
    assert any("no capture times" in w for w in json.loads(as_json.stdout)["warnings"])
    assert "warning: visit 0002: no capture times" in as_json.stderr


def test_inspect_bad_mission_exit_2_writes_nothing(tiny_mission: Path) -> None:
    (tiny_mission / "odometry.csv").write_text("t,distance_m\n0,0\n1,x\n")
    before = sorted(p.name for p in tiny_mission.rglob("*"))
    result = CliRunner().invoke(cli, ["inspect", str(tiny_mission)])
    assert result.exit_code == 2
    assert "odometry.csv:3" in result.output and "'x' is not a finite number" in result.output
    assert sorted(p.name for p in tiny_mission.rglob("*")) == before
