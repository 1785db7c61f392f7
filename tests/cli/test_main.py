"""The command group: version, help, verbosity and the one error handler."""

from __future__ import annotations

import json
import logging
import signal
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner
from pipetopo.cli.main import COMMANDS, cli

from pipetopo import __version__


def test_version_and_help() -> None:
    runner = CliRunner()
    result = runner.invoke(cli, ["--version"])
    assert result.exit_code == 0 and __version__ in result.output
    result = runner.invoke(cli, ["--help"])
    assert result.exit_code == 0
    assert "inspect" in result.output and "config" in result.output


def test_domain_error_is_one_line_and_exit_code_2(tmp_path) -> None:
    result = CliRunner().invoke(cli, ["inspect", str(tmp_path / "missing")])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert lines == [f"error: {tmp_path / 'missing'}: mission folder not found"]


def test_config_show_and_errors() -> None:
    runner = CliRunner()
    result = runner.invoke(cli, ["config", "show", "--set", "mission.visit_gap_s=7"])
    assert result.exit_code == 0 and "visit_gap_s: 7.0" in result.output
    result = runner.invoke(cli, ["config", "show", "--set", "mission.gap=7"])
    assert result.exit_code == 2 and "allowed keys" in result.output
    result = runner.invoke(cli, ["config", "presets"])
    assert result.exit_code == 0 and result.output.splitlines()[0] == "default"


HEAVY = ("numpy", "cv2", "scipy", "matplotlib", "pandas", "networkx")


