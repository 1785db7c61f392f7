"""The executors: a mission over the time limit is stopped and failed while the others go on
(on Dask, one past it never publishes); the Dask executor gives the same summary as the local
one (on a LocalCluster)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

import pipetopo.pipeline as pipeline
from pipetopo.batch.executors import LocalExecutor, ProcessGate, _Slot, dask_task
from pipetopo.batch.run import BatchOptions, run_batch
from pipetopo.batch.worker import PublishGate, Task
from pipetopo.config import load_config
from tests.batch.archives import corrupt_mcap, short_tree6, tiny

TIMED = ("seconds", "cpu_seconds", "worker_peak_mb")  # differ from run to run


def _rows(result) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMED} for row in result.rows]


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("archive")
    short_tree6(root / "a" / "short", visits=2)
    tiny(root / "b" / "tiny")
    corrupt_mcap(root / "b" / "broken.mcap")
    return root


def test_a_mission_over_the_time_limit_fails_and_the_others_go_on(archive: Path, tmp_path: Path) -> None:
    # 10 ms is far less than any mission takes (loading alone): every mission times out, each
    # in a fresh worker (one job: the second could only run once the first worker was replaced).
    result = run_batch(BatchOptions(archive, tmp_path / "out", timeout_s=0.01, jobs=1))
    statuses = {r["mission"]: (r["status"], r["error"]) for r in result.rows}
    assert result.exit_code == 1
    assert statuses["a/short"][0] == "failed" and "--mission-timeout" in statuses["a/short"][1]
    assert statuses["b/tiny"][0] == "failed" and "--mission-timeout" in statuses["b/tiny"][1]
    assert statuses["b/broken.mcap"][0] == "failed"  # on its own or over the limit: load decides
    assert not (tmp_path / "out" / "a" / "short").exists()  # nothing half-published
    again = run_batch(BatchOptions(archive, tmp_path / "out"))
    assert {r["mission"]: r["status"] for r in again.rows} == {
        "a/short": "ok",
        "b/tiny": "ok",
        "b/broken.mcap": "failed",
    }
    assert "--mission-timeout" not in {r["mission"]: r["error"] for r in again.rows}["b/broken.mcap"]
    assert not list((tmp_path / "out").rglob("staging-*"))  # the killed workers' staging is cleaned


def test_a_worker_over_the_memory_limit_fails_its_mission(archive: Path, tmp_path: Path) -> None:
    # 1 MB is less than any Python process holds: each worker stops as it starts its mission.
    result = run_batch(BatchOptions(archive / "b", tmp_path / "out", memory_mb=1.0))
    errors = {r["mission"]: r["error"] for r in result.rows}
    assert "over --worker-memory (1 MB)" in errors["tiny"] and not (tmp_path / "out" / "tiny").exists()


def test_dask_gives_the_same_summary_as_local(archive: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    local = run_batch(BatchOptions(archive, tmp_path / "local", jobs=2))
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask = run_batch(
            BatchOptions(archive, tmp_path / "dask", executor="dask", scheduler=cluster.scheduler_address)
        )
    assert _rows(dask) == _rows(local)
    assert {r["status"] for r in local.rows} == {"ok", "failed"}
    for key in ("a/short", "b/tiny"):
        assert (tmp_path / "dask" / key / "map.json").read_bytes().replace(b"/dask/", b"/local/") == (
            tmp_path / "local" / key / "map.json"
        ).read_bytes()


def _slow_mission(seconds: float, published: Path):
    """A build_map_mission stand-in: works ``seconds``, then stages and publishes a marker."""

    def build(mission, out, config, before_publish=None):
        time.sleep(seconds)
        staged = published.parent / f"staged-{published.name}"
        staged.mkdir()
        (staged / "map.json").write_text("{}")  # the worker records its digest
        before_publish(SimpleNamespace(root=str(staged)))
        staged.rename(published)  # the one publish step
        return SimpleNamespace(
            report={"visits": 1, "nodes": 1, "edges": 0, "unexplored_exits": 0, "failed_visits": []}
        )

    return build


def _task(tmp_path: Path) -> Task:
    return Task(
        "slow", str(tmp_path / "mission"), "folder", str(tmp_path / "out"), load_config(), (), None, None
    )


@pytest.mark.parametrize("seconds", [0.6, 0.0])
def test_dask_time_limit_is_authoritative(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, seconds: float
) -> None:
    # A thread cannot be stopped: past the limit the mission is failed and must never publish
    # afterwards; one done in time is published and reported ok.
    published = tmp_path / "published"
    monkeypatch.setattr(pipeline, "build_map_mission", _slow_mission(seconds, published))
    outcome = dask_task(_task(tmp_path), 0.3)
    time.sleep(seconds + 0.5)  # the runaway thread has long reached its publish step
    if seconds:
        assert outcome["status"] == "failed" and "--mission-timeout" in outcome["error"]
        assert not published.exists()
    else:
        assert outcome["status"] == "ok" and published.is_dir()


def test_the_publish_gate_lets_one_side_win() -> None:
    late = PublishGate()
    assert late.cancel() and not late.enter() and late.cancel()
    publishing = PublishGate()
    assert publishing.enter() and not publishing.cancel()


def _ignores_sigint(pid: int) -> bool:
    with open(f"/proc/{pid}/status", encoding="ascii") as handle:
        mask = next(line for line in handle if line.startswith("SigIgn:")).split()[1]
    return bool(int(mask, 16) & (1 << (signal.SIGINT - 1)))


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads /proc")
def test_workers_ignore_sigint_and_an_outcome_sent_before_the_stop_is_kept(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Ctrl-C reaches the whole process group: a worker must go on (the batch stops it), and an
    # outcome it already sent when the batch is interrupted is a finished, published mission.
    task = Task(
        "m", str(tiny(tmp_path / "m")), "folder", str(tmp_path / "out" / "m"), load_config(), (), None, None
    )
    executor, original, sent = LocalExecutor(1), LocalExecutor._check, []
    deadline = time.monotonic() + 30

    def check(self, slot):
        if slot.task is not None and not slot.connection.poll():
            if not sent and (_ignores_sigint(slot.process.pid) or time.monotonic() > deadline):
                os.kill(slot.process.pid, signal.SIGINT)
                sent.append(slot.process.pid)
            return None
        if slot.task is not None:
            raise KeyboardInterrupt  # the interruption lands just as the outcome arrives
        return original(self, slot)

    monkeypatch.setattr(LocalExecutor, "_check", check)
    with pytest.raises(KeyboardInterrupt):
        for _ in executor.run([task]):
            pass
    assert sent, "the mission finished before the worker was sent SIGINT"
    ((done, outcome),) = executor.collected
    assert done.key == "m" and outcome["status"] == "ok", outcome
    assert (tmp_path / "out" / "m" / "map.json").is_file()


class _Pipe:
    """A worker's end of the pipe as _check sees it: the outcome arrives after ``delay`` s."""

    def __init__(self, outcome: dict, delay: float):
        self.outcome, self.ready = outcome, time.monotonic() + delay

    def poll(self, timeout: float = 0.0) -> bool:
        time.sleep(max(0.0, min(timeout, self.ready - time.monotonic())))
        return time.monotonic() >= self.ready

    def recv(self) -> dict:
        return self.outcome

    def close(self) -> None:
        pass


