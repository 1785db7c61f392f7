"""build-map's early workers: how many a mission's folders pay for, counted before it is loaded."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pipetopo.cli.build_map import visit_folders

from tests.conftest import REPO


def test_visit_folders_counts_a_folder_missions_junctions(tmp_path: Path) -> None:
    tree6 = REPO / "sample_missions" / "tree6"
    assert visit_folders(tree6) == len([p for p in (tree6 / "junctions").iterdir() if p.is_dir()]) == 11
    (tmp_path / "junctions" / "0000").mkdir(parents=True)
    (tmp_path / "junctions" / "notes.txt").write_text("not a visit")
    assert visit_folders(tmp_path) == 1
    # Another form (a bag file) or no mission at all: none counted, the loader decides later.
    (tmp_path / "mission.mcap").write_bytes(b"")
    assert visit_folders(tmp_path / "mission.mcap") == 0
    assert visit_folders(tmp_path / "missing") == 0


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except (OSError, ValueError):
        return []


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="counts children in /proc (Linux)")
def test_a_killed_run_with_workers_leaves_nothing_on_stderr(tmp_path: Path) -> None:
    command = [sys.executable, "-c", "from pipetopo.cli.main import main; main()", "build-map"]
    command += [str(REPO / "sample_missions" / "tree6"), "--out", str(tmp_path / "out"), "--jobs", "2"]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while len(_children(process.pid)) < 2 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.05)  # the resource tracker and the worker
        assert len(_children(process.pid)) >= 2, "the worker never started"
        time.sleep(0.3)
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.kill()
        process.wait()
    _, errors = process.communicate(timeout=30)  # EOF once the worker and the tracker are gone
    # Before: the resource tracker's "There appear to be 5 leaked semaphore objects" warning.
    assert not errors.decode(errors="replace").strip(), errors
