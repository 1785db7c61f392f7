"""Mission names a batch writes down: one that is not valid UTF-8, one with a line break."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.batch.manifest import JOURNAL_NAME, MANIFEST_NAME, Manifest
from pipetopo.batch.names import one_line, utf8_values
from tests.batch.archives import tiny

LATIN1 = os.fsdecode(b"caf\xe9")  # "café" in Latin-1: 'caf\udce9' to Python


def test_utf8_values_and_one_line_escape_names() -> None:
    assert utf8_values({LATIN1: [LATIN1, 1, None], "k": (LATIN1,)}) == {
        "caf\\xe9": ["caf\\xe9", 1, None],
        "k": ("caf\\xe9",),
    }
    assert one_line(f"a\nb\tc\x1b{LATIN1}") == "a\\nb\\tc\\x1bcaf\\xe9"


def _fs_takes_latin1(folder: Path) -> bool:
    try:
        (folder / LATIN1).mkdir()
    except (OSError, UnicodeEncodeError):
        return False
    (folder / LATIN1).rmdir()
    return True


def test_a_mission_named_in_latin1_does_not_stop_the_run(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    archive.mkdir()
    if not _fs_takes_latin1(archive):
        pytest.skip("this file system refuses names that are not UTF-8")
    tiny(archive / "good")
    tiny(archive / LATIN1)
    result = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out)])
    # Before: exit 3, no summary, the manifest empty and its journal left behind.
    assert result.exit_code == 0, result.output
    document = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    rows = {r["mission"]: r for r in document["missions"]}
    assert set(rows) == {"good", "caf\\xe9"} and rows["good"]["status"] == "ok"
    assert rows["caf\\xe9"]["status"] == "ok"  # mapped too: run.json and report paths as \\xNN
    assert "caf\\xe9" in (out / "summary.csv").read_text(encoding="utf-8")
    assert not (out / JOURNAL_NAME).exists()
    (out / MANIFEST_NAME).read_bytes().decode("utf-8")  # valid UTF-8 throughout
    assert set(Manifest.load(out).entries) == {"good", "caf\\xe9"}
    assert all(os.fsencode(p.name).decode("utf-8") for p in out.rglob("*"))  # every name UTF-8
    assert "caf\\xe9" in result.output and "\udce9" not in result.output

    again = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out), "--json"])
    rows = {r["mission"]: r["status"] for r in json.loads(again.stdout)["missions"]}
    assert rows["good"] == "skipped" and "caf\\xe9" in rows  # the same key: not vanished


def test_two_names_written_alike_fail_the_second_only(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    archive.mkdir()
    if not _fs_takes_latin1(archive):
        pytest.skip("this file system refuses names that are not UTF-8")
    tiny(archive / "caf\\xe9")  # spelt with a backslash: the key the Latin-1 name is written as
    tiny(archive / LATIN1)
    result = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out), "--json"])
    rows = json.loads(result.stdout)["missions"]
    assert result.exit_code == 1 and sorted(r["status"] for r in rows) == ["failed", "ok"], rows
    failed = next(r for r in rows if r["status"] == "failed")
    assert "the same as another mission" in failed["error"] and "caf\\xe9" in failed["error"]
    assert (out / "caf\\xe9" / "map.json").is_file()
    assert set(Manifest.load(out).entries) == {"caf\\xe9"}


def test_a_line_break_in_a_name_stays_on_one_console_line(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "two\nlines")
    result = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out)])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert len(lines) == 2 and lines[0].startswith("ok       two\\nlines: "), lines  # the mission, the total
    rows = json.loads((out / "summary.json").read_text(encoding="utf-8"))["missions"]
    assert [r["mission"] for r in rows] == ["two\nlines"]  # the files keep the real name
    assert (out / "two\nlines" / "map.json").is_file()
