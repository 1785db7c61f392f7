"""``pipetopo build-map``: the metrically enhanced topological map of a mission."""

from __future__ import annotations

import atexit
import contextlib
import gc
import json
import logging
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import click
from pipetopo.cli.common import (
    DEFAULT_OUT_ROOT,
    UserPath,
    build_config,
    config_options,
    exit_for_failures,
    print_json,
    progress,
    require_mission,
    result_line,
    show_warnings,
)

from pipetopo.errors import MissionError, OutputError

logger = logging.getLogger(__name__)


def default_out(mission: Path, cwd: Path | None = None) -> Path:
    """``./pipetopo-out/<mission folder's name>/``, refused where it would fall inside the mission.

    ``mission`` may name a file (an .mcap); its stem is used then. Raises :class:`OutputError`
    when the working directory is the mission (or inside it), so the default would write into it.
    """
    cwd = Path(os.path.abspath(cwd or Path.cwd()))
    source = Path(os.path.abspath(mission))
    name = source.stem if source.is_file() else source.name
    out = cwd / DEFAULT_OUT_ROOT / name
    root = source if source.is_dir() else source.parent
    if out == root or root in out.parents:
        raise OutputError(
            f"the default output folder ./{DEFAULT_OUT_ROOT}/{name} would lie inside the "
            f"mission {root} (the working directory is the mission); give --out OUT "
            "outside it",
            out,
        )
    return out


def visit_folders(mission: Path) -> int:
    """The visit folders of a folder mission (``junctions/*/``), 0 for another form or none.

    Counted before anything is loaded, to start the workers a mission that long pays for; the
    loaded mission has the last word (a run uses fewer workers than started, never more).
    """
    try:
        with os.scandir(mission / "junctions") as entries:
            return sum(entry.is_dir() for entry in entries)
    except OSError:
        return 0


def bar(items: Iterable[Any], total: int | None = None, desc: str = "") -> Iterable[Any]:
    """The visits' progress bar."""
    return progress(items, total=total, desc=desc or "geometry")


def stitch_warnings(out: Path) -> dict[str, list[str]]:
    """The stitch warnings of every visit, read from the published ``visits/*.stitch.json``."""
    found: dict[str, list[str]] = {}
    for record in sorted((out / "visits").glob("*.stitch.json")):
        try:
            data = json.loads(record.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError):  # damaged: its warnings are not told
            continue
        if data.get("warnings"):
            found[str(data.get("visit", record.name.split(".")[0]))] = list(data["warnings"])
    return found


@click.command("build-map")
@click.argument("mission", type=UserPath(MissionError))
@click.option(
    "--out",
    "out_dir",
    type=UserPath(OutputError),
    default=None,
    help=f"Output folder [default: ./{DEFAULT_OUT_ROOT}/<mission folder's name>/]: map.json, "
    "map.graphml, map.geojson, map.png, map.svg, panoramas/, run.json.",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary.")
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Processes computing the visits' geometry [default: the cores available less those the "
    "1-minute load average says are busy, at least 1]; the outputs are the same for every value.",
)
@config_options
def build_map_command(
    mission: Path,
    out_dir: Path | None,
    as_json: bool,
    jobs: int | None,
    config_files: tuple[str, ...],
    overrides: tuple[str, ...],
) -> None:
    """Build the topological map of MISSION: every visit identified as a new or known junction.

    Stitches each visit's panorama and finds its exits (resuming where an earlier run left
    records with the same configuration), identifies every visit from its exits, IMU heading,
    odometry and appearance (`identify.method`: fused, thesis-ch3, thesis-ch4), and writes the
    map: junctions with their exits, pipes with lengths, positions in metres of the mission frame.

    Without --out the map goes to ./pipetopo-out/<mission folder's name>/ (refused when the
    working directory is the mission itself). The outputs are published together in one atomic
    step (OUT is a link to the version written); a second run on the same OUT is refused while
    one runs. Stitch warnings are counted at the end (-v lists each). Exit code 0 when every
    visit was used, 1 when the map was written but some visits failed (each is named), 2 on
    bad input or an unusable OUT.

    \b
      pipetopo build-map sample_missions/tree6
      pipetopo build-map MISSION --out OUT --set identify.method=thesis-ch4 --json
    """
    from pipetopo.io import workers as process

    # Before numpy loads here or in a worker (spawned with this environment): OpenBLAS on one
    # thread; and freed memory kept for the next visit's arrays (docs/speed.md, seventh pass).
    # Both only in a process that has not loaded numpy: not in a test's or a program's.
    threads_set = process.single_threaded_libraries()
    process.keep_heap()
    # At the interpreter's exit, nothing left is collected: its final collections would walk
    # every object of the imports (0.4 to 1.1 s -> 0.1 s at load 6; docs/speed.md, sixth pass).
    # So no __del__ in a reference cycle runs then: every output is closed explicitly before.
    atexit.unregister(gc.freeze)
    atexit.register(gc.freeze)
    jobs = jobs or process.default_jobs()
    workers = process.processes(jobs, visit_folders(mission)) - 1
    # Started first: their start-up (imports) overlaps this process's own and the loading.
    start = process.WorkerPool(workers, process.PIPELINE_SETUP, ("build-map",)) if workers else None
    try:
        with start or contextlib.nullcontext() as pool:
            from pipetopo.pipeline import build_map_mission

            config = build_config(config_files, overrides)
            if out_dir is None:
                require_mission(mission)  # not found: said so, not that the default is inside it
                out_dir = default_out(mission)
            built = build_map_mission(
                mission,
                out_dir,
                config,
                progress=bar,
                jobs=jobs,
                pool=pool,
            )
    finally:
        if threads_set:  # read as numpy loaded and by the workers: not left for a caller's process
            process.forget_single_threaded()
    from pipetopo.pipeline import summarise_stitch

    report, out = built.report, built.out
    if as_json:
        print_json(report, carry_on=True)
    else:
        result_line(
            f"{report['visits']} visits -> {report['nodes']} nodes, {report['edges']} pipes "
            f"({report['known']} revisits, {report['unexplored_exits']} unexplored exits); "
            f"map in {out.root}"
        )
    found = stitch_warnings(Path(out.root))
    for visit, warnings in found.items():
        for warning in warnings:
            logger.info("visit %s: stitch: %s", visit, warning)
    line = summarise_stitch(found)
    show_warnings([*report["warnings"], *([line] if line else [])])
    for note in report["notes"]:
        logger.info(note)
    exit_for_failures(built.failed)
