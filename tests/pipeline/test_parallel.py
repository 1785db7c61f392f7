"""--jobs: visits' geometry in worker processes, outputs byte-identical for every job count."""

from __future__ import annotations

import functools
import json
import os
import pickle
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from pipetopo.config import default_config, load_config
from pipetopo.io import workers
from pipetopo.io.workers import WorkerPool
from pipetopo.mapping import mission_map
from pipetopo.mission import load_mission
from pipetopo.pipeline import build_map_mission, parallel, process_visits, run
from pipetopo.pipeline.parallel import MIN_VISITS_PER_WORKER, Runner, available_cores
from tests.conftest import REPO
from tests.io.test_workers import freed_mb_resident

TREE6 = REPO / "sample_missions" / "tree6"
# Outputs that hold timings (reports, run.json) differ between any two runs; the rest must not.
TIMED = ("reports/", "run.json")


def _files(root: Path) -> dict[str, bytes]:
    root = root.resolve()
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and not str(p.relative_to(root)).startswith(TIMED)
    }


def test_the_outputs_are_byte_identical_for_one_two_and_three_jobs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Three jobs on tree6's 11 visits: two workers and this process (none held back for length).
    monkeypatch.setattr(workers, "MIN_VISITS_PER_WORKER", 3)
    # build-map's end imports and the deeper queue of its last visits run only while the end's
    # modules are not imported yet: a stand-in module (never imported in the suite) keeps them on.
    calls: list[int] = []
    monkeypatch.setattr(run, "TAIL_MODULES", (*run.TAIL_MODULES, "json.tool"))
    monkeypatch.setattr(run, "_import_tail", lambda: calls.append(1))
    spares: list[int] = []
    submit = Runner.submit
    monkeypatch.setattr(
        Runner, "submit", lambda self, *a, spare=0: (spares.append(spare), submit(self, *a, spare=spare))[1]
    )
    config = default_config()
    built = {}
    for jobs in (1, 2, 3):
        calls.clear()
        built[jobs] = build_map_mission(TREE6, tmp_path / f"out{jobs}", config, jobs=jobs)
        assert len(calls) == (jobs > 1) and (max(spares) > 0) == (jobs > 1)
        spares.clear()
    files = {jobs: _files(tmp_path / f"out{jobs}") for jobs in built}
    assert "map.json" in files[1] and any(name.startswith("panoramas/") for name in files[1])
    assert files[2] == files[1] and files[3] == files[1]
    assert "jobs" not in json.dumps(json.loads(files[1]["map.json"]))
    assert [g["visit"] for g in built[2].report["failed_visits"]] == []
    assert built[2].report["timings_s"].keys() == built[1].report["timings_s"].keys()


def test_a_failing_visit_fails_alone_in_a_worker_as_in_process(tmp_path: Path) -> None:
    mission = tmp_path / "tree6"
    shutil.copytree(TREE6, mission)
    config = default_config()
    loaded = load_mission(mission, config.mission)
    broken = sorted((mission / "junctions" / "0003").glob("*.jpg"))[1]
    broken.write_bytes(broken.read_bytes()[:200])  # truncated after loading: fails at decoding
    # build-map's appearance descriptors: made here (keep) or where the visit is computed (reduce).
    describe = functools.partial(mission_map.describe_visit, config=config)
    serial = process_visits(loaded, config, None, jobs=1, keep=describe)
    workers = process_visits(loaded, config, None, jobs=2, reduce=describe, keep=lambda kept: kept)
    assert [g.visit for g in workers] == [v.name for v in loaded.visits]
    assert [g.error is not None for g in workers] == [v.name == "0003" for v in loaded.visits]
    assert [g.error for g in workers] == [g.error for g in serial]
    for a, b in zip(serial, workers, strict=True):
        assert a.panorama is None and b.panorama is None
        if a.exits is not None:
            assert a.exits.headings_deg == b.exits.headings_deg
        if a.kept is not None:
            assert np.array_equal(a.kept.descriptor.values, b.kept.descriptor.values)
            assert np.array_equal(a.kept.descriptor.mask, b.kept.descriptor.mask)
            assert (a.kept.weight, a.kept.closes_circle) == (b.kept.weight, b.kept.closes_circle)
    assert sum(g.kept is not None for g in workers) == len(workers) - 1


def test_a_second_run_with_two_jobs_reuses_every_visit(tmp_path: Path) -> None:
    config = default_config()
    build_map_mission(TREE6, tmp_path / "out", config, jobs=2)
    first = _files(tmp_path / "out")
    build_map_mission(TREE6, tmp_path / "out", config, jobs=2)
    stitch = json.loads((tmp_path / "out" / "reports" / "stitch.json").read_text())
    assert (stitch["computed"], stitch["reused"]) == (0, 11)
    assert _files(tmp_path / "out") == first


