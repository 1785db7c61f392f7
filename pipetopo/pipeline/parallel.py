"""Computing visits' geometry in worker processes and in this one, results taken in visit order.

``build-map --jobs N`` runs N processes on the visits that must be computed (not resumed from
their records): this one and N - 1 spawned workers. A visit goes to a worker while a worker has
room (two visits queued each, once it has started: its imports take several visits' time),
else this process computes it at once, between writing the records of the visits done. The
caller takes the results in visit order, so the outputs are byte-identical for every N. Each
worker runs OpenCV on one thread (N processes, N cores).

What a worker receives is kept small: per task one visit, and the mission without its logs or
visits (the camera and the capture settings) with the configuration, pickled once per run and
unpickled by a worker once. Workers may be started before the mission is even loaded
(``build-map`` starts them first, with ``set_up_worker("build-map")``), so nothing of the run is given to
them at their start; spawning writes a worker's arguments into a pipe the new interpreter
reads only after its imports, which a large payload would hold this process for
(docs/speed.md, third pass).
"""

from __future__ import annotations

import dataclasses
import gc
import importlib
import itertools
import os
import pickle
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any

from pipetopo.io import workers
from pipetopo.io.workers import MIN_VISITS_PER_WORKER as MIN_VISITS_PER_WORKER
from pipetopo.io.workers import WorkerPool
from pipetopo.io.workers import available_cores as available_cores


class Done:
    """A result computed at once, with a Future's ``result()`` and ``done()``."""

    def __init__(self, value: Any):
        self.value = value

    def result(self) -> Any:
        return self.value

    def done(self) -> bool:
        return True


QUEUED_PER_WORKER = 2
# How many more of the run's last visits a worker may queue while build-map's end imports
# (matplotlib, networkx) are still to come: this process imports while the workers compute
# them, instead of stitching them (the imports take about 3 of its visits' time; docs/speed.md).
END_QUEUED_PER_WORKER = 3
# What build-map's workers import before they report ready: what a first visit would (find_peaks'
# scipy.signal, describe_visit's identification), so that it takes a visit's time, not 2 s.
WARM = {
    "": (),
    "stitch": ("pipetopo.pipeline.geometry_stage",),
    "geometry": ("pipetopo.pipeline.geometry_stage", "scipy.signal"),
    "build-map": ("pipetopo.pipeline.geometry_stage", "scipy.signal", "pipetopo.mapping.mission_map"),
}

# Set in each worker by _run: (token, (work, mission, config, stages)) of the run last seen.
_CONTEXT: tuple[Any, Any] = (None, None)
_RUNS = itertools.count()


def set_up_worker(purpose: str) -> None:
    """A worker's set-up (``workers.PIPELINE_SETUP``): OpenBLAS on one thread and freed memory
    kept for reuse (``workers.single_threaded_libraries``, ``keep_heap``), one OpenCV thread, the
    ``WARM`` imports, then what they made frozen (``gc.freeze``)."""
    # Before cv2 brings numpy: both apply only in a process that has not loaded it yet.
    workers.single_threaded_libraries()
    workers.keep_heap()
    import cv2

    cv2.setNumThreads(1)
    for name in WARM[purpose]:
        importlib.import_module(name)
    # Modules are never garbage: left out of every collection, the worker's exit (which the run
    # waits for) skips walking them: 0.3 to 0.9 s -> 0.1 s at load 6 (docs/speed.md, sixth pass).
    gc.freeze()


def _context(token: Any, context: bytes) -> Any:
    global _CONTEXT
    if _CONTEXT[0] != token:  # a new run (a pool may serve several): unpickled once, not per task
        _CONTEXT = (token, pickle.loads(context))
    return _CONTEXT[1]


def _run(token: Any, context: bytes, *args: Any) -> Any:
    work, _, mission, config, stages = _context(token, context)
    return work(mission, config, stages, *args)