def _modules_after(*argv: str) -> set[str]:
    """The heavy modules a fresh interpreter holds after running ``pipetopo ARGV``."""
    code = "\n".join(
        [
            "import sys",
            "from pipetopo.cli.main import main",
            "sys.argv = ['pipetopo', *sys.argv[1:]]",
            "try:",
            "    main()",
            "except SystemExit:",
            "    pass",
            f"print(' '.join(m for m in sorted(sys.modules) if m in {HEAVY!r}), file=sys.stderr)",
        ]
    )
    done = subprocess.run(
        [sys.executable, "-c", code, *argv],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert done.returncode == 0, done.stderr
    return set(done.stderr.split())


def test_help_and_plain_commands_import_nothing_heavy() -> None:
    # `pipetopo --help` lists every command from the group's table, importing none of them.
    assert _modules_after("--help") == set()
    assert _modules_after("config", "show") == set()
    assert _modules_after("config", "presets", "--json") == set()
    assert _modules_after("build-map", "--help") == set()


def test_help_lists_every_command_with_the_default_out() -> None:
    result = CliRunner().invoke(cli, ["--help"])
    for name in COMMANDS:
        assert f"  {name} " in result.output, name
    assert "./pipetopo-out/<mission>/" in result.output
    for name in COMMANDS:  # every registered command imports and has the name it is listed under
        assert cli.get_command(click.Context(cli), name).name == name


def test_errors_go_out_as_json_with_json(tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(cli, ["inspect", str(tmp_path / "missing"), "--json"])
    assert result.exit_code == 2
    assert json.loads(result.stdout) == {
        "error": f"{tmp_path / 'missing'}: mission folder not found",
        "exit_code": 2,
    }
    result = runner.invoke(cli, ["config", "show", "--json", "--set", "mission.gap=7"])
    assert result.exit_code == 2 and "allowed keys" in json.loads(result.stdout)["error"]
    result = runner.invoke(cli, ["inspect", "--json"])  # a usage error too
    assert result.exit_code == 2 and "MISSION" in json.loads(result.stdout)["error"]
    result = runner.invoke(cli, ["config", "presets", "--json"])
    assert result.exit_code == 0 and json.loads(result.stdout)[0] == "default"


@pytest.mark.parametrize(
    ("flags", "own", "third"),
    [
        ([], logging.WARNING, logging.WARNING),
        (["-v"], logging.INFO, logging.WARNING),
        (["-vv"], logging.DEBUG, logging.WARNING),
        (["-q"], logging.ERROR, logging.ERROR),
    ],
)
def test_verbosity_sets_pipetopo_loggers_and_keeps_libraries_quiet(
    flags: list[str], own: int, third: int
) -> None:
    result = CliRunner().invoke(cli, [*flags, "config", "presets"])
    assert result.exit_code == 0
    assert logging.getLogger("pipetopo.geometry.stitch").getEffectiveLevel() == own
    for name in ("matplotlib", "matplotlib.font_manager", "PIL", "distributed", "asyncio"):
        assert logging.getLogger(name).getEffectiveLevel() == third, name


def test_a_command_run_in_process_gives_the_callers_signal_handlers_back() -> None:
    from pipetopo.cli.main import PipetopoGroup, _on_sigterm

    from pipetopo.errors import PipetopoError

    seen: list[object] = []
    group = PipetopoGroup(name="probe")

    @group.command()
    @click.option("--fail", is_flag=True)
    def run(fail: bool) -> None:
        seen.append(signal.getsignal(signal.SIGTERM))
        if fail:
            raise PipetopoError("refused")

    def mine(signum: int, frame: object) -> None:  # the caller's own handler
        raise AssertionError("not raised")

    held = signal.signal(signal.SIGTERM, mine)
    xfsz = signal.getsignal(signal.SIGXFSZ)
    try:
        for args in (["run"], ["run", "--fail"]):
            result = CliRunner().invoke(group, args)
            assert result.exit_code == (2 if "--fail" in args else 0), result.output
            assert seen.pop() is _on_sigterm  # the command itself unwinds on SIGTERM
            assert signal.getsignal(signal.SIGTERM) is mine, args
            assert signal.getsignal(signal.SIGXFSZ) == xfsz, args
    finally:
        signal.signal(signal.SIGTERM, held)


def test_path_shaped_os_errors_are_bad_input_and_other_errors_bugs() -> None:
    from pipetopo.cli.main import environment_error

    @click.command("boom")
    @click.argument("kind")
    def boom(kind: str) -> None:
        raise {
            "long": OSError(36, "File name too long", "out/yyy"),
            "exists": FileExistsError(17, "File exists", "afile"),
            "full": OSError(28, "No space left on device"),
            "loop": RuntimeError("Symlink loop from '/tmp/x/loopA'"),
            "bug": RuntimeError("something else"),
            "other": OSError(5, "Input/output error", "disk"),
            # A path's error that names no path is not the user's to fix: a bug.
            "bare_exists": OSError(17, "File exists"),
            "bare_perm": PermissionError(1, "Operation not permitted"),
            "bare_dir": IsADirectoryError(21, "Is a directory"),
        }[kind]

    cli.add_command(boom)
    try:
        expect = {
            "long": (2, "error: out/yyy: File name too long"),
            "exists": (2, "error: afile: File exists"),
            "full": (2, "error: No space left on device"),
            "loop": (2, "error: /tmp/x/loopA: a symbolic link loop"),
            "bug": (3, "internal error: RuntimeError: something else"),
            "other": (3, "internal error: OSError:"),
            "bare_exists": (3, "internal error: FileExistsError: [Errno 17] File exists (a bug"),
            "bare_perm": (3, "internal error: PermissionError:"),
            "bare_dir": (3, "internal error: IsADirectoryError:"),
        }
        for kind, (code, start) in expect.items():
            result = CliRunner().invoke(cli, ["boom", kind])
            assert result.exit_code == code and result.output.startswith(start), (kind, result.output)
    finally:
        cli.commands.pop("boom")
    assert environment_error(ValueError("x")) is None
    assert environment_error(OSError(122, "Disk quota exceeded")) == "Disk quota exceeded"


def _closed_stdout(args: list[str], cwd: Path) -> tuple[int, str]:
    """``pipetopo ARGS`` with its stdout a pipe whose reader has gone (``| head`` done reading)."""
    command = [sys.executable, "-c", "from pipetopo.cli.main import main; main()", *args]
    process = subprocess.Popen(command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()  # before the command writes anything: its first write is EPIPE
    _, errors = process.communicate(timeout=120)
    return process.returncode, errors.decode(errors="replace")


def test_a_closed_stdout_ends_a_command_quietly(tmp_path: Path) -> None:
    from tests.conftest import TINY_MISSION

    # Before: "internal error: BrokenPipeError ... (a bug)", exit 3.
    for args in (["config", "show"], ["inspect", str(TINY_MISSION)], ["config", "show", "--json"]):
        code, errors = _closed_stdout(args, tmp_path)
        assert code == 141 and errors == "", (args, code, errors)  # 128 + SIGPIPE, as coreutils
    # An error that cannot be written keeps its exit code (click's own EPIPE exit is 1).
    code, errors = _closed_stdout(["inspect", "missing", "--json"], tmp_path)
    assert code == 2 and errors == "", errors
    # build-map's work is done when it reports: its own exit code, the map published.
    for out, extra in (("out", []), ("out2", ["--json"])):
        code, errors = _closed_stdout(["build-map", str(TINY_MISSION), "--out", out, "-q", *extra], tmp_path)
        assert code == 0 and errors == "", errors
        assert (tmp_path / out / "map.json").is_file()


def test_verbosity_is_taken_after_the_command_too(tmp_path: Path) -> None:
    from tests.conftest import TINY_MISSION

    args = ["build-map", str(TINY_MISSION), "--out", str(tmp_path / "out")]
    loud = CliRunner().invoke(cli, args)
    assert loud.exit_code == 0 and "warning: " in loud.stderr  # the tiny mission has warnings
    for quiet in (["-q", *args], [*args, "-q"], [*args, "--quiet"]):
        result = CliRunner().invoke(cli, quiet)  # before: "No such option: -q" after the command
        assert result.exit_code == 0 and "warning: " not in result.stderr, (quiet, result.output)
    result = CliRunner().invoke(cli, ["config", "presets", "-vv"])
    assert result.exit_code == 0 and logging.getLogger("pipetopo.x").getEffectiveLevel() == logging.DEBUG
    help_text = CliRunner().invoke(cli, ["batch", "--help"]).output
    assert "-q, --quiet" in help_text and "-v, --verbose" in help_text


def test_every_commands_help_keeps_its_examples_on_their_lines() -> None:
    # A backslash ending a docstring line (a shell continuation in an example) joins the two
    # lines with the next line's indentation unless it is written "\\": seen in evaluate's help.
    import re

    group = CliRunner().invoke(cli, ["--help"]).output
    names = re.findall(r"^  ([a-z][a-z-]+)  ", group.split("Commands:")[1], flags=re.M)
    assert "evaluate" in names and "batch" in names
    for name in names:
        text = CliRunner().invoke(cli, [name, "--help"], terminal_width=200).output
        usage = text.partition("Options:")[0]
        assert not re.search(r"\S {6,}\S", usage), (name, usage)
