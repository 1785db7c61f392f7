"""``--out /`` (a crontab's ``--out $MAPS/`` with MAPS unset) is a usage error in every command."""

from __future__ import annotations

import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from tests.conftest import TINY_MISSION


@pytest.mark.parametrize("command", ["build-map", "stitch", "exits"])
def test_out_at_the_root_folder_exits_2_in_one_line(command: str) -> None:
    # Before: "internal error: StopIteration:  (a bug; ...)", exit 3 (HU4 D5).
    result = CliRunner().invoke(cli, [command, str(TINY_MISSION), "--out", "/"])
    assert result.exit_code == 2, result.output
    assert result.stderr.count("\n") == 1 and "--out is the root folder" in result.stderr
