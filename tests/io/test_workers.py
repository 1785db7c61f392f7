"""WorkerPool: workers started before the work is known, tied to the run, set up by name."""

from __future__ import annotations

import os

import pytest

from pipetopo.io import workers
from pipetopo.io.workers import WorkerPool, processes


def test_a_pool_sets_up_its_workers_by_name_before_their_first_task() -> None:
    # "os:getpid" stands for the pipeline's set-up: named, so this process imports nothing for it.
    with WorkerPool(2, "os:getpid") as pool:
        pids = {probe.result(timeout=60) for probe in pool.probes}
        assert pool.ready() == 2 and os.getpid() not in pids
        assert pool.submit(os.getppid).result(timeout=60) == os.getpid()
    pool.shutdown()  # a second shutdown is harmless
    with pytest.raises(RuntimeError):
        pool.submit(os.getpid)


def test_a_set_up_that_fails_breaks_the_pool_instead_of_hanging() -> None:
    with WorkerPool(1, "os:no_such_function") as pool, pytest.raises(Exception, match="pool"):
        pool.probes[0].result(timeout=60)


@pytest.mark.parametrize(
    ("jobs", "visits", "expected"),
    [(2, 3, 1), (2, 8, 2), (8, 11, 2), (1, 100, 1), (4, 0, 1)],
)
def test_processes_follow_the_mission_length(jobs: int, visits: int, expected: int) -> None:
    assert workers.MIN_VISITS_PER_WORKER == 4
    assert processes(jobs, visits) == expected


@pytest.mark.parametrize(
    ("cores", "total", "load", "expected"),
    [
        (2, 2, 0.0, 2),
        (2, 2, 0.6, 2),  # a machine idle but for short jobs
        (2, 2, 1.0, 1),  # a core's worth of other work: a second process only shares it
        (2, 2, 7.5, 1),  # at least one, however busy
        (8, 8, 3.2, 5),
        (2, 8, 3.2, 2),  # this process may use 2 of 8 cores: the machine's load leaves both free
        (4, 4, -1.0, 4),
    ],
)
def test_default_jobs_leave_the_cores_others_keep_busy(
    cores: int, total: int, load: float, expected: int
) -> None:
    assert workers.default_jobs(cores, total, load) == expected


def test_default_jobs_read_the_load_average(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(workers.os, "getloadavg", lambda: (2.5, 0.0, 0.0))
    monkeypatch.setattr(workers.os, "cpu_count", lambda: 4)
    assert workers.default_jobs(cores=4) == 2
    monkeypatch.setattr(workers.os, "getloadavg", lambda: (_ for _ in ()).throw(OSError()))
    assert workers.default_jobs(cores=4) == 4


def test_keep_heap_sets_glibcs_thresholds_where_there_is_glibc() -> None:
    import ctypes
    import platform

    kept = workers.keep_heap()
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        assert kept
        # Setting the same values again is accepted; an impossible one is refused: the calls land.
        mallopt = ctypes.CDLL(None).mallopt
        assert mallopt(workers.M_MMAP_THRESHOLD, workers.HEAP_MMAP_BYTES) == 1
    else:
        assert kept is False


def test_single_threaded_libraries_leave_the_users_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    workers.single_threaded_libraries()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    workers.single_threaded_libraries()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "4"


def test_a_worker_started_after_it_inherits_the_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    workers.single_threaded_libraries()
    with WorkerPool(1, "os:getpid") as pool:
        assert pool.submit(_environment, "OPENBLAS_NUM_THREADS").result(timeout=60) == "1"


def _environment(name: str) -> str | None:
    return os.environ.get(name)


def test_build_map_sets_them_before_numpy_loads() -> None:
    # OpenBLAS reads its thread count as numpy loads: the command must come before any import of it.
    import subprocess
    import sys

    script = "import sys, pipetopo.cli.main, pipetopo.cli.build_map\nprint('numpy' in sys.modules)\n"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["False"]
