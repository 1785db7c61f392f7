"""``pipetopo batch`` where an archive or a run goes wrong: prune keeps what it did not search,
OUT's own names are refused as missions, an unreachable scheduler changes nothing, an
interruption before the missions still writes the summary, the last line counts missed bounds,
the first --verify after a plain run does not redo every mission."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from pipetopo.cli.batch import _counts
from pipetopo.cli.main import Terminated, cli

from pipetopo.batch import executors, plan, run
from pipetopo.batch import manifest as manifest_module
from pipetopo.batch.manifest import MANIFEST_NAME, Manifest
from pipetopo.batch.summary import STATUSES
from tests.batch.archives import corrupt_mcap, tiny


def _batch(*args: str) -> tuple[int, dict, str]:
    result = CliRunner().invoke(cli, ["batch", *args, "--json"])
    document = json.loads(result.stdout) if result.stdout.startswith("{") else {}
    return result.exit_code, document, result.stderr


def _statuses(document: dict) -> dict[str, str]:
    return {row["mission"]: row["status"] for row in document["missions"]}


def test_prune_keeps_what_was_not_searched_and_clears_empty_folders(tmp_path: Path) -> None:
    archive, out, elsewhere = tmp_path / "archive", tmp_path / "out", tmp_path / "elsewhere"
    tiny(archive / "site1" / "run1")
    tiny(archive / "site2" / "deep" / "run2")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    elsewhere.mkdir()
    (archive / "site2").rename(elsewhere / "site2")  # the site became a link: not searched
    (archive / "site2").symlink_to(elsewhere / "site2", target_is_directory=True)
    code, document, stderr = _batch(str(archive), "--out", str(out), "--prune")
    rows = {r["mission"]: r for r in document["missions"]}
    assert code == 0 and rows["site2/deep/run2"]["status"] == "vanished", rows
    assert "not searched" in rows["site2/deep/run2"]["error"] and "kept" in rows["site2/deep/run2"]["error"]
    assert (out / "site2/deep/run2/map.json").is_file() and "site2/deep/run2" in Manifest.load(out).entries
    assert document["folders_not_searched"] == 1 and "symbolic link" in stderr

    (archive / "site2").unlink()  # now really gone: pruned, and the folders it leaves empty too
    code, document, _ = _batch(str(archive), "--out", str(out), "--prune")
    assert code == 0 and _statuses(document)["site2/deep/run2"] == "pruned"
    assert not (out / "site2").exists() and (out / "site1/run1/map.json").is_file()


def test_a_mission_hidden_inside_a_new_mission_is_warned_about_and_kept(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "site" / "sub")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    corrupt_mcap(archive / "site" / "mission.mcap")  # site is now a mission: never searched inside
    _, document, stderr = _batch(str(archive), "--out", str(out), "--prune")
    rows = {r["mission"]: r for r in document["missions"]}
    assert rows["site/sub"]["status"] == "vanished" and "inside mission site" in rows["site/sub"]["error"]
    assert (out / "site/sub/map.json").is_file() and "site/sub" in Manifest.load(out).entries
    assert document["folders_not_searched"] == 1
    assert f"{archive / 'site' / 'sub'}: not searched, inside mission site" in stderr


def test_a_dangling_mcap_link_is_warned_about_and_never_pruned(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "tiny")
    target = corrupt_mcap(tmp_path / "store" / "run.mcap")
    (archive / "run.mcap").symlink_to(target)
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 1 and _statuses(document)["run.mcap"] == "failed"  # followed, recorded
    target.unlink()  # the store is not mounted
    code, document, stderr = _batch(str(archive), "--out", str(out), "--prune")
    assert code == 0 and _statuses(document)["run.mcap"] == "vanished"
    assert document["folders_not_searched"] == 1 and "not there" in stderr
    assert "run.mcap" in Manifest.load(out).entries


def test_a_mission_named_like_outs_own_files_is_refused(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "summary.json")
    tiny(archive / "manifest.json")
    tiny(archive / "good")
    for _ in range(2):  # and OUT stays usable
        code, document, _ = _batch(str(archive), "--out", str(out))
        rows = {r["mission"]: r for r in document["missions"]}
        assert code == 1 and rows["good"]["status"] in ("ok", "skipped"), rows
        for name in ("summary.json", "manifest.json"):
            assert rows[name]["status"] == "failed" and str(out / name) in rows[name]["error"]
        assert (out / "summary.json").is_file() and not (out / "summary.json").is_symlink()
        assert json.loads((out / "summary.json").read_text())["missions"] == document["missions"]
        assert set(Manifest.load(out).entries) == {"good"}


def test_an_unreachable_scheduler_runs_and_records_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("distributed")
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    tiny(archive / "b")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    shutil.rmtree(archive / "b")  # vanished: --prune would remove its outputs
    before = {p: p.read_bytes() for p in (out / MANIFEST_NAME, out / "summary.json")}
    monkeypatch.setattr(executors, "CONNECT_S", 1)
    code, failure, _ = _batch(
        str(archive), "--out", str(out), "--prune", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1"
    )
    assert code == 2 and "cannot reach the Dask scheduler" in failure["error"]
    assert (out / "b/map.json").is_file() and not (out / "manifest.journal").exists()
    assert {p: p.read_bytes() for p in before} == before
    fresh = tmp_path / "fresh"
    assert (
        _batch(str(archive), "--out", str(fresh), "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1")[0]
        == 2
        and not fresh.exists()
    )


def test_a_signal_while_planning_writes_the_summary(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    for key in ("a", "b", "c"):
        tiny(archive / key)
    assert _batch(str(archive), "--out", str(out))[0] == 0
    (archive / "c" / "odometry.csv").write_text((archive / "c" / "odometry.csv").read_text() + "\n")
    fingerprint, seen = plan.fingerprint, []

    def slow_hashing(path, *args):  # SIGTERM arrives during --verify's hashing, at the third mission
        seen.append(path)
        if len(seen) == 3:
            raise Terminated()
        return fingerprint(path, *args)

    monkeypatch.setattr(plan, "fingerprint", slow_hashing)
    code, _, stderr = _batch(str(archive), "--out", str(out), "--verify")
    assert code == 143
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("error: terminated: 2 skipped, 1 interrupted;") and "summary in" in last, stderr
    document = json.loads((out / "summary.json").read_text())
    assert document["exit_code"] == 143 and _statuses(document) == {
        "a": "skipped",
        "b": "skipped",
        "c": "interrupted",
    }
    monkeypatch.setattr(plan, "fingerprint", fingerprint)
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 0 and _statuses(document) == {"a": "skipped", "b": "skipped", "c": "ok"}


def test_a_signal_while_a_finished_mission_is_recorded_keeps_it_done(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # SIGTERM landing in _record (it once imported pipetopo.evaluate.run there, ~1 s): the mission,
    # published and its outcome received, was summarised "not started: the run was interrupted".
    archive, out = tmp_path / "archive", tmp_path / "out"
    for key in ("a", "b"):
        tiny(archive / key)
    real, calls = run._outcome_row, []

    def interrupted_once(mission, outcome, bounds):  # run._outcome_row's signature
        calls.append(mission.key)
        if len(calls) == 1:
            raise Terminated()
        return real(mission, outcome, bounds)

    monkeypatch.setattr(run, "_outcome_row", interrupted_once)
    code, _, stderr = _batch(str(archive), "--out", str(out))
    assert code == 143, stderr
    document = json.loads((out / "summary.json").read_text())
    statuses = _statuses(document)
    assert statuses[calls[0]] == "ok" and sorted(statuses.values()) == ["interrupted", "ok"], statuses
    assert [r["mission"] for r in document["missions"]].count(calls[0]) == 1
    assert Manifest.load(out).entries[calls[0]].status == "ok"


def test_the_last_line_counts_missed_bounds() -> None:
    rows = [
        {"mission": "a", "bounds_missed": ["exit_heading_error_deg.p95 = 3.1 > 2"]},
        {"mission": "b", "bounds_missed": None},
    ]
    document = {
        "counts": {**dict.fromkeys(STATUSES, 0), "skipped": 2},
        "missions": rows,
        "folders_not_searched": 0,
    }
    assert _counts(document) == "2 skipped, 1 missed a bound"


def test_the_first_verify_after_a_plain_run_compares_contents(tmp_path: Path) -> None:
    # A copy that does not keep modification times: every file looks new by size and time.
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    later = time.time() + 60
    for folder, _, files in os.walk(archive):
        for name in files:
            os.utime(Path(folder) / name, (later, later))
    code, document, _ = _batch(str(archive), "--out", str(out), "--verify")
    assert code == 0 and _statuses(document) == {"a": "skipped"}
    (archive / "a" / "odometry.csv").write_text((archive / "a" / "odometry.csv").read_text() + "\n")
    code, document, _ = _batch(str(archive), "--out", str(out), "--verify")
    assert code == 0 and _statuses(document) == {"a": "ok"}


def test_a_mission_whose_result_cannot_be_recorded_fails_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    tiny(archive / "b")
    real = run._outcome_row

    def broken(mission, outcome, bounds):  # run._outcome_row's signature
        if mission.key == "a":
            raise RuntimeError("no row today")
        return real(mission, outcome, bounds)

    monkeypatch.setattr(run, "_outcome_row", broken)
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 1 and _statuses(document) == {"a": "failed", "b": "ok"}
    error = document["missions"][0]["error"]
    assert "recording its result" in error and "RuntimeError: no row today" in error
    assert json.loads((out / "summary.json").read_text())["counts"]["failed"] == 1
    entries = Manifest.load(out).entries
    assert entries["a"].status == "failed" and entries["b"].status == "ok"
    assert not (out / "manifest.journal").exists()


def test_a_mission_that_cannot_be_planned_fails_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    tiny(archive / "b")
    real = plan.fingerprint

    def broken(mission, *args):  # plan.fingerprint's signature
        if mission.name == "a":
            raise RuntimeError("cannot fingerprint today")
        return real(mission, *args)

    monkeypatch.setattr(plan, "fingerprint", broken)
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 1 and _statuses(document) == {"a": "failed", "b": "ok"}
    assert (
        "internal error planning it: RuntimeError: cannot fingerprint today"
        in document["missions"][0]["error"]
    )
    assert (out / "summary.csv").is_file() and (out / "b/map.json").is_file() and not (out / "a").exists()


def _plain(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, ["-q", "batch", *args])
    return result.exit_code, result.stderr


def _full_disk(*args: object, **kwargs: object) -> None:
    raise OSError(28, os.strerror(28))


def test_a_full_disk_names_the_file_and_a_new_out_is_not_left(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive, out = tmp_path / "archive", tmp_path / "new" / "out"
    tiny(archive / "a")
    monkeypatch.setattr(manifest_module, "write_json", _full_disk)  # manifest.json at the start
    code, stderr = _plain(str(archive), "--out", str(out))
    assert code == 2 and stderr == f"error: {out / MANIFEST_NAME}: cannot write: No space left on device\n"
    assert not (tmp_path / "new").exists()  # nothing run or recorded: the new OUT is not created
    monkeypatch.undo()
    real, calls = manifest_module.write_json, []

    def at_the_end(path: Path, data: object) -> None:  # the disk fills while the missions run
        calls.append(path)
        if len(calls) > 1:
            _full_disk()
        real(path, data)

    monkeypatch.setattr(manifest_module, "write_json", at_the_end)
    code, stderr = _plain(str(archive), "--out", str(out))
    assert code == 2 and stderr.endswith(
        f"error: {out / MANIFEST_NAME}: cannot write: No space left on device\n"
    )
    assert "Traceback" not in stderr and (out / "a" / "map.json").is_file()
    monkeypatch.undo()  # room again: the journal kept the mission, so it is skipped
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 0 and _statuses(document) == {"a": "skipped"}


def test_a_journal_on_a_full_disk_fails_the_mission_not_as_a_bug(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a")
    (tiny(archive / "bad") / "mission.yaml").write_text("name: [unclosed\n")  # fails in its worker
    tiny(archive / "cfg" / "m")  # fails as it is planned
    (archive / "cfg" / "pipetopo.yaml").write_text("mission: {visit_gap_s: -1}\n")
    real = os.write

    def short(descriptor: int, data: bytes) -> int:  # a disk that fills in the middle of a line
        return (
            real(descriptor, data[: len(data) // 2])
            if os.path.basename(os.readlink(f"/proc/self/fd/{descriptor}")) == "manifest.journal"
            else real(descriptor, data)
        )

    monkeypatch.setattr(manifest_module.os, "write", short)
    code, document, _ = _batch(str(archive), "--out", str(out))
    unrecorded = (
        f"its result cannot be recorded: {out / 'manifest.journal'}: cannot write: No space left on device"
    )
    rows = {row["mission"]: row for row in document["missions"]}
    assert code == 1 and {key: row["status"] for key, row in rows.items()} == dict.fromkeys(rows, "failed")
    published = json.loads((out / "a" / "map.json").read_text())  # what it published is said
    assert rows["a"]["error"] == unrecorded and rows["a"]["nodes"] == len(published["nodes"]) > 0
    # A mission's own failure is kept, the recording's added (worker's and plan's alike).
    assert rows["bad"]["error"].startswith(f"{archive / 'bad' / 'mission.yaml'}:2: malformed YAML: ")
    assert rows["cfg/m"]["error"].startswith(f"{archive / 'cfg' / 'pipetopo.yaml'}: 'mission.visit_gap_s' ")
    assert all(row["error"].endswith(f"; {unrecorded}") for key, row in rows.items() if key != "a")
    monkeypatch.undo()
    entries = Manifest.load(out).entries  # no half line left: it reads
    assert {key: entry.status for key, entry in entries.items()} == dict.fromkeys(rows, "failed")
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 1 and _statuses(document) == {"a": "ok", "bad": "failed", "cfg/m": "failed"}
