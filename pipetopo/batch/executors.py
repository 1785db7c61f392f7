"""Where a batch's missions run: a local pool of worker processes, or a Dask cluster.

Both take :class:`pipetopo.batch.worker.Task` items and yield ``(task, outcome)`` as missions
finish, outcome being :func:`pipetopo.batch.worker.run_task`'s dict.

The local pool keeps ``jobs`` long-lived worker processes, forked from a server that imported
pipetopo once (``forkserver``, preloaded), so no mission pays the start-up. Each worker runs one
mission at a time; one over the time limit is killed and replaced, the mission failed, the
others go on; a worker that dies (a crash, the kernel's OOM killer) fails only its mission.
Workers leave when the batch process is gone, even after a SIGKILL (within POLL_S).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from pipetopo.batch import worker
from pipetopo.batch.worker import PublishGate, Task, failed_outcome
from pipetopo.errors import BatchError
from pipetopo.io.signals import swap_handlers
from pipetopo.io.workers import die_with_parent, quiet_resource_tracker, safe_path, watch_parent

# fork_server first: its hook is in place whatever the others' imports do (see its docstring).
PRELOAD = [
    "pipetopo.batch.fork_server",
    "pipetopo.batch.worker",
    "pipetopo.pipeline.run",
    "pipetopo.evaluate.run",
]
POLL_S = 0.2
MEMORY_POLL_S = 0.05
EXIT_MEMORY = 97  # a worker's exit code when it passed --worker-memory
CONNECT_S = 20  # seconds to reach a Dask scheduler
RESTART_S = 120  # seconds a restarted Dask worker may take to come back
PUBLISH_WAIT_S = 30.0  # past the time limit, how long a mission already publishing is waited for
Outcome = dict[str, Any]


def resident_mb() -> float:
    """This process's resident memory now, in MB (0 where /proc is not there: no limit)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as handle:
            return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def _memory_check(memory_mb: float) -> Callable[[], None]:
    """Leave with EXIT_MEMORY when this worker's resident memory passes ``memory_mb``."""

    def check() -> None:
        if resident_mb() > memory_mb:
            os._exit(EXIT_MEMORY)

    return check


class ProcessGate:
    """:class:`~pipetopo.batch.worker.PublishGate` across processes (one byte of shared memory):
    the worker calls :meth:`enter` right before it publishes, the batch process :meth:`cancel`
    at the time limit; a worker killed just after its publish rename is not reported failed."""

    RUNNING, PUBLISHING, CANCELLED = 0, 1, 2

    def __init__(self, context: Any):
        self.value = context.Value("b", self.RUNNING)

    def reset(self) -> None:
        """Before a new mission (its worker is idle, waiting for it)."""
        with self.value.get_lock():
            self.value.value = self.RUNNING

    def enter(self) -> bool:
        """True: publish now; False: cancelled, do not."""
        with self.value.get_lock():
            if self.value.value == self.CANCELLED:
                return False
            self.value.value = self.PUBLISHING
            return True

    def cancel(self) -> bool:
        """True: cancelled (the mission will not publish); False: it is already publishing."""
        with self.value.get_lock():
            if self.value.value == self.PUBLISHING:
                return False
            self.value.value = self.CANCELLED
            return True


def _serve(
    connection: Connection, parent: int, memory_mb: float | None = None, gate: ProcessGate | None = None
) -> None:
    """A worker process's loop: receive a task, send its outcome; None ends it."""
    # Ctrl-C reaches the whole process group: the batch process stops the workers itself
    # (a worker's KeyboardInterrupt would only print its traceback).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Leave when the batch process is gone (a killed batch must not leave missions running).
    die_with_parent()
    if memory_mb is None:
        watch_parent(parent, POLL_S)
    else:
        watch_parent(parent, MEMORY_POLL_S, _memory_check(memory_mb))
    worker.init_worker()
    while True:
        try:
            task = connection.recv()
            if task is None:
                return
            connection.send(worker.run_task(task, gate))
        except (EOFError, OSError):  # the batch process is gone (killed): leave without a word
            return


@dataclass
class _Slot:
    """One worker process and the mission it runs."""

    process: Any
    connection: Connection
    gate: ProcessGate | None = None
    task: Task | None = None
    started: float = field(default=0.0)


