"""``pipetopo batch`` end to end: processed, failed and skipped missions, exit codes, the
summary, a run killed with SIGKILL and run again, a concurrent run refused by the lock."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.batch.manifest import MANIFEST_NAME, Manifest
from pipetopo.batch.summary import COLUMNS
from pipetopo.errors import BatchError
from pipetopo.mission import load_mission
from tests.batch.archives import as_mcap, corrupt_mcap, map_files, short_tree6, tiny
from tests.conftest import REPO

COMPLETE = {"map.json", "map.graphml", "map.geojson", "map.png", "run.json", "batch.json"}
EVALUATED = {"evaluation/report.json", "evaluation/report.md", "evaluation/report.html"}


def _batch(*args: str) -> tuple[int, dict, str]:
    result = CliRunner().invoke(cli, ["batch", *args, "--json"])
    document = json.loads(result.stdout) if result.exit_code in (0, 1) else {}
    return result.exit_code, document, result.stderr


def _statuses(document: dict) -> dict[str, str]:
    return {row["mission"]: row["status"] for row in document["missions"]}


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("archive")
    short = short_tree6(root / "siteA" / "run1", visits=2)
    as_mcap(short, root / "siteB" / "run2.mcap")
    corrupt_mcap(root / "siteB" / "broken.mcap")
    tiny(root / "siteB" / "tiny")
    return root


def test_processed_failed_then_skipped(archive: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    code, first, _ = _batch(str(archive), "--out", str(out), "--jobs", "2")
    assert code == 1
    assert _statuses(first) == {
        "siteA/run1": "ok",
        "siteB/broken.mcap": "failed",
        "siteB/run2.mcap": "ok",
        "siteB/tiny": "ok",
    }
    rows = {r["mission"]: r for r in first["missions"]}
    error = rows["siteB/broken.mcap"]["error"]
    assert "siteB/broken.mcap" in error and "\n" not in error
    truth = load_mission(archive / "siteA" / "run1")
    for key in ("siteA/run1", "siteB/run2.mcap"):  # both forms map the same and are evaluated
        assert rows[key]["visits"] == len(truth.visits) and rows[key]["visits_correct"] is not None
        assert map_files(out / key) >= COMPLETE | EVALUATED
    assert rows["siteA/run1"]["nodes"] == rows["siteB/run2.mcap"]["nodes"]
    page = (out / "siteA/run1/evaluation/report.md").read_text()
    assert "staging-" not in page and str(out / "siteA/run1") in page  # names the published map
    assert rows["siteB/tiny"]["visits_correct"] is None and not (out / "siteB/tiny/evaluation").exists()
    with (out / "summary.csv").open() as handle:
        table = list(csv.DictReader(handle))
    assert tuple(table[0]) == COLUMNS and [r["mission"] for r in table] == sorted(rows)

    code, second, _ = _batch(str(archive), "--out", str(out))
    assert code == 1
    assert _statuses(second) == {
        **_statuses(first),
        "siteA/run1": "skipped",
        "siteB/run2.mcap": "skipped",
        "siteB/tiny": "skipped",
    }
    again = {r["mission"]: r for r in second["missions"]}
    assert again["siteA/run1"]["nodes"] == rows["siteA/run1"]["nodes"]

    log = archive / "siteB" / "tiny" / "odometry.csv"
    code, verified, _ = _batch(str(archive), "--out", str(out), "--verify")  # records digests
    assert _statuses(verified)["siteB/tiny"] == "skipped"
    os.utime(log, (time.time() + 5, time.time() + 5))  # touched only: --verify sees the same contents
    code, verified, _ = _batch(str(archive), "--out", str(out), "--verify")
    assert _statuses(verified)["siteB/tiny"] == "skipped"
    code, fresh, _ = _batch(str(archive), "--out", str(out))  # verified stats recorded: still skipped
    assert _statuses(fresh)["siteB/tiny"] == "skipped"

    log.write_text(log.read_text() + "\n")  # a changed mission is redone
    code, third, _ = _batch(str(archive), "--out", str(out), "--fail-under", "visits_correct=1.01")
    assert code == 1
    assert _statuses(third)["siteB/tiny"] == "ok" and _statuses(third)["siteA/run1"] == "skipped"
    missed = {r["mission"]: r["bounds_missed"] for r in third["missions"]}
    assert missed["siteA/run1"] and missed["siteB/run2.mcap"] and missed["siteB/tiny"] is None


def test_configuration_per_subtree_and_vanished_missions(archive: Path, tmp_path: Path) -> None:
    copy = tmp_path / "archive"
    shutil.copytree(archive / "siteB" / "tiny", copy / "x" / "tiny")
    shutil.copytree(archive / "siteB" / "tiny", copy / "y" / "tiny")
    (copy / "y" / "pipetopo.yaml").write_text("identify:\n  method: thesis-ch4\n")
    out = tmp_path / "out"
    code, first, _ = _batch(str(copy), "--out", str(out))
    assert code == 0 and set(_statuses(first).values()) == {"ok"}
    methods = {
        k: json.loads((out / k / "map.json").read_text())["config"]["identify"]["method"]
        for k in ("x/tiny", "y/tiny")
    }
    assert methods == {"x/tiny": "fused", "y/tiny": "thesis-ch4"}
    sources = json.loads((out / "y/tiny/batch.json").read_text())["config_sources"]
    assert sources == [str(copy / "y" / "pipetopo.yaml")]

    shutil.rmtree(copy / "x")
    code, second, _ = _batch(str(copy), "--out", str(out))
    assert code == 0 and _statuses(second) == {"x/tiny": "vanished", "y/tiny": "skipped"}
    assert (out / "x/tiny/map.json").is_file()  # outputs kept
    code, third, _ = _batch(str(copy), "--out", str(out), "--prune")
    assert code == 0 and _statuses(third)["x/tiny"] == "pruned" and not (out / "x" / "tiny").exists()
    assert "x/tiny" not in json.loads((out / MANIFEST_NAME).read_text())["missions"]


def test_an_evaluation_that_fails_keeps_the_map_and_fails_the_mission(tmp_path: Path) -> None:
    mission = tiny(tmp_path / "archive" / "tiny")
    shutil.copy2(REPO / "sample_missions" / "tree6" / "layout.yaml", mission / "layout.yaml")
    (mission / "truth.yaml").write_text("format: pipetopo.truth/1\nlayout: layout.yaml\nvisits: [S, T1]\n")
    code, document, _ = _batch(str(tmp_path / "archive"), "--out", str(tmp_path / "out"))
    row = document["missions"][0]
    assert code == 1 and row["status"] == "failed" and row["visits"] == 3
    assert "evaluation failed" in row["error"] and "truth.yaml" in row["error"]
    assert (tmp_path / "out" / "tiny" / "map.json").is_file()


def test_bad_arguments_exit_2(archive: Path, tmp_path: Path) -> None:
    other = tmp_path / "theirs"
    other.mkdir()
    (other / "notes.txt").write_text("x")
    for args, message in (
        (["--out", str(other)], "did not write"),
        (["--out", str(tmp_path / "o"), "--set", "nope.key=1"], "nope"),
        (["--out", str(tmp_path / "o"), "--fail-under", "visits_correct"], "METRIC=VALUE"),
        (["--out", str(tmp_path / "o"), "--executor", "dask"], "--scheduler"),
    ):
        result = CliRunner().invoke(cli, ["batch", str(archive), *args])
        assert result.exit_code == 2 and message in result.stderr, (args, result.output)


def _wait_for_a_finished_mission(out: Path, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        with contextlib.suppress(BatchError):
            if Manifest.load(out).entries:
                return
        time.sleep(0.05)


def _complete_or_absent(out: Path, keys: list[str]) -> None:
    for key in keys:
        folder = out / key
        if folder.exists():
            assert map_files(folder) >= COMPLETE, key


def test_killed_mid_way_then_run_again_and_a_concurrent_run_is_refused(tmp_path: Path) -> None:
    archive = tmp_path / "archive"
    keys = [f"run{i}" for i in range(8)]
    for key in keys:
        tiny(archive / key)
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-c",
        "from pipetopo.cli.main import main; main()",
        "batch",
        str(archive),
        "--out",
        str(out),
    ]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _wait_for_a_finished_mission(out, process)
        refused = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out)])
        assert refused.exit_code == 2
        assert "another pipetopo batch is working on this output folder" in refused.stderr
        assert process.poll() is None, "the batch finished before it could be killed"
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.kill()
        process.wait()
    time.sleep(1.0)  # its workers leave within 0.2 s of it (executors.POLL_S)
    # Nothing on stderr (the cron mail): no worker's BrokenPipeError traceback, no resource
    # tracker's "leaked semaphore" warning. EOF once the workers and the tracker are gone; a
    # worker left alive holds stderr open: TimeoutExpired fails the test rather than hanging it.
    _, raw = process.communicate(timeout=30)
    errors = raw.decode(errors="replace")
    assert "Traceback" not in errors and "leaked" not in errors and not errors.strip(), errors
    done = Manifest.load(out).entries  # manifest.json and the journal of the killed run
    assert 1 <= len(done) < len(keys)
    _complete_or_absent(out, keys)

    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 0
    statuses = _statuses(document)
    assert all(statuses[k] == "skipped" for k in done) and set(statuses) == set(keys)
    assert set(statuses.values()) <= {"ok", "skipped"}
    _complete_or_absent(out, keys)
    manifest = json.loads((out / MANIFEST_NAME).read_text())["missions"]
    assert sorted(manifest) == keys and all(e["status"] == "ok" for e in manifest.values())
    leftovers = [p for p in out.rglob("staging-*")]
    assert not leftovers


def test_a_skipped_missions_stale_staging_is_removed(tmp_path: Path) -> None:
    # Before: a killed run's OUT/site1/.run1.pipetopo/staging-<pid>/ stayed for as long as the
    # mission was skipped as unchanged, possibly for good (HU4 L4).
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "site1" / "run1")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    published = sorted(p.name for p in (out / "site1" / "run1").iterdir())
    stale = out / "site1" / ".run1.pipetopo" / "staging-999999"  # the pid of no live process
    (stale / "panoramas").mkdir(parents=True)
    (stale / "panoramas" / "0000.png").write_bytes(b"partial")
    code, document, _ = _batch(str(archive), "--out", str(out))
    assert code == 0 and _statuses(document) == {"site1/run1": "skipped"}
    assert not list(out.rglob("staging-*"))
    assert sorted(p.name for p in (out / "site1" / "run1").iterdir()) == published


def test_prune_refused_on_an_empty_or_another_archive(archive: Path, tmp_path: Path) -> None:
    copy = tmp_path / "archive"
    tiny(copy / "a" / "tiny")
    out = tmp_path / "out"
    assert _batch(str(copy), "--out", str(out))[0] == 0
    empty = tmp_path / "empty"  # an unmounted or emptied archive
    empty.mkdir()
    for source, message in ((empty, "no missions found"), (archive, "another archive")):
        result = CliRunner().invoke(cli, ["batch", str(source), "--out", str(out), "--prune"])
        assert result.exit_code == 2 and message in result.stderr, result.output
        assert (out / "a/tiny/map.json").is_file()
        assert "a/tiny" in json.loads((out / MANIFEST_NAME).read_text())["missions"]
    assert json.loads((out / MANIFEST_NAME).read_text())["archive"] == str(copy)


def test_prune_through_a_link_to_the_archive_is_the_same_archive(tmp_path: Path) -> None:
    real, link, out = tmp_path / "archive", tmp_path / "link", tmp_path / "out"
    tiny(real / "a")
    tiny(real / "b")
    link.symlink_to(real, target_is_directory=True)
    assert _batch(str(link), "--out", str(out))[0] == 0
    assert json.loads((out / MANIFEST_NAME).read_text())["archive"] == str(real.resolve())  # one form
    shutil.rmtree(real / "b")
    # Before: "--prune refused: this output folder was made from another archive" both ways.
    code, document, stderr = _batch(str(link), "--out", str(out), "--prune")
    assert code == 0 and _statuses(document) == {"a": "skipped", "b": "pruned"}, stderr
    assert document["archive"] == str(real.resolve()) and not (out / "b").exists()
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    manifest["archive"] = str(link)  # as an earlier version recorded a run through the link
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    tiny(real / "c")
    shutil.rmtree(real / "a")
    code, document, stderr = _batch(str(real), "--out", str(out), "--prune")
    assert code == 0 and _statuses(document) == {"a": "pruned", "c": "ok"}, stderr
    assert json.loads((out / MANIFEST_NAME).read_text())["archive"] == str(real.resolve())


def test_an_empty_archive_warns_and_exits_0(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    result = CliRunner().invoke(cli, ["batch", str(tmp_path / "empty"), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0 and "warning: no missions found in" in result.stderr, result.output


def test_refused_up_front_without_creating_out(archive: Path, tmp_path: Path) -> None:
    inside = archive / "siteA" / "run1" / "res"
    for args, message in (
        ([str(tmp_path / "nosuch"), "--out", str(tmp_path / "o1")], "not a folder"),
        ([str(archive), "--out", str(inside)], "inside mission siteA/run1"),
        ([str(archive), "--out", str(tmp_path / "o2"), "--fail-under", "nosuch=1"], "unknown metric"),
    ):
        result = CliRunner().invoke(cli, ["batch", *args])
        assert result.exit_code == 2 and message in result.stderr, (args, result.output)
        assert not Path(args[2]).exists(), args


def test_build_map_warnings_reach_the_row_and_the_line(tmp_path: Path) -> None:
    source = as_mcap(short_tree6(tmp_path / "src" / "run", visits=3), tmp_path / "src" / "whole.mcap")
    data = source.read_bytes()
    cut = tmp_path / "archive" / "cut.mcap"  # a download cut short: the last visit is lost
    cut.parent.mkdir()
    cut.write_bytes(data[: int(len(data) * 0.7)])
    code, document, _ = _batch(str(tmp_path / "archive"), "--out", str(tmp_path / "out"))
    (row,) = document["missions"]
    assert code == 0 and row["status"] == "ok" and row["visits"] < 3
    assert any("truncated" in w and str(cut) in w for w in row["warnings"])
    with (tmp_path / "out" / "summary.csv").open() as handle:
        assert "truncated" in next(csv.DictReader(handle))["warnings"]
    again = CliRunner().invoke(cli, ["batch", str(tmp_path / "archive"), "--out", str(tmp_path / "out")])
    assert again.exit_code == 0 and "skipped  cut.mcap" in again.stdout and "; warning: " in again.stdout


def test_a_visit_that_failed_is_named_and_exits_1_even_quiet(tmp_path: Path) -> None:
    mission = short_tree6(tmp_path / "archive" / "onei", visits=3)
    visit = mission / "junctions" / "0001"  # 2 of its 12 images, no frames.csv: no 360° burst
    for image in sorted(visit.glob("*.jpg"))[1:-1]:
        image.unlink()
    (visit / "frames.csv").unlink()
    out = tmp_path / "out"
    code, document, stderr = _batch(str(tmp_path / "archive"), "--out", str(out))
    (row,) = document["missions"]
    assert code == 1 and document["exit_code"] == 1  # as build-map's exit 1
    assert row["status"] == "ok" and row["failed_visits"] == 1 and row["nodes"] is not None
    assert row["error"].startswith("1 visit failed, the map was made without them: 0001: ")
    assert "360" in row["error"] and "ok       onei: " in stderr and row["error"] in stderr
    with (out / "summary.csv").open() as handle:
        assert next(csv.DictReader(handle))["error"] == row["error"]
    quiet = CliRunner().invoke(cli, ["-q", "batch", str(tmp_path / "archive"), "--out", str(out)])
    assert quiet.exit_code == 1 and quiet.stdout == ""  # cron's -q: still a line, and exit 1
    assert quiet.stderr.startswith("skipped  onei: ") and row["error"] in quiet.stderr
    # A manifest recorded before the visits were named: the skipped row says where they are.
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    manifest["missions"]["onei"]["row"]["error"] = None
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    code, document, _ = _batch(str(tmp_path / "archive"), "--out", str(out))
    assert code == 1 and document["missions"][0]["status"] == "skipped"
    assert document["missions"][0]["error"] == (
        f"1 visit failed, the map was made without them: named in {out}/onei/reports/build_map.json"
    )


def _move_into(folder: Path, name: str) -> None:
    """Make ``folder`` (a mission) the folder holding it as ``folder/name``."""
    aside = folder.with_name(folder.name + ".aside")
    folder.rename(aside)
    folder.mkdir()
    aside.rename(folder / name)


def _move_up(folder: Path) -> None:
    """Make the only mission ``folder`` holds the folder itself (the reverse of _move_into)."""
    (inner,) = list(folder.iterdir())
    aside = folder.with_name(folder.name + ".aside")
    inner.rename(aside)
    folder.rmdir()
    aside.rename(folder)


def test_prune_never_removes_a_live_missions_outputs(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a" / "run")  # will become a folder holding a mission: a/run/sub
    tiny(archive / "b" / "run" / "sub")  # will become the mission b/run itself
    assert _batch(str(archive), "--out", str(out))[0] == 0
    _move_into(archive / "a" / "run", "sub")
    _move_up(archive / "b" / "run")
    code, document, _ = _batch(str(archive), "--out", str(out), "--prune")
    rows = {r["mission"]: r for r in document["missions"]}
    assert code == 0, rows
    # b/run/sub's outputs were in b/run's way: pruned first, so b/run is published this run.
    assert rows["b/run/sub"]["status"] == "pruned" and rows["b/run"]["status"] == "ok"
    assert (out / "b/run/map.json").is_file() and not (out / "b/run/sub").exists()
    # a/run's outputs hold a/run/sub's: kept, and said why.
    assert rows["a/run/sub"]["status"] == "ok" and rows["a/run"]["status"] == "vanished"
    assert "a/run/sub" in rows["a/run"]["error"] and "kept" in rows["a/run"]["error"]
    code, again, _ = _batch(str(archive), "--out", str(out), "--prune")
    assert code == 0 and _statuses(again)["a/run/sub"] == "skipped"
    assert map_files(out / "a/run/sub") >= COMPLETE
    assert "a/run" in Manifest.load(out).entries and "b/run/sub" not in Manifest.load(out).entries


def test_an_out_path_that_is_not_utf8_maps_and_evaluates(tmp_path: Path) -> None:
    # Before: every mission "failed internal error: UnicodeEncodeError ... at atomic.py:57".
    out = Path(os.fsdecode(os.fsencode(tmp_path) + b"/b\xfd"))
    try:
        out.mkdir()
    except (OSError, UnicodeError):
        pytest.skip("this file system does not take file names that are not UTF-8")
    short_tree6(tmp_path / "archive" / "run1", visits=2)
    code, document, errors = _batch(str(tmp_path / "archive"), "--out", str(out))
    assert code == 0 and _statuses(document) == {"run1": "ok"}, errors
    assert document["missions"][0]["visits_correct"] is not None
    shown = f"{tmp_path}/b\\xfd/run1"  # the published folder, its undecodable byte as \xNN
    for name in EVALUATED:
        page = (out / "run1" / name).read_bytes().decode("utf-8")  # strict: valid UTF-8
        assert "staging-" not in page, name  # names the published map, the same bytes every run
    report = json.loads((out / "run1/evaluation/report.json").read_text(encoding="utf-8"))
    assert report["map"] == shown
    assert f"| map | {shown} |" in (out / "run1/evaluation/report.md").read_text(encoding="utf-8")


def test_sigterm_records_what_was_done_and_exits_143(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    keys = [f"run{i}" for i in range(6)]
    for key in keys:
        tiny(archive / key)
    command = [
        sys.executable,
        "-c",
        "from pipetopo.cli.main import main; main()",
        "batch",
        str(archive),
        "--out",
        str(out),
    ]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_a_finished_mission(out, process)
        assert process.poll() is None, "the batch finished before it could be stopped"
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 143, stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("error: terminated: ") and str(out / MANIFEST_NAME) in last, stderr
    entries = Manifest.load(out).entries
    assert not (out / "manifest.journal").exists()  # folded into manifest.json
    document = json.loads((out / "summary.json").read_text())
    assert document["exit_code"] == 143 and set(_statuses(document)) == set(keys)
    stopped = {k for k, s in _statuses(document).items() if s == "interrupted"}
    assert stopped and {k for k, e in entries.items() if e.status == "interrupted"} == stopped
    assert f"{document['counts']['interrupted']} interrupted" in last
    code, rerun, _ = _batch(str(archive), "--out", str(out))
    assert code == 0 and all(_statuses(rerun)[k] == "ok" for k in stopped)


_HELD_BATCH = """
import sys
from pipetopo.batch import executors
executors.PRELOAD.append("tests.batch.held_fork_server")
from pipetopo.cli.main import main
sys.argv[0] = "pipetopo"
main()
"""


def test_sigterm_while_the_workers_start_prints_one_line(tmp_path: Path) -> None:
    # A batch stopped while its fork server was still importing exited, removing the workers'
    # semaphores; the fork server then forked the start it had been sent, and that worker's
    # FileNotFoundError traceback (SemLock._rebuild) came after the batch's one line.
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "run0")
    ready, go = tmp_path / "fork-server-ready", tmp_path / "fork-server-go"
    environment = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
        "PIPETOPO_TEST_READY": str(ready),
        "PIPETOPO_TEST_GO": str(go),
    }
    command = [sys.executable, "-c", _HELD_BATCH, "batch", str(archive), "--out", str(out)]
    process = subprocess.Popen(command, cwd=tmp_path, env=environment, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not ready.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert ready.exists() and process.poll() is None, "the fork server was not seen importing"
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=60)  # gone (its semaphores with it) before the fork server goes on
        go.touch()
        _, errors = process.communicate(timeout=120)  # to the end: the fork server's children too
    finally:
        go.touch()
        process.kill()
    assert process.returncode == 143, errors
    (line,) = errors.strip().splitlines()
    assert line.startswith("error: terminated: ") and "1 interrupted" in line, errors


_IMPORTS_AT_START = """
import sys
from pathlib import Path
from pipetopo.batch import executors
from pipetopo.batch.run import BatchOptions, run_batch

