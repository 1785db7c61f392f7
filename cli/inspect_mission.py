"""``pipetopo inspect``: what a mission holds."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click
from pipetopo.cli.common import UserPath, build_config, config_options, print_json, show_warnings

from pipetopo.errors import MissionError

if TYPE_CHECKING:
    from pipetopo.mission.summary import MissionSummary


def _number(value: float | None, spec: str) -> str:
    """Format a number, or a right-aligned '-' of the same width when it is unknown."""
    width = int(spec.split(".")[0])
    return f"{'-':>{width}}" if value is None else format(value, spec)


def render_table(summary: MissionSummary) -> str:
    """The human-readable report of ``inspect`` (its warnings go to stderr, not here)."""
    camera = summary.camera
    lines = [
        f"mission  {summary.mission}" + (f"  (robot {summary.robot})" if summary.robot else ""),
        f"camera   {camera['width']}x{camera['height']}, hfov {camera['hfov_deg']:.1f}°, "
        f"yaw step {summary.yaw_step_deg:g}°",
        f"form     {summary.form}"
        + (f"  ({len(summary.files)} file{'s' * (len(summary.files) != 1)})" if summary.files else ""),
    ]
    if summary.topics:
        lines += ["", f"{'topic':<28} {'type':<32} {'messages':>8} {'rate Hz':>8}  use"]
        lines += [
            f"{t.topic:<28} {t.type:<32} {t.messages:>8} {t.rate_hz:8.2f}  {t.use or '-'}"
            for t in summary.topics
        ]
    lines += [
        "",
        f"{'visit':<12} {'images':>6} {'size':>9} {'start s':>9} {'dur s':>7} {'heading°':>9} {'dist m':>8}",
    ]
    for visit in summary.visits:
        size = f"{visit.width}x{visit.height}"
        lines.append(
            f"{visit.name:<12} {visit.images:>6} {size:>9} {_number(visit.start_s, '9.2f')} "
            f"{_number(visit.duration_s, '7.2f')} {_number(visit.heading_deg, '9.2f')} "
            f"{_number(visit.distance_m, '8.3f')}"
        )
    lines.append("")
    if summary.logs:
        lines.append(f"{'log':<10} {'variant':<11} {'from s':>9} {'to s':>9} {'samples':>8} {'rate Hz':>8}")
        for log in summary.logs:
            lines.append(
                f"{log.name:<10} {log.source:<11} {log.start_s:9.2f} {log.end_s:9.2f} "
                f"{log.samples:>8} {log.rate_hz:8.1f}"
            )
    else:
        lines.append("no logs")
    return "\n".join(lines)


@click.command("inspect")
@click.argument("mission", type=UserPath(MissionError, text=True))
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@config_options
def inspect_command(
    mission: str, as_json: bool, config_files: tuple[str, ...], overrides: tuple[str, ...]
) -> None:
    """Show what MISSION holds: its form, visits, logs and anything amiss.

    MISSION is a mission folder, an .mcap file, a folder holding one, or a rosbag2 folder; for
    the bag forms the topics are listed with their types, message counts, rates and use.

    For every visit: images, image size, start time, duration, IMU heading at capture start
    (degrees, mission frame, unwrapped) and the distance driven since the previous visit.
    Every image's header and end are checked (no pixels are decoded).
    """
    from pipetopo.mission import load_mission
    from pipetopo.mission.summary import summarize

    config = build_config(config_files, overrides)
    summary = summarize(load_mission(mission, config.mission))
    if as_json:
        print_json(summary.to_dict())
    else:
        click.echo(render_table(summary))
    # On stderr as every command's load warnings (not with -q); the JSON keeps them too.
    show_warnings(summary.warnings)
