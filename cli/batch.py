"""``pipetopo batch``: map (and evaluate) every mission of an archive, incrementally, cron-safe."""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Any

import click
from pipetopo.cli.common import (
    UserPath,
    bound_options,
    config_options,
    parse_bounds,
    print_json,
    quiet,
    reader_gone,
    say,
    show_warnings,
    silence,
)

# Only what --help needs at import (pipetopo.batch's __init__ is one constant): the batch
# machinery (and through it the configuration, numpy, OpenCV) is imported when the command runs.
from pipetopo.batch import EXECUTORS
from pipetopo.batch.names import one_line
from pipetopo.errors import BatchError, OutputError


def _line(row: dict[str, Any]) -> str:
    """One plain line per mission (cron mail stays readable): a line break or other control
    character in a mission's name or error is escaped (``\\n``)."""
    name, status = row["mission"], row["status"]
    if status in ("vanished", "pruned") or (status == "failed" and row["visits"] is None):
        return one_line(f"{status:8} {name}: {row['error']}")
    text = (
        f"{status:8} {name}: {row['visits']} visits -> {row['nodes']} nodes, {row['pipes']} pipes, "
        f"{row['unexplored_exits']} unexplored exits"
    )
    if row["visits_correct"] is not None:
        text += f", visits correct {100 * row['visits_correct']:.1f} %"
    if row.get("warnings"):
        first, more = row["warnings"][0], len(row["warnings"]) - 1
        text += f"; warning: {first}" + (f" (and {more} more in summary.csv)" if more else "")
    if row["error"]:
        text += f"; {row['error']}"
    if row["bounds_missed"]:
        text += f"; bound missed: {'; '.join(row['bounds_missed'])}"
    return one_line(text + (f" ({row['seconds']:.1f} s)" if status == "ok" else ""))


