"""``pipetopo batch`` end to end: find missions, skip the unchanged, run the rest, summarise.

Under the lock on OUT (:class:`pipetopo.batch.lock.BatchLock`), :func:`run_batch` finds every
mission of the archive (:func:`pipetopo.batch.discover.discover`), builds each one's effective
configuration (``--config`` files, then the archive's pipetopo.yaml files root first, then
``--set``), skips those whose fingerprint, configuration digest and pipetopo version match the
manifest, runs the others on an executor and appends each finished mission to the manifest's
journal. A mission gone from the archive is reported and its outputs kept (``prune`` removes
them, before the missions run, never where they are or hold a live mission's, nor where the
mission may still be there unsearched: :mod:`pipetopo.batch.out_folder`). A Dask scheduler is
connected to before OUT is locked. Finally the journal is folded into manifest.json and
summary.csv and summary.json are written; an interrupted run (SIGINT, SIGTERM) records the
missions it did not finish as ``interrupted`` and writes the summary before it raises
:class:`BatchInterrupted` (from the moment OUT is locked).
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipetopo.batch import EXECUTORS, summary
from pipetopo.batch.discover import ArchiveMission, Discovery, discover_all
from pipetopo.batch.executors import DaskExecutor, LocalExecutor
from pipetopo.batch.lock import BatchLock
from pipetopo.batch.manifest import MANIFEST_NAME, Manifest
from pipetopo.batch.names import utf8_text
from pipetopo.batch.out_folder import (
    check_missions,
    check_out,
    check_prune,
    record_gone,
)
from pipetopo.batch.plan import Configs, RunState, bound_misses, failed_row, manifest_entry, plan
from pipetopo.batch.worker import Task
from pipetopo.errors import BatchError, PipetopoError, bug_summary
from pipetopo.io.signals import swap_handlers
from pipetopo.io.versions import clean_after_killed_runs

if TYPE_CHECKING:
    from pipetopo.evaluate.run import Bound

log = logging.getLogger(__name__)
EXIT_OK, EXIT_SOME_FAILED = 0, 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT; an interruption may carry its own (``exit_code``: SIGTERM's 143)


@dataclass(frozen=True)
class BatchOptions:
    """What ``pipetopo batch`` was asked (see its --help for each)."""

    archive: Path
    out: Path
    config_files: tuple[str, ...] = ()
    overrides: tuple[str, ...] = ()
    jobs: int = 1
    force: bool = False
    verify: bool = False
    prune: bool = False
    timeout_s: float | None = None
    memory_mb: float | None = None
    executor: str = "local"
    scheduler: Any = None
    bounds: tuple[Bound, ...] = ()


@dataclass(frozen=True)
class BatchResult:
    """The summary rows (mission order), the summary document, the exit code (0 or 1)."""

    rows: list[dict[str, Any]]
    document: dict[str, Any]
    exit_code: int
    warnings: tuple[str, ...] = ()


class BatchInterrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM, after it recorded what it did.

    Attributes
    ----------
    result
        The summary of the run so far (rows with status ``interrupted`` for the missions it did
        not finish; written to summary.csv and summary.json).
    exit_code
        130 (SIGINT) or 143 (SIGTERM).
    manifest
        The manifest's path (the unfinished missions are recorded there and rerun next time).
    """

    def __init__(self, result: BatchResult, exit_code: int, manifest: Path):
        super().__init__("interrupted")
        self.result, self.exit_code, self.manifest = result, exit_code, manifest


def _executor(options: BatchOptions) -> LocalExecutor | DaskExecutor:
    if options.executor == "dask":
        if options.scheduler is None:
            raise BatchError("--executor dask needs --scheduler tcp://HOST:PORT")
        try:
            import distributed  # noqa: F401
        except ImportError as err:
            raise BatchError("--executor dask needs dask.distributed: pip install 'pipetopo[dask]'") from err
        return DaskExecutor(options.scheduler, options.timeout_s)
    if options.executor != "local":
        raise BatchError(f"unknown executor {options.executor!r}; one of {', '.join(EXECUTORS)}")
    return LocalExecutor(options.jobs, options.timeout_s, options.memory_mb)


def _outcome_row(
    mission: ArchiveMission, outcome: dict[str, Any], bounds: tuple[Bound, ...]
) -> dict[str, Any]:
    if "visits" not in outcome:  # no map was made
        return failed_row(mission, outcome["error"], outcome["seconds"])
    metrics = outcome.get("metrics")
    missed = bound_misses(metrics, bounds)
    failures = summary.failed_visits_text(outcome.get("failed_visit_errors") or [])
    return summary.row(
        mission=mission.key,
        form=mission.form,
        status=outcome["status"],
        error="; ".join(t for t in (outcome["error"], failures) if t) or None,
        visits=outcome["visits"],
        nodes=outcome["nodes"],
        pipes=outcome["pipes"],
        unexplored_exits=outcome["unexplored_exits"],
        failed_visits=outcome["failed_visits"],
        **summary.metric_cells(metrics),
        bounds_missed=missed or None,
        seconds=round(outcome["seconds"], 3),
        cpu_seconds=round(outcome["cpu_seconds"], 3),
        worker_peak_mb=round(outcome["worker_peak_mb"], 1),
        warnings=outcome.get("warnings") or None,
    )


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM ignored while an interrupted run records what it did (a second
    signal would leave no summary); restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = swap_handlers({signal.SIGINT: signal.SIG_IGN, signal.SIGTERM: signal.SIG_IGN})
    try:
        yield
    finally:
        swap_handlers(held)


