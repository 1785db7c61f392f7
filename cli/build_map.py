"""``pipetopo build-map``: the metrically enhanced topological map of a mission."""

from __future__ import annotations

import logging
from pathlib import Path

import click

from cli.common import build_config, config_options, exit_for_failures, print_json, progress, show_warnings
from pipetopo.pipeline import build_map_mission

logger = logging.getLogger("pipetopo.build_map")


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

    The outputs are published together in one atomic step (OUT is a link to the version
    written); a second run on the same OUT is refused while one runs. Exit code 0 when every
    visit was used, 1 when the map was written but some visits failed (each is named), 2 on
    bad input or an unusable OUT.

    \b
      pipetopo build-map sample_missions/tree6 --out out/tree6
      pipetopo build-map MISSION --out OUT --set identify.method=thesis-ch4 --json
    """
    config = build_config(config_files, overrides)
    built = build_map_mission(
        mission, out_dir, config,
        progress=lambda items, total=None, desc="": progress(items, total=total, desc=desc or "geometry"),
    )
    report, out = built.report, built.out
    if as_json:
        print_json(report)
    else:
        click.echo(f"{report['visits']} visits -> {report['nodes']} nodes, {report['edges']} pipes "
                   f"({report['known']} revisits, {report['unexplored_exits']} unexplored exits); "
                   f"map in {out.root}")
    show_warnings(report["warnings"])
    for note in report["notes"]:
        logger.info(note)
    exit_for_failures(built.failed)