class LocalExecutor:
    """``jobs`` worker processes on this machine, with a per-mission time limit.

    Parameters
    ----------
    jobs
        Worker processes (missions run at once).
    timeout_s
        Seconds a mission may take before its worker is killed and the mission failed; None: no limit.
    memory_mb
        Resident memory (MB) a worker may reach before it stops and its mission fails (checked
        every 50 ms, Linux); None: no limit.
    """

    def __init__(self, jobs: int = 1, timeout_s: float | None = None, memory_mb: float | None = None):
        self.jobs = max(1, jobs)
        self.timeout_s = timeout_s
        self.memory_mb = memory_mb
        self._slots: list[_Slot] = []
        self.collected: list[tuple[Task, Outcome]] = []  # outcomes already sent when the run was stopped
        worker.single_thread_environment()
        methods = multiprocessing.get_all_start_methods()
        self.context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if "forkserver" in methods:
            self.context.set_forkserver_preload(PRELOAD)

    def _start_server(self) -> None:
        """Start the fork server with SIGINT ignored: it inherits that through exec, so a Ctrl-C
        during its imports (before it ignores SIGINT itself) prints no traceback, and the
        workers it forks ignore SIGINT from their first instruction."""
        quiet_resource_tracker()  # before the fork server: it would start the tracker itself
        main = threading.current_thread() is threading.main_thread()
        if self.context.get_start_method() != "forkserver" or not main:
            return  # started by the first worker's start (safe_path there too)
        from multiprocessing import forkserver

        held = swap_handlers({signal.SIGINT: signal.SIG_IGN})
        try:
            with safe_path():
                forkserver.ensure_running()
        finally:
            swap_handlers(held)

    def _start(self) -> _Slot:
        ours, theirs = self.context.Pipe()
        gate = ProcessGate(self.context)
        process = self.context.Process(
            target=_serve,
            args=(theirs, os.getpid(), self.memory_mb, gate),
            daemon=True,
            name="pipetopo-batch-worker",
        )
        with safe_path():  # a fork server that died is started again here
            process.start()
        theirs.close()
        return _Slot(process, ours, gate)

    @staticmethod
    def _stop(slot: _Slot, kill: bool) -> None:
        if kill:
            slot.process.kill()
        else:
            with contextlib.suppress(OSError, BrokenPipeError):
                slot.connection.send(None)
        slot.process.join(timeout=5)
        if slot.process.is_alive():
            slot.process.kill()
            slot.process.join()
        slot.connection.close()

    def start(self) -> None:
        """Nothing to connect to (the workers start with :meth:`run`)."""

    def close(self) -> None:
        """Nothing to release (:meth:`run` stops its workers)."""

    @property
    def running(self) -> list[str]:
        """The missions on a worker now (or when the run was stopped)."""
        return [s.task.key for s in self._slots if s.task is not None]

    def run(
        self, tasks: Iterable[Task], prepare: Callable[[], None] | None = None
    ) -> Iterator[tuple[Task, Outcome]]:
        """Run every task; yield each with its outcome as it finishes (not in task order).

        ``prepare`` is called once in this process before the first task is sent, while the
        fork server imports (so its time is not added to the run's)."""
        pending = deque(tasks)
        if pending:
            self._start_server()
            if prepare is not None:
                prepare()
        slots = self._slots = [self._start() for _ in range(min(self.jobs, len(pending)))]
        try:
            while pending or any(s.task is not None for s in slots):
                for slot in slots:
                    if slot.task is None and pending:
                        slot.task, slot.started = pending.popleft(), time.monotonic()
                        if slot.gate is not None:
                            slot.gate.reset()
                        with contextlib.suppress(OSError):  # a worker already gone: _check says why
                            slot.connection.send(slot.task)
                busy = [s for s in slots if s.task is not None]
                wait([s.connection for s in busy] + [s.process.sentinel for s in busy], timeout=POLL_S)
                for index, slot in enumerate(slots):
                    done = self._check(slot)
                    if done is None:
                        continue
                    task, outcome, replace = done
                    if replace:
                        slots[index] = self._start()
                    yield task, outcome
        finally:
            for slot in slots:
                self._collect(slot)
                self._stop(slot, kill=slot.task is not None)

    def _collect(self, slot: _Slot) -> None:
        """Keep the outcome a busy worker already sent (its mission published) before it is stopped."""
        with contextlib.suppress(EOFError, OSError):
            if slot.task is not None and slot.connection.poll():
                self.collected.append((slot.task, slot.connection.recv()))
                slot.task = None

    def _check(self, slot: _Slot) -> tuple[Task, Outcome, bool] | None:
        """A finished, dead or timed-out slot's task, outcome and whether to replace its worker."""
        if slot.task is None:
            return None
        task, seconds = slot.task, time.monotonic() - slot.started
        try:
            if slot.connection.poll():
                outcome = slot.connection.recv()
                slot.task = None
                return task, outcome, False
        except (EOFError, OSError):
            pass
        if not slot.process.is_alive():
            code = slot.process.exitcode
            self._stop(slot, kill=True)
            if code == EXIT_MEMORY:
                why = f"over --worker-memory ({self.memory_mb:g} MB): stopped"
                return task, failed_outcome(why, seconds), True
            if code is not None and code < 0:  # the kernel's OOM killer sends SIGKILL
                why = f"killed by signal {-code}" + ("; out of memory?" if -code == signal.SIGKILL else "")
            else:  # Python's own exit: its traceback went to stderr
                why = f"exit code {code}; its error is on stderr"
            return task, failed_outcome(f"the worker process died ({why})", seconds), True
        if self.timeout_s is not None and seconds > self.timeout_s:
            # Already publishing (one rename): its outcome follows at once; kill only without it.
            if slot.gate is not None and not slot.gate.cancel():
                with contextlib.suppress(EOFError, OSError):
                    if slot.connection.poll(PUBLISH_WAIT_S):
                        outcome = slot.connection.recv()
                        slot.task = None
                        return task, outcome, False
            self._stop(slot, kill=True)
            why = f"over --mission-timeout ({self.timeout_s:g} s): stopped"
            return task, failed_outcome(why, seconds), True
        return None


