"""The command group: version, help, verbosity and the one error handler."""

from __future__ import annotations

from click.testing import CliRunner

from cli.main import cli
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
