"""Computing visits' geometry in worker processes and in this one, results taken in visit order.

``build-map --jobs N`` runs N processes on the visits that must be computed (not resumed from
their records): this one and N - 1 spawned workers. A visit goes to a worker while a worker has
room (two visits queued each, once it has started: its imports take several visits' time),
else this process computes it at once, between writing the records of the visits done. The
caller takes the results in visit order, so the outputs are byte-identical for every N. Each
worker runs OpenCV on one thread (N processes, N cores).

What a worker receives is kept small: the mission without its logs or visits (the camera and
the capture settings), the configuration, and per task one visit. Spawning writes the
worker's arguments into a pipe the new interpreter reads only after its imports, so a large
payload (a mission's logs) would hold this process for each worker's whole start-up
(docs/speed.md, third pass).
"""

from __future__ import annotations

import dataclasses
import importlib
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from pipetopo.io.workers import die_with_parent, watch_parent


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


class Done:
    """A result computed at once, with a Future's ``result()`` and ``done()``."""

    def __init__(self, value: Any):
        self.value = value

    def result(self) -> Any:
        return self.value

    def done(self) -> bool:
        return True


# Set in each worker by _init_worker: (work, mission, config, stages).
_WORKER: tuple[Any, ...] | None = None

MIN_VISITS_PER_WORKER = 4
WATCH_S = 0.5
QUEUED_PER_WORKER = 2


def _tie_to_parent(parent: int) -> None:
    """End this spawned process with the run's process ``parent``, even if that died already."""
    # A killed run must not leave children behind (holding its pipes open): Linux kills this one
    # when the run's process dies; the watch covers other systems.
    die_with_parent()
    if os.getppid() != parent:  # the run died while this child was starting
        os._exit(1)
    watch_parent(parent, WATCH_S)


def _init_worker(
    work: Callable[..., Any],
    mission: Any,
    config: Any,
    stages: Sequence[str],
    parent: int,
    warm: Sequence[str] = (),
) -> None:
    global _WORKER
    _tie_to_parent(parent)
    import cv2

    cv2.setNumThreads(1)
    # What the first visit would import (scipy.signal for find_peaks, ...), imported before the
    # worker reports ready: its first visit then takes a visit's time, not 2 s on a busy machine.
    for name in warm:
        importlib.import_module(name)
    _WORKER = (work, mission, config, tuple(stages))


def _run(*args: Any) -> Any:
    assert _WORKER is not None, "worker not initialised"
    work, mission, config, stages = _WORKER
    return work(mission, config, stages, *args)


def processes(jobs: int, visits: int) -> int:
    """How many of ``jobs`` processes ``visits`` visits pay for (at least 1)."""
    return max(1, min(int(jobs), visits // MIN_VISITS_PER_WORKER))


def without_logs(mission: Any) -> Any:
    """The mission as a worker needs it: camera and capture, no visits, no logs (a few kB)."""
    if not dataclasses.is_dataclass(mission):
        return mission
    return dataclasses.replace(mission, visits=(), imu=None, odometry=None, range=None, warnings=())


class Runner:
    """Runs ``work(mission, config, stages, *args)`` for visits, in workers or here.

    Use as a context manager; ``submit(*args)`` returns something with ``result()`` and
    ``done()``. ``jobs`` counts the processes computing, this one included: ``jobs - 1``
    workers, none for fewer than ``MIN_VISITS_PER_WORKER`` visits per process (a worker's
    imports cost several visits' geometry). ``warm`` names modules a worker imports before it
    takes visits. ``window`` is how many results the caller may hold unfinished before it
    must wait for the oldest.
    """

    def __init__(
        self,
        mission: Any,
        config: Any,
        stages: Sequence[str],
        jobs: int,
        work: Callable[..., Any] | None = None,
        warm: Sequence[str] = (),
    ):
        if work is None:
            from pipetopo.pipeline.geometry_stage import compute_visit

            work = compute_visit
        self.mission, self.config, self.stages, self.work = mission, config, tuple(stages), work
        self.warm = tuple(warm)
        self.jobs = processes(jobs, len(mission.visits))
        self.slots = QUEUED_PER_WORKER * (self.jobs - 1)
        # Room for the workers' queued visits and those computed here while the oldest runs (a
        # worker's start-up is several visits long): small with build-map's reduce, a panorama each
        # without (5 MB at 640x480).
        self.window = 0 if self.jobs == 1 else self.slots + 2 * self.jobs + 4
        self.pool: ProcessPoolExecutor | None = None
        self._queued: list[Future[Any]] = []
        self._probes: list[Future[int]] = []

    def __enter__(self) -> Runner:
        if self.jobs > 1:
            # Not fork: a forked child of a process whose OpenCV ran threads deadlocks in
            # cv2.setNumThreads. Not the fork server: it outlives a killed run (docs/speed.md).
            context = multiprocessing.get_context("spawn")
            self.pool = ProcessPoolExecutor(
                self.jobs - 1,
                mp_context=context,
                initializer=_init_worker,
                initargs=(
                    self.work,
                    without_logs(self.mission),
                    self.config,
                    self.stages,
                    os.getpid(),
                    self.warm,
                ),
            )
            # One probe a worker (and the spawn of each): a worker gets visits once one is back, so
            # none waits queued behind a worker's imports while this process could compute it.
            self._probes = [self.pool.submit(os.getpid) for _ in range(self.jobs - 1)]
        return self

    def __exit__(self, *exc: object) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None

    def submit(self, *args: Any) -> Future[Any] | Done:
        """Queue the work for a worker when one has room, else do it here and now."""
        if self.pool is not None:
            self._queued = [f for f in self._queued if not f.done()]
            ready = sum(probe.done() for probe in self._probes)
            if len(self._queued) < QUEUED_PER_WORKER * ready:
                future = self.pool.submit(_run, *args)
                self._queued.append(future)
                return future
        return Done(self.work(self.mission, self.config, self.stages, *args))


def _init_helper(parent: int, modules: Sequence[str]) -> None:
    _tie_to_parent(parent)
    for name in modules:
        importlib.import_module(name)


def helper(modules: Sequence[str]) -> ProcessPoolExecutor:
    """One spawned process, started now, that imports ``modules`` while this one works on.

    build-map draws its map.png and map.svg there: matplotlib's import (0.3 s idle, 2 s on a
    busy machine) then overlaps the visits, not the end of the run. Shut it down when done.
    """
    pool = ProcessPoolExecutor(
        1,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_init_helper,
        initargs=(os.getpid(), tuple(modules)),
    )
    pool.submit(int)  # workers are spawned on the first task: this one
    return pool


def render_map(topomap: Any, config: Any) -> tuple[bytes, bytes]:
    """map.png's and map.svg's bytes (:func:`pipetopo.mapping.plot.render_map`), by a name and
    of types that neither the caller nor the unpickling of the result import matplotlib for."""
    from pipetopo.mapping import plot

    images = plot.render_map(topomap, config)
    return images.png, images.svg
