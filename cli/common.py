"""What the commands share: configuration options, JSON output, warnings, exit codes, progress."""

from __future__ import annotations

import errno
import json
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from pipetopo.errors import MissionError, OutputError, PipetopoError

if TYPE_CHECKING:
    from pipetopo.config import Config
    from pipetopo.evaluate.run import Bound

# build-map's --out default: ./pipetopo-out/<mission folder's name>/
DEFAULT_OUT_ROOT = "pipetopo-out"
F = TypeVar("F", bound=Callable[..., Any])
T = TypeVar("T")


# A file name's longest, in bytes, where the file system does not say (Linux's NAME_MAX).
NAME_MAX = 255


def _existing_ancestor(path: str) -> str:
    """The nearest of ``path`` and its parents that exists (``/`` at worst)."""
    while not os.path.lexists(path) and os.path.dirname(path) != path:
        path = os.path.dirname(path)
    return path


def _name_max(path: str) -> int:
    try:
        return int(os.pathconf(_existing_ancestor(path), "PC_NAME_MAX"))
    except (OSError, ValueError):
        return NAME_MAX


def _first(path: str, test: Callable[[str], bool]) -> str | None:
    """The first of ``path``'s leading parts (``/a``, ``/a/b``, ...) that passes ``test``."""
    parts = Path(path).parts
    for end in range(1, len(parts) + 1):
        if test(os.path.join(*parts[:end])):
            return os.path.join(*parts[:end])
    return None


def _loops(part: str) -> bool:
    try:
        os.stat(part)
    except OSError as err:
        return err.errno == errno.ELOOP
    return False


def path_problem(path: str | Path) -> str | None:
    """Why no file or folder can be at ``path``, in a few words, or None when one can (whether
    one is there or not: that is for the command to judge).

    Caught: a name longer than the file system allows, a symbolic link loop, a part of the
    path that is a file, a folder that may not be searched. Checked where a command's
    arguments are parsed, so such a path is bad input (exit 2), never an internal error.
    """
    absolute = os.path.abspath(path)
    limit = _name_max(absolute)
    for part in Path(absolute).parts:
        size = len(os.fsencode(part))
        if size > limit:
            return f"a name in the path is too long ({size} bytes; the file system allows {limit})"
    try:
        os.stat(absolute)
    except FileNotFoundError:
        return None
    except OSError as err:
        if err.errno == errno.ELOOP:
            return f"a symbolic link loop at {_first(absolute, _loops) or absolute}"
        if err.errno == errno.ENOTDIR:
            file = _first(absolute, lambda p: os.path.exists(p) and not os.path.isdir(p))
            return f"{file or 'a part of it'} is a file, not a folder"
        if err.errno == errno.ENAMETOOLONG:
            return "the path is too long for the file system"
        return err.strerror or str(err)
    return None


class GivenPath(click.ParamType):
    """A path a user gives, refused when empty (a usage error, exit 2): ``Path("")`` is the
    working directory, and an empty ``$VAR`` is a mistake, not a wish to use it."""

    name = "path"

    def __init__(self, text: bool = False, what: str = "a path"):
        self.text, self.what = text, what

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if not os.fspath(value).strip():
            self.fail(f"empty: give {self.what}", param, ctx)
        return os.fspath(value) if self.text else Path(value)


class UserPath(GivenPath):
    """A path a user gives (a mission, a layout, an output folder), refused up front when empty
    (:class:`GivenPath`) or where no file can be there (:func:`path_problem`): the ``error``
    class, naming the path, exit 2."""

    def __init__(self, error: type[PipetopoError] = OutputError, text: bool = False):
        super().__init__(text)
        self.error = error

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        value = super().convert(value, param, ctx)
        problem = path_problem(value)
        if problem is not None:
            raise self.error(problem, Path(value))
        return value


def require_mission(mission: Path) -> None:
    """MissionError ``mission folder not found`` (``MCAP file`` for an .mcap) where nothing is at
    ``mission`` (a dangling link included), and the loader's ``this is not a mission folder``
    for a folder of no form (no mission.yaml, no bag): said before any output path is derived
    from it (``build-map .`` in such a folder would otherwise be told its default --out lies
    inside the mission). Anything more is the loader's to judge."""
    if not os.path.exists(mission):
        what = "MCAP file" if mission.suffix.lower() == ".mcap" else "mission folder"
        raise MissionError(f"{what} not found", mission)
    if os.path.isdir(mission) and not os.path.lexists(mission / "mission.yaml"):
        from pipetopo.mission.forms import detect_form

        if detect_form(mission) is None:  # the folder form, without its mission.yaml
            raise MissionError(
                "mission.yaml not found: this is not a mission folder", mission / "mission.yaml"
            )


def config_options(function: F) -> F:
    """Add ``--config`` and ``--set`` to a command."""
    function = click.option(
        "--set",
        "overrides",
        multiple=True,
        metavar="SECTION.KEY=VALUE",
        help="Override one configuration value (repeatable), e.g. --set identify.method=thesis-ch3.",
    )(function)
    function = click.option(
        "--config",
        "config_files",
        multiple=True,
        type=GivenPath(text=True, what="a file or a preset name"),
        metavar="FILE|PRESET",
        help="A partial YAML file or a preset name (see `pipetopo config presets`), merged over "
        "the defaults; repeatable, later ones win.",
    )(function)
    return function


