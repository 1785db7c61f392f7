"""WorkerPool: workers started before the work is known, tied to the run, set up by name."""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path

import pytest

from pipetopo.io import workers
from pipetopo.io.workers import WorkerPool, processes
from tests.conftest import REPO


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


def freed_mb_resident() -> int:
    """The MB still resident after 100 blocks of 1 MB are malloc'd, touched and freed (glibc's
    default gives 1 MB blocks back at once, a kept heap does not). Linux only."""
    import ctypes

    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]

    def rss() -> int:
        with open("/proc/self/status") as status:
            return int(next(line for line in status if line.startswith("VmRSS")).split()[1]) // 1024

    start = rss()
    blocks = [libc.malloc(1 << 20) for _ in range(100)]
    for block in blocks:
        ctypes.memset(block, 1, 1 << 20)
    for block in blocks:
        libc.free(block)
    return rss() - start


def _probe_heap(before: str = "") -> tuple[str, int]:
    # In a fresh interpreter: ``before``, then keep_heap, then the probe.
    import subprocess
    import sys

    script = (
        f"{before}\nfrom pipetopo.io import workers\nkept = workers.keep_heap()\n"
        "from tests.io.test_workers import freed_mb_resident\nprint(kept, freed_mb_resident())\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, cwd=REPO
    )
    kept, resident = done.stdout.split()
    return kept, int(resident)


@pytest.mark.skipif(workers._glibc_function("mallopt") is None, reason="glibc only")
def test_keep_heap_keeps_freed_memory_in_a_fresh_process_only() -> None:
    # A process that had numpy loaded before (a test's, a program's calling build-map) keeps its
    # heap as it was: the setting would last beyond the call.
    assert _probe_heap() == ("True", pytest.approx(100, abs=10))
    kept, resident = _probe_heap("import numpy")
    assert kept == "False" and resident < 20


@pytest.mark.skipif(workers._glibc_function("mallopt") is None, reason="glibc only")
def test_trim_heap_gives_the_kept_heap_back() -> None:
    # build-map trims once its visits' loop is over (issue 16): the pages kept go back.
    import subprocess
    import sys

    script = (
        "from pipetopo.io import workers\nfrom tests.io.test_workers import freed_mb_resident\n"
        "kept = workers.keep_heap()\nfreed = freed_mb_resident()\n"
        "def rss():\n    with open('/proc/self/status') as status:\n"
        "        return int(next(x for x in status if x.startswith('VmRSS')).split()[1]) // 1024\n"
        "before = rss()\ntrimmed = workers.trim_heap()\nprint(kept, trimmed, freed, before - rss())\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, cwd=REPO
    )
    kept, trimmed, freed, released = done.stdout.split()
    assert (kept, trimmed) == ("True", "True")
    assert int(freed) == pytest.approx(100, abs=10)  # kept resident...
    assert int(released) == pytest.approx(100, abs=10)  # ... until trimmed


def test_keep_heap_changes_nothing_in_a_process_that_loaded_numpy() -> None:
    import numpy  # noqa: F401 - as in a test's process, or a program's that calls build-map

    assert workers.keep_heap() is False


def _windows_cdll(name: object, *args: object, **kwargs: object) -> object:
    # What ctypes.CDLL(None) does on Windows ("'/' in name" on None).
    raise TypeError("argument of type 'NoneType' is not iterable")


@pytest.mark.parametrize("platform", ["win32", "linux"])
def test_keep_heap_and_die_with_parent_are_quiet_where_ctypes_cannot_load_the_c_library(
    monkeypatch: pytest.MonkeyPatch, platform: str
) -> None:
    monkeypatch.setattr(workers.sys, "platform", platform)
    monkeypatch.setattr(workers.ctypes, "CDLL", _windows_cdll)
    monkeypatch.setattr(workers, "fresh_process", lambda: True)
    assert workers.keep_heap() is False
    workers.die_with_parent()  # no error: a no-op


THREADS_UNSET = dict.fromkeys(workers.THREAD_VARIABLES)


def _unset_thread_variables(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in workers.THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)


def test_single_threaded_libraries_set_openblas_in_a_fresh_process(monkeypatch: pytest.MonkeyPatch) -> None:
    _unset_thread_variables(monkeypatch)
    monkeypatch.setattr(workers, "fresh_process", lambda: True)
    assert workers.single_threaded_libraries() is True
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"


