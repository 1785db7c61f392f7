"""A mission folder in, the map (or the panoramas and exits) and its records written out.

The stages stay pure (``geometry``, ``mapping``); this module strings them together with the
mission reader and the output folder, for ``pipetopo build-map``, ``stitch`` and ``exits``,
the benchmarks and batch runs alike.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import logging
import platform
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import pipetopo
from pipetopo.config import Config, config_to_dict
from pipetopo.geometry.align import NO_MATCH
from pipetopo.io.atomic import write_json
from pipetopo.io.outputs import OutputFolder
from pipetopo.io.publish import Publisher
from pipetopo.io.workers import WorkerPool, trim_heap
from pipetopo.mapping import mission_map
from pipetopo.mapping.descriptor_store import DescriptorStore
from pipetopo.mission import load_mission
from pipetopo.mission.model import Mission
from pipetopo.pipeline.geometry_stage import process_visits
from pipetopo.pipeline.records import VisitGeometry
from pipetopo.pipeline.resume import RecordCache
from pipetopo.text import utf8_text

Progress = Callable[..., Iterable[Any]]
logger = logging.getLogger(__name__)

TAIL_MODULES = ("pipetopo.mapping.plot", "pipetopo.mapping.build_map", "pipetopo.mapping.graph_io")
NO_PROFILE = np.zeros(0, np.float32)
PACKAGES = ("numpy", "scipy", "networkx", "opencv-python-headless", "matplotlib", "pyyaml")


def versions() -> dict[str, str]:
    """Versions of pipetopo, Python and the libraries that shape its results."""
    return dict(_versions())


@functools.cache
def _versions() -> dict[str, str]:
    # Read once per process: build-map reads them while it waits for its workers (_import_tail).
    from importlib import metadata

    found = {"pipetopo": pipetopo.__version__, "python": platform.python_version()}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def summary(
    result: mission_map.MissionMap,
    published: Path,
    timings: dict[str, float],
    failed: list[dict[str, str]],
    mission_warnings: Iterable[str],
) -> dict[str, Any]:
    """The --json summary (and the stage report's body)."""
    topomap = result.topomap
    decisions = [v.decision for v in topomap.visits]
    unexplored = sum(1 for n in topomap.nodes for e in n.exits if e.pipe is None)
    return {
        "mission": topomap.mission,
        "out": utf8_text(str(published)),
        "method": topomap.method,
        "visits": len(topomap.visits),
        "new": decisions.count("new"),
        "known": decisions.count("known"),
        "nodes": len(topomap.nodes),
        "edges": len(topomap.edges),
        "unexplored_exits": unexplored,
        # Visits whose burst does not close the circle (used with stitch.open_burst_weight).
        "open_bursts": [v.visit for v in topomap.visits if not v.closes_circle],
        "metric": topomap.metric,
        "hypotheses_max": result.identification.hypotheses_max,
        "failed_visits": failed,
        "warnings": list(dict.fromkeys([*mission_warnings, *result.warnings, *topomap.warnings])),
        "notes": list(result.identification.notes),
        "timings_s": {k: round(v, 4) for k, v in timings.items()},
    }


@dataclass(frozen=True)
class BuildResult:
    """What one build-map run made.

    Attributes
    ----------
    result
        The mapping stage's result (the map, the identification, the observations).
    out
        The published output folder (``OUT``, a link to the version written).
    report
        The summary written to ``reports/build_map.json`` (also ``--json``'s output).
    """

    result: mission_map.MissionMap
    out: OutputFolder
    report: dict[str, Any]

    @property
    def failed(self) -> list[dict[str, str]]:
        """The visits whose geometry failed: ``{"visit", "error"}`` each."""
        return list(self.report["failed_visits"])


def failures(geometries: Iterable[VisitGeometry]) -> list[dict[str, str]]:
    """``{"visit", "error"}`` of every visit a geometry stage failed on."""
    return [{"visit": g.visit, "error": str(g.error)} for g in geometries if g.error]


def open_bursts(geometries: Iterable[VisitGeometry]) -> list[str]:
    """A warning per visit whose burst does not close the circle (used, with a lower weight)."""
    found = []
    for g in geometries:
        panorama = g.panorama if g.kept is None else g.kept
        if panorama is not None and not getattr(panorama, "closes_circle", True):
            found.append(
                f"visit {g.visit}: the burst does not close the circle; used with weight "
                f"{getattr(panorama, 'weight', 1.0):g}"
            )
    return found


def summarise_stitch(found: dict[str, list[str]]) -> str | None:
    """One line counting the stitch warnings (unreliable matches, loop residuals), or None.

    ``found`` maps each visit with warnings to them (:func:`stitch_warnings`).
    """
    if not found:
        return None
    every = [w for warnings in found.values() for w in warnings]
    matches = sum(NO_MATCH in w for w in every)
    residuals = sum(w.startswith("loop residual") for w in every)
    other = len(every) - matches - residuals
    parts = [f"{matches} unreliable match{'es' * (matches != 1)}"] if matches else []
    parts += [f"{residuals} loop residual{'s' * (residuals != 1)} over the limit"] if residuals else []
    parts += [f"{other} other"] if other else []
    return f"stitch: {len(found)} of the visits have warnings ({', '.join(parts)}); -v lists them"


@dataclass(frozen=True)
class GeometryResult:
    """What one stitch or exits run made: the per-visit results, the mission's warnings."""

    visits: list[VisitGeometry]
    warnings: tuple[str, ...]
    out: OutputFolder | None

    @property
    def stitch_warnings(self) -> dict[str, list[str]]:
        """Each visit with stitch warnings, mapped to them (in visit order)."""
        return {
            r.visit: list(r.panorama.warnings)
            for r in self.visits
            if r.panorama is not None and r.panorama.warnings
        }

    @property
    def failed(self) -> list[dict[str, str]]:
        """The visits whose geometry failed: ``{"visit", "error"}`` each."""
        return failures(self.visits)

    def all_warnings(self) -> list[str]:
        """The mission's warnings, then one line counting the stitch warnings (if any)."""
        line = summarise_stitch(self.stitch_warnings)
        return [*self.warnings, *([line] if line else [])]


def geometry_mission(
    mission_path: str | Path,
    out_dir: str | Path | None,
    config: Config,
    stages: tuple[str, ...],
    progress: Progress | None = None,
    jobs: int = 1,
) -> GeometryResult:
    """Run the geometry stages over a mission, publishing panoramas and records in ``out_dir``.

    Without ``out_dir`` everything is computed in memory and nothing is written. ``jobs``
    worker processes compute the visits (1: this process); the results do not depend on it.

    Raises
    ------
    MissionError, OutputError
        On bad input or an unusable output folder (checked before any work).
    """
    loaded = load_mission(mission_path, config.mission)
    if out_dir is None:
        visits = process_visits(loaded, config, None, progress, stages, jobs=jobs)
        return _geometry_result(visits, loaded.warnings, None)
    publisher = Publisher(out_dir, mission_path)
    with publisher.run() as run:
        staged = OutputFolder(run.staging)
        visits = process_visits(
            loaded, config, staged, progress, stages, cache=RecordCache(run.cache), jobs=jobs
        )
        run.publish()
    return _geometry_result(visits, loaded.warnings, OutputFolder(publisher.out))


def _geometry_result(
    visits: list[VisitGeometry], mission_warnings: Iterable[str], out: OutputFolder | None
) -> GeometryResult:
    made = GeometryResult(visits, (*mission_warnings, *open_bursts(visits)), out)
    # Each stitch warning at INFO (-v); all_warnings() counts them in one line.
    for visit, warnings in made.stitch_warnings.items():
        for warning in warnings:
            logger.info("visit %s: stitch: %s", visit, warning)
    return made


def _stored(appearance: mission_map.VisitAppearance, store: DescriptorStore) -> mission_map.VisitAppearance:
    """The visit's appearance with its descriptor moved to ``store``."""
    if appearance.descriptor is None:
        return appearance
    return dataclasses.replace(appearance, descriptor=store.add(appearance.descriptor))


def build_map_mission(
    mission_path: str | Path,
    out_dir: str | Path,
    config: Config,
    progress: Progress | None = None,
    before_publish: Callable[[OutputFolder], None] | None = None,
    jobs: int = 1,
    pool: WorkerPool | None = None,
) -> BuildResult:
    """Map one mission folder and write every output (resuming per-visit geometry records).

    Parameters
    ----------
    mission_path
        The mission folder (contract section 1a).
    out_dir
        The output folder: map.json, map.graphml, map.geojson, map.png, panoramas/, visits/,
        reports/, run.json; published as one atomic step (``pipetopo.io.publish``), with the
        per-visit records kept in its cache for the next run.
    config
        The effective configuration.
    progress
        Wraps the per-visit loop (a progress bar), or None.
    before_publish
        Called with the staged folder once every output is written, before the one publish
        step, so callers (batch's evaluation) add files that appear together with the map.
    jobs
        Worker processes for the visits' geometry (1: this process). A run option: every
        output is byte-identical for every value, and it is not recorded in map.json.
    pool
        Workers the caller started already (``workers.PIPELINE_SETUP`` for build-map;
        the command starts them before its imports), used for the geometry in place of ``jobs - 1`` new ones.
        The caller shuts them down.

    Returns
    -------
    BuildResult

    Raises
    ------
    MissionError
        If the mission cannot be read; nothing is written then.
    OutputError
        If ``out_dir`` cannot be used (checked before any work), is locked by another run, or
        a write fails (the previous outputs are then left as they were).
    """
    timings: dict[str, float] = {}
    start = time.perf_counter()
    loaded = load_mission(mission_path, config.mission)
    timings["load"] = time.perf_counter() - start
    publisher = Publisher(out_dir, mission_path)
    with publisher.run() as run:
        return _build(
            loaded, mission_path, config, publisher, run, progress, before_publish, jobs, pool, timings
        )


def _import_tail() -> None:
    """The modules of the map's drawing (matplotlib), building (networkx, scipy.sparse) and
    writing, imported the first time this process waits for a worker (``on_idle``; usually for
    the workers' last visits): not before its first visit, when it could compute (docs/speed.md,
    sixth pass)."""
    for name in TAIL_MODULES:
        importlib.import_module(name)
    versions()


def _build(
    loaded: Mission,
    mission_path: str | Path,
    config: Config,
    publisher: Publisher,
    run: Any,
    progress: Progress | None,
    before_publish: Callable[[OutputFolder], None] | None,
    jobs: int,
    pool: WorkerPool | None,
    timings: dict[str, float],
) -> BuildResult:
    """build_map_mission's work inside the locked run: every output staged, then published."""
    out = OutputFolder(run.staging)
    start = time.perf_counter()
    # Each panorama is reduced to its descriptor at once, kept on disk (an unlinked file beside
    # the outputs, gone when closed): memory stays flat in mission length.
    store = DescriptorStore(run.staging)
    geometries = process_visits(
        loaded,
        config,
        out,
        progress=progress,
        cache=RecordCache(run.cache),
        jobs=jobs,
        pool=pool,
        on_idle=None if all(name in sys.modules for name in TAIL_MODULES) else _import_tail,
        # Described where the visit is computed (its pixels never leave the worker), then
        # stored here in visit order: the same descriptors as describe_visit(p, config, store).
        reduce=functools.partial(mission_map.describe_visit, config=config),
        keep=lambda appearance: _stored(appearance, store),
    )
    timings["geometry"] = time.perf_counter() - start
    failed, bursts = failures(geometries), open_bursts(geometries)
    panoramas = [g.kept for g in geometries]
    # Mapping reads an exit set's exits, not its profile (2 kB a visit; the records have it).
    exits = [
        None if g.exits is None else dataclasses.replace(g.exits, profile=NO_PROFILE) for g in geometries
    ]
    del geometries  # what is left of each visit: its appearance and exits (issue 16)
    # The visits' loop kept freed pages for its next visit (keep_heap): mapping starts without.
    trim_heap()

    result = mission_map.run(loaded, panoramas, exits, config)
    store.close()
    del panoramas, exits
    trim_heap()  # and the drawing without identification's (its spectra: 32 MB)
    timings.update(result.timings_s)

    from pipetopo.mapping import graph_io, plot  # lazily: networkx, matplotlib (docs/speed.md)

    start = time.perf_counter()
    images = plot.render_map(result.topomap, config.map)
    png, svg = images.png, images.svg
    timings["plot"] = time.perf_counter() - start
    plain_config = config_to_dict(config)
    start = time.perf_counter()
    graph_io.write_map(out, result.topomap, plain_config, png, svg)
    timings["write"] = time.perf_counter() - start
    report = summary(result, publisher.out, timings, failed, [*loaded.warnings, *bursts])
    write_json(out.stage_report("build_map"), report)
    write_json(
        out.run_record,
        {
            "command": "build-map",
            "mission": utf8_text(str(mission_path)),
            "versions": versions(),
            "config": plain_config,
            "timings_s": report["timings_s"],
        },
    )
    if before_publish is not None:
        before_publish(out)
    run.publish()
    return BuildResult(result, OutputFolder(publisher.out), report)
