"""The ``pipetopo`` command group and the one place domain errors become exit codes."""

from __future__ import annotations

import logging
import sys
from typing import Any

import click

from pipetopo import __version__
from pipetopo.errors import PipetopoError

EXIT_BAD_INPUT = 2
log = logging.getLogger("pipetopo")


class PipetopoGroup(click.Group):
    """A click group that turns every :class:`PipetopoError` into one line and exit code 2."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except PipetopoError as err:
            click.echo(f"error: {err}", err=True)
            ctx.exit(EXIT_BAD_INPUT)


@click.group(cls=PipetopoGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="pipetopo")
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors; no progress bars.")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Turn recorded pipe-inspection robot missions into maps of the pipe network.

    A mission is a folder (mission.yaml, junctions/, logs); see docs/mission-format.md.
    Typical use:

    \b
      pipetopo inspect MISSION          what a mission holds
      pipetopo build-map MISSION        the topological map
      pipetopo config show              the effective configuration
    """
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s", stream=sys.stderr, force=True)
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet
    ctx.obj["verbose"] = verbose


def _register() -> None:
    from cli import build_map, config_cmd, exits, inspect_mission, simulate, stitch

    cli.add_command(inspect_mission.inspect_command)
    cli.add_command(config_cmd.config_group)
    cli.add_command(simulate.simulate_command)
    cli.add_command(build_map.build_map_command)
    cli.add_command(stitch.stitch_command)
    cli.add_command(exits.exits_command)
    cli.add_command(__import__("cli.convert", fromlist=["convert_command"]).convert_command)
    cli.add_command(__import__("cli.evaluate", fromlist=["evaluate_command"]).evaluate_command)


_register()


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="pipetopo")
