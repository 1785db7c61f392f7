"""The ``pipetopo`` command group and the one place domain errors become exit codes."""

from __future__ import annotations

import logging
import signal
import sys
import threading
import traceback
from typing import Any

import click

from pipetopo import __version__
from pipetopo.errors import PipetopoError

# The exit codes, as docs/usage.md tabulates them (batch statuses follow the same table).
EXIT_OK = 0
EXIT_SOME_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT
EXIT_TERMINATED = 143  # 128 + SIGTERM
log = logging.getLogger("pipetopo")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like SIGINT's KeyboardInterrupt so the same clean-up runs."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def install_signal_handlers() -> None:
    """SIGTERM unwinds like SIGINT; SIGXFSZ (a file-size limit) becomes an ordinary write error."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGTERM, _on_sigterm)
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


class PipetopoGroup(click.Group):
    """A click group that turns every :class:`PipetopoError` into one line and exit code 2.

    An interruption (SIGINT, SIGTERM) ends with one line and 130 or 143 after the clean-up of
    the code it unwound (nothing is published); any other exception is a bug: one line, exit
    code 3, the traceback with ``-vv``.
    """

    def invoke(self, ctx: click.Context) -> Any:
        install_signal_handlers()
        try:
            return super().invoke(ctx)
        except PipetopoError as err:
            click.echo(f"error: {err}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except KeyboardInterrupt as err:
            terminated = isinstance(err, Terminated)
            click.echo(f"error: {'terminated' if terminated else 'interrupted'}; nothing new was "
                       "published, earlier outputs are unchanged", err=True)
            ctx.exit(EXIT_TERMINATED if terminated else EXIT_INTERRUPTED)
        except MemoryError:
            click.echo("error: out of memory", err=True)
            ctx.exit(EXIT_INTERNAL)
        except (click.exceptions.Exit, click.ClickException, click.Abort, SystemExit):
            raise
        except Exception as err:  # the last resort: one line, never a traceback
            if (ctx.obj or {}).get("verbose", 0) >= 2:
                traceback.print_exc()
            first = str(err).strip().splitlines()[0] if str(err).strip() else ""
            click.echo(f"internal error: {type(err).__name__}: {first} (a bug; -vv shows the traceback)",
                       err=True)
            ctx.exit(EXIT_INTERNAL)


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
    cli.add_command(__import__("cli.batch", fromlist=["batch_command"]).batch_command)


_register()


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="pipetopo")
