"""``pipetopo batch``'s plan: a mission is skipped only while OUT/<key> holds the outputs batch
published (by content: batch.json and map.json's digest), whatever became of its link."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.batch.manifest import MANIFEST_NAME
from pipetopo.io.publish import publishing_for_batch
from tests.batch.archives import tiny


def _batch(*args: str) -> tuple[int, dict, str]:
    result = CliRunner().invoke(cli, ["batch", *args, "--json"])
    document = json.loads(result.stdout) if result.exit_code in (0, 1) else {}
    return result.exit_code, document, result.stderr


def _rows(document: dict) -> dict[str, dict]:
    return {row["mission"]: row for row in document["missions"]}


def _digest(folder: Path) -> str:
    return "sha256:" + hashlib.sha256((folder / "map.json").read_bytes()).hexdigest()


def _published(out: Path) -> dict[str, str | None]:
    missions = json.loads((out / MANIFEST_NAME).read_text())["missions"]
    return {key: entry.get("published") for key, entry in missions.items()}


def _refusal(out: Path, key: str) -> str:
    return (
        f"error: {out / key}: --out is mission {key}'s folder in the pipetopo batch output {out} "
        "(its batch.json names the mission, that folder holds batch's manifest): batch publishes "
        "there and would replace this run's outputs; give another --out\n"
    )


def test_outputs_another_run_replaced_are_redone_not_skipped(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    assert _published(out) == {"a": _digest(out / "a")} and os.readlink(out / "a") == ".a.pipetopo/v000001"
    built = CliRunner().invoke(cli, ["-q", "build-map", str(archive / "a"), "--out", str(out / "a")])
    assert built.exit_code == 2 and built.stderr == _refusal(out, "a")  # build-map leaves batch's alone
    assert os.readlink(out / "a") == ".a.pipetopo/v000001"
    mine = tmp_path / "mine"  # a map made elsewhere and copied over batch's (the same map.json bytes)
    assert CliRunner().invoke(cli, ["-q", "build-map", str(archive / "a"), "--out", str(mine)]).exit_code == 0
    (out / "a").unlink()
    shutil.copytree(mine, out / "a")
    code, document, _ = _batch(str(archive), "--out", str(out))
    row = _rows(document)["a"]
    assert code == 0 and row["status"] == "ok" and (out / "a" / "batch.json").is_file()
    assert row["warnings"][0] == (
        f"{out / 'a'} was replaced since this batch published it (no batch.json beside its "
        "map.json: another run's outputs): redone"
    )
    assert os.readlink(out / "a") == ".a.pipetopo/v000002"
    code, document, _ = _batch(str(archive), "--out", str(out))  # batch's own again: skipped
    row = _rows(document)["a"]
    assert code == 0 and row["status"] == "skipped" and not any("replaced" in w for w in row["warnings"])
    # batch.json kept but another map.json (edited by hand): redone, by content, not by the link.
    edited = tmp_path / "edited"
    shutil.copytree(out / "a", edited)
    (edited / "map.json").write_text(json.dumps(json.loads((edited / "map.json").read_text())))
    (out / "a").unlink()
    edited.rename(out / "a")
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 0 and _rows(document)["a"]["warnings"][0] == (
        f"{out / 'a'} was replaced since this batch published it (its map.json is not the one "
        "batch published): redone"
    )


def test_an_entry_older_than_the_digest_is_judged_by_batch_json_and_gets_it(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    tiny(archive / "b")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    with publishing_for_batch():  # as a build-map of before the refusal took batch's folder
        built = CliRunner().invoke(cli, ["-q", "build-map", str(archive / "a"), "--out", str(out / "a")])
    assert built.exit_code == 0 and not (out / "a" / "batch.json").exists()
    manifest = json.loads((out / MANIFEST_NAME).read_text())  # written before batch kept digests
    for entry in manifest["missions"].values():
        del entry["published"]
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    code, document, _ = _batch(str(archive), "--out", str(out))
    rows = _rows(document)
    assert code == 0 and rows["a"]["status"] == "ok" and rows["b"]["status"] == "skipped"
    assert rows["a"]["warnings"][0] == (
        f"{out / 'a'} was replaced since this batch published it (no batch.json beside its "
        "map.json: another run's outputs; it links to .a.pipetopo/v000002): redone"
    )
    assert _published(out) == {"a": _digest(out / "a"), "b": _digest(out / "b")}  # b's filled in
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 0 and {r["status"] for r in document["missions"]} == {"skipped"}


def test_an_out_restored_by_copying_through_its_links_is_still_batchs(tmp_path: Path) -> None:
    archive, out, restored = tmp_path / "archive", tmp_path / "out", tmp_path / "restored"
    tiny(archive / "site" / "a")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    shutil.copytree(out, restored)  # links followed, as docs/usage.md's cp -rL
    assert not (restored / "site" / "a").is_symlink()
    code, document, _ = _batch(str(archive), "--out", str(restored))
    row = _rows(document)["site/a"]
    assert code == 0 and row["status"] == "skipped" and not any("replaced" in w for w in row["warnings"])
    built = CliRunner().invoke(
        cli, ["-q", "build-map", str(archive / "site" / "a"), "--out", str(restored / "site" / "a")]
    )
    assert built.exit_code == 2 and built.stderr == _refusal(restored, "site/a")
    # One mission's outputs copied out of OUT (the link and its versions) are a map folder.
    mine = tmp_path / "mine"
    mine.mkdir()
    for name in ("a", ".a.pipetopo"):
        shutil.copytree(out / "site" / name, mine / name, symlinks=True)
    built = CliRunner().invoke(
        cli, ["-q", "build-map", str(archive / "site" / "a"), "--out", str(mine / "a")]
    )
    assert built.exit_code == 0 and os.readlink(mine / "a") == ".a.pipetopo/v000002"


def test_another_missions_outputs_copied_over_an_old_entry_are_redone(tmp_path: Path) -> None:
    # R4: an entry without the digest was judged by batch.json's presence alone, so b's folder
    # copied over a's (cp -rL) was skipped as a's, and b's digest recorded for a for good.
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    tiny(archive / "b")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    for entry in manifest["missions"].values():
        del entry["published"]
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    (out / "a").unlink()
    shutil.copytree(out / "b", out / "a", symlinks=False)
    code, document, _ = _batch(str(archive), "--out", str(out))
    rows = _rows(document)
    assert code == 0 and rows["a"]["status"] == "ok" and rows["b"]["status"] == "skipped"
    assert rows["a"]["warnings"][0] == (
        f"{out / 'a'} was replaced since this batch published it (its batch.json names b, not a): redone"
    )
    assert json.loads((out / "a" / "batch.json").read_text())["mission"] == "a"