def dask_task(task: Task, timeout_s: float | None) -> Outcome:
    """Run one mission on a Dask worker, in a thread watched for the time limit.

    A thread cannot be killed: past the limit the mission is reported failed with the worker's
    address (the client restarts that worker: its nanny starts a fresh process), and the
    mission's :class:`~pipetopo.batch.worker.PublishGate` is shut, so a runaway mission that
    goes on in the background never publishes. One already publishing when the limit passes
    is waited for and reported as it ended (publishing is one rename, not a mission's work).
    """
    worker.init_worker()
    box: list[Outcome] = []
    gate = PublishGate()
    thread = threading.Thread(target=lambda: box.append(worker.run_task(task, gate)), daemon=True)
    started = time.monotonic()
    thread.start()
    thread.join(timeout_s)
    if not box and not gate.cancel():
        thread.join()  # it won the race: publishing now
    if box:
        return box[0]
    outcome = failed_outcome(f"over --mission-timeout ({timeout_s:g} s): stopped", time.monotonic() - started)
    address = _worker_address()
    if address is not None:
        outcome["restart_worker"] = address
    return outcome


def _worker_address() -> str | None:
    """The Dask worker this runs on, or None outside one."""
    from distributed import get_worker

    try:
        return get_worker().address
    except ValueError:
        return None


def _restart(client: Any, address: str) -> None:
    """Restart one Dask worker (its nanny starts a fresh process), off the batch's loop: the call
    waits for the worker to come back."""
    with contextlib.suppress(Exception):
        client.restart_workers([address], timeout=RESTART_S, raise_for_error=False)


class DaskExecutor:
    """Missions as tasks on an existing ``dask.distributed`` cluster (pipetopo[dask]).

    Parameters
    ----------
    scheduler
        The scheduler's address (``tcp://host:8786``), or a ``distributed.Client`` (tests).
    timeout_s
        Per-mission time limit, or None.

    The archive and OUT must be on storage every worker sees at the same paths.
    """

    def __init__(self, scheduler: Any, timeout_s: float | None = None):
        self.scheduler = scheduler
        self.timeout_s = timeout_s
        self._futures: dict[Any, Task] = {}
        self._client: Any = None
        self._own = False  # whether start() opened the client (close() closes only that)
        self.collected: list[tuple[Task, Outcome]] = []  # outcomes finished but not yet read when stopped

    def start(self) -> None:
        """Connect to the scheduler (before the batch locks, plans or prunes anything).

        Raises
        ------
        BatchError
            If the scheduler cannot be reached within CONNECT_S seconds.
        """
        from distributed import Client

        if isinstance(self.scheduler, Client):
            self._client = self.scheduler
            return
        try:
            self._client = Client(self.scheduler, timeout=CONNECT_S)
        except (OSError, TimeoutError, ValueError) as err:
            raise BatchError(f"cannot reach the Dask scheduler at {self.scheduler}: {err}") from err
        self._own = True

    def close(self) -> None:
        """Close a client :meth:`start` opened (the scheduler drops the missions still queued)."""
        if self._own and self._client is not None:
            self._client.close()
        self._client = None

    @property
    def running(self) -> list[str]:
        """The missions submitted and not finished (queued or running on the cluster)."""
        return [task.key for task in self._futures.values()]

    def run(
        self, tasks: Iterable[Task], prepare: Callable[[], None] | None = None
    ) -> Iterator[tuple[Task, Outcome]]:
        """Run every task; yield each with its outcome as it finishes. ``prepare`` is called
        once in this process before the first task is submitted."""
        from distributed import as_completed

        if self._client is None:
            self.start()
        client = self._client
        futures: dict[Any, Task] = {}
        if prepare is not None:
            prepare()
        try:
            restarted: set[str] = set()
            futures = self._futures = {
                client.submit(
                    dask_task, task, self.timeout_s, pure=False, key=f"pipetopo-batch-{index}-{task.key}"
                ): task
                for index, task in enumerate(tasks)
            }
            for future in as_completed(futures):
                task = futures.pop(future)
                try:
                    outcome = future.result()
                except Exception as err:  # the worker was lost, or the task could not run
                    outcome = failed_outcome(f"on the Dask cluster: {type(err).__name__}: {err}", 0.0)
                # Released, a finished mission is not recomputed when its worker is restarted.
                future.release()
                address = outcome.pop("restart_worker", None)
                if address and address not in restarted:
                    restarted.add(address)  # several missions may time out on one worker
                    threading.Thread(target=_restart, args=(client, address), daemon=True).start()
                yield task, outcome
        finally:
            for future, task in list(futures.items()):
                if future.status == "finished":
                    with contextlib.suppress(Exception):
                        self.collected.append((task, future.result(timeout=0)))
