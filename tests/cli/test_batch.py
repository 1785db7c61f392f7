"""``pipetopo batch``'s console: a closed stdout stops the lines, never the run."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from pipetopo.batch.manifest import MANIFEST_NAME
from tests.batch.archives import tiny
from tests.conftest import REPO


@pytest.mark.parametrize("extra", [[], ["--json"]])
def test_a_closed_stdout_leaves_the_run_and_its_summary_whole(tmp_path: Path, extra: list[str]) -> None:
    keys = ["m1", "m2", "m3"]
    for key in keys:
        tiny(tmp_path / "archive" / key)
    out = tmp_path / "out"
    command = [sys.executable, "-c", "from pipetopo.cli.main import main; main()", "batch"]
    command += [str(tmp_path / "archive"), "--out", str(out), *extra]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()  # `| head -1` done: every write to stdout is EPIPE
    _, raw = process.communicate(timeout=120)
    errors = raw.decode(errors="replace")
    # Before: "internal error: BrokenPipeError ... (a bug)", exit 3 after the first mission,
    # manifest.journal left behind and no summary.
    assert process.returncode == 0, errors
    assert "internal error" not in errors and "Traceback" not in errors, errors
    with (out / "summary.csv").open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert sorted(row["mission"] for row in rows) == keys
    assert {row["status"] for row in rows} == {"ok"}
    assert (out / MANIFEST_NAME).is_file() and not (out / "manifest.journal").exists()
    assert all((out / key / "map.json").is_file() for key in keys)


def test_a_console_that_fails_is_dropped_and_the_run_goes_on(tmp_path: Path) -> None:
    from pipetopo.batch.run import BatchOptions, run_batch

    for key in ("m1", "m2"):
        tiny(tmp_path / "archive" / key)
    told: list[str] = []

    def report(row: dict, total: int) -> None:
        told.append(row["mission"])
        raise RuntimeError("a bug in printing")

    result = run_batch(BatchOptions(tmp_path / "archive", tmp_path / "out"), report)
    assert len(told) == 1  # said once on the log, then not told again
    assert [row["status"] for row in result.document["missions"]] == ["ok", "ok"]
    assert (tmp_path / "out" / "summary.json").is_file()
