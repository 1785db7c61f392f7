"""OUT's checks: a folder pipetopo batch did not write is refused, ``--force`` included, and a
user's folder under a batch's OUT is never taken over by a mission's outputs."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.batch.manifest import MANIFEST_NAME, Manifest
from pipetopo.batch.out_folder import check_out
from pipetopo.errors import BatchError
from tests.batch.archives import tiny


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_foreign_manifest_json_is_refused_before_the_run(tmp_path: Path) -> None:
    archive = tmp_path / "archive"
    tiny(archive / "a")
    out = tmp_path / "userout"
    (out / "a").mkdir(parents=True)
    (out / "a" / "file.txt").write_text("mine")
    (out / MANIFEST_NAME).write_text('{"mine": 1}\n')
    before = _tree(out)
    with pytest.raises(BatchError) as info:
        check_out(out, archive)
    assert "not a pipetopo batch manifest" in str(info.value)
    for extra in ([], ["--force"]):  # the user's report: --force overwrote it and took over a/
        result = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out), *extra])
        assert result.exit_code == 2, result.output
        assert "not a pipetopo batch manifest" in result.stderr and "--force" not in result.stderr
        assert result.stderr.count("\n") == 1
    assert _tree(out) == before and sorted(p.name for p in out.iterdir()) == ["a", MANIFEST_NAME]


def test_a_batch_out_with_its_own_manifest_is_accepted(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    Manifest(out / MANIFEST_NAME).save()
    assert json.loads((out / MANIFEST_NAME).read_text())["format"].startswith("pipetopo.batch-manifest/")
    assert check_out(out, tmp_path / "archive") == out


def _users_folder_in_batch_out(tmp_path: Path, missions: str) -> tuple[Path, Path]:
    """An archive of tiny ``missions`` and a batch OUT holding the user's folder ``a/``."""
    archive = tmp_path / "archive"
    for name in missions:
        tiny(archive / name)
    out = tmp_path / "out"
    out.mkdir()
    Manifest(out / MANIFEST_NAME).save()
    (out / "a").mkdir()
    (out / "a" / "file.txt").write_text("mine")
    return archive, out


def test_a_users_folder_in_a_batch_out_fails_its_mission_and_is_kept(tmp_path: Path) -> None:
    archive, out = _users_folder_in_batch_out(tmp_path, "ab")
    result = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out), "--json", "--force"])
    assert result.exit_code == 1, result.output
    rows = {row["mission"]: row for row in json.loads(result.stdout)["missions"]}
    assert rows["a"]["status"] == "failed" and "did not write" in rows["a"]["error"]
    assert rows["b"]["status"] == "ok" and (out / "b" / "map.json").is_file()
    assert not (out / "a").is_symlink() and (out / "a" / "file.txt").read_text() == "mine"
    assert sorted(p.name for p in (out / "a").iterdir()) == ["file.txt"]


def test_prune_keeps_a_users_folder_whose_mission_was_refused(tmp_path: Path) -> None:
    # The reviewer's case: mission a failed on the user's OUT/a, stayed in the manifest, and
    # once a left the archive --prune removed OUT/a with the user's file.
    archive, out = _users_folder_in_batch_out(tmp_path, "abc")
    first = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out)])
    assert first.exit_code == 1, first.output
    assert (out / "c").is_symlink()
    for name in ("a", "c"):
        shutil.rmtree(archive / name)
    result = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out), "--prune", "--json"])
    assert result.exit_code == 0, result.output
    rows = {row["mission"]: row for row in json.loads(result.stdout)["missions"]}
    assert rows["a"]["status"] == "vanished"
    assert "a folder pipetopo did not write" in rows["a"]["error"], rows["a"]
    assert (out / "a" / "file.txt").read_text() == "mine"
    assert sorted(p.name for p in (out / "a").iterdir()) == ["file.txt"]
    # What pipetopo published is still pruned.
    assert rows["c"]["status"] == "pruned"
    assert not os.path.lexists(out / "c") and not (out / ".c.pipetopo").exists()


@pytest.mark.parametrize("damage", [b"", b'{"format": "pipetopo.batch-manifest/1", "missions": {"a": '])
def test_a_damaged_manifest_of_a_batch_out_names_force_which_starts_afresh(
    tmp_path: Path, damage: bytes
) -> None:
    # The reviewer's case: an emptied or cut manifest.json in a folder batch clearly wrote was
    # taken for a foreign one, refused for good, --force included.
    archive = tmp_path / "archive"
    tiny(archive / "a")
    out = tmp_path / "out"
    first = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out)])
    assert first.exit_code == 0, first.output
    (out / MANIFEST_NAME).write_bytes(damage)
    result = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out)])
    assert (
        result.exit_code == 2 and "cannot read" in result.stderr and "--force starts afresh" in result.stderr
    )
    result = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out), "--force"])
    assert result.exit_code == 0, result.output
    assert "a" in json.loads((out / MANIFEST_NAME).read_text())["missions"]
    # Another tool's manifest stays refused even beside batch's files, --force included.
    (out / MANIFEST_NAME).write_text('{"format": "other.tool/1"}')
    result = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out), "--force"])
    assert result.exit_code == 2 and "not a pipetopo batch manifest" in result.stderr
    assert (out / MANIFEST_NAME).read_text() == '{"format": "other.tool/1"}'


def test_out_dot_dot_from_inside_a_missions_link_names_the_versions_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    first = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out)])
    assert first.exit_code == 0, first.output
    monkeypatch.chdir(out / "a")  # a link into .a.pipetopo/: the shell's `..` is OUT, the OS's is not
    result = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", ".."])
    assert result.exit_code == 2, result.output
    assert "versions folder of" in result.stderr and "OUT's own path" in result.stderr
    assert "no manifest.json" not in result.stderr and result.stderr.count("\n") == 1