seen = []
start = executors.LocalExecutor._start

def _start(self):
    seen.append("pipetopo.evaluate.run" in sys.modules)
    return start(self)

executors.LocalExecutor._start = _start
result = run_batch(BatchOptions(Path(sys.argv[1]), Path(sys.argv[2])))
print(seen[0], result.rows[0]["status"], "pipetopo.evaluate.run" in sys.modules)
"""


@pytest.mark.parametrize("evaluated", [True, False])
def test_what_recording_needs_is_imported_before_the_first_mission_starts(
    tmp_path: Path, evaluated: bool
) -> None:
    # Imported at the first result (~1 s, networkx), a SIGTERM inside the import left networkx
    # half made: the missions still recorded were failed ("KeyError: 'Algorithm already exists
    # in dispatch namespace'"), published ones among them. A batch that evaluates nothing skips it.
    archive = tmp_path / "archive"
    if evaluated:
        short_tree6(archive / "run1", visits=2)
    else:
        tiny(archive / "run1")
    args = [sys.executable, "-c", _IMPORTS_AT_START, str(archive), str(tmp_path / "out")]
    done = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == [str(evaluated), "ok", str(evaluated)]


def test_a_bad_config_option_is_refused_before_anything(archive: Path, tmp_path: Path) -> None:
    for args in (["--set", "nope.key=1"], ["--config", "no-such-preset"]):
        out = tmp_path / "out"
        result = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out), *args])
        assert result.exit_code == 2 and not out.exists(), result.output
        (line,) = result.stderr.strip().splitlines()
        assert line.startswith("error: ") and args[1].split(".")[0] in line


def test_a_bad_subtree_config_fails_its_missions_in_the_manifest(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "good" / "tiny")
    mission = tiny(archive / "bad" / "tiny")
    config = archive / "bad" / "pipetopo.yaml"
    config.write_text("identify:\n  no_such_key: 1\n")
    code, document, _ = _batch(str(archive), "--out", str(out))
    rows = {r["mission"]: r for r in document["missions"]}
    assert code == 1 and rows["good/tiny"]["status"] == "ok" and rows["bad/tiny"]["status"] == "failed"
    assert str(config) in rows["bad/tiny"]["error"] and "no_such_key" in rows["bad/tiny"]["error"]
    recorded = Manifest.load(out).entries["bad/tiny"]
    assert recorded.status == "failed" and recorded.row["error"] == rows["bad/tiny"]["error"]
    config.write_text("identify: {}\n")
    code, again, _ = _batch(str(archive), "--out", str(out))
    assert code == 0 and _statuses(again) == {"good/tiny": "skipped", "bad/tiny": "ok"}
    assert (out / "bad/tiny/map.json").is_file() and mission.is_dir()


def test_folders_not_searched_are_named_and_counted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "real" / "tiny")
    (archive / "linked").symlink_to(archive / "real", target_is_directory=True)
    locked = archive / "locked"
    tiny(locked / "tiny")
    scandir = os.scandir

    def unreadable(path: object = ".") -> object:  # root reads any folder: fake the refusal
        if Path(os.fspath(path)) == locked:
            raise PermissionError(13, "Permission denied", str(path))
        return scandir(path)

    monkeypatch.setattr(os, "scandir", unreadable)
    result = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out), "--json"])
    document = json.loads(result.stdout)
    assert result.exit_code == 0 and _statuses(document) == {"real/tiny": "ok"}
    assert document["folders_not_searched"] == 2
    warned = [line for line in result.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warned) == 2 and document["warnings"] == [w[len("warning: ") :] for w in warned]
    assert any(str(archive / "linked") in w and "symbolic link" in w for w in warned)
    assert any(str(locked) in w and "Permission denied" in w for w in warned)
    assert json.loads((out / "summary.json").read_text())["folders_not_searched"] == 2
    plain = CliRunner().invoke(cli, ["batch", str(archive), "--out", str(out)])
    assert "2 folders not searched" in plain.stdout.splitlines()[-1]


def test_help_and_an_up_to_date_rerun_import_no_heavy_module(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "a" / "tiny")
    assert _batch(str(archive), "--out", str(out))[0] == 0
    heavy = (
        "numpy",
        "cv2",
        "pandas",
        "scipy",
        "networkx",
        "pipetopo.mission.folder",  # the loader (the package's bounds are plain numbers, read by config)
        "pipetopo.mission.model",
        "pipetopo.evaluate.run",
        "pipetopo.pipeline",
        "tqdm",
    )
    script = (
        "import sys\nfrom click.testing import CliRunner\nfrom pipetopo.cli.main import cli\n"
        "result = CliRunner().invoke(cli, sys.argv[1:])\n"
        "print(result.exit_code, 'skipped  a/tiny' in result.output)\n"
        f"print(' '.join(m for m in {heavy!r} if m in sys.modules))\n"
    )
    rerun = ["batch", str(archive), "--out", str(out)]
    for args, expected in ((["batch", "--help"], "0 False"), (rerun, "0 True")):
        done = subprocess.run(
            [sys.executable, "-c", script, *args], cwd=REPO, capture_output=True, text=True, check=True
        )
        lines = done.stdout.splitlines()
        assert lines[0] == expected and lines[1:] in ([], [""]), (args, done.stdout, done.stderr)


def test_batch_and_evaluate_share_the_bound_options() -> None:
    from pipetopo.cli.batch import batch_command
    from pipetopo.cli.evaluate import evaluate_command

    def bounds(command) -> list[tuple]:
        return [(p.name, p.help, p.metavar, p.multiple) for p in command.params if p.name.startswith("fail_")]

    assert bounds(batch_command) == bounds(evaluate_command) and len(bounds(batch_command)) == 2
