"""``pipetopo evaluate`` end to end: read the map, layout and truth, evaluate, write the folder.

:func:`evaluate_map` reads and checks every input (one-line errors naming the file), runs
:func:`pipetopo.evaluate.core.evaluate`, renders the pages (:func:`pipetopo.evaluate.pages.render_pages`)
and the GIS files (:func:`pipetopo.evaluate.survey.survey_files`) in memory, and only then writes
them, each atomically, report.json last: a failure leaves no half-written evaluation.
``--fail-under`` / ``--fail-over`` bounds (contract section 5) are checked here too.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipetopo.config import Config
from pipetopo.errors import EvaluationError
from pipetopo.evaluate.core import evaluate
from pipetopo.evaluate.inputs import load_map, load_truth
from pipetopo.io.atomic import dumps_json, write_bytes, write_text
from pipetopo.layout import load_layout

REPORT_JSON = "report.json"


@dataclass(frozen=True)
class Bound:
    """One ``--fail-under`` (``under``) or ``--fail-over`` (``over``) bound on a metric."""

    metric: str
    value: float
    kind: str

    def missed(self, actual: float) -> bool:
        return actual < self.value if self.kind == "under" else actual > self.value


@dataclass(frozen=True)
class EvaluationResult:
    """What one evaluation made: the report, the folder written, the bounds missed (text)."""

    report: dict[str, Any]
    out: Path
    failures: tuple[str, ...]
    files: tuple[str, ...]


def parse_bound(text: str, kind: str) -> Bound:
    """``METRIC=VALUE`` (nested metrics with a dot: ``exit_heading_error_deg.p95=3``)."""
    option = f"--fail-{kind}"
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise EvaluationError(f"{option} {text!r}: expected METRIC=VALUE")
    try:
        number = float(value)
    except ValueError as err:
        raise EvaluationError(f"{option} {text!r}: {value!r} is not a number") from err
    if not math.isfinite(number):
        raise EvaluationError(f"{option} {text!r}: the bound must be finite")
    return Bound(name.strip(), number, kind)


def metric_value(metrics: dict[str, Any], name: str) -> float | None:
    """The metric ``name`` (dotted for nested ones) as a number; bools as 0/1; None when null.

    Raises
    ------
    EvaluationError
        If no such metric exists or it is not a number.
    """
    value: Any = metrics
    for part in name.split("."):
        if not isinstance(value, dict) or part not in value:
            numeric = sorted(k for k, v in metrics.items() if not isinstance(v, dict))
            raise EvaluationError(f"unknown metric {name!r}; metrics: {', '.join(numeric)}, and nested "
                                  "ones such as exit_heading_error_deg.p95")
        value = value[part]
    if value is None:
        return None
    if isinstance(value, (bool, int, float)):
        return float(value)
    raise EvaluationError(f"metric {name!r} is not a number (give one of its parts, e.g. {name}.median)")


def check_bounds(metrics: dict[str, Any], bounds: Sequence[Bound]) -> tuple[str, ...]:
    """The bounds missed, as text; a bound on a null metric is an :class:`EvaluationError`."""
    missed = []
    for bound in bounds:
        actual = metric_value(metrics, bound.metric)
        if actual is None:
            raise EvaluationError(f"--fail-{bound.kind} {bound.metric}: the metric is null for this "
                                  "evaluation (visits_correct and exact need --truth)")
        if bound.missed(actual):
            relation = "below" if bound.kind == "under" else "above"
            missed.append(f"{bound.metric} = {actual:g} is {relation} {bound.value:g}")
    return tuple(missed)


def default_out(map_path: Path) -> Path:
    """``evaluation/`` in the map folder (MAP a folder) or beside the map file."""
    return (map_path if map_path.is_dir() else map_path.parent) / "evaluation"


def _check_writable(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise EvaluationError("the output folder is a file", out)
    existing = out
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not os.access(existing, os.W_OK | os.X_OK):
        raise EvaluationError(f"cannot write here ({existing} is read-only): give --out DIR", out)


def _pages(report: dict[str, Any], doc: dict[str, Any], layout: Any, folder: Path | None,
           crs: str | None) -> dict[str, bytes]:
    """report.md, report.html and the GIS files, in memory (engineer R's renderers)."""
    from pipetopo.evaluate.pages import render_pages
    from pipetopo.evaluate.survey import survey_files

    markdown, html = render_pages(report, doc, layout, folder)
    files = {"report.md": markdown.encode("utf-8"), "report.html": html.encode("utf-8")}
    files.update(survey_files(doc, report, layout, crs))
    return files


def evaluate_map(map_path: str | Path, layout_path: str | Path, config: Config,
                 truth_path: str | Path | None = None, out_dir: str | Path | None = None,
                 crs: str | None = None, entry: str | None = None,
                 bounds: Sequence[Bound] = ()) -> EvaluationResult:
    """Evaluate a map against a surveyed layout and write the evaluation folder.

    Parameters
    ----------
    map_path
        A build-map output folder, its map.json, or a map.graphml.
    layout_path
        layout.yaml or GeoJSON (lon/lat GeoJSON needs ``crs``); zero-length pipes between
        coincident nodes are folded (report ``folded``).
    config
        The effective configuration (its ``evaluate`` section).
    truth_path
        truth.yaml, or None for the survey-only registration.
    out_dir
        The output folder (default :func:`default_out`).
    crs
        The layout's projected CRS (``EPSG:NNNN``): lon/lat layouts are projected into it, and
        the GIS files carry it.
    entry
        Layout node the mission started at (anchors the survey-only registration).
    bounds
        ``--fail-under`` / ``--fail-over`` bounds.

    Raises
    ------
    PipetopoError
        On bad input (MapError, LayoutError, TruthError, EvaluationError); nothing is written then.
    """
    started = time.perf_counter()
    map_path, layout_path = Path(map_path), Path(layout_path)
    out = Path(out_dir) if out_dir is not None else default_out(map_path)
    loaded = load_map(map_path)
    layout = load_layout(layout_path, merge_zero_length=True, crs=crs)
    truth = load_truth(truth_path, layout, len(loaded.doc["visits"])) if truth_path is not None else None
    if not loaded.doc["nodes"]:
        raise EvaluationError("the map has no nodes", loaded.path)
    _check_writable(out)
    report = evaluate(loaded.doc, layout, config.evaluate, truth=truth.visits if truth else None,
                      driven=truth.driven if truth else None, entry=entry)
    report.update({"map": str(map_path), "layout": str(layout_path),
                   "truth": None if truth_path is None else str(truth_path)})
    failures = check_bounds(report["metrics"], bounds)
    start = time.perf_counter()
    files = _pages(report, loaded.doc, layout, loaded.folder, crs)
    report["timings_s"]["pages"] = round(time.perf_counter() - start, 4)
    report["timings_s"]["total"] = round(time.perf_counter() - started, 4)
    for name in sorted(files):
        write_bytes(out / name, files[name])
    write_text(out / REPORT_JSON, dumps_json(report))
    return EvaluationResult(report, out, failures, (*sorted(files), REPORT_JSON))