def recording_imports(tasks: list[Task]) -> None:
    """Import what recording an evaluated mission needs (pipetopo.evaluate.run: the metric cells,
    the bounds), when a task has a layout, before any mission runs.

    Imported lazily at the first result (about 1 s, networkx), a SIGINT or SIGTERM landing inside
    the import left networkx half made: every later import raised (KeyError: "Algorithm already
    exists in dispatch namespace"), and the missions the interrupted run still recorded, published
    ones among them, were failed. Interrupted here, no mission has a result to record yet."""
    if any(task.layout is not None for task in tasks):
        import pipetopo.evaluate.run  # noqa: F401


def _record(
    state: RunState, manifest: Manifest, task: Task, outcome: dict[str, Any], bounds: tuple[Bound, ...]
) -> dict[str, Any]:
    """One finished mission: its row and its manifest line.

    Whatever goes wrong recording it (an outcome it cannot read, a manifest line it cannot
    write) fails this mission alone, with why: the others and the summary go on.
    """
    mission, stats, content, digest = state.pending[task.key]
    row: dict[str, Any] | None = None
    try:
        row = _outcome_row(mission, outcome, bounds)
        # No "published" (a worker of another pipetopo): not known, batch.json judged next run.
        made = (outcome["status"], row, outcome.get("metrics"), outcome.get("published"))
        manifest.record(task.key, manifest_entry(mission, stats, content, digest, *made))
    except Exception as err:  # one mission's record must not end the run
        # A journal line that cannot be written (a full disk) is named as such, not as a bug.
        why = f"its result cannot be recorded: {err}" if isinstance(err, PipetopoError) else None
        why = why or f"internal error recording its result: {bug_summary(err)}"
        if row is not None:  # its own outcome stays (counts, a failure's reason), the record's added
            row = {**row, "status": "failed", "error": "; ".join(t for t in (row["error"], why) if t)}
        else:
            seconds = outcome.get("seconds") if isinstance(outcome, dict) else None
            row = failed_row(mission, why, float(seconds or 0.0))
        with contextlib.suppress(Exception):  # failed in the manifest: run again next time
            manifest.record(task.key, manifest_entry(mission, stats, content, digest, "failed", row))
    if task.key in state.replaced:  # this run's alone (not kept for skips); first: on its line
        row = {**row, "warnings": [state.replaced[task.key], *(row["warnings"] or [])]}
    state.rows.append(row)
    state.done.add(task.key)
    return row


def _interrupted(
    state: RunState, missions: list[ArchiveMission], running: set[str], manifest: Manifest | None
) -> None:
    """Rows (and manifest entries) of the missions an interrupted run did not finish.

    A planned mission is recorded ``interrupted`` (run again next time); one the run had not
    reached yet keeps its manifest entry (skipped next time if it is unchanged)."""
    for task in state.tasks:
        if task.key in state.done:
            continue
        mission, stats, content, digest = state.pending[task.key]
        why = (
            "interrupted while it ran; redone next run"
            if task.key in running
            else "not started: the run was interrupted; run next time"
        )
        state.rows.append(summary.row(mission=task.key, form=task.form, status="interrupted", error=why))
        if manifest is not None:
            manifest.record(
                task.key, manifest_entry(mission, stats, content, digest, "interrupted", state.rows[-1])
            )
    decided = state.decided()
    for mission in missions:
        if mission.key not in decided:
            state.rows.append(
                summary.row(
                    mission=mission.key,
                    form=mission.form,
                    status="interrupted",
                    error="not started: the run was interrupted before it got to it",
                )
            )


def _finish(
    state: RunState, out: Path, archive: Path, found: Discovery, warnings: tuple[str, ...], code: int | None
) -> BatchResult:
    """Sort the rows, write the summary; ``code`` None: 0, or 1 where a mission failed, was
    mapped without failed visits or missed a bound."""
    rows = sorted(state.rows, key=lambda r: r["mission"]) + state.gone
    if code is None:
        bad = any(
            r["status"] == "failed" or r["bounds_missed"] or summary.with_failed_visits(r) for r in rows
        )
        code = EXIT_SOME_FAILED if bad else EXIT_OK
    skipped = (*found.skipped, *state.notes)
    document = summary.write_summary(out, archive, rows, code, skipped, warnings)
    return BatchResult(rows, document, code, (*skipped, *warnings))


