"""``pipetopo stitch``: every visit's 360° panorama."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from pipetopo.cli.common import (
    UserPath,
    build_config,
    config_options,
    exit_for_failures,
    print_json,
    progress,
    quiet,
    show_warnings,
)

from pipetopo.errors import MissionError, OutputError

if TYPE_CHECKING:
    from pipetopo.pipeline import VisitGeometry


def stitch_summary(result: VisitGeometry) -> dict[str, Any]:
    """A visit's stitch, for --json."""
    entry: dict[str, Any] = {
        "visit": result.visit,
        "status": "error" if result.error else "ok",
        "reused": result.reused,
    }
    panorama = result.panorama
    if result.error:
        entry["error"] = result.error
    if panorama is not None:
        entry.update(
            {
                "width": panorama.width,
                "px_per_deg": panorama.px_per_deg,
                "heading_left_deg": panorama.heading_left_deg,
                "loop_residual_deg": panorama.loop_residual_deg,
                "image_yaw_deg": list(panorama.image_yaw_deg),
                "warnings": list(panorama.warnings),
            }
        )
    return entry


@click.command("stitch")
@click.argument("mission", type=UserPath(MissionError))
@click.option(
    "--out",
    "out_dir",
    type=UserPath(OutputError),
    required=True,
    help="Output folder: panoramas/<visit>.png, visits/<visit>.stitch.json, reports/stitch.json.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the per-visit results as JSON.")
@config_options
def stitch_command(
    mission: Path, out_dir: Path, as_json: bool, config_files: tuple[str, ...], overrides: tuple[str, ...]
) -> None:
    """Stitch every visit of MISSION into a 360° panorama (`stitch.method`: cylinder, thesis).

    Visits whose records in --out have the same configuration and inputs are not recomputed;
    the outputs are published together in one atomic step, and a second run on the same --out
    is refused while one runs.
    Exit code 1 when some visits could not be stitched (each is named; the others are written),
    2 on bad input.

    \b
      pipetopo stitch sample_missions/tree6 --out out/tree6
      pipetopo stitch MISSION --out OUT --set stitch.method=thesis
    """
    from pipetopo.io.outputs import OutputFolder
    from pipetopo.pipeline import geometry_mission

    made = geometry_mission(
        mission, out_dir, build_config(config_files, overrides), ("stitch",), progress=progress
    )
    show_warnings(made.all_warnings())
    results = made.visits
    if as_json:
        print_json([stitch_summary(r) for r in results])
    elif not quiet():  # -q: errors only (a failed visit is named on stderr below)
        click.echo(f"{'visit':<12} {'status':<7} {'width':>6} {'residual°':>10}  warnings")
        for r in results:
            if r.panorama is None:
                click.echo(f"{r.visit:<12} {'error':<7} {'-':>6} {'-':>10}  {r.error}")
                continue
            p = r.panorama
            residual = f"{p.loop_residual_deg:.2f}"
            click.echo(f"{r.visit:<12} {'ok':<7} {p.width:>6} {residual:>10}  {len(p.warnings)}")
        click.echo(f"panoramas in {OutputFolder(out_dir).panoramas_dir}")
    exit_for_failures(made.failed)
