"""What the commands share: the user's paths checked where they are parsed."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from click.testing import CliRunner
from pipetopo.cli.common import path_problem
from pipetopo.cli.main import cli

from tests.conftest import REPO

TREE6 = REPO / "sample_missions" / "tree6"
LONG = "y" * 256


def test_path_problem_names_what_no_file_system_takes(tmp_path: Path) -> None:
    (tmp_path / "loopA").symlink_to(tmp_path / "loopB")
    (tmp_path / "loopB").symlink_to(tmp_path / "loopA")
    (tmp_path / "afile").write_text("")
    assert "too long (256 bytes" in path_problem(tmp_path / "out" / LONG)
    assert path_problem(tmp_path / "loopA" / "x") == f"a symbolic link loop at {tmp_path / 'loopA'}"
    assert path_problem(tmp_path / "afile" / "x.mcap") == f"{tmp_path / 'afile'} is a file, not a folder"
    for fine in (tmp_path / "new" / "deeper", tmp_path / "afile", tmp_path / ("y" * 255)):
        assert path_problem(fine) is None


@pytest.fixture()
def scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "loopA").symlink_to("loopB")
    (tmp_path / "loopB").symlink_to("loopA")
    (tmp_path / "afile").write_text("")
    (tmp_path / "arch").mkdir()
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize(
    ("args", "named", "why"),
    [
        (["build-map", str(TREE6), "--out", f"out/{LONG}"], f"out/{LONG}", "too long"),
        (["build-map", LONG], LONG, "too long"),
        (["inspect", LONG], LONG, "too long"),
        (["build-map", str(TREE6), "--out", "loopA"], "loopA", "symbolic link loop"),
        (["batch", "loopA", "--out", "x"], "loopA", "symbolic link loop"),
        (["batch", "arch", "--out", "loopA"], "loopA", "symbolic link loop"),
        (["convert", str(TREE6), "loopA", "--to", "mcap"], "loopA", "symbolic link loop"),
        (["convert", str(TREE6), "afile/x.mcap", "--to", "mcap"], "afile/x.mcap", "is a file, not a folder"),
    ],
)
def test_bad_paths_are_bad_input_not_bugs(scratch: Path, args: list[str], named: str, why: str) -> None:
    before = sorted(os.listdir(scratch))
    result = CliRunner().invoke(cli, args)
    # Before: "internal error: OSError / RuntimeError / FileExistsError ..." and exit 3.
    assert result.exit_code == 2, result.output
    assert result.output.startswith(f"error: {named}: ") and why in result.output
    assert len(result.output.splitlines()) == 1 and "internal error" not in result.output
    assert sorted(os.listdir(scratch)) == before  # nothing made
    as_json = CliRunner().invoke(cli, [*args, "--json"])
    assert as_json.exit_code == 2 and why in json.loads(as_json.output)["error"]


@pytest.mark.parametrize("command", ["build-map", "stitch", "exits"])
def test_an_empty_path_is_refused_not_taken_for_the_working_directory(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    for args in ([str(TREE6), "--out", ""], ["", "--out", str(tmp_path / "out")]):
        result = CliRunner().invoke(cli, [command, *args])
        assert result.exit_code == 2, result.output
        assert "empty: give a path" in result.output
    assert list(tmp_path.iterdir()) == []  # nothing written anywhere


LAYOUT = str(TREE6 / "layout.yaml")


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["inspect", ""], "'MISSION'"),
        (["convert", "", "x.mcap", "--to", "mcap"], "'MISSION'"),
        (["convert", str(TREE6), "", "--to", "mcap"], "'OUT'"),
        (["batch", "", "--out", "x"], "'ARCHIVE'"),
        (["batch", "arch", "--out", ""], "'--out'"),
        (["evaluate", "", "--layout", LAYOUT], "'MAP'"),
        (["evaluate", str(TREE6), "--layout", ""], "'--layout'"),
        (["evaluate", str(TREE6), "--layout", LAYOUT, "--truth", ""], "'--truth'"),
        (["evaluate", str(TREE6), "--layout", LAYOUT, "--out", ""], "'--out'"),
        (["simulate", "", "--out", "x"], "'[LAYOUT]'"),
        (["simulate", LAYOUT, "--out", "", "--overwrite"], "'--out'"),
        (["validate", ""], "'FILE...'"),
        (["validate", str(TREE6 / "mission.yaml"), ""], "'FILE...'"),
        (["config", "show", "--config", ""], "'--config'"),
        (["build-map", str(TREE6), "--out", "x", "--config", ""], "'--config'"),
    ],
)
def test_every_commands_empty_path_is_refused(scratch: Path, args: list[str], names: str) -> None:
    # Before: "" was the working directory (".: no map.json", ".: layout is not a regular file",
    # validate checking ".", simulate --out "" leaving a ..xxxx.old folder in it).
    before = sorted(os.listdir(scratch))
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2, result.output
    assert f"Invalid value for {names}: empty: give a " in result.output, result.output
    assert sorted(os.listdir(scratch)) == before  # nothing made, nothing moved aside
