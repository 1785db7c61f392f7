"""``-q`` is errors only (docs/usage.md): a command that writes outputs prints nothing else, so a
cron job that succeeds mails nothing; what was asked for (--json) is still printed."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner
from pipetopo.cli.main import cli

from tests.batch.archives import corrupt_mcap, tiny
from tests.conftest import TINY_MISSION


def _both(args: list[str]) -> tuple[object, object]:
    """The run without and with -q (each into its own --out, the last argument)."""
    loud = CliRunner().invoke(cli, args)
    quiet = CliRunner().invoke(cli, ["-q", *args[:-1], args[-1] + "-q"])
    return loud, quiet


def test_commands_that_write_outputs_print_nothing_when_quiet(tmp_path: Path) -> None:
    # Before: build-map, stitch, exits, convert, simulate and evaluate printed their result
    # line (or table) on stdout with -q, evaluate its warnings on stderr too (HU4 L2).
    out = str(tmp_path / "map")
    commands = {
        "build-map": ["build-map", str(TINY_MISSION), "--out", out],
        "stitch": ["stitch", str(TINY_MISSION), "--out", str(tmp_path / "st")],
        "exits": ["exits", str(TINY_MISSION), "--out", str(tmp_path / "ex")],
        "convert": ["convert", str(TINY_MISSION), "--to", "folder", str(tmp_path / "conv")],
        "simulate": [
            "simulate",
            "--random-layout",
            "--junctions",
            "2",
            *("--set", "simulate.camera.width=64", "--set", "simulate.camera.height=48"),
            "--out",
            str(tmp_path / "sim"),
        ],
    }
    for name, args in commands.items():
        loud, quiet = _both(args)
        assert loud.exit_code == 0 and loud.stdout.strip(), (name, loud.output)
        assert quiet.exit_code == 0 and quiet.stdout == "" and quiet.stderr == "", (name, quiet.output)
    evaluate = ["evaluate", out, "--layout", str(tmp_path / "sim" / "layout.yaml"), "--out"]
    loud, quiet = _both([*evaluate, str(tmp_path / "ev")])
    assert loud.exit_code == 0 and "report in" in loud.stdout
    assert quiet.exit_code == 0 and quiet.stdout == "" and quiet.stderr == "", quiet.output
    asked = CliRunner().invoke(cli, ["-q", "build-map", str(TINY_MISSION), "--out", out, "--json"])
    assert asked.exit_code == 0 and json.loads(asked.stdout)["visits"] == 3  # --json is asked for


def test_a_quiet_batch_prints_only_failures_then_where_the_summary_is(tmp_path: Path) -> None:
    archive, out = tmp_path / "archive", tmp_path / "out"
    tiny(archive / "good")
    quiet = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out)])
    assert quiet.exit_code == 0 and quiet.output == ""  # a good night mails nothing
    corrupt_mcap(archive / "bad.mcap")
    # Before: only the failed line, not where to read on (the summary line was dropped).
    quiet = CliRunner().invoke(cli, ["-q", "batch", str(archive), "--out", str(out)])
    assert quiet.exit_code == 1 and quiet.stdout == ""
    lines = quiet.stderr.splitlines()
    assert len(lines) == 2 and lines[0].startswith("failed   bad.mcap: ")
    assert lines[1] == f"1 skipped, 1 failed; summary in {out / 'summary.csv'}"