@pytest.mark.parametrize("publishing", [True, False])
def test_local_time_limit_waits_for_a_mission_already_publishing(tmp_path: Path, publishing: bool) -> None:
    # Past the limit, a worker that has entered its publish step (one rename) is waited for and
    # reported as it ended; one that has not is stopped and failed, and can no longer publish.
    executor = LocalExecutor(1, timeout_s=0.05)
    process = SimpleNamespace(
        is_alive=lambda: True, kill=lambda: None, join=lambda timeout=None: None, exitcode=None
    )
    slot = _Slot(
        process,
        _Pipe({"status": "ok", "error": None}, 0.3),
        ProcessGate(executor.context),
        _task(tmp_path),
        time.monotonic() - 1.0,
    )
    if publishing:
        assert slot.gate.enter()
    task, outcome, replace = executor._check(slot)
    assert task.key == "slow"
    if publishing:
        assert outcome["status"] == "ok" and not replace
    else:
        assert outcome["status"] == "failed" and "--mission-timeout" in outcome["error"] and replace
        assert not slot.gate.enter()  # the worker, were it still running, would not publish


def test_workers_import_nothing_from_the_working_directory(tmp_path: Path) -> None:
    # Before: every mission failed (HU4 D2): Python 3.11's fork server ignores the sys_path it is
    # given, so the working directory (cron's $HOME holding a ~/pipetopo clone) came first on
    # the workers' sys.path ("module 'pipetopo' has no attribute '__version__'", or a numpy.py's
    # traceback per mission). The batch is run as the console script runs it (sys.path[0] is
    # the script's folder, not the working directory), in a fresh process: no fork server yet.
    home = tmp_path / "home"
    (home / "pipetopo").mkdir(parents=True)  # an empty clone folder: a namespace package
    (home / "numpy.py").write_text("raise SystemExit('numpy.py of the working directory imported')\n")
    tiny(tmp_path / "archive" / "m1")
    script = tmp_path / "bin" / "pipetopo-batch"
    script.parent.mkdir()
    script.write_text("from pipetopo.cli.main import main\nif __name__ == '__main__':\n    main()\n")
    out = tmp_path / "out"
    command = [sys.executable, str(script), "batch", str(tmp_path / "archive"), "--out", str(out)]
    environment = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    done = subprocess.run(command, cwd=home, env=environment, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Traceback" not in done.stderr and (out / "m1" / "map.json").is_file()


@pytest.mark.parametrize(
    ("exitcode", "said"),
    [(1, "exit code 1; its error is on stderr)"), (-9, "killed by signal 9; out of memory?)")],
)
def test_a_dead_worker_is_named_by_how_it_died(tmp_path: Path, exitcode: int, said: str) -> None:
    # Before: "exit code 1); out of memory?" for a worker whose start-up raised (HU4 D2's
    # numpy.py): only a SIGKILL is the kernel's OOM killer.
    executor = LocalExecutor(1)
    process = SimpleNamespace(
        is_alive=lambda: False, kill=lambda: None, join=lambda timeout=None: None, exitcode=exitcode
    )
    slot = _Slot(process, _Pipe({}, 3600.0), None, _task(tmp_path), time.monotonic())
    task, outcome, replace = executor._check(slot)
    assert task.key == "slow" and replace and outcome["status"] == "failed"
    assert outcome["error"] == f"the worker process died ({said}"