@pytest.mark.parametrize("name", workers.THREAD_VARIABLES)
def test_single_threaded_libraries_leave_the_users_choice(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    # Any one of them set: the user chose the threads (e.g. OMP_NUM_THREADS=4), nothing is added.
    _unset_thread_variables(monkeypatch)
    monkeypatch.setattr(workers, "fresh_process", lambda: True)
    monkeypatch.setenv(name, "4")
    assert workers.single_threaded_libraries() is False
    assert {n: os.environ.get(n) for n in workers.THREAD_VARIABLES} == {**THREADS_UNSET, name: "4"}


def test_single_threaded_libraries_leave_a_process_that_loaded_numpy_as_it_was(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Called from a test or a program: the variable would outlive the call (and numpy ignores it).
    import numpy  # noqa: F401

    _unset_thread_variables(monkeypatch)
    assert workers.single_threaded_libraries() is False
    assert {n: os.environ.get(n) for n in workers.THREAD_VARIABLES} == THREADS_UNSET


def test_a_worker_started_after_it_inherits_the_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    _unset_thread_variables(monkeypatch)
    monkeypatch.setattr(workers, "fresh_process", lambda: True)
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


TREE6 = REPO / "sample_missions" / "tree6"


def test_a_build_map_called_from_a_program_leaves_its_environment_as_it_was(tmp_path: Path) -> None:
    # A fresh program (numpy not loaded) calling the command: OpenBLAS's variable is set for the
    # run (numpy reads it as it loads), then taken out again.
    import subprocess
    import sys

    script = (
        "import os, sys\nfrom pipetopo.cli.main import cli\nseen = []\n"
        "import pipetopo.io.workers as w\nkeep = w.keep_heap\n"
        "w.keep_heap = lambda: seen.append(os.environ.get('OPENBLAS_NUM_THREADS')) or keep()\n"
        f"args = ['-q', 'build-map', {str(TREE6)!r}, '--out', {str(tmp_path)!r}]\n"
        "cli([*args, '--jobs', '1'], standalone_mode=False)\n"
        "print(seen, os.environ.get('OPENBLAS_NUM_THREADS'))\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in workers.THREAD_VARIABLES}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1].split() == ["['1']", "None"]


def test_workers_import_nothing_from_the_working_directory(tmp_path: Path) -> None:
    # Before: a selectors.py in the working directory broke `build-map --jobs 2` (exit 3,
    # REVFIX 4): a spawned worker starts as `python -c`, the working directory first on its path.
    import subprocess
    import sys

    home = tmp_path / "home"
    home.mkdir()
    (home / "selectors.py").write_text("raise SystemExit('selectors.py of the working directory imported')\n")
    script = tmp_path / "pool.py"
    script.write_text(
        "from pipetopo.io.workers import WorkerPool\n"
        "if __name__ == '__main__':\n"
        "    with WorkerPool(1, 'os:getpid') as pool:\n"
        "        print('worker', pool.probes[0].result(timeout=120))\n"
    )
    environment = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    done = subprocess.run(
        [sys.executable, str(script)], cwd=home, env=environment, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0 and done.stdout.startswith("worker "), done.stdout + done.stderr


def _sigint_state(pid: int) -> tuple[bool, bool] | None:
    """(blocked, ignored): SIGINT in process ``pid``'s SigBlk and SigIgn; None once it is gone."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as handle:
            masks = dict(line.split(":", 1) for line in handle if line.startswith(("SigBlk", "SigIgn")))
    except (FileNotFoundError, ProcessLookupError):
        return None
    bit = 1 << (signal.SIGINT - 1)
    return bool(int(masks["SigBlk"], 16) & bit), bool(int(masks["SigIgn"], 16) & bit)


def _spawned_workers(parent: int) -> list[int]:
    """The processes ``parent`` started as multiprocessing spawn workers (exec done)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid == parent and b"spawn_main" in (entry / "cmdline").read_bytes():
                found.append(int(entry.name))
        except (OSError, IndexError, ValueError):
            continue  # gone meanwhile
    return found


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads /proc")
def test_a_worker_takes_no_ctrl_c_from_its_start_to_its_end() -> None:
    # Ctrl-C reaches the whole process group: a build-map --jobs 2 worker interrupted in its
    # start-up or its set-up printed "Exception in initializer" and a KeyboardInterrupt traceback.
    # From its exec it holds SIGINT blocked (inherited), then ignores it (its set-up).
    with WorkerPool(1, "os:getpid") as pool:
        samples = []
        deadline = time.monotonic() + 60
        while not pool.probes[0].done() and time.monotonic() < deadline:
            samples += [_sigint_state(pid) for pid in _spawned_workers(os.getpid())]
            time.sleep(0.002)
        status = pool.submit(Path.read_text, Path("/proc/self/status")).result(timeout=60)
    samples = [s for s in samples if s is not None]
    assert samples, "the worker was never seen starting"
    assert all(blocked or ignored for blocked, ignored in samples), samples
    masks = dict(line.split(":", 1) for line in status.splitlines() if line.startswith(("SigBlk", "SigIgn")))
    bit = 1 << (signal.SIGINT - 1)
    assert int(masks["SigIgn"], 16) & bit and not int(masks["SigBlk"], 16) & bit  # ignored, unblocked
    assert not signal.pthread_sigmask(signal.SIG_BLOCK, set())  # this process blocks nothing after


def _maps_opencv(pid: int) -> bool:
    try:
        return "cv2" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads /proc")
def test_ctrl_c_while_build_map_workers_set_up_prints_one_line(tmp_path: Path) -> None:
    # The readiness marker: a worker has loaded OpenCV, i.e. it is in its set-up's imports (~1 s).
    import subprocess
    import sys

    script = Path(sys.executable).parent / "pipetopo"  # as a user runs it: the spawn re-imports it
    fallback = [sys.executable, "-c", "from pipetopo.cli.main import main; main()"]
    command = [str(script)] if script.is_file() else fallback
    mission, out = REPO / "sample_missions" / "tree6", tmp_path / "out"
    args = [*command, "-q", "build-map", str(mission), "--out", str(out), "--jobs", "2"]
    process = subprocess.Popen(args, cwd=tmp_path, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while process.poll() is None and time.monotonic() < deadline:
            if any(_maps_opencv(pid) for pid in _spawned_workers(process.pid)):
                break
            time.sleep(0.005)
        assert process.poll() is None, "build-map ended before its worker set up"
        os.killpg(process.pid, signal.SIGINT)
        _, errors = process.communicate(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130, errors
    assert errors.splitlines() == [
        "error: interrupted; nothing new was published, earlier outputs are unchanged"
    ]
