"""An IMU turning clockwise is refused against the panoramas' exits (HOSTILE H2)."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.config import load_config
from pipetopo.errors import MissionError
from pipetopo.mapping.conventions import turn_sense_fit
from pipetopo.mapping.observe import observe_mission
from pipetopo.mission import load_mission

SAMPLES = Path(__file__).resolve().parents[2] / "sample_missions"


def test_an_asymmetric_junction_votes_and_a_symmetric_one_does_not() -> None:
    # Arrived heading 0 (the pipe behind at 180), left to the left (90): exits 90 and 180.
    # A T entered by its stem (exits 90, 180, 270) fits the mirror as well: no vote.
    fit = turn_sense_fit(
        ["L", "T"], [0.0, 0.0], [(90.0, 180.0), (90.0, 180.0, 270.0)], [0.0, 0.0], [90.0, 90.0]
    )
    assert (fit.logged, fit.mirrored) == (1, 0)
    mirrored = turn_sense_fit(["L"], [0.0], [(270.0, 180.0)], [0.0], [90.0])
    assert (mirrored.logged, mirrored.mirrored, mirrored.mirrored_visits) == (0, 1, ("L",))
    # Without an IMU heading a visit's exits are in its own frame: not compared.
    assert turn_sense_fit(["L"], [None], [(270.0, 180.0)], [None], [None]).mirrored == 0


def test_a_few_mirrored_pipes_among_many_that_fit_are_not_a_sign_error() -> None:
    names = [f"{i:04d}" for i in range(10)]
    exits = [(90.0, 180.0)] * 7 + [(270.0, 180.0)] * 3  # three panoramas poor enough to mirror
    fit = turn_sense_fit(names, [0.0] * 10, exits, [0.0] * 10, [90.0] * 10)
    assert (fit.logged, fit.mirrored) == (7, 3) and not fit.mirrored_wins
    fit = turn_sense_fit(names[:3], [0.0] * 3, exits[7:], [0.0] * 3, [90.0] * 3)
    assert fit.mirrored_wins


def _negated_imu(name: str, out: Path) -> Path:
    mission = out / name
    shutil.copytree(SAMPLES / name, mission)
    rows = list(csv.reader((mission / "imu.csv").open()))
    for row in rows[1:]:
        row[1] = repr(-float(row[1]))
    with (mission / "imu.csv").open("w", newline="") as handle:
        csv.writer(handle).writerows(rows)
    return mission


def _true_exits(mission_path: Path) -> list[list[float]]:
    """Each visit's exits as its panorama shows them: truth.yaml's, in the body frame at the
    capture, turned by the mission's own IMU heading there (as the geometry stage does)."""
    truth = yaml.safe_load((mission_path / "truth.yaml").read_text())["visit_truth"]
    mission = load_mission(mission_path)
    found = []
    for visit, true in zip(mission.visits, truth, strict=True):
        heading = mission.visit_heading_deg(visit)
        found.append([heading + e - true["body_heading_deg"] for e in true["exits_deg"]])
    return found


@pytest.mark.parametrize("name", ["tree6", "loop5"])
def test_a_clockwise_imu_is_refused_and_the_sample_passes(tmp_path: Path, name: str) -> None:
    config = load_config([], []).identify
    observe_mission(load_mission(SAMPLES / name), _true_exits(SAMPLES / name), config)
    negated = _negated_imu(name, tmp_path)
    with pytest.raises(MissionError, match=r"IMU heading turns the other way.*negate the IMU's yaw_rad"):
        observe_mission(load_mission(negated), _true_exits(negated), config)


def test_a_clockwise_imu_exits_2_through_the_cli(tmp_path: Path) -> None:
    mission = _negated_imu("tree6", tmp_path)
    result = CliRunner().invoke(cli, ["-q", "build-map", str(mission), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert "turns the other way" in result.output
    assert not (tmp_path / "o" / "map.json").exists()
