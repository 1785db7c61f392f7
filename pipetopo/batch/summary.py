"""A batch's summary: one row per mission, as ``summary.csv`` and ``summary.json`` in OUT.

Columns (docs/batch.md): mission, form, status (ok / skipped / failed; interrupted when the run
was stopped before the mission finished; vanished / pruned for a mission gone from the archive),
visits, nodes, pipes, unexplored_exits, failed_visits, the key evaluation metrics where the
mission was evaluated (visits_correct, exact, node_recall, edge_recall, exit_count_accuracy,
exit_heading_error_p95_deg, length_error_median_pct, position_rmse_m, coverage), bounds_missed,
seconds, cpu_seconds, worker_peak_mb (the worker process's peak resident memory after the
mission), warnings (build-map's, as in its report), error. Empty
cells (null in JSON) where a value does not apply.
"""

from __future__ import annotations

import csv
import io
from collections import Counter
from pathlib import Path
from typing import Any

from pipetopo.batch.names import utf8_values
from pipetopo.errors import OutputError
from pipetopo.io.atomic import write_json, write_text

SUMMARY_FORMAT = "pipetopo.batch-summary/1"
CSV_NAME, JSON_NAME = "summary.csv", "summary.json"
STATUSES = ("ok", "skipped", "failed", "interrupted", "vanished", "pruned")
# summary column -> path under report.json's metrics
METRIC_COLUMNS = {
    "visits_correct": "visits_correct",
    "exact": "exact",
    "node_recall": "node_recall",
    "edge_recall": "edge_recall",
    "exit_count_accuracy": "exit_count_accuracy",
    "exit_heading_error_p95_deg": "exit_heading_error_deg.p95",
    "length_error_median_pct": "length_error_pct.median",
    "position_rmse_m": "position_rmse_m",
    "coverage": "coverage",
}
COLUMNS = (
    "mission",
    "form",
    "status",
    "visits",
    "nodes",
    "pipes",
    "unexplored_exits",
    "failed_visits",
    *METRIC_COLUMNS,
    "bounds_missed",
    "seconds",
    "cpu_seconds",
    "worker_peak_mb",
    "warnings",
    "error",
)


def metric_cells(metrics: dict[str, Any] | None) -> dict[str, Any]:
    """The summary's metric columns of an evaluation's ``metrics`` (all None without one)."""
    if not metrics:
        return dict.fromkeys(METRIC_COLUMNS)
    from pipetopo.evaluate.run import metric_lookup  # only once a mission was evaluated

    return {column: metric_lookup(metrics, path) for column, path in METRIC_COLUMNS.items()}


def row(**values: Any) -> dict[str, Any]:
    """A summary row with every column, in column order (missing ones None); its text valid
    UTF-8 (a path with an undecodable byte in an error names it as ``\\xNN``)."""
    unknown = set(values) - set(COLUMNS)
    if unknown:
        raise ValueError(f"not summary columns: {sorted(unknown)}")
    return {column: utf8_values(values.get(column)) for column in COLUMNS}


def failed_visits_text(failures: list[dict[str, str]]) -> str | None:
    """One line naming each visit whose geometry failed and why (build-map's exit 1), or None.

    ``failures``: build-map's report ``failed_visits`` (``{"visit", "error"}`` each); an
    error that starts with its visit's name is not made to say it twice."""
    if not failures:
        return None
    parts = []
    for item in failures:
        visit, error = str(item.get("visit")), str(item.get("error"))
        parts.append(f"{visit}: {error.removeprefix(f'visit {visit}: ')}")
    return f"{_made_without(len(parts))}: {'; '.join(parts)}"


def _made_without(count: int) -> str:
    return f"{count} visit{'s' if count != 1 else ''} failed, the map was made without them"


def skipped_error(row: dict[str, Any], target: Path) -> str | None:
    """A skipped mission's error (``row``: its last run's, ``target``: its OUT/<key>): none, or
    the visits its current map was made without, as that run named them (one recorded before
    they were named says where they are)."""
    if not row.get("failed_visits"):
        return None
    if row.get("error"):
        return str(row["error"])
    return f"{_made_without(row['failed_visits'])}: named in {target / 'reports' / 'build_map.json'}"


def with_failed_visits(row: dict[str, Any]) -> bool:
    """Whether a mission's map (made now or skipped as current) was made without failed visits:
    as build-map's exit 1, it makes the run's exit code 1."""
    return row.get("status") in ("ok", "skipped") and bool(row.get("failed_visits"))


def counts(rows: list[dict[str, Any]]) -> dict[str, int]:
    """Missions per status, every status listed."""
    found = Counter(r["status"] for r in rows)
    return {status: found.get(status, 0) for status in STATUSES}


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "; ".join(str(v) for v in value)
    return str(value)


def csv_text(rows: list[dict[str, Any]]) -> str:
    """The rows as CSV (header first, one line per mission)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    for item in rows:
        writer.writerow([_cell(item[c]) for c in COLUMNS])
    return buffer.getvalue()


def write_summary(
    out: Path,
    archive: Path,
    rows: list[dict[str, Any]],
    exit_code: int,
    skipped_folders: tuple[str, ...] = (),
    warnings: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Write summary.csv and summary.json (each atomically); return the JSON document
    (OutputError naming the file that cannot be written).

    ``skipped_folders``: the archive's folders not searched (a symbolic link, an unreadable
    folder), one line each: counted in ``folders_not_searched`` and listed, with the run's
    other ``warnings``, in ``warnings``.
    """
    document = utf8_values(
        {
            "format": SUMMARY_FORMAT,
            "archive": str(archive),
            "out": str(out),
            "exit_code": exit_code,
            "counts": counts(rows),
            "folders_not_searched": len(skipped_folders),
            "warnings": [*skipped_folders, *warnings],
            "missions": rows,
        }
    )
    for name, write, data in ((CSV_NAME, write_text, csv_text(rows)), (JSON_NAME, write_json, document)):
        try:
            write(out / name, data)
        except OSError as err:  # a full disk: that file named (the old one is left as it was)
            raise OutputError(f"cannot write: {err.strerror or err}", out / name) from err
    return document