def test_jobs_must_be_positive_and_default_to_the_cores_available(tmp_path: Path) -> None:
    config = default_config()
    loaded = load_mission(TREE6, config.mission)
    with pytest.raises(ValueError, match="jobs"):
        process_visits(loaded, config, None, jobs=0)
    assert available_cores() >= 1


def test_workers_are_started_only_for_missions_long_enough_to_pay_for_them(tiny_mission: Path) -> None:
    config = default_config()
    tree6 = load_mission(TREE6, config.mission)  # 11 visits
    tiny = load_mission(tiny_mission, config.mission)  # 3 visits
    assert Runner(tree6, config, ("stitch",), 2).jobs == 2
    assert Runner(tree6, config, ("stitch",), 8).jobs == len(tree6.visits) // MIN_VISITS_PER_WORKER
    assert Runner(tiny, config, ("stitch",), 2).jobs == 1


def _work_pid(mission: object, config: object, stages: object, seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_this_process_computes_too_while_the_workers_are_busy() -> None:
    config = default_config()
    mission = load_mission(TREE6, config.mission)
    runner = Runner(mission, config, ("stitch",), 2, work=_work_pid)
    with runner:
        tasks = [runner.submit(0.15) for _ in range(16)]
        pids = [t.result() for t in tasks]
    assert os.getpid() in pids and len(set(pids)) == 2


def test_spare_room_queues_more_visits_in_a_ready_worker() -> None:
    config = default_config()
    mission = load_mission(TREE6, config.mission)
    with Runner(mission, config, ("stitch",), 2, work=_work_pid) as runner:
        runner.pool.probes[0].result(timeout=120)
        normal = [runner.submit(0.5) for _ in range(parallel.QUEUED_PER_WORKER + 1)]
        assert [t.result() == os.getpid() for t in normal] == [False] * (len(normal) - 1) + [True]
        deeper = [runner.submit(0.5, spare=2) for _ in range(parallel.QUEUED_PER_WORKER + 2)]
        assert os.getpid() not in [t.result() for t in deeper]


def test_a_worker_receives_the_mission_without_its_logs() -> None:
    config = default_config()
    mission = load_mission(TREE6, config.mission)
    light = parallel.without_logs(mission)
    assert (light.camera, light.capture) == (mission.camera, mission.capture)
    assert light.visits == () and light.imu is None and light.odometry is None
    # Spawning writes this into a pipe the worker reads after its imports: under 64 kB, no wait.
    assert len(pickle.dumps((light, config))) < 16_000 < len(pickle.dumps(mission))


def _work_config(mission: object, config: object, stages: object, visit: int) -> tuple[int, float, int]:
    return os.getpid(), config.stitch.px_per_deg, visit


def test_a_pool_started_before_the_run_serves_runs_with_their_own_configurations() -> None:
    # build-map starts its workers before the mission and configuration exist; each run's context
    # reaches them with its tasks, so two runs on one pool never mix their configurations.
    mission = load_mission(TREE6, default_config().mission)
    configs = [load_config([], [f"stitch.px_per_deg={value}"]) for value in (5.0, 7.0)]
    with WorkerPool(1, workers.PIPELINE_SETUP, ("",)) as pool:
        pool.probes[0].result(timeout=120)
        for config in configs:
            with Runner(mission, config, ("stitch",), 2, work=_work_config, pool=pool) as runner:
                assert runner.jobs == 2
                done = [task.result() for task in [runner.submit(i) for i in range(8)]]
            assert [(px, i) for _, px, i in done] == [(config.stitch.px_per_deg, i) for i in range(8)]
            assert any(pid != os.getpid() for pid, _, _ in done)
        assert pool.submit(os.getpid).result(timeout=60) != os.getpid()  # left to its owner


def test_with_workers_this_process_leaves_every_visits_exits_to_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Finding exits imports scipy.signal (about 1 s a process): with workers, only they pay it.
    from pipetopo.pipeline import geometry_stage

    config = default_config()
    loaded = load_mission(TREE6, config.mission)
    serial = process_visits(loaded, config, None, jobs=1)

    def here(*args: object) -> None:
        raise AssertionError("exits found in the run's own process")

    monkeypatch.setattr(geometry_stage, "_exits", here)
    split = process_visits(loaded, config, None, jobs=2)
    assert [g.error for g in split] == [g.error for g in serial] == [None] * len(serial)
    for a, b in zip(serial, split, strict=True):
        assert (a.exits.exits, a.exits.entry_heading_deg) == (b.exits.exits, b.exits.entry_heading_deg)
        assert np.array_equal(a.exits.profile, b.exits.profile)
        assert (
            np.array_equal(a.panorama.image, b.panorama.image)
            and a.panorama.image_yaw_deg == b.panorama.image_yaw_deg
        )


def test_a_worker_freezes_what_its_set_up_imported() -> None:
    # Left out of every collection, the modules are not walked again when the worker exits.
    import gc

    with WorkerPool(1, workers.PIPELINE_SETUP, ("",)) as pool:
        assert pool.submit(gc.get_freeze_count).result(timeout=120) > 1000


def _threads(mission: object, config: object, stages: object, visit: int) -> tuple[int, int]:
    import cv2

    return os.getpid(), cv2.getNumThreads()


def test_every_process_computing_visits_runs_opencv_on_one_thread_and_this_one_gets_its_back() -> None:
    # Two processes on two cores: OpenCV's own threads in this one would take the worker's core.
    import cv2

    config = default_config()
    mission = load_mission(TREE6, config.mission)
    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        with Runner(mission, config, ("stitch",), 2, work=_threads) as runner:
            done = [t.result() for t in [runner.submit(i) for i in range(12)]]
            assert cv2.getNumThreads() == 1
        assert {threads for _, threads in done} == {1} and os.getpid() in {pid for pid, _ in done}
        assert cv2.getNumThreads() == 2  # restored once the workers are gone
        with Runner(mission, config, ("stitch",), 1, work=_threads) as runner:
            assert runner.submit(0).result() == (os.getpid(), 2)  # one process: left as it was
    finally:
        cv2.setNumThreads(before)


def test_a_pipeline_worker_imports_what_its_visits_need_and_not_the_runs_end() -> None:
    with WorkerPool(1, workers.PIPELINE_SETUP, ("build-map",)) as pool:
        pool.probes[0].result(timeout=120)
        # eval, not a function of this module: unpickling one would import this module's imports.
        loaded = pool.submit(eval, "sorted(__import__('sys').modules)").result(timeout=60)
    # What build-map's workers need (the visits' halves, describe_visit) but not the run's end.
    assert {"pipetopo.pipeline.geometry_stage", "pipetopo.mapping.mission_map", "scipy.signal"} <= set(loaded)
    assert not {"pipetopo.pipeline.run", "pipetopo.io.publish"} & set(loaded)


_STARTED: list[_Pool] = []


class _Pool:
    """A WorkerPool's stand-in: records its shutdown, which may raise ``fails``."""

    def __init__(self, size: int, *args: object, fails: BaseException | None = None):
        self.size, self.fails, self.shut = size, fails, False
        _STARTED.append(self)

    def shutdown(self, wait: bool = True) -> None:
        self.shut = True
        if self.fails is not None:
            raise self.fails


def _pool_that_cannot_start(*args: object) -> None:
    raise OSError("no more processes")


@pytest.mark.parametrize("failure", ["unpicklable work", "pool start"])
def test_a_runner_that_fails_to_start_leaves_opencv_and_no_pool_behind(
    monkeypatch: pytest.MonkeyPatch, failure: str
) -> None:
    import cv2

    config = default_config()
    mission = load_mission(TREE6, config.mission)
    _STARTED.clear()
    start = _Pool if failure == "unpicklable work" else _pool_that_cannot_start
    monkeypatch.setattr(parallel, "WorkerPool", start)
    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        runner = Runner(mission, config, ("stitch",), 2, work=lambda *args: None)
        with pytest.raises((pickle.PicklingError, AttributeError, OSError)), runner:
            pytest.fail("entered")
        assert cv2.getNumThreads() == 2
        assert runner.pool is None and all(pool.shut for pool in _STARTED)
        assert len(_STARTED) == (failure == "unpicklable work")
    finally:
        cv2.setNumThreads(before)


def test_a_runner_gives_opencv_its_threads_back_even_if_the_pools_shutdown_is_interrupted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import cv2

    config = default_config()
    mission = load_mission(TREE6, config.mission)
    monkeypatch.setattr(parallel, "WorkerPool", functools.partial(_Pool, fails=KeyboardInterrupt()))
    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        runner = Runner(mission, config, ("stitch",), 2, work=_threads)
        with pytest.raises(KeyboardInterrupt), runner:
            assert cv2.getNumThreads() == 1
        assert cv2.getNumThreads() == 2 and runner.pool is None
    finally:
        cv2.setNumThreads(before)


def _heap_and_threads() -> tuple[int, str | None]:
    return freed_mb_resident(), os.environ.get("OPENBLAS_NUM_THREADS")


@pytest.mark.skipif(workers._glibc_function("mallopt") is None, reason="glibc only")
def test_a_pipeline_worker_keeps_its_heap_and_one_openblas_thread_whatever_this_process_did(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # This process (pytest's, numpy loaded) sets neither; a worker, fresh, sets both for itself.
    for name in workers.THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    with WorkerPool(1, workers.PIPELINE_SETUP, ("",)) as pool:
        resident, threads = pool.submit(_heap_and_threads).result(timeout=120)
    assert resident == pytest.approx(100, abs=10) and threads == "1"
    assert "OPENBLAS_NUM_THREADS" not in os.environ
