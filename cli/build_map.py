"""``pipetopo build-map``: the metrically enhanced topological map of a mission."""

from __future__ import annotations

import logging
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import click

from cli.common import build_config, config_options, print_json, progress
from pipetopo import __version__
from pipetopo.config import config_to_dict
from pipetopo.geometry.process import process_visits
from pipetopo.io.atomic import write_json
from pipetopo.io.outputs import OutputFolder
from pipetopo.mapping import graph_io, mission_map, plot
from pipetopo.mission import load_mission

logger = logging.getLogger("pipetopo.build_map")

PACKAGES = ("numpy", "scipy", "networkx", "opencv-python-headless", "matplotlib", "pyyaml")


def versions() -> dict[str, str]:
    """Versions of pipetopo, Python and the libraries that shape its results."""
    found = {"pipetopo": __version__, "python": platform.python_version()}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def summary(result: mission_map.MissionMap, out: OutputFolder, timings: dict[str, float]) -> dict[str, Any]:
    """The --json summary (and the stage report's body)."""
    topomap = result.topomap
    decisions = [v.decision for v in topomap.visits]
    unexplored = sum(1 for n in topomap.nodes for e in n.exits if e.pipe is None)
    return {
        "mission": topomap.mission,
        "out": str(out.root),
        "method": topomap.method,
        "visits": len(topomap.visits),
        "new": decisions.count("new"),
        "known": decisions.count("known"),
        "nodes": len(topomap.nodes),
        "edges": len(topomap.edges),
        "unexplored_exits": unexplored,
        "metric": topomap.metric,
        "hypotheses_max": result.identification.hypotheses_max,
        "warnings": [*result.warnings, *topomap.warnings],
        "notes": list(result.identification.notes),
        "timings_s": {k: round(v, 4) for k, v in timings.items()},
    }


@click.command("build-map")
@click.argument("mission", type=click.Path(path_type=Path))
@click.option("--out", "out_dir", type=click.Path(path_type=Path), required=True,
              help="Output folder: map.json, map.graphml, map.geojson, map.png, panoramas/, run.json.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary.")
@config_options
def build_map_command(mission: Path, out_dir: Path, as_json: bool, config_files: tuple[str, ...],
                      overrides: tuple[str, ...]) -> None:
    """Build the topological map of MISSION: every visit identified as a new or known junction.

    Stitches each visit's panorama and finds its exits (resuming where an earlier run left
    records with the same configuration), identifies every visit from its exits, IMU heading,
    odometry and appearance (`identify.method`: fused, thesis-ch3, thesis-ch4), and writes the
    map: junctions with their exits, pipes with lengths, positions in metres of the mission frame.

    \b
      pipetopo build-map sample_missions/tree6 --out out/tree6
      pipetopo build-map MISSION --out OUT --set identify.method=thesis-ch4 --json
    """
    config = build_config(config_files, overrides)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    loaded = load_mission(mission, config.mission)
    timings["load"] = time.perf_counter() - start
    out = OutputFolder(out_dir)

    start = time.perf_counter()
    geometries = process_visits(
        loaded, config, out,
        progress=lambda items, total=None, desc="": progress(items, total=total, desc=desc or "geometry"),
    )
    timings["geometry"] = time.perf_counter() - start
    panoramas = [getattr(g, "panorama", None) for g in geometries]
    exits = [getattr(g, "exits", None) for g in geometries]

    result = mission_map.run(loaded, panoramas, exits, config)
    timings.update(result.timings_s)

    start = time.perf_counter()
    png = plot.render_png(result.topomap, config.map)
    timings["plot"] = time.perf_counter() - start
    plain_config = config_to_dict(config)
    start = time.perf_counter()
    graph_io.write_map(out, result.topomap, plain_config, png)
    timings["write"] = time.perf_counter() - start
    report = summary(result, out, timings)
    write_json(out.stage_report("build_map"), report)
    write_json(out.run_record, {
        "command": "build-map",
        "mission": str(mission),
        "versions": versions(),
        "config": plain_config,
        "timings_s": report["timings_s"],
    })
    if as_json:
        print_json(report)
    else:
        click.echo(f"{report['visits']} visits -> {report['nodes']} nodes, {report['edges']} pipes "
                   f"({report['known']} revisits, {report['unexplored_exits']} unexplored exits); "
                   f"map in {out.root}")
        for warning in report["warnings"]:
            click.echo(f"warning: {warning}", err=True)
    for note in report["notes"]:
        logger.info(note)