def run_batch(
    options: BatchOptions,
    report: Callable[[dict[str, Any], int], None] = lambda row, total: None,
) -> BatchResult:
    """Run a batch; ``report(row, total)`` is called with each mission's row as it is decided
    (``total``: the missions found in the archive).

    Raises
    ------
    PipetopoError
        Bad options (BatchError, ConfigError, EvaluationError), a locked or unusable OUT
        (OutputError), an unreachable Dask scheduler: before anything is run or recorded.
    BatchInterrupted
        On SIGINT (KeyboardInterrupt) or SIGTERM, once the summary and manifest say what was done
        (from the moment OUT is locked: planning, pruning and the missions alike).
    """
    out = check_out(options.out, options.archive)
    executor = _executor(options)
    archive = Path(os.path.abspath(options.archive))
    # Before the lock: a bad --config / --set, a bad ARCHIVE or an OUT inside a mission creates nothing.
    configs = Configs(options)
    found = discover_all(archive, skip=(out,))
    # The archive as resolved, in the manifest and summary alike: reached through a symbolic
    # link or by its own path, it is the same archive (--prune compares the two).
    archive = Path(os.path.realpath(archive))
    missions = found.missions
    check_missions(out, missions)
    warnings = () if missions else (f"no missions found in {archive}",)
    executor.start()  # an unreachable scheduler: exit 2 before OUT is touched
    try:
        with BatchLock(out, soft=options.executor == "dask"):
            return _locked(options, configs, executor, found, out, archive, warnings, report)
    finally:
        executor.close()


def _same_folder(recorded: str, archive: Path) -> bool:
    """Whether the manifest's ``recorded`` archive path is ``archive`` (resolved), e.g. a link to it."""
    try:
        return os.path.samefile(recorded, archive)
    except (OSError, ValueError):  # gone, unreadable, or not a path this system takes
        return False


def _console(report: Callable[[dict[str, Any], int], None], total: int) -> Callable[[dict[str, Any]], None]:
    """``report(row, total)`` for each row, outside any mission's record: a console that fails
    (a bug in printing; the CLI's own copes with a closed pipe) is said once on the log and not
    told again, and the run and its summary go on."""
    failed: list[Exception] = []

    def tell(row: dict[str, Any]) -> None:
        if failed:
            return
        try:
            report(row, total)
        except Exception as err:
            failed.append(err)
            log.warning(
                "mission lines stopped (%s: %s); the run goes on, summary.csv has them all",
                type(err).__name__,
                err,
            )

    return tell


def _sweep_staging(out: Path, missions: list[ArchiveMission], state: RunState) -> None:
    """Remove the staging folders killed runs left in the outputs of the missions this run does
    not redo (a skipped mission's would stay for good; one that runs cleans its own)."""
    running = {task.key for task in state.tasks}
    for mission in missions:
        if mission.key not in running:
            clean_after_killed_runs(out / mission.key)


def _locked(
    options: BatchOptions,
    configs: Configs,
    executor: LocalExecutor | DaskExecutor,
    found: Discovery,
    out: Path,
    archive: Path,
    warnings: tuple[str, ...],
    report: Callable[[dict[str, Any], int], None],
) -> BatchResult:
    """The run under the lock on OUT: plan, prune, run, record, summarise (see :func:`run_batch`)."""
    missions = found.missions
    state, manifest = RunState(), None
    recording: list[tuple[Task, dict[str, Any]]] = []
    tell = _console(report, len(missions))
    try:
        try:
            manifest = Manifest.load(out)
        except BatchError:
            if not options.force:
                raise
            manifest = Manifest(out / MANIFEST_NAME)  # --force redoes everything: start afresh
        recorded = utf8_text(str(archive))
        if manifest.archive is not None and _same_folder(manifest.archive, archive):
            manifest.archive = recorded  # an earlier run recorded it as a link to it
        if options.prune:
            check_prune(manifest, Path(recorded), missions)
        manifest.archive = recorded
        manifest.save()  # folds in a killed run's journal; records the archive
        plan(options, configs, missions, manifest, out, tell, state)
        _sweep_staging(out, missions, state)
        record_gone(options, manifest, missions, out, found, archive, state, tell)
        prepare = functools.partial(recording_imports, state.tasks)
        with contextlib.closing(executor.run(state.tasks, prepare)) as outcomes:
            for task, outcome in outcomes:
                # Out of the executor now: a signal landing in _record must not lose it.
                recording[:] = [(task, outcome)]
                row = _record(state, manifest, task, outcome, options.bounds)
                recording.clear()
                tell(row)
    except KeyboardInterrupt as err:
        with _signals_held():
            # Sent before the stop (finished, published), the one a signal stopped recording too.
            for task, outcome in [*recording, *executor.collected]:
                if task.key not in state.done and manifest is not None:
                    state.rows[:] = [r for r in state.rows if r["mission"] != task.key]  # half done
                    _record(state, manifest, task, outcome, options.bounds)
            _interrupted(state, missions, set(executor.running), manifest)
            code = getattr(err, "exit_code", EXIT_INTERRUPTED)
            if manifest is not None:
                manifest.save()
            result = _finish(state, out, archive, found, warnings, code)
        raise BatchInterrupted(result, code, out / MANIFEST_NAME) from err
    manifest.save()
    return _finish(state, out, archive, found, warnings, None)
