"""What a batch worker does with one mission: build-map, evaluate, one published folder.

Runs in a long-lived worker process (a local pool's or a Dask worker's), so the imports are
paid once per worker, not per mission. Every output of a mission (the map, the evaluation and
``batch.json``) is staged together and published in one atomic step by
:func:`pipetopo.pipeline.build_map_mission`, so a killed run leaves each mission with its old
complete outputs or its new ones.
"""

from __future__ import annotations

import html
import json
import os
import resource
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipetopo.batch.manifest import map_digest
from pipetopo.batch.names import utf8_text, utf8_values
from pipetopo.config import Config
from pipetopo.errors import PipetopoError, bug_summary
from pipetopo.io.atomic import write_json, write_text
from pipetopo.io.publish import BATCH_RECORD, publishing_for_batch
from pipetopo.io.workers import THREAD_VARIABLES as THREAD_VARIABLES
from pipetopo.text import markdown_cell

EVALUATION_DIR = "evaluation"


@dataclass(frozen=True)
class Task:
    """One mission to run: where it is, where its outputs go, with what configuration."""

    key: str
    mission: str
    form: str
    out: str
    config: Config
    config_sources: tuple[str, ...]
    truth: str | None
    layout: str | None


def failed_outcome(error: str, seconds: float) -> dict[str, Any]:
    """The outcome of a mission that made no map: its one-line error and the seconds it took."""
    return {"status": "failed", "error": error, "seconds": seconds}


class PublishRefusedError(Exception):
    """A mission's publication was refused: its time limit fired first (:class:`PublishGate`)."""


class PublishGate:
    """Decides, once, between a mission's publication and its time limit (thread-safe).

    The mission thread calls :meth:`enter` right before it publishes; the watcher calls
    :meth:`cancel` when the limit passes. Whichever comes first wins: a cancelled mission never
    publishes, and a mission already publishing is waited for and reported as it ends.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._state = "running"

    def enter(self) -> bool:
        """True: publish now (the limit can no longer cancel); False: cancelled, do not."""
        with self._lock:
            if self._state == "cancelled":
                return False
            self._state = "publishing"
            return True

    def cancel(self) -> bool:
        """True: cancelled (the mission will not publish); False: it is already publishing."""
        with self._lock:
            if self._state == "publishing":
                return False
            self._state = "cancelled"
            return True


def single_thread_environment() -> None:
    """Ask numeric libraries for one thread each (before they are imported in a new process)."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def init_worker() -> None:
    """Once per worker process: import the pipeline and give OpenCV one thread.

    Workers run one mission each, side by side: threads inside a mission would only fight the
    other workers for the same cores.
    """
    import cv2

    import pipetopo.evaluate.run
    import pipetopo.pipeline.run  # noqa: F401

    cv2.setNumThreads(1)


def _evaluate(task: Task, staged: Path) -> dict[str, Any] | None:
    """Evaluate the staged map against the mission's layout (and truth); the metrics."""
    from pipetopo.evaluate.run import evaluate_map

    if task.layout is None:
        return None
    folder = staged / EVALUATION_DIR
    result = evaluate_map(staged, task.layout, task.config, task.truth, folder)
    # The pages name the map by the staging path it was read from (with this worker's pid):
    # name the published folder instead, so the same inputs give the same bytes.
    for name in ("report.json", "report.md", "report.html"):
        path = folder / name
        if path.is_file():
            text = path.read_text(encoding="utf-8")
            write_text(path, text.replace(page_form(str(staged), name), page_form(task.out, name)))
    return result.report["metrics"]


def page_form(path: str, page: str) -> str:
    """``path`` as the evaluation page ``page`` (report.json, .md or .html) writes it: undecodable
    bytes as ``\\xNN`` (:func:`utf8_text`), then that format's escapes (pipetopo.evaluate.pages:
    JSON's, HTML's, :func:`markdown_cell`)."""
    text = utf8_text(path)
    if page.endswith(".json"):
        return json.dumps(text, ensure_ascii=False)[1:-1]
    if page.endswith(".html"):
        return html.escape(text, quote=True)
    return markdown_cell(text)