CRS_HELP = "The projected CRS (metres) a lon/lat GeoJSON layout is read in"


def crs_option(function: F | None = None, *, adds: str = "") -> Any:
    """Add ``--crs EPSG:NNNN`` (the value as ``crs``): the projected CRS a lon/lat GeoJSON layout
    is read in, the same option on every command that reads a layout; ``adds`` tells what else
    the command does with it (``@crs_option(adds="...")``)."""

    def add(command: F) -> F:
        return click.option("--crs", default=None, metavar="EPSG:NNNN", help=f"{CRS_HELP}{adds or ''}.")(
            command
        )

    return add if function is None else add(function)


def bound_options(function: F) -> F:
    """Add ``--fail-under`` and ``--fail-over`` (``METRIC=VALUE``, repeatable) to a command."""
    function = click.option(
        "--fail-over",
        "fail_over",
        multiple=True,
        metavar="METRIC=VALUE",
        help="Exit 1 when an evaluated metric is above VALUE, e.g. exit_heading_error_deg.p95=3 "
        "(repeatable).",
    )(function)
    function = click.option(
        "--fail-under",
        "fail_under",
        multiple=True,
        metavar="METRIC=VALUE",
        help="Exit 1 when an evaluated metric is below VALUE (repeatable; nested ones with a dot).",
    )(function)
    return function


def parse_bounds(fail_under: Iterable[str], fail_over: Iterable[str]) -> list[Bound]:
    """The bounds of ``--fail-under`` and ``--fail-over``, in that order (EvaluationError when
    one is not METRIC=VALUE)."""
    fail_under, fail_over = list(fail_under), list(fail_over)
    if not fail_under and not fail_over:
        return []  # the evaluation's modules are not needed
    from pipetopo.evaluate.run import parse_bound

    return [parse_bound(b, "under") for b in fail_under] + [parse_bound(b, "over") for b in fail_over]


def build_config(config_files: Iterable[str], overrides: Iterable[str]) -> Config:
    """The effective configuration of a command's ``--config`` and ``--set`` options."""
    from pipetopo.config import load_config

    return load_config(list(config_files), list(overrides))


def reader_gone(err: BaseException) -> bool:
    """Whether ``err`` says the reader of a stream has gone (EPIPE: ``| head`` closed the pipe)."""
    return isinstance(err, OSError) and err.errno == errno.EPIPE


def silence(stream: Any) -> None:
    """Point ``stream``'s file descriptor at /dev/null, as well-behaved tools do once the reader
    has gone: later writes, and the flush at exit, succeed unseen (a stream with no descriptor,
    as a test's buffer, is left as it is)."""
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


def say(text: str, err: bool = False) -> None:
    """``click.echo(text)``, on stderr with ``err``; where the reader has gone, that stream is
    silenced and the command goes on (its work and exit code are not the console's to stop)."""
    try:
        click.echo(text, err=err)
    except OSError as error:
        if not reader_gone(error):
            raise
        silence(sys.stderr if err else sys.stdout)


def print_json(data: Any, carry_on: bool = False) -> None:
    """Print ``data`` as indented JSON on stdout. Where the reader has gone, the command stops
    (exit 141, cli/main.py) unless ``carry_on``: a command whose work is on disk (build-map,
    batch) goes on to its own exit code (:func:`say`)."""
    text = json.dumps(data, indent=2, sort_keys=False, default=str)
    say(text) if carry_on else click.echo(text)


def quiet() -> bool:
    """Whether ``pipetopo -q`` was given."""
    ctx = click.get_current_context(silent=True)
    return bool(ctx and ctx.find_root().obj and ctx.find_root().obj.get("quiet"))


def result_line(text: str) -> None:
    """A command's result line on stdout (:func:`say`), unless quiet: ``-q`` is errors only, and
    the result of a command that writes outputs is in its files (a cron job mails any output)."""
    if not quiet():
        say(text)


def show_warnings(warnings: Iterable[str]) -> None:
    """Each warning once, as ``warning: ...`` on stderr, unless quiet."""
    if quiet():
        return
    for warning in dict.fromkeys(warnings):
        say(f"warning: {warning}", err=True)


def exit_for_failures(failed: Iterable[dict[str, str]]) -> None:
    """Name every visit a stage failed on (stderr, even when quiet) and exit 1 if there was any.

    Exit codes (docs/usage.md): 0 every visit used; 1 the stage finished but these visits
    failed; 2 bad input (raised as a PipetopoError before this point).
    """
    failed = list(failed)
    for item in failed:
        say(f"error: visit {item['visit']} failed: {item['error']}", err=True)
    if failed:
        sys.exit(1)


def progress(items: Iterable[T], total: int | None = None, desc: str = "") -> Iterable[T]:
    """A progress bar on stderr, shown only when stderr is a terminal and not quiet (else the
    items as they are: tqdm, about 60 ms to import, is loaded only for a bar)."""
    if quiet() or not sys.stderr.isatty():
        return items
    from tqdm import tqdm

    return tqdm(items, total=total, desc=desc, unit="visit", file=sys.stderr, leave=False, dynamic_ncols=True)
