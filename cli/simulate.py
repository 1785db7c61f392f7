"""``pipetopo simulate``: a realistic simulated mission over a surveyed or random layout."""

from __future__ import annotations

import time
from pathlib import Path

import click
from pipetopo.cli.common import (
    UserPath,
    build_config,
    config_options,
    crs_option,
    print_json,
    progress,
    result_line,
)

from pipetopo.errors import LayoutError, OutputError


@click.command("simulate")
@click.argument("layout", required=False, type=UserPath(LayoutError))
@click.option(
    "--out",
    "out",
    required=True,
    type=UserPath(OutputError),
    help="The mission folder to write (with truth.yaml and layout.yaml inside).",
)
@click.option(
    "--random-layout",
    "use_random",
    is_flag=True,
    help="Generate a random planar layout instead of reading LAYOUT.",
)
@click.option(
    "--junctions",
    type=click.IntRange(min=2),
    default=8,
    show_default=True,
    help="--random-layout: number of nodes.",
)
@click.option(
    "--loops",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="--random-layout: number of independent loops.",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0),  # numpy's SeedSequence takes no negative seed
    default=0,
    show_default=True,
    help="Seed of the layout (with --random-layout) and of every simulated error.",
)
@click.option(
    "--start",
    metavar="NODE",
    default=None,
    help="Node the mission starts and ends at (default: the layout's entry, else its first node).",
)
@click.option(
    "--merge-zero-length",
    is_flag=True,
    help="Fold zero-length pipes between coincident nodes (EPANET pumps, valves) into one node.",
)
@click.option(
    "--format",
    "form",
    type=click.Choice(("folder", "mcap", "rosbag2")),
    default="folder",
    show_default=True,
    help="Mission form written: the folder form, a folder holding mission.mcap, "
    "or a rosbag2 folder (docs/mcap.md).",
)
@crs_option
@click.option(
    "--overwrite",
    is_flag=True,
    help="Replace --out if it exists and is a mission (not a folder holding LAYOUT).",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary.")
@config_options
def simulate_command(
    layout: Path | None,
    out: Path,
    use_random: bool,
    junctions: int,
    loops: int,
    seed: int,
    start: str | None,
    merge_zero_length: bool,
    form: str,
    crs: str | None,
    overwrite: bool,
    as_json: bool,
    config_files: tuple[str, ...],
    overrides: tuple[str, ...],
) -> None:
    """Simulate a robot exploring LAYOUT (layout.yaml or GeoJSON; lon/lat GeoJSON needs --crs) and
    write the mission to --out.

    The robot explores by the configured route rule, stops at every junction, turns its camera
    through 360° and logs IMU, odometry and ranges with the configured errors (see the
    `simulate:` section of `pipetopo config show`, presets sim-easy, sim-realistic, sim-hard).
    The mission is deterministic for a seed.

    \b
      pipetopo simulate layout.yaml --out mission --config sim-realistic
      pipetopo simulate --random-layout --junctions 20 --loops 3 --seed 7 --out mission
      pipetopo simulate survey.geojson --crs EPSG:27700 --out mission
    """
    from pipetopo.layout import load_layout
    from pipetopo.simulate.layouts import random_layout
    from pipetopo.simulate.run import simulate
    from pipetopo.simulate.write import write_mission_as

    config = build_config(config_files, overrides)
    if use_random == (layout is not None):
        raise click.UsageError("give either LAYOUT or --random-layout")
    if use_random and crs is not None:
        raise click.UsageError("--crs reads a lon/lat GeoJSON LAYOUT; a random layout has none")
    started = time.perf_counter()
    if use_random:
        shape = config.simulate.random_layout
        try:
            network = random_layout(
                junctions,
                loops,
                seed,
                pipe_length_m=tuple(shape.pipe_length_m),  # type: ignore[arg-type]
                diameter_m=shape.diameter_m,
                min_angle_deg=shape.min_angle_deg,
                clearance_m=shape.clearance_m,
            )
        except ValueError as err:
            raise LayoutError(str(err)) from err
    else:
        network = load_layout(layout, merge_zero_length=merge_zero_length, crs=crs)  # type: ignore[arg-type]
    mission = simulate(network, config, seed, start=start)
    summary = write_mission_as(
        mission,
        out,
        form,
        overwrite=overwrite,
        progress=progress,
        mission_config=config.mission,
        source=layout,
    )
    seconds = time.perf_counter() - started
    report = {
        "mission": mission.name,  # mission.yaml's name, as build-map, inspect and convert give it
        "root": str(summary.root),
        "layout": network.name,
        "nodes": len(network.nodes),
        "pipes": len(network.pipes),
        "loops": network.independent_loops,
        "route_rule": mission.route.rule,
        "visits": summary.visits,
        "images": summary.images,
        "bytes": summary.bytes,
        "seed": seed,
        "seconds": round(seconds, 3),
        "seconds_per_visit": round(seconds / max(summary.visits, 1), 4),
    }
    if as_json:
        print_json(report)
    else:
        result_line(
            f"{summary.root}: {summary.visits} visits of {len(network.nodes)} nodes, "
            f"{summary.images} images, {summary.bytes / 1e6:.1f} MB in {seconds:.1f} s"
        )
