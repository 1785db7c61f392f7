"""``pipetopo evaluate`` end to end: read the map, layout and truth, evaluate, write the folder.

:func:`evaluate_map` reads and checks every input (one-line errors naming the file), runs
:func:`pipetopo.evaluate.core.evaluate`, renders the pages (:func:`pipetopo.evaluate.pages.render_pages`)
and the GIS files (:func:`pipetopo.evaluate.survey.survey_files`) in memory, holding OUT's lock
from before the evaluation (a second run on OUT is refused at once), and only then writes them:
staged and published together as build-map's outputs are (:mod:`pipetopo.io.publish`: OUT a
link to a complete version), so a failure (a full disk, a file-size limit) leaves the previous
evaluation whole, never a mix. Inside a staging folder (batch's evaluation of a staged map) the
files are written into it directly, report.json last, and published with it by its run.
``--fail-under`` / ``--fail-over`` bounds (contract section 5) are checked here too.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipetopo.config import Config
from pipetopo.errors import EvaluationError
from pipetopo.evaluate.core import check_entry, evaluate
from pipetopo.evaluate.inputs import LoadedMap, Truth, load_map, load_truth
from pipetopo.evaluate.metrics import METRIC_NAMES
from pipetopo.io.atomic import dumps_json, write_bytes, write_text
from pipetopo.io.publish import Publisher, Run
from pipetopo.io.versions import in_staging, published_out
from pipetopo.layout import Layout, load_layout
from pipetopo.text import utf8_text

REPORT_JSON = "report.json"
# The run's timings, beside the report (as build-map's reports/build_map.json): report.json stays
# byte-identical between runs of the same inputs.
STAGE_REPORT = "reports/evaluate.json"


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
    timings_s: dict[str, float]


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


def metric_lookup(metrics: dict[str, Any], name: str) -> Any:
    """The metric ``name`` (dotted for nested ones) as report.json holds it: a number, a bool,
    a dict of parts, or None when null (also where a nested metric's parent is null).

    Raises
    ------
    EvaluationError
        If no such metric exists.
    """
    value: Any = metrics
    for part in name.split("."):
        if value is None and name in METRIC_NAMES:
            return None  # a nested metric whose parent is null (decisions without truth)
        if not isinstance(value, dict) or part not in value:
            raise EvaluationError(f"unknown metric {name!r}; metrics: {', '.join(metric_names(metrics))}")
        value = value[part]
    return value


def metric_value(metrics: dict[str, Any], name: str) -> float | None:
    """The metric ``name`` (dotted for nested ones) as a number; bools as 0/1; None when null.

    Raises
    ------
    EvaluationError
        If no such metric exists or it is not a number.
    """
    value = metric_lookup(metrics, name)
    if value is None:
        return None
    if isinstance(value, (bool, int, float)):
        return float(value)
    raise EvaluationError(f"metric {name!r} is not a number (give one of its parts, e.g. {name}.median)")


def metric_names(metrics: dict[str, Any]) -> list[str]:
    """Every name a bound may use: the numeric metrics, nested ones dotted (``decisions.new_right``)."""
    names = []
    for key, value in metrics.items():
        if isinstance(value, dict):
            names.extend(f"{key}.{part}" for part, inner in value.items() if not isinstance(inner, dict))
        else:
            names.append(key)
    return sorted(names)


# The metrics that are null without --truth (so a bound on them cannot be judged then).
NEED_TRUTH = ("visits_correct", "exact", "decisions")


def check_bound_names(bounds: Sequence[Bound], names: Sequence[str], truth: bool = True) -> None:
    """Reject bounds naming no metric, and (``truth`` False) bounds on a metric that needs
    --truth, before the (possibly long) evaluation runs."""
    for bound in bounds:
        needs_truth = bound.metric.split(".")[0] in NEED_TRUTH
        if bound.metric not in names and not needs_truth:
            raise EvaluationError(
                f"--fail-{bound.kind} {bound.metric}: unknown metric; metrics: {', '.join(names)}"
            )
        if needs_truth and not truth:
            raise EvaluationError(
                f"--fail-{bound.kind} {bound.metric}: the metric is null for this "
                f"evaluation ({_null_reason(bound.metric)})"
            )


def _null_reason(name: str) -> str:
    if name.split(".")[0] in NEED_TRUTH:
        return "it needs --truth"
    return "this map and layout do not give it: a schematic map, for one, has no positions"


def check_bounds(metrics: dict[str, Any], bounds: Sequence[Bound]) -> tuple[str, ...]:
    """The bounds missed, as text; a bound on a null metric is an :class:`EvaluationError`."""
    missed = []
    for bound in bounds:
        actual = metric_value(metrics, bound.metric)
        if actual is None:
            raise EvaluationError(
                f"--fail-{bound.kind} {bound.metric}: the metric is null for this "
                f"evaluation ({_null_reason(bound.metric)})"
            )
        if bound.missed(actual):
            relation = "below" if bound.kind == "under" else "above"
            missed.append(f"{bound.metric} = {actual:g} is {relation} {bound.value:g}")
    return tuple(missed)


def default_out(map_path: Path) -> Path:
    """Where the evaluation goes without ``--out``: beside a build-map output folder, as
    ``NAME-evaluation`` (its versions are never modified, and the next build-map would drop
    anything put inside one); else ``evaluation/`` in the folder holding the map (MAP a folder,
    or the folder of a map file)."""
    folder = map_path if map_path.is_dir() else map_path.parent
    published = published_out(folder)
    if published is None:
        return folder / "evaluation"
    return published.with_name(f"{published.name}-evaluation")


def _check_writable(out: Path) -> None:
    """Fail before the evaluation when OUT cannot be made: probe where its link and versions go
    (the first existing folder above it) with a real file, root included."""
    if out.exists() and not out.is_dir():
        raise EvaluationError("cannot write here: the output folder is not a folder; give --out DIR", out)
    existing = Path(os.path.abspath(out)).parent
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise EvaluationError(
            f"cannot write here: {existing}, on the way to it, is not a folder; give --out DIR", out
        )
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as err:
        raise EvaluationError(
            f"cannot write here ({existing} is read-only or not a real folder: "
            f"{err.strerror}): give --out DIR",
            out,
        ) from err


def _check_out(out: Path, map_file: Path) -> Publisher:
    """The publisher of OUT, refused (exit 2) where OUT is the map's own folder or holds it, or
    lies in a mission folder (one holding mission.yaml, or a rosbag2 folder's metadata.yaml: a
    recording is read, never written)."""
    real = Path(os.path.realpath(out))
    if _within(Path(os.path.realpath(map_file)), real):
        raise EvaluationError("--out holds the map being evaluated; give another folder", out)
    # A folder mission, a rosbag2 recording (mission.rosbag2.METADATA, whose package is not
    # imported here: evaluate reads no missions).
    marks = ("mission.yaml", "metadata.yaml")
    found = ((p, name) for p in (real, *real.parents) for name in marks if (p / name).is_file())
    mission, mark = next(found, (None, None))
    if mission is not None:
        where = "is" if mission == real else "lies inside"
        raise EvaluationError(
            f"--out {where} the mission folder {mission} (it holds {mark}: a recording is "
            "never written); give a folder outside it",
            out,
        )
    return Publisher(out, kind="evaluation")


def _within(child: Path, parent: Path) -> bool:
    return child == parent or parent in child.parents


def _write(out: Path, files: dict[str, bytes], report: dict[str, Any], stage: dict[str, Any]) -> None:
    """The files, then report.json last (each atomically), into ``out``."""
    for name in sorted(files):
        write_bytes(out / name, files[name])
    write_text(out / STAGE_REPORT, dumps_json(stage))
    write_text(out / REPORT_JSON, dumps_json(report))


@contextlib.contextmanager
def _locked(publisher: Publisher | None) -> Iterator[Run | None]:
    """``publisher``'s locked run on OUT, or no run (OUT inside a caller's staging folder).

    A run that publishes nothing (an error found under the lock, an interrupt) leaves a new OUT
    as it found it: the ``.OUT.pipetopo/`` it created is removed while the lock is still held
    (nothing in it is then another run's), and so are the parent folders it made, if empty.
    """
    if publisher is None:
        yield None
        return
    created = _missing_folders(publisher.home)
    try:
        with publisher.run() as run:
            try:
                yield run
            except BaseException:
                if created and run.published is None:
                    shutil.rmtree(publisher.home, ignore_errors=True)
                raise
    except BaseException:
        for folder in created[1:]:  # the lock released: only empty folders go
            try:
                folder.rmdir()
            except OSError:
                break
        raise


def _missing_folders(path: Path) -> list[Path]:
    """``path`` and those of its parents that do not exist yet, deepest first."""
    missing = []
    for folder in (path, *path.parents):
        if os.path.lexists(folder):
            break
        missing.append(folder)
    return missing


def _write_or_say(
    folder: Path, out: Path, files: dict[str, bytes], report: dict[str, Any], stage: dict[str, Any]
) -> None:
    try:
        _write(folder, files, report, stage)
    except OSError as err:
        raise EvaluationError(
            f"cannot write the evaluation: {err.strerror or err}; the previous evaluation is unchanged",
            out,
        ) from err


def _pages(
    report: dict[str, Any], doc: dict[str, Any], layout: Any, folder: Path | None, crs: str | None
) -> dict[str, bytes]:
    """report.md, report.html and the GIS files, in memory (the renderers of pages.py and survey.py)."""
    from pipetopo.evaluate.pages import render_pages
    from pipetopo.evaluate.survey import survey_files

    markdown, html = render_pages(report, doc, layout, folder)
    files = {"report.md": markdown.encode("utf-8"), "report.html": html.encode("utf-8")}
    files.update(survey_files(doc, report, layout, crs))
    return files


def evaluate_map(
    map_path: str | Path,
    layout_path: str | Path,
    config: Config,
    truth_path: str | Path | None = None,
    out_dir: str | Path | None = None,
    crs: str | None = None,
    entry: str | None = None,
    bounds: Sequence[Bound] = (),
    publish: bool | None = None,
) -> EvaluationResult:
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
    publish
        Publish OUT as one version (True), or write the files into it (False: a caller's
        staging folder); None: publish unless OUT lies inside a staging folder.

    Raises
    ------
    PipetopoError
        On bad input (MapError, LayoutError, TruthError, EvaluationError); nothing is written then.
    """
    started = time.perf_counter()
    map_path, layout_path = Path(map_path), Path(layout_path)
    if out_dir is not None and not str(out_dir).strip():
        raise EvaluationError("--out is empty: give a folder")
    out = Path(out_dir) if out_dir is not None else default_out(map_path)
    loaded = load_map(map_path)
    layout = load_layout(layout_path, merge_zero_length=True, crs=crs)
    if crs is not None:
        from pipetopo.layout_geo import check_crs_fits, projected_crs

        parsed, crs = projected_crs(crs, layout_path)  # "EPSG:NNNN" from here on (GIS files name it)
        check_crs_fits(parsed, crs, [(n.x, n.y) for n in layout.nodes], layout_path)
    if entry is not None:
        check_entry(layout, entry, layout_path)
    truth = load_truth(truth_path, layout, len(loaded.doc["visits"])) if truth_path is not None else None
    check_bound_names(bounds, METRIC_NAMES, truth=truth is not None)
    _check_writable(out)
    if publish is None:
        publish = not in_staging(out)
    publisher = _check_out(out, loaded.path) if publish else None
    sources = {
        "map": utf8_text(str(map_path)),
        "layout": utf8_text(str(layout_path)),
        "truth": None if truth_path is None else utf8_text(str(truth_path)),
    }
    # The lock before the work, as build-map's: a second run on OUT is refused at once, not
    # after its whole evaluation.
    with _locked(publisher) as run:
        report, files, timings, failures = _evaluated(
            loaded, layout, config, truth, crs, entry, sources, bounds
        )
        timings["total"] = round(time.perf_counter() - started, 4)
        stage = {"command": "evaluate", "timings_s": timings}
        _write_or_say(out if run is None else run.staging, out, files, report, stage)
        if run is not None:
            run.publish()
    return EvaluationResult(report, out, failures, (*sorted(files), STAGE_REPORT, REPORT_JSON), timings)


def _evaluated(
    loaded: LoadedMap,
    layout: Layout,
    config: Config,
    truth: Truth | None,
    crs: str | None,
    entry: str | None,
    sources: dict[str, str | None],
    bounds: Sequence[Bound],
) -> tuple[dict[str, Any], dict[str, bytes], dict[str, float], tuple[str, ...]]:
    """The report (naming its ``sources``), the other files in memory, the timings (s) and the
    bounds missed (a bound on a null metric raises before the pages are made)."""
    report = evaluate(
        loaded.doc,
        layout,
        config.evaluate,
        truth=truth.visits if truth else None,
        driven=truth.driven if truth else None,
        entry=entry,
        truth_names=truth.names if truth else None,
    )
    timings = report.pop("timings_s")
    if truth is not None and truth.names_note:
        report["warnings"].append(truth.names_note)
    report.update(sources)
    failures = check_bounds(report["metrics"], bounds)
    start = time.perf_counter()
    files = _pages(report, loaded.doc, layout, loaded.folder, crs)
    timings["pages"] = round(time.perf_counter() - start, 4)
    return report, files, timings, failures
