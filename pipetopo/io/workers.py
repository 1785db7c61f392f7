"""Worker processes that never outlive the run that started them.

Both process pools of pipetopo (build-map's ``--jobs`` in :mod:`pipetopo.pipeline.parallel` and
batch's local executor in :mod:`pipetopo.batch.executors`) start workers that must leave when
their run dies, even by SIGKILL, so that no worker keeps computing or holds the run's pipes open.

:class:`WorkerPool` starts spawned workers without importing what they will run: build-map
starts its workers before it imports the pipeline, so that their start-up overlaps its own.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported when a pool starts: the commands that start none never load them
    from concurrent.futures import Future

PR_SET_PDEATHSIG = 1


def _libc_function(name: str) -> Callable[..., int] | None:
    """The C library's function ``name`` on Linux, or None (another system, or no such name)."""
    if not sys.platform.startswith("linux"):  # Windows' ctypes.CDLL(None) is a TypeError
        return None
    try:
        function: Callable[..., int] = getattr(ctypes.CDLL(None, use_errno=True), name)
    except (OSError, ValueError, AttributeError, TypeError):
        return None
    return function


def die_with_parent() -> None:
    """Linux: have the kernel SIGKILL this process when its parent exits (elsewhere a no-op)."""
    prctl = _libc_function("prctl")
    if prctl is not None:
        with contextlib.suppress(OSError):
            prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def _watch(parent: int, poll_s: float, check: Callable[[], None] | None) -> None:
    while True:
        if check is not None:
            check()
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:
            pass
        time.sleep(poll_s)


def watch_parent(parent: int, poll_s: float, check: Callable[[], None] | None = None) -> None:
    """Exit this process when ``parent`` is gone, polled every ``poll_s`` seconds in a daemon thread
    (covers systems without PR_SET_PDEATHSIG); ``check`` runs at each poll (e.g. a memory bound)."""
    threading.Thread(target=_watch, args=(parent, poll_s, check), daemon=True).start()


# glibc's mallopt parameters and what build-map's processes set: blocks under 32 MB from the
# heap, never trimmed under 256 MB free, so each visit's arrays reuse pages already faulted in
# (glibc's defaults map and unmap them afresh each visit; docs/speed.md, seventh pass).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
HEAP_MMAP_BYTES = 32 << 20
HEAP_TRIM_BYTES = 256 << 20
# Read by the libraries that start thread pools of their own (numpy's, SciPy's and OpenCV's
# OpenBLAS, OpenMP, MKL) as they load. Any of them set: the user chose, pipetopo sets none.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
# What build-map sets otherwise: with more threads, each OpenBLAS copy starts threads that spin
# for CPU at start-up in every process (docs/speed.md, seventh pass).
SINGLE_THREADED = {"OPENBLAS_NUM_THREADS": "1"}


def fresh_process() -> bool:
    """Whether numpy is not imported yet: only then do the thread variables have any effect, and
    only then is this process build-map's own (not a test's or a program's that called it)."""
    return "numpy" not in sys.modules


