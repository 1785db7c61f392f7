"""``pipetopo exits``: the pipe exits of every visit."""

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


def exits_summary(result: VisitGeometry) -> dict[str, Any]:
    """A visit's exits, for --json."""
    entry: dict[str, Any] = {"visit": result.visit, "status": "error" if result.error else "ok"}
    if result.error:
        entry["error"] = result.error
    if result.exits is not None:
        entry.update(
            {
                "heading_deg": result.heading_deg,
                "entry_heading_deg": result.exits.entry_heading_deg,
                "count": result.exits.count,
                "dead_end": result.exits.dead_end,
                "exits": [
                    {
                        "heading_deg": e.heading_deg,
                        "confidence": e.confidence,
                        "width_deg": e.width_deg,
                        "clock": e.clock,
                    }
                    for e in result.exits.exits
                ],
            }
        )
    return entry


def _clock_text(clock: float | None) -> str:
    if clock is None:
        return "-"
    hours = int(clock)
    minutes = int(round((clock - hours) * 60.0))
    if minutes == 60:
        hours, minutes = hours + 1, 0
    return f"{(hours - 1) % 12 + 1}:{minutes:02d}"


@click.command("exits")
@click.argument("mission", type=UserPath(MissionError))
@click.option(
    "--out",
    "out_dir",
    type=UserPath(OutputError),
    default=None,
    help="Output folder for panoramas and records (resumed); without it nothing is written.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the per-visit exits as JSON.")
@config_options
def exits_command(
    mission: Path,
    out_dir: Path | None,
    as_json: bool,
    config_files: tuple[str, ...],
    overrides: tuple[str, ...],
) -> None:
    """Find the pipe exits of every visit of MISSION (`exits.method`: profile, template).

    Headings are degrees in the mission frame (counter-clockwise); clock positions put the
    pipe the robot came in by at 12 o'clock, clockwise seen from above. A visit with one exit
    is a dead end. Exit code 1 when some visits failed (each is named), 2 on bad input.

    \b
      pipetopo exits sample_missions/tree6
      pipetopo exits MISSION --out OUT --json --set exits.method=template
    """
    from pipetopo.pipeline import geometry_mission

    made = geometry_mission(
        mission, out_dir, build_config(config_files, overrides), ("stitch", "exits"), progress=progress
    )
    show_warnings(made.all_warnings())
    results = made.visits
    if as_json:
        print_json([exits_summary(r) for r in results])
    elif not quiet():  # -q: errors only (a failed visit is named on stderr below)
        click.echo(f"{'visit':<12} {'exits':>5}  headings° (clock)")
        for r in results:
            if r.exits is None:
                click.echo(f"{r.visit:<12} {'-':>5}  error: {r.error}")
                continue
            text = ", ".join(f"{e.heading_deg:.1f} ({_clock_text(e.clock)})" for e in r.exits.exits)
            suffix = "  dead end" if r.exits.dead_end else ""
            click.echo(f"{r.visit:<12} {r.exits.count:>5}  {text}{suffix}")
    exit_for_failures(made.failed)
