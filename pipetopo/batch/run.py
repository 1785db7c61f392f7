"""``pipetopo batch`` end to end: find missions, skip the unchanged, run the rest, summarise.

Under the lock on OUT (:class:`pipetopo.batch.lock.BatchLock`), :func:`run_batch` finds every
mission of the archive (:func:`pipetopo.batch.discover.discover`), builds each one's effective
configuration (``--config`` files, then the archive's pipetopo.yaml files root first, then
``--set``), skips those whose fingerprint, configuration digest and pipetopo version match the
manifest, runs the others on an executor, and after each finished mission replaces the
manifest in one rename. A mission gone from the archive is reported and its outputs kept
(``prune`` removes them). Finally summary.csv and summary.json are written.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipetopo import __version__
from pipetopo.batch import summary
from pipetopo.batch.discover import ArchiveMission, discover
from pipetopo.batch.executors import DaskExecutor, LocalExecutor
from pipetopo.batch.lock import LEASE_NAME, LOCK_NAME, BatchLock
from pipetopo.batch.manifest import MANIFEST_NAME, Entry, Manifest, config_digest, fingerprint
from pipetopo.batch.worker import Task
from pipetopo.config import Config, load_config
from pipetopo.errors import BatchError, EvaluationError, PipetopoError
from pipetopo.evaluate.run import Bound, check_bounds, metric_value
from pipetopo.io.publish import versions_dir

EXIT_OK, EXIT_SOME_FAILED = 0, 1
EXECUTORS = ("local", "dask")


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


def check_out(out: Path, archive: Path) -> Path:
    """OUT made absolute; refused where it is a file, another tool's folder or holds the archive."""
    path = Path(os.path.abspath(out))
    if path.exists() and not path.is_dir():
        raise BatchError("--out names an existing file, not a folder", path)
    archive = Path(os.path.abspath(archive))
    if path == archive or archive.resolve().is_relative_to(path.resolve()):
        raise BatchError("the archive lies inside --out; give an output folder beside it", path)
    if path.is_dir():
        names = {e.name for e in os.scandir(path)}
        if names and not names & {MANIFEST_NAME, LOCK_NAME, LEASE_NAME}:
            raise BatchError("--out is a folder that pipetopo batch did not write (no manifest.json); "
                             "give a new or empty folder", path)
    return path


def check_missions(out: Path, missions: list[ArchiveMission]) -> None:
    """Refuse an OUT inside a mission folder (its outputs would be the mission's input)."""
    real = out.resolve()
    for mission in missions:
        if mission.path.is_dir() and real.is_relative_to(mission.path.resolve()):
            raise BatchError(f"--out lies inside mission {mission.key}; give an output folder outside "
                             "every mission", out)


def check_prune(manifest: Manifest, archive: Path, missions: list[ArchiveMission]) -> None:
    """Refuse ``--prune`` where it would remove outputs by mistake: no mission found (an empty or
    unmounted archive) or OUT made from another archive."""
    if not missions and manifest.entries:
        raise BatchError("--prune refused: no missions found in the archive (empty or not mounted?); "
                         f"it would remove the outputs of all {len(manifest.entries)} missions", archive)
    if manifest.archive is not None and manifest.archive != str(archive):
        raise BatchError(f"--prune refused: this output folder was made from another archive "
                         f"({manifest.archive}); run without --prune or give that archive", archive)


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


def bound_misses(metrics: dict[str, Any] | None, bounds: tuple[Bound, ...]) -> list[str]:
    """The bounds an evaluated mission missed (a null metric, e.g. without truth, is not judged)."""
    if not metrics:
        return []
    missed: list[str] = []
    for bound in bounds:
        try:
            if metric_value(metrics, bound.metric) is not None:
                missed.extend(check_bounds(metrics, [bound]))
        except EvaluationError as err:
            missed.append(err.message)
    return missed


class _Configs:
    """Effective configurations, loaded once per distinct chain of pipetopo.yaml files."""

    def __init__(self, options: BatchOptions):
        self.options = options
        # Bad --config / --set: exit 2 now, before any mission.
        config = load_config(list(options.config_files), list(options.overrides))
        self.cache: dict[tuple[Path, ...], tuple[Config, str]] = {(): (config, config_digest(config))}

    def get(self, chain: tuple[Path, ...]) -> tuple[Config, str]:
        if chain not in self.cache:
            config = load_config([*self.options.config_files, *chain], list(self.options.overrides))
            self.cache[chain] = (config, config_digest(config))
        return self.cache[chain]


def _failed_row(mission: ArchiveMission, error: str, seconds: float = 0.0) -> dict[str, Any]:
    return summary.row(mission=mission.key, form=mission.form, status="failed", error=error,
                       seconds=round(seconds, 3))