def _glibc_function(name: str) -> Callable[..., int] | None:
    """glibc's function ``name``, or None on any other system or C library (musl has the
    heap functions' names too, with other meanings)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        if not (os.confstr("CS_GNU_LIBC_VERSION") or "").startswith("glibc"):
            return None
    except (OSError, ValueError):  # the name unknown to this C library
        return None
    return _libc_function(name)


def keep_heap() -> bool:
    """glibc, in a fresh process (:func:`fresh_process`): keep freed memory in this process's
    heap for reuse (``mallopt``); False (nothing done) elsewhere. The setting lasts for the
    process's life, so a process that was running before build-map was called keeps its own.

    What is freed stays resident for the next visit instead of going back to the system, so the
    peak is a little higher (the heap's fragments stay; docs/speed.md, seventh pass)."""
    mallopt = _glibc_function("mallopt") if fresh_process() else None
    if mallopt is None:
        return False
    mapped = mallopt(M_MMAP_THRESHOLD, HEAP_MMAP_BYTES)
    return bool(mapped) and bool(mallopt(M_TRIM_THRESHOLD, HEAP_TRIM_BYTES))


def trim_heap() -> bool:
    """glibc: give the heap's free pages back to the system (``malloc_trim``), once the stage that
    kept them for reuse (:func:`keep_heap`) is over, so the next starts from what is live (issue
    16); False (nothing done) elsewhere."""
    trim = _glibc_function("malloc_trim")
    return trim is not None and bool(trim(0))


def single_threaded_libraries() -> bool:
    """OpenBLAS on one thread in this process and the processes it starts (``os.environ``), only
    in a fresh process (:func:`fresh_process`) and unless the user set any of
    ``THREAD_VARIABLES``. True if it set them."""
    if not fresh_process() or any(name in os.environ for name in THREAD_VARIABLES):
        return False
    os.environ.update(SINGLE_THREADED)
    return True


def forget_single_threaded() -> None:
    """Take out of ``os.environ`` what :func:`single_threaded_libraries` set, once the libraries
    and the workers have read it: a program that called build-map does not keep it."""
    for name, value in SINGLE_THREADED.items():
        if os.environ.get(name) == value:
            del os.environ[name]


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def default_jobs(cores: int | None = None, total: int | None = None, load: float | None = None) -> int:
    """build-map's default ``--jobs``: the ``cores`` this process may use (its affinity) less
    the cores the last minute's load average says others keep busy, at least 1.

    ``total`` is the machine's core count (``os.cpu_count()``), ``load`` its 1-minute load
    average (``os.getloadavg()``, 0 where unknown). A core counts as busy for each whole unit of
    load: on 2 cores, a load under 1 gives 2 jobs, 1 or more gives 1 (with a core's worth of
    other work, a second process costs its start-up and shares a core: no faster, docs/speed.md).
    """
    cores = available_cores() if cores is None else cores
    total = (os.cpu_count() or cores) if total is None else total
    if load is None:
        try:
            load = os.getloadavg()[0]
        except (OSError, AttributeError):  # not available on this system
            load = 0.0
    free = total - math.floor(max(0.0, load))
    return max(1, min(cores, free))


WATCH_S = 0.5
MIN_VISITS_PER_WORKER = 4
# The set-up of the pipeline's workers (pipetopo.pipeline.parallel), named and not imported here.
PIPELINE_SETUP = "pipetopo.pipeline.parallel:set_up_worker"


def processes(jobs: int, visits: int) -> int:
    """How many of ``jobs`` processes ``visits`` visits pay for (at least 1): a worker's start-up
    costs several visits' geometry, so one process per ``MIN_VISITS_PER_WORKER`` visits at most."""
    return max(1, min(int(jobs), visits // MIN_VISITS_PER_WORKER))


# multiprocessing's resource tracker's warning about what a run killed by SIGKILL left (it still
# removes those semaphores): printed on the run's stderr, into the cron mail, and nothing to act on.
TRACKER_WARNINGS = "ignore:resource_tracker:UserWarning"


def quiet_resource_tracker() -> None:
    """Start multiprocessing's resource tracker now (if it is not running) with its leak warnings
    off: a run killed by SIGKILL or the OOM killer leaves no warning behind. Call before a pool or
    fork server starts (each would start the tracker with the warnings on)."""
    if sys.platform == "win32":  # no resource tracker there
        return
    from multiprocessing import resource_tracker

    held = os.environ.get("PYTHONWARNINGS")
    warnings = f"{held},{TRACKER_WARNINGS}" if held else TRACKER_WARNINGS
    # The tracker, spawned now, reads the variable; this process's filters stay as they are.
    with _environment("PYTHONWARNINGS", warnings), safe_path():
        resource_tracker.ensure_running()


@contextlib.contextmanager
def _environment(name: str, value: str) -> Iterator[None]:
    """``os.environ[name]`` is ``value`` within the block, as it was (or unset) after it."""
    held = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if held is None:
            del os.environ[name]
        else:
            os.environ[name] = held


def safe_path() -> contextlib.AbstractContextManager[None]:
    """Within the block, Python processes started with ``python -c`` (the fork server, the
    resource tracker) put no working directory first on ``sys.path`` (``PYTHONSAFEPATH``)."""
    # Python 3.11's fork server ignores the sys_path it is given: a numpy.py or a pipetopo/ clone
    # in the working directory (cron's $HOME) would be imported by every batch worker.
    return _environment("PYTHONSAFEPATH", "1")


def tie_to_parent(parent: int) -> None:
    """End this spawned process with the run's process ``parent``, even if that died already."""
    # A killed run must not leave children behind (holding its pipes open): Linux kills this one
    # when the run's process dies; the watch covers other systems.
    die_with_parent()
    if os.getppid() != parent:  # the run died while this child was starting
        os._exit(1)
    watch_parent(parent, WATCH_S)


@contextlib.contextmanager
def sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread within the block (held, delivered after it): a process
    started within inherits the mask through exec and gets no Ctrl-C until it unblocks it."""
    if not hasattr(signal, "pthread_sigmask"):  # not POSIX
        yield
        return
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _set_up(parent: int, setup: str, args: Sequence[Any]) -> None:
    # Ctrl-C reaches the whole process group: the run stops its workers itself. Started with
    # SIGINT blocked (WorkerPool), so that multiprocessing's start-up (which imports the CLI
    # script) is not interrupted either; once ignored, the held one is dropped. (A worker's
    # KeyboardInterrupt only printed a traceback: "Exception in initializer".)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    tie_to_parent(parent)
    module, _, name = setup.partition(":")
    getattr(importlib.import_module(module), name)(*args)


class WorkerPool:
    """``size`` spawned worker processes, started now, each set up by ``setup`` before any task.

    ``setup`` names a function as ``"module:function"`` (called with ``args`` in each worker,
    after it is tied to this process), so that this process need not import it. Use as a
    context manager or call :meth:`shutdown`; shutting down twice is harmless.
    """

    def __init__(self, size: int, setup: str, args: Sequence[Any] = ()):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.size = size
        quiet_resource_tracker()
        # Not fork: a forked child of a process whose OpenCV ran threads deadlocks in
        # cv2.setNumThreads. Not the fork server: it outlives a killed run (docs/speed.md).
        self.executor = ProcessPoolExecutor(
            size,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_set_up,
            initargs=(os.getpid(), setup, tuple(args)),
        )
        # One probe a worker (and the spawn of each: a worker starts on a task). A probe is back
        # once a worker has set up: the caller gives work to the workers ready, not to a queue
        # behind a start-up it could spend computing. A spawned worker starts as `python -c`:
        # until it takes this process's sys.path, the working directory's selectors.py would do.
        with safe_path(), sigint_blocked():  # each submit spawns a worker (_set_up unblocks)
            self.probes = [self.executor.submit(os.getpid) for _ in range(size)]

    def ready(self) -> int:
        """How many workers have set up (probes back)."""
        return sum(probe.done() for probe in self.probes)

    def submit(self, function: Callable[..., Any], *args: Any) -> Future[Any]:
        """Run ``function(*args)`` (picklable) in a worker."""
        return self.executor.submit(function, *args)

    def shutdown(self, wait: bool = True) -> None:
        """Cancel what has not started; with ``wait``, wait for the rest and the workers' exit."""
        self.executor.shutdown(wait=wait, cancel_futures=True)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown(wait=exc[0] is None)
