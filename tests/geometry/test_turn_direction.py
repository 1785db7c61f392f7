"""Pans of the wrong sign are refused: the bursts' pairs match only the other way (HOSTILE H1)."""

from __future__ import annotations

import csv
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.config import load_config
from pipetopo.errors import MissionError
from pipetopo.geometry.turn_direction import StepCheck, check_steps, mission_message
from pipetopo.mission import load_mission
from pipetopo.mission.images import decode_grey
from pipetopo.pipeline.geometry_stage import process_visits

SAMPLES = Path(__file__).resolve().parents[2] / "sample_missions"


def _negated_pans(name: str, out: Path) -> Path:
    mission = out / name
    shutil.copytree(SAMPLES / name, mission)
    for frames in (mission / "junctions").glob("*/frames.csv"):
        rows = list(csv.reader(frames.open()))
        index = rows[0].index("pan_deg")
        for row in rows[1:]:
            row[index] = repr(-float(row[index]))
        with frames.open("w", newline="") as handle:
            csv.writer(handle).writerows(rows)
    return mission


def _negated_step(name: str, out: Path) -> Path:
    """Pans not logged (frames.csv keeps file,t) and capture.yaw_step_deg of the wrong sign."""
    mission = out / name
    shutil.copytree(SAMPLES / name, mission)
    for frames in (mission / "junctions").glob("*/frames.csv"):
        rows = [row[:2] for row in csv.reader(frames.open())]
        with frames.open("w", newline="") as handle:
            csv.writer(handle).writerows(rows)
    text = (mission / "mission.yaml").read_text()
    (mission / "mission.yaml").write_text(re.sub(r"yaw_step_deg: *", "yaw_step_deg: -", text))
    return mission


def _checks(path: Path) -> list[StepCheck]:
    mission, config = load_mission(path), load_config([], [])
    size = (mission.camera.width, mission.camera.height)
    return [
        check_steps(
            [decode_grey(f.source, "uint8", size, config.mission.max_image_pixels) for f in v.frames],
            v.pans_deg,
            mission.camera,
            config.stitch,
        )
        for v in mission.visits
    ]


def test_the_pairs_match_at_the_logged_steps_and_not_reversed(tmp_path: Path) -> None:
    right, wrong = _checks(SAMPLES / "tree6"), _checks(_negated_pans("tree6", tmp_path))
    assert sum(c.nominal for c in right) > 2 * sum(c.reversed for c in right)
    assert not any(c.says_reversed for c in right)
    assert sum(c.says_reversed for c in wrong) > len(wrong) / 2
    # Mirrored: what matched at the logged steps matches at the reversed ones.
    assert [c.reversed for c in wrong] == [c.nominal for c in right]


def test_the_mission_decides_not_a_visit() -> None:
    fix = "negate them"
    reversed_ = StepCheck(12, 0, 5)
    # Two of five visits reversed is not most of them.
    assert mission_message({"a": reversed_, "b": reversed_}, 5, fix) is None
    assert "3 of 5 visits" in (mission_message(dict.fromkeys("abc", reversed_), 5, fix) or "")
    # Most visits fail, but their pairs match no better the other way: a dark mission.
    assert mission_message(dict.fromkeys("abc", StepCheck(12, 2, 3)), 4, fix) is None
    # A camera off its axis: every pair fails both ways, and the few chance matches of a long
    # mission (6 reversed of 720 pairs, 2 at the logged steps) are no evidence (REV5).
    chance = {f"{k:04d}": StepCheck(12, int(k < 2), int(k < 6)) for k in range(60)}
    assert mission_message(chance, 65, fix) is None


@pytest.mark.parametrize("name", ["tree6", "loop5"])
def test_pans_of_the_wrong_sign_are_refused_naming_frames_csv(tmp_path: Path, name: str) -> None:
    mission = load_mission(_negated_pans(name, tmp_path))
    with pytest.raises(MissionError, match=r"logged pans .* turn the other way: negate them") as caught:
        process_visits(mission, load_config([], []), None)
    assert caught.value.path is not None and caught.value.path.name == "frames.csv"


def test_a_yaw_step_of_the_wrong_sign_exits_2_through_the_cli(tmp_path: Path) -> None:
    mission = _negated_step("tree6", tmp_path)
    result = CliRunner().invoke(cli, ["-q", "build-map", str(mission), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert "mission.yaml" in result.output and "set it to 30" in result.output
    assert not (tmp_path / "o" / "map.json").exists()