def _run_second(token: Any, context: bytes, first: Any) -> Any:
    _, second, mission, config, stages = _context(token, context)
    return second(mission, config, stages, first)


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
    imports cost several visits' geometry). ``split``: ``(first, second)`` with ``work`` the
    same as ``second(mission, config, stages, first(mission, config, stages, *args))``; work this
    process does while it has workers runs ``first`` here and, where that result's ``remote`` is
    true, ``second`` in a worker (on the result's ``packed()``). ``pool``: workers started already (a
    :class:`WorkerPool` set up by ``set_up_worker("build-map")``), used in place of ``jobs - 1`` new
    ones and left to its owner to shut down; else ``warm`` names the ``WARM`` set the new
    workers import before they take visits. ``window`` is how many results the caller may hold
    unfinished before it must wait for the oldest.
    """

    def __init__(
        self,
        mission: Any,
        config: Any,
        stages: Sequence[str],
        jobs: int,
        work: Callable[..., Any] | None = None,
        warm: str = "",
        pool: WorkerPool | None = None,
        split: tuple[Callable[..., Any], Callable[..., Any]] | None = None,
    ):
        if work is None:
            from pipetopo.pipeline.geometry_stage import compute_visit

            work = compute_visit
        self.mission, self.config, self.stages, self.work = mission, config, tuple(stages), work
        self.warm, self.given, self.split = warm, pool, split
        self.jobs = workers.processes(jobs, len(mission.visits))
        if pool is not None and self.jobs > 1:
            self.jobs = pool.size + 1
        self.slots = QUEUED_PER_WORKER * (self.jobs - 1)
        # Room for the workers' queued visits and those computed here while the oldest runs (a
        # worker's start-up is several visits long): small with build-map's reduce, a panorama each
        # without (5 MB at 640x480).
        self.window = 0 if self.jobs == 1 else self.slots + 2 * self.jobs + 4
        self.pool: WorkerPool | None = None
        self._queued: list[Future[Any]] = []
        self._token = (os.getpid(), next(_RUNS))
        self._context = b""
        self._threads: int | None = None

    def __enter__(self) -> Runner:
        if self.jobs > 1:
            import cv2

            # One OpenCV thread here too while workers compute: its other threads would take
            # the workers' cores, and spin (docs/speed.md, seventh pass).
            self._threads = cv2.getNumThreads()
            cv2.setNumThreads(1)
            try:
                self.pool = self.given or WorkerPool(self.jobs - 1, workers.PIPELINE_SETUP, (self.warm,))
                second = self.split[1] if self.split else None
                light = (self.work, second, without_logs(self.mission), self.config, self.stages)
                self._context = pickle.dumps(light, protocol=pickle.HIGHEST_PROTOCOL)
            except BaseException:  # unpicklable work, a pool that cannot start: nothing left behind
                self.__exit__(*sys.exc_info())
                raise
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            if self.pool is not None and self.pool is not self.given:
                self.pool.shutdown(wait=True)
        finally:
            self.pool = None
            if self._threads is not None:
                import cv2

                cv2.setNumThreads(self._threads)
                self._threads = None

    def submit(self, *args: Any, spare: int = 0) -> Future[Any] | Done:
        """Queue the work for a worker when one has room (``QUEUED_PER_WORKER`` visits each, and
        ``spare`` more), else do it here and now."""
        if self.pool is not None:
            self._queued = [f for f in self._queued if not f.done()]
            if len(self._queued) < (QUEUED_PER_WORKER + spare) * self.pool.ready():
                future = self.pool.submit(_run, self._token, self._context, *args)
                self._queued.append(future)
                return future
            if self.split is not None:
                first = self.split[0](self.mission, self.config, self.stages, *args)
                if first.remote:  # not counted as queued: a few ms of a worker's time
                    return self.pool.submit(_run_second, self._token, self._context, first.packed())
                return Done(self.split[1](self.mission, self.config, self.stages, first))
        return Done(self.work(self.mission, self.config, self.stages, *args))