def peak_mb() -> float:
    """This process's peak resident memory so far, in MB (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_task(task: Task, gate: PublishGate | None = None) -> dict[str, Any]:
    """Run one mission to its published outputs; never raises for the mission's own faults.

    ``gate``: asked right before the outputs are published (the time limit: Dask's thread
    gate, or the local worker's ProcessGate); refused, the staged outputs are removed and
    nothing is published.

    Returns
    -------
    dict
        ``status`` ("ok" or "failed"), ``error`` (one line or None), ``seconds``, and where a
        map was made ``cpu_seconds`` (this process's CPU time on it), ``worker_peak_mb``,
        ``visits``, ``nodes``, ``pipes``, ``unexplored_exits``, ``failed_visits`` (how many)
        and ``failed_visit_errors`` (``{"visit", "error"}`` each, build-map's report's),
        ``metrics`` (the evaluation's, or None where the mission has no layout), ``warnings``
        (build-map's report's: a truncated recording, open bursts, ...), ``published`` (the
        SHA-256 of the map.json it published: :func:`pipetopo.batch.manifest.map_digest`).
    """
    import cv2

    from pipetopo.pipeline import build_map_mission

    cv2.setNumThreads(1)
    started, cpu = time.perf_counter(), time.process_time()
    metrics: dict[str, Any] | None = None
    evaluation_error: str | None = None
    published: str | None = None

    def finish(staged: Any) -> None:
        nonlocal metrics, evaluation_error, published
        try:
            metrics = _evaluate(task, Path(staged.root))
        except PipetopoError as err:  # the map stands; the mission fails with why it was not judged
            evaluation_error = f"the map was made, the evaluation failed: {err}"
        write_json(
            Path(staged.root) / BATCH_RECORD,
            utf8_values(  # paths with an undecodable byte as \xNN: valid UTF-8
                {
                    "mission": task.key,
                    "form": task.form,
                    "config_sources": list(task.config_sources),
                    "truth": task.truth,
                    "layout": task.layout,
                    "evaluation_error": evaluation_error,
                }
            ),
        )
        # What this run publishes, by content: a later run that replaces it (build-map, a copy)
        # is told apart from it whatever happens to the link meanwhile.
        published = map_digest(Path(staged.root))
        if gate is not None and not gate.enter():
            raise PublishRefusedError()

    try:
        with publishing_for_batch():  # its own mission folder: build-map alone is refused there
            built = build_map_mission(task.mission, task.out, task.config, before_publish=finish)
    except PipetopoError as err:
        return failed_outcome(str(err), time.perf_counter() - started)
    except PublishRefusedError:
        return failed_outcome(
            "over --mission-timeout: stopped before publishing", time.perf_counter() - started
        )
    except MemoryError:
        return failed_outcome("out of memory", time.perf_counter() - started)
    except Exception as err:  # a bug, not the mission's fault; the others go on
        last = traceback.extract_tb(err.__traceback__)[-1]
        where = f" at {Path(last.filename).name}:{last.lineno}"
        return failed_outcome(f"internal error: {bug_summary(err)}{where}", time.perf_counter() - started)
    report = built.report
    return {
        "status": "failed" if evaluation_error else "ok",
        "error": evaluation_error,
        "seconds": time.perf_counter() - started,
        "cpu_seconds": time.process_time() - cpu,
        "worker_peak_mb": peak_mb(),
        "visits": report["visits"],
        "nodes": report["nodes"],
        "pipes": report["edges"],
        "unexplored_exits": report["unexplored_exits"],
        "failed_visits": len(report["failed_visits"]),
        "failed_visit_errors": [
            {"visit": item["visit"], "error": item["error"]} for item in report["failed_visits"]
        ],
        "metrics": metrics,
        "warnings": list(report.get("warnings", [])),
        "published": published,
    }