def _plan(options: BatchOptions, missions: list[ArchiveMission], manifest: Manifest, out: Path,
          report: Callable[[dict[str, Any]], None]) -> tuple[list[Task], dict[str, tuple], list[dict]]:
    """Tasks to run, their manifest data by key, and the rows already decided (skipped, failed)."""
    configs = _Configs(options)
    tasks, pending, rows = [], {}, []
    for mission in missions:
        if mission.problem is not None:
            rows.append(_failed_row(mission, mission.problem))
            report(rows[-1])
            continue
        try:
            config, digest = configs.get(mission.configs)
        except PipetopoError as err:
            rows.append(_failed_row(mission, str(err)))
            report(rows[-1])
            continue
        stats, content = fingerprint(mission.path, mission.inputs, options.verify)
        entry = manifest.entries.get(mission.key)
        target = out / mission.key
        if (not options.force and entry is not None and entry.unchanged(stats, content, digest, __version__)
                and (target / "map.json").is_file()):
            if options.verify:  # remember what was verified: later runs compare these
                entry.fingerprint, entry.content_digest = stats, content
            missed = bound_misses(entry.metrics, options.bounds)
            rows.append({**summary.row(), **entry.row, "status": "skipped", "seconds": 0.0,
                         "cpu_seconds": None, "worker_peak_mb": None, "error": None,
                         "bounds_missed": missed or None})
            report(rows[-1])
            continue
        sources = tuple(str(p) for p in (*options.config_files, *mission.configs))
        tasks.append(Task(mission.key, str(mission.path), mission.form, str(target), config, sources,
                          str(mission.truth) if mission.truth else None,
                          str(mission.layout) if mission.layout else None))
        pending[mission.key] = (mission, stats, content, digest)
    return tasks, pending, rows


def _outcome_row(mission: ArchiveMission, outcome: dict[str, Any],
                 bounds: tuple[Bound, ...]) -> dict[str, Any]:
    if "visits" not in outcome:  # no map was made
        return _failed_row(mission, outcome["error"], outcome["seconds"])
    metrics = outcome.get("metrics")
    missed = bound_misses(metrics, bounds)
    return summary.row(
        mission=mission.key, form=mission.form, status=outcome["status"], error=outcome["error"],
        visits=outcome["visits"], nodes=outcome["nodes"], pipes=outcome["pipes"],
        unexplored_exits=outcome["unexplored_exits"], failed_visits=outcome["failed_visits"],
        **summary.metric_cells(metrics), bounds_missed=missed or None,
        seconds=round(outcome["seconds"], 3), cpu_seconds=round(outcome["cpu_seconds"], 3),
        worker_peak_mb=round(outcome["worker_peak_mb"], 1), warnings=outcome.get("warnings") or None,
    )


def _gone(options: BatchOptions, manifest: Manifest, found: set[str], out: Path) -> list[dict[str, Any]]:
    """Rows of missions in the manifest but no longer in the archive (pruned with ``prune``)."""
    rows = []
    for key in sorted(set(manifest.entries) - found):
        entry = manifest.entries[key]
        status = "vanished"
        if options.prune and ".." not in Path(key).parts and not Path(key).is_absolute():
            target = out / key  # only ever under OUT, whatever the manifest says
            with contextlib.suppress(FileNotFoundError):
                if target.is_symlink() or target.is_file():
                    target.unlink()
                else:
                    shutil.rmtree(target)
            shutil.rmtree(versions_dir(target), ignore_errors=True)
            del manifest.entries[key]
            status = "pruned"
        rows.append(summary.row(mission=key, form=entry.form, status=status,
                                error="the mission is no longer in the archive; outputs "
                                + ("removed" if options.prune else "kept (--prune removes them)")))
    return rows


def run_batch(options: BatchOptions, report: Callable[[dict[str, Any], int], None] = lambda row, total: None,
              ) -> BatchResult:
    """Run a batch; ``report(row, total)`` is called with each mission's row as it is decided
    (``total``: the missions found in the archive).

    Raises
    ------
    PipetopoError
        Bad options (BatchError, ConfigError, EvaluationError), a locked or unusable OUT
        (OutputError): before any mission runs.
    """
    out = check_out(options.out, options.archive)
    executor = _executor(options)
    archive = Path(os.path.abspath(options.archive))
    # Before the lock: a bad ARCHIVE or an OUT inside a mission creates nothing.
    missions = discover(archive, skip=(out,))
    check_missions(out, missions)
    warnings = () if missions else (f"no missions found in {archive}",)
    with BatchLock(out, soft=options.executor == "dask"):
        try:
            manifest = Manifest.load(out)
        except BatchError:
            if not options.force:
                raise
            manifest = Manifest(out / MANIFEST_NAME)  # --force redoes everything: start afresh
        if options.prune:
            check_prune(manifest, archive, missions)
        manifest.archive = str(archive)
        tell = lambda row: report(row, len(missions))  # noqa: E731
        tasks, pending, rows = _plan(options, missions, manifest, out, tell)
        for task, outcome in executor.run(tasks):
            mission, stats, content, digest = pending[task.key]
            rows.append(_outcome_row(mission, outcome, options.bounds))
            manifest.entries[task.key] = Entry(mission.form, stats, content, digest, __version__,
                                               outcome["status"], rows[-1], outcome.get("metrics"))
            manifest.save()
            tell(rows[-1])
        found = {m.key for m in missions}
        gone = _gone(options, manifest, found, out)
        for item in gone:
            tell(item)
        manifest.save()
        rows = sorted(rows, key=lambda r: r["mission"]) + gone
        bad = any(r["status"] == "failed" or r["bounds_missed"] for r in rows)
        code = EXIT_SOME_FAILED if bad else EXIT_OK
        document = summary.write_summary(out, archive, rows, code)
    return BatchResult(rows, document, code, warnings)
