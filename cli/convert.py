"""``pipetopo convert``: a mission from one form into another (folder, MCAP, rosbag2)."""

from __future__ import annotations

from pathlib import Path

import click
from pipetopo.cli.common import (
    UserPath,
    build_config,
    config_options,
    print_json,
    progress,
    result_line,
    show_warnings,
)

from pipetopo.errors import MissionError, OutputError
from pipetopo.mission.targets import CHUNK_BYTES, TARGETS


@click.command("convert")
@click.argument("mission", type=UserPath(MissionError))
@click.argument("out", type=UserPath(OutputError))
@click.option(
    "--to",
    "target",
    type=click.Choice(TARGETS),
    required=True,
    help="mcap: OUT.mcap, or a folder holding mission.mcap; rosbag2: a folder with metadata.yaml; "
    "folder: mission.yaml + junctions/.",
)
@click.option(
    "--compression",
    type=click.Choice(("zstd", "none")),
    default="zstd",
    show_default=True,
    help="Chunk compression of the MCAP written (zstd with CRCs, as rosbag2's zstd_fast).",
)
@click.option(
    "--chunk-bytes",
    type=click.IntRange(min=4096),
    default=CHUNK_BYTES,
    show_default=True,
    help="Chunk size before compression (bytes).",
)
@click.option(
    "--split-bytes",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="rosbag2: start a new .mcap file past this size (0: one file).",
)
@click.option(
    "--overwrite", is_flag=True, help="Replace OUT if it exists and is a mission (not one holding MISSION)."
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary.")
@config_options
def convert_command(
    mission: Path,
    out: Path,
    target: str,
    compression: str,
    chunk_bytes: int,
    split_bytes: int,
    overwrite: bool,
    as_json: bool,
    config_files: tuple[str, ...],
    overrides: tuple[str, ...],
) -> None:
    """Write MISSION (any form) to OUT in the form --to.

    Images keep their bytes (raw Image messages become PNG files in the folder form), stamps
    are nanoseconds of the capture and log times; truth.yaml and its layout travel along where
    OUT is a folder. A mission a bag cannot hold faithfully (no capture times, visits not more
    than mission.visit_gap_s apart) is refused. See docs/mcap.md.

    \b
      pipetopo convert sample_missions/tree6 out/tree6-bag --to rosbag2
      pipetopo convert out/tree6-bag out/tree6.mcap --to mcap --compression none
    """
    from pipetopo.mission import load_mission
    from pipetopo.mission.convert import convert
    from pipetopo.mission.mcap_write import WriteOptions

    config = build_config(config_files, overrides)
    loaded = load_mission(mission, config.mission)
    done = convert(
        loaded,
        out,
        target,
        config.mission,
        options=WriteOptions(compression, chunk_bytes, split_bytes),
        overwrite=overwrite,
        progress=progress,
    )
    show_warnings(loaded.warnings)  # what the copy lacks (a cut bag's last visit) must be said
    report = {
        "mission": loaded.name,  # mission.yaml's name, as build-map and inspect give it
        "root": str(mission),
        "out": str(done.out),
        "form": done.form,
        "visits": done.visits,
        "images": done.images,
        "bytes": done.bytes,
        "files": len(done.files),
    }
    if as_json:
        print_json(report)
    else:
        result_line(
            f"{done.out} ({done.form}): {done.visits} visits, {done.images} images, "
            f"{done.bytes / 1e6:.1f} MB in {len(done.files)} files"
        )
