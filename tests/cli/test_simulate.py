"""``pipetopo simulate``'s options: bad values are usage errors (exit 2), never internal ones."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner
from pipetopo.cli.main import cli

from tests.conftest import REPO

TREE6 = REPO / "sample_missions" / "tree6" / "layout.yaml"


def test_a_negative_seed_is_a_usage_error(tmp_path: Path) -> None:
    # Before: numpy's SeedSequence refused it mid-run, "internal error", exit 3.
    result = CliRunner().invoke(cli, ["simulate", str(TREE6), "--out", str(tmp_path / "m"), "--seed", "-1"])
    assert result.exit_code == 2, result.output
    assert "--seed" in result.stderr and "x>=0" in result.stderr
    assert not (tmp_path / "m").exists()


def test_settings_pipetopo_could_not_map_are_refused_before_anything_is_written(tmp_path: Path) -> None:
    # Before: rc 0 and 11 visits of one image each, every one of which build-map then failed.
    out = tmp_path / "m"
    result = CliRunner().invoke(
        cli, ["simulate", str(TREE6), "--out", str(out), "--set", "simulate.capture.images=1"]
    )
    assert result.exit_code == 2, result.output
    assert result.stderr.count("\n") == 1
    assert result.stderr.startswith("error: 'simulate.capture.images': 1 image(s) of 30° steps")
    assert "cannot cover 360°" in result.stderr and not out.exists()
