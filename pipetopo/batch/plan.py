"""``pipetopo batch``'s plan: which missions run, which are skipped or failed before running.

:func:`plan` decides every mission found (:class:`RunState` holds what is decided, kept whole
when a run is interrupted); :class:`Configs` builds each mission's effective configuration
once per chain of pipetopo.yaml files; :func:`manifest_entry` is what the manifest records.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipetopo import __version__
from pipetopo.batch import summary
from pipetopo.batch.discover import ArchiveMission, confirm_form
from pipetopo.batch.manifest import Entry, Manifest, config_digest, fingerprint
from pipetopo.batch.names import utf8_text, utf8_values
from pipetopo.batch.out_folder import RESERVED_NAMES, reserved_clash
from pipetopo.batch.worker import Task
from pipetopo.config import Config, load_config
from pipetopo.errors import EvaluationError, PipetopoError, bug_summary

if TYPE_CHECKING:
    from pipetopo.batch.run import BatchOptions
    from pipetopo.evaluate.run import Bound


def bound_misses(metrics: dict[str, Any] | None, bounds: tuple[Bound, ...]) -> list[str]:
    """The bounds an evaluated mission missed (a null metric, e.g. without truth, is not judged)."""
    if not metrics or not bounds:
        return []
    from pipetopo.evaluate.run import check_bounds, metric_value  # only with bounds to judge

    missed: list[str] = []
    for bound in bounds:
        try:
            if metric_value(metrics, bound.metric) is not None:
                missed.extend(check_bounds(metrics, [bound]))
        except EvaluationError as err:
            missed.append(err.message)
    return missed


class Configs:
    """Effective configurations, loaded once per distinct chain of pipetopo.yaml files."""

    def __init__(self, options: BatchOptions):
        self.options = options
        # A bad --config / --set / preset: refused now (exit 2), before the lock or any mission.
        config = load_config(list(options.config_files), list(options.overrides))
        self.cache: dict[tuple[Path, ...], tuple[Config, str]] = {(): (config, config_digest(config))}

    def get(self, chain: tuple[Path, ...]) -> tuple[Config, str]:
        if chain not in self.cache:
            config = load_config([*self.options.config_files, *chain], list(self.options.overrides))
            self.cache[chain] = (config, config_digest(config))
        return self.cache[chain]


def failed_row(mission: ArchiveMission, error: str, seconds: float = 0.0) -> dict[str, Any]:
    return summary.row(
        mission=mission.key, form=mission.form, status="failed", error=error, seconds=round(seconds, 3)
    )


def manifest_entry(
    mission: ArchiveMission,
    stats: str,
    content: str | None,
    digest: str,
    status: str,
    row: dict[str, Any],
    metrics: dict[str, Any] | None = None,
    published: str | None = None,
) -> Entry:
    # Text valid UTF-8: an entry the manifest cannot write would stop the whole run.
    return Entry(
        mission.form,
        stats,
        content,
        digest,
        __version__,
        status,
        utf8_values(row),
        utf8_values(metrics),
        utf8_text(published) if published is not None else None,
    )


@dataclass
class RunState:
    """What a run has decided so far (kept whole when it is interrupted at any point)."""

    tasks: list[Task] = field(default_factory=list)
    pending: dict[str, tuple] = field(default_factory=dict)  # key -> (mission, stats, content, digest)
    rows: list[dict[str, Any]] = field(default_factory=list)
    gone: list[dict[str, Any]] = field(default_factory=list)
    done: set[str] = field(default_factory=set)
    notes: list[str] = field(default_factory=list)  # missions not searched (inside a mission)
    replaced: dict[str, str] = field(default_factory=dict)  # key -> why its outputs are redone

    def decided(self) -> set[str]:
        return {r["mission"] for r in self.rows} | set(self.pending)


def plan(
    options: BatchOptions,
    configs: Configs,
    missions: list[ArchiveMission],
    manifest: Manifest,
    out: Path,
    report: Callable[[dict[str, Any]], None],
    state: RunState,
) -> None:
    """Fill ``state``: tasks to run, their manifest data by key, the rows already decided
    (skipped, failed).

    A mission that cannot be run (its form, its truth, a pipetopo.yaml of its subtree) is
    failed and recorded in the manifest with why, so the next run tries it again. One named
    like the batch's own files in OUT (summary.json, ...), or whose key another mission has
    already (a name with an undecodable byte ``\\xNN`` and one spelt so), is failed and not
    recorded (its outputs would replace that file or the other's).
    """
    keys: set[str] = set()
    for mission in missions:
        if mission.key in keys:  # two names alike once undecodable bytes are written as \xNN
            state.rows.append(
                failed_row(
                    mission,
                    f"{utf8_text(str(mission.path))}: its name is written {mission.key} in OUT, the same "
                    "as another mission's (a byte that is not UTF-8 is written \\xNN); rename one",
                )
            )
            report(state.rows[-1])
            continue
        keys.add(mission.key)
        try:
            _plan_one(options, configs, mission, manifest, out, report, state)
        except Exception as err:  # one mission's planning must not end the run: it fails alone
            state.pending.pop(mission.key, None)
            state.tasks = [t for t in state.tasks if t.key != mission.key]
            decided = None
            if state.rows and state.rows[-1]["mission"] == mission.key:  # decided, then failed
                decided = state.rows.pop()["error"]
            why = str(err) if isinstance(err, PipetopoError) else None  # a journal on a full disk
            if why and decided:  # its failure kept: it could not be recorded (no journal line)
                why = f"{decided}; its result cannot be recorded: {why}"
            state.rows.append(failed_row(mission, why or f"internal error planning it: {bug_summary(err)}"))
            report(state.rows[-1])


def _plan_one(
    options: BatchOptions,
    configs: Configs,
    mission: ArchiveMission,
    manifest: Manifest,
    out: Path,
    report: Callable[[dict[str, Any]], None],
    state: RunState,
) -> None:
    """Decide one mission (see :func:`_plan`): a row, or a task and its manifest data."""
    clash = reserved_clash(mission.key)
    if clash is not None:
        state.rows.append(
            failed_row(
                mission,
                f"its name clashes with the batch's own {out / clash}; "
                "rename the mission (pipetopo batch reserves "
                f"{', '.join(sorted(RESERVED_NAMES))} at the top of OUT)",
            )
        )
        report(state.rows[-1])
        return
    stats, content = fingerprint(mission.path, mission.inputs, options.verify)
    try:
        config, digest = configs.get(mission.configs)
    except PipetopoError as err:
        state.rows.append(failed_row(mission, str(err)))
        manifest.record(mission.key, manifest_entry(mission, stats, content, "", "failed", state.rows[-1]))
        report(state.rows[-1])
        return
    entry = manifest.entries.get(mission.key)
    target = out / mission.key
    current = (
        not options.force
        and mission.problem is None
        and entry is not None
        and entry.unchanged(stats, content, digest, __version__)
        and (target / "map.json").is_file()
    )
    why = entry.replaced_why(target, mission.key) if current else None  # an old entry gets its digest here
    if why is not None:
        current = False
        state.replaced[mission.key] = entry.replaced(target, why)
    if current:
        if options.verify:  # remember what was verified: later runs compare these
            entry.fingerprint, entry.content_digest = stats, content
        missed = bound_misses(entry.metrics, options.bounds)
        state.rows.append(
            {
                **summary.row(),
                **entry.row,
                "status": "skipped",
                "seconds": 0.0,
                "cpu_seconds": None,
                "worker_peak_mb": None,
                "error": summary.skipped_error(entry.row, target),
                "bounds_missed": missed or None,
            }
        )
        report(state.rows[-1])
        return
    mission = confirm_form(mission)
    if mission.problem is not None:
        state.rows.append(failed_row(mission, mission.problem))
        manifest.record(
            mission.key, manifest_entry(mission, stats, content, digest, "failed", state.rows[-1])
        )
        report(state.rows[-1])
        return
    if content is None:  # a mission that runs stores its contents' digest: a later --verify compares it
        stats, content = fingerprint(mission.path, mission.inputs, True)
    sources = tuple(str(p) for p in (*options.config_files, *mission.configs))
    state.tasks.append(
        Task(
            mission.key,
            str(mission.path),
            mission.form,
            str(target),
            config,
            sources,
            str(mission.truth) if mission.truth else None,
            str(mission.layout) if mission.layout else None,
        )
    )
    state.pending[mission.key] = (mission, stats, content, digest)
