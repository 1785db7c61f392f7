"""Computing visits' geometry in worker processes, results taken back in visit order.

``build-map --jobs N`` hands each visit that must be computed (not resumed from its records)
to one of N worker processes; the parent writes the records and builds the results in visit
order, so the outputs are byte-identical for every N. Each worker runs OpenCV on one thread
(N workers, N cores). At most ``window`` visits are in flight, so the memory of results not
yet taken stays bounded (docs/speed.md gives the peak per worker).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import cv2

from pipetopo.geometry.detect_exits import Exits
from pipetopo.geometry.stitch import Panorama
from pipetopo.io.workers import die_with_parent, watch_parent


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class Computed:
    """One visit computed: its panorama and exits (None where failed), the error, the PNG.

    ``png`` is the panorama PNG's bytes (None without a panorama); ``seconds`` the time the
    computation took where it ran (s).
    """

    panorama: Panorama | None
    exits: Exits | None
    error: str | None
    png: bytes | None
    seconds: float


class _Done:
    """A result computed at once, with a Future's ``result()``."""

    def __init__(self, value: Computed):
        self.value = value

    def result(self) -> Computed:
        return self.value


# Set in each worker by _init_worker: (work, mission, config, stages).
_WORKER: tuple[Any, ...] | None = None


MIN_VISITS_PER_WORKER = 4
WATCH_S = 0.5


def _init_worker(
    work: Callable[..., Computed], mission: Any, config: Any, stages: Sequence[str], parent: int
) -> None:
    global _WORKER
    # A killed run must not leave workers behind (holding its pipes open): Linux kills this one
    # when the run's process dies; the watch covers other systems.
    die_with_parent()
    if os.getppid() != parent:  # the run died while this worker was starting
        os._exit(1)
    watch_parent(parent, WATCH_S)
    cv2.setNumThreads(1)
    _WORKER = (work, mission, config, tuple(stages))


def _run(index: int, heading: float | None) -> Computed:
    assert _WORKER is not None, "worker not initialised"
    work, mission, config, stages = _WORKER
    return work(mission, config, stages, index, heading)


class Runner:
    """Runs ``work(mission, config, stages, index, heading)`` for visits, here or in workers.

    Use as a context manager; ``submit(visit, heading)`` returns something with ``result()``.
    With ``jobs == 1`` the work is done in this process at submission.
    """

    def __init__(
        self,
        mission: Any,
        config: Any,
        stages: Sequence[str],
        jobs: int,
        work: Callable[..., Computed] | None = None,
    ):
        if work is None:
            from pipetopo.pipeline.geometry_stage import compute_visit

            work = compute_visit
        self.mission, self.config, self.stages, self.work = mission, config, tuple(stages), work
        # A worker's start-up (its imports, ~1 s) costs several visits' geometry: no worker for
        # fewer than MIN_VISITS_PER_WORKER visits (a 3-visit mission runs in this process).
        self.jobs = max(1, min(int(jobs), len(mission.visits) // MIN_VISITS_PER_WORKER))
        self.index = {id(v): i for i, v in enumerate(mission.visits)}
        # Two visits per worker in flight keep every worker busy while the parent writes.
        self.window = 0 if self.jobs == 1 else 2 * self.jobs
        self.pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> Runner:
        if self.jobs > 1:
            # Not fork: a forked child of a process whose OpenCV ran threads deadlocks in
            # cv2.setNumThreads. Not the fork server: it outlives a killed run (docs/speed.md).
            context = multiprocessing.get_context("spawn")
            self.pool = ProcessPoolExecutor(
                self.jobs,
                mp_context=context,
                initializer=_init_worker,
                initargs=(self.work, self.mission, self.config, self.stages, os.getpid()),
            )
        return self

    def __exit__(self, *exc: object) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None

    def submit(self, visit: Any, heading: float | None) -> Future[Computed] | _Done:
        index = self.index[id(visit)]
        if self.pool is None:
            return _Done(self.work(self.mission, self.config, self.stages, index, heading))
        return self.pool.submit(_run, index, heading)