class _Reporter:
    """A progress bar over missions on a terminal; otherwise one line per mission."""

    def __init__(self, as_json: bool):
        self.stream = sys.stderr if as_json else sys.stdout
        self.quiet = quiet()
        self.bar: Any = None
        self.tty = sys.stderr.isatty() and not self.quiet

    def __call__(self, row: dict[str, Any], total: int) -> None:
        try:
            self._show(row, total)
        except OSError as err:  # the reader has gone (| head): that stream silenced, the run goes on
            if not reader_gone(err):
                raise
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except OSError:
                    silence(stream)

    def _show(self, row: dict[str, Any], total: int) -> None:
        from pipetopo.batch.summary import with_failed_visits  # imported by the run already

        if self.tty and self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, desc="missions", unit="mission", file=sys.stderr, dynamic_ncols=True, leave=False
            )
        important = row["status"] == "failed" or bool(row["bounds_missed"]) or with_failed_visits(row)
        if self.bar is not None:
            if important or row["status"] in ("vanished", "pruned"):
                self.bar.write(_line(row), file=sys.stderr)
            if row["status"] not in ("vanished", "pruned"):
                self.bar.update(1)
        elif not self.quiet or important:
            click.echo(_line(row), file=self.stream if not important else sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@click.command("batch")
@click.argument("archive", type=UserPath(BatchError))
@click.option(
    "--out",
    "out_dir",
    type=UserPath(OutputError),
    required=True,
    help="Output tree: OUT/<mission path>/ per mission, manifest.json, summary.csv, summary.json.",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Missions run at once (local executor), each in its own worker process.",
)
@click.option("--force", is_flag=True, help="Redo every mission, changed or not.")
@click.option(
    "--verify", is_flag=True, help="Tell changed inputs by their contents (hashes), not sizes and times."
)
@click.option("--prune", is_flag=True, help="Remove the outputs of missions gone from the archive.")
@click.option(
    "--mission-timeout",
    "timeout_s",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    metavar="SECONDS",
    help="Fail a mission that takes longer (its worker is stopped); the others go on.",
)
@click.option(
    "--worker-memory",
    "memory_mb",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    metavar="MB",
    help="Fail a mission whose worker passes this resident memory (local executor).",
)
@click.option(
    "--executor",
    type=click.Choice(EXECUTORS),
    default="local",
    show_default=True,
    help="local: a process pool on this machine; dask: tasks on a dask.distributed cluster.",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="The Dask scheduler (tcp://host:8786) for --executor dask.",
)
@bound_options
@click.option(
    "--json", "as_json", is_flag=True, help="Print summary.json on stdout (per-mission lines go to stderr)."
)
@config_options
@click.pass_context
def batch_command(
    ctx: click.Context,
    archive: Path,
    out_dir: Path,
    jobs: int,
    force: bool,
    verify: bool,
    prune: bool,
    timeout_s: float | None,
    memory_mb: float | None,
    executor: str,
    scheduler: str | None,
    fail_under: tuple[str, ...],
    fail_over: tuple[str, ...],
    as_json: bool,
    config_files: tuple[str, ...],
    overrides: tuple[str, ...],
) -> None:
    """Map every mission under ARCHIVE into OUT, skipping those unchanged since the last run.

    Missions are found at any depth: folder form, .mcap files, rosbag2 folders. A pipetopo.yaml
    in a folder of the archive configures the missions below it (after --config, before --set).
    A mission with truth.yaml, or under a layout.yaml / layout.geojson, is also evaluated.
    Each mission's outputs are published atomically; a lock on OUT refuses a second run.

    Exit codes: 0 every mission ok or skipped; 1 some failed, were mapped without failed
    visits (named) or missed a --fail-under / --fail-over bound; 2 bad arguments (a bad
    --config or --set included: nothing is run) or OUT in use; 130 / 143 interrupted or
    terminated (the unfinished missions are recorded and rerun next time). See docs/batch.md
    (cron, Dask).

    \b
      pipetopo batch /data/inspections --out /data/maps --jobs 2
      pipetopo batch ARCHIVE --out OUT --fail-under visits_correct=0.95 --json
      pipetopo batch ARCHIVE --out OUT --executor dask --scheduler tcp://head:8786
    """
    from pipetopo.batch.run import BatchInterrupted, BatchOptions, run_batch

    bounds = tuple(parse_bounds(fail_under, fail_over))
    if bounds:  # an unknown metric: exit 2 before any mission
        from pipetopo.evaluate.metrics import METRIC_NAMES
        from pipetopo.evaluate.run import check_bound_names

        check_bound_names(bounds, METRIC_NAMES)
    options = BatchOptions(
        archive,
        out_dir,
        config_files,
        overrides,
        jobs,
        force,
        verify,
        prune,
        timeout_s,
        memory_mb,
        executor,
        scheduler,
        bounds,
    )
    reporter = _Reporter(as_json)
    try:
        result = run_batch(options, reporter)
    except BatchInterrupted as stopped:
        reporter.close()
        _interrupted(stopped, as_json)
        ctx.exit(stopped.exit_code)
    finally:
        reporter.close()
    show_warnings(one_line(w) for w in result.warnings)
    if as_json:
        print_json(result.document, carry_on=True)
    elif not quiet() or result.exit_code != 0:  # -q: after the failures' lines, where to read on
        line = f"{_counts(result.document)}; summary in {Path(result.document['out']) / 'summary.csv'}"
        say(line, err=quiet())
    ctx.exit(result.exit_code)


def _counts(document: dict[str, Any]) -> str:
    from pipetopo.batch.summary import with_failed_visits  # imported by the run already

    text = ", ".join(f"{n} {status}" for status, n in document["counts"].items() if n) or "no missions"
    partial = sum(1 for row in document["missions"] if with_failed_visits(row))
    if partial:
        text += f", {partial} with failed visits"
    missed = sum(1 for row in document["missions"] if row["bounds_missed"])
    if missed:
        text += f", {missed} missed a bound"
    skipped = document["folders_not_searched"]
    return text + (
        f"; {skipped} folder{'s' if skipped > 1 else ''} not searched (warnings above)" if skipped else ""
    )


def _interrupted(stopped: Any, as_json: bool) -> None:
    """What an interrupted run did, on stderr even with -q (summary.json on stdout with --json)."""
    document = stopped.result.document
    show_warnings(one_line(w) for w in stopped.result.warnings)
    what = "terminated" if stopped.exit_code == 128 + signal.SIGTERM else "interrupted"
    out = Path(document["out"])
    say(
        f"error: {what}: {_counts(document)}; the interrupted missions are recorded in "
        f"{stopped.manifest} and run again next time; summary in {out / 'summary.csv'}",
        err=True,
    )
    if as_json:
        print_json(document, carry_on=True)
