"""The ``pipetopo`` command group and the one place domain errors become exit codes.

Commands are registered by name and imported on first use (``LazyGroup``), so ``pipetopo
--help`` and a plain command start without loading numpy, OpenCV, SciPy or matplotlib.
"""

from __future__ import annotations

import errno
import importlib
import json
import logging
import re
import signal
import sys
import threading
import traceback
from typing import Any

import click
from pipetopo.cli.common import DEFAULT_OUT_ROOT, reader_gone, say, silence

from pipetopo.errors import PipetopoError, bug_summary
from pipetopo.io.signals import swap_handlers

# The exit codes, as docs/usage.md tabulates them (batch statuses follow the same table).
EXIT_OK = 0
EXIT_SOME_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT
EXIT_TERMINATED = 143  # 128 + SIGTERM
EXIT_READER_GONE = 141  # 128 + SIGPIPE: what a shell reports for a tool stopped by a closed pipe
log = logging.getLogger("pipetopo")

# name -> ("module:attribute" in this package, short help shown by `pipetopo --help` without
# importing the module)
COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("inspect_mission:inspect_command", "Show what a mission holds: form, visits, logs."),
    "config": ("config_cmd:config_group", "Show the configuration and the named presets."),
    "simulate": ("simulate:simulate_command", "Simulate a robot mission over a layout."),
    "build-map": (
        "build_map:build_map_command",
        f"Build the topological map (default --out ./{DEFAULT_OUT_ROOT}/<mission>/).",
    ),
    "stitch": ("stitch:stitch_command", "Stitch every visit into a 360° panorama."),
    "exits": ("exits:exits_command", "Find the pipe exits of every visit."),
    "evaluate": ("evaluate:evaluate_command", "Score a map against a surveyed layout."),
    "convert": ("convert:convert_command", "Convert a mission between folder, MCAP and rosbag2."),
    "batch": ("batch:batch_command", "Map (and evaluate) every mission of an archive."),
    "validate": ("validate:validate_command", "Check a map, report, layout, truth or mission file."),
}
# OSErrors that say a path the user gave cannot be used, not a bug: exit 2 naming the path, so
# only when the error names one (a bare EEXIST or EPERM is a bug: exit 3). Commands check their
# paths up front (pipetopo.cli.common.UserPath); these catch the rest (a folder made read-only,
# a name too long deeper down).
PATH_ERRNOS = frozenset(
    {
        errno.ENAMETOOLONG,
        errno.ELOOP,
        errno.ENOTDIR,
        errno.EISDIR,
        errno.EEXIST,
        errno.EACCES,
        errno.EPERM,
        errno.EROFS,
    }
)
# A full disk or quota, a file-size limit: the environment's, with or without a file name (a
# write names none), exit 2.
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
# pathlib's resolve() on a symbolic link loop (Python < 3.13) raises RuntimeError, not OSError.
SYMLINK_LOOP = re.compile(r"^Symlink loop from (['\"])(?P<path>.*)\1$")
# Third-party loggers that flood -vv (matplotlib's font search, PIL's chunk reads, ...).
QUIET_LOGGERS = ("matplotlib", "PIL", "numba", "fsspec", "distributed", "asyncio", "urllib3", "h5py")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like SIGINT's KeyboardInterrupt so the same clean-up runs."""

    exit_code = EXIT_TERMINATED


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def install_signal_handlers() -> dict[int, Any]:
    """SIGTERM unwinds like SIGINT; SIGXFSZ (a file-size limit) becomes an ordinary write error.

    Returns the handlers it replaced, which :meth:`PipetopoGroup.invoke` puts back: a caller
    running the command in its own process (``CliRunner``, ``standalone_mode=False``) keeps its own.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    handlers: dict[int, Any] = {signal.SIGTERM: _on_sigterm}
    if hasattr(signal, "SIGXFSZ"):
        handlers[signal.SIGXFSZ] = signal.SIG_IGN
    return swap_handlers(handlers)


def configure_logging(verbose: int, quiet: bool) -> None:
    """One stderr handler; pipetopo's loggers at WARNING / INFO (-v) / DEBUG (-vv), ERROR with -q.

    Third-party loggers stay at WARNING whatever -v says (ERROR with -q); the library itself
    only creates loggers (``logging.getLogger(__name__)``), never handlers.
    """
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    logging.basicConfig(
        level=logging.ERROR if quiet else logging.WARNING,
        format="%(levelname)s: %(name)s: %(message)s" if verbose >= 2 else "%(levelname)s: %(message)s",
        stream=sys.stderr,
        force=True,
    )
    logging.getLogger("pipetopo").setLevel(level)
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.ERROR if quiet else logging.WARNING)
    logging.captureWarnings(True)
    logging.getLogger("py.warnings").setLevel(logging.ERROR if quiet else logging.WARNING)


# -v and -q after a command (:func:`with_verbosity`): their names, kind and help.
VERBOSITY_OPTIONS = (
    (("-v", "--verbose"), {"count": True}, "As `pipetopo -v` (-vv: DEBUG)."),
    (("-q", "--quiet"), {"is_flag": True}, "As `pipetopo -q`: only errors."),
)


def _verbosity_after(ctx: click.Context, param: click.Parameter, value: Any) -> None:
    """``-v`` / ``-q`` given after the command (``pipetopo build-map X -q``): as before it."""
    if ctx.resilient_parsing or not value:
        return
    settings = ctx.find_root().ensure_object(dict)
    if param.name == "quiet":
        settings["quiet"] = True
    else:
        settings["verbose"] = settings.get("verbose", 0) + value
    configure_logging(settings.get("verbose", 0), settings.get("quiet", False))


def with_verbosity(command: click.Command) -> click.Command:
    """``command`` (and a group's commands) taking ``-v`` and ``-q`` as ``pipetopo`` itself does,
    where it has no options of those names."""
    names = {name for param in command.params for name in (*param.opts, *param.secondary_opts)}
    for opts, kind, help_text in VERBOSITY_OPTIONS:
        if not names & set(opts):
            command.params.append(
                click.Option(
                    list(opts), expose_value=False, callback=_verbosity_after, help=help_text, **kind
                )
            )
    for sub in getattr(command, "commands", {}).values():
        with_verbosity(sub)
    return command


def _wants_json(ctx: click.Context) -> bool:
    """Whether the command line holds ``--json`` (before any ``--``)."""
    args = [*getattr(ctx, "_protected_args", []), *ctx.args]
    return "--json" in (args[: args.index("--")] if "--" in args else args)


def environment_error(err: BaseException) -> str | None:
    """The one line of an error that a user's path or disk caused (:data:`PATH_ERRNOS` naming a
    path, :data:`DISK_ERRNOS`, a symbolic link loop), naming the path; None for any other error
    (a bug, a path error naming no path included)."""
    if isinstance(err, OSError) and err.errno in PATH_ERRNOS | DISK_ERRNOS:
        names = [str(n) for n in (err.filename, err.filename2) if n is not None]
        what = err.strerror or str(err)
        if names:
            return f"{' -> '.join(names)}: {what}"
        if err.errno in DISK_ERRNOS:
            return what
    found = SYMLINK_LOOP.match(str(err)) if type(err) is RuntimeError else None
    if found:
        return f"{found.group('path')}: a symbolic link loop"
    return None


def _fail(message: str, code: int, as_json: bool, ctx: click.Context) -> None:
    """Print one error line (stderr), or ``{"error", "exit_code"}`` on stdout with --json; exit."""
    if as_json:
        say(json.dumps({"error": message, "exit_code": code}))
    else:
        say(f"error: {message}" if not message.startswith("internal error") else message, err=True)
    ctx.exit(code)  # the code stands where the line could not be written (the reader gone)


class PipetopoGroup(click.Group):
    """A lazy click group that turns every :class:`PipetopoError` into one line and exit code 2.

    An interruption (SIGINT, SIGTERM) ends with one line and 130 or 143 after the clean-up of
    the code it unwound (nothing is published); an OSError a path or disk caused (a name too
    long, a link loop, a file where a folder should be, no permission, a full disk) is bad
    input: one line naming the path, exit 2; any other exception is a bug: one line, exit
    code 3, the traceback with ``-vv``. With ``--json`` the line is a JSON object on stdout
    (``{"error": "...", "exit_code": 2}``), usage errors included.
    """

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*COMMANDS, *self.commands})

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in self.commands:
            return self.commands[name]
        if name not in COMMANDS:
            return None
        module, attribute = COMMANDS[name][0].split(":")
        module = f"{__package__}.{module}"
        command = with_verbosity(getattr(importlib.import_module(module), attribute))
        self.commands[name] = command
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [
            (
                name,
                COMMANDS[name][1]
                if name in COMMANDS and name not in self.commands
                else self.commands[name].get_short_help_str(limit=formatter.width - 20),
            )
            for name in self.list_commands(ctx)
        ]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def invoke(self, ctx: click.Context) -> Any:
        held = install_signal_handlers()
        as_json = _wants_json(ctx)
        try:
            return super().invoke(ctx)
        except PipetopoError as err:
            _fail(str(err), EXIT_BAD_INPUT, as_json, ctx)
        except KeyboardInterrupt as err:
            terminated = isinstance(err, Terminated)
            _fail(
                f"{'terminated' if terminated else 'interrupted'}; nothing new was published, earlier "
                "outputs are unchanged",
                EXIT_TERMINATED if terminated else EXIT_INTERRUPTED,
                as_json,
                ctx,
            )
        except MemoryError:
            _fail("out of memory", EXIT_INTERNAL, as_json, ctx)
        except click.ClickException as err:
            if not as_json:
                raise
            _fail(err.format_message(), err.exit_code, True, ctx)
        except (click.exceptions.Exit, click.Abort, SystemExit):
            raise
        except Exception as err:  # the last resort: one line, never a traceback
            if reader_gone(err):  # `| head` closed stdout: stop quietly, as coreutils do
                silence(sys.stdout)
                silence(sys.stderr)
                ctx.exit(EXIT_READER_GONE)
            if (ctx.obj or {}).get("verbose", 0) >= 2:
                traceback.print_exc()
            bad_path = environment_error(err)
            if bad_path is not None:  # a path or a disk the user gave, not a bug
                _fail(bad_path, EXIT_BAD_INPUT, as_json, ctx)
            _fail(
                f"internal error: {bug_summary(err)} (a bug; -vv shows the traceback)",
                EXIT_INTERNAL,
                as_json,
                ctx,
            )
        finally:
            swap_handlers(held)


def _show_version(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    """``--version``: the version read only when asked (importlib.metadata is slow to import)."""
    if not value or ctx.resilient_parsing:
        return
    import pipetopo

    click.echo(f"pipetopo, version {pipetopo.__version__}")
    ctx.exit()


@click.group(cls=PipetopoGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_show_version,
    help="Show the version and exit.",
)
@click.option(
    "-v", "--verbose", count=True, help="pipetopo's log at INFO (-vv: DEBUG); other libraries stay quiet."
)
@click.option("-q", "--quiet", is_flag=True, help="Only errors: no warnings, no progress bars.")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Turn recorded pipe-inspection robot missions into maps of the pipe network.

    A mission is a folder (mission.yaml, junctions/, logs) or a ROS 2 bag (an .mcap file, a
    folder holding one, a rosbag2 folder); see docs/mission-format.md. Typical use:

    \b
      pipetopo inspect MISSION          what a mission holds
      pipetopo build-map MISSION        the map, in ./pipetopo-out/<mission>/ (or --out OUT)
      pipetopo evaluate OUT --layout L  the map against a surveyed layout (report.html)
      pipetopo batch ARCHIVE --out OUT  every mission of an archive, incrementally (cron)
      pipetopo validate OUT/map.json    check an output against the contract
      pipetopo config show              the effective configuration

    Commands that report take --json (errors then go out as JSON on stdout too).
    Exit codes: 0 ok, 1 some visits or bounds failed, 2 bad input, 3 a bug, 130/143 interrupted.
    """
    configure_logging(verbose, quiet)
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet
    ctx.obj["verbose"] = verbose


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="pipetopo")
