"""Images and logs on different clocks are refused at load, naming both time ranges."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from pipetopo.mission.logs import HeadingLog
from tests.conftest import REPO

CONFIG = default_config().mission
TREE6 = REPO / "sample_missions" / "tree6"
WALL = 1.7e9  # a wall-clock stamp (2023) beside simulation time starting near 0


def _shift_csv(path: Path, offset: float) -> None:
    lines = path.read_text().splitlines()
    rows = [f"{float(line.split(',', 1)[0]) + offset:.6f},{line.split(',', 1)[1]}" for line in lines[1:]]
    path.write_text("\n".join([lines[0], *rows]) + "\n")


def test_a_folder_log_on_another_clock_is_refused_naming_both_ranges(tmp_path: Path) -> None:
    shutil.copytree(TREE6, tmp_path / "m")
    _shift_csv(tmp_path / "m" / "imu.csv", WALL)
    mission = load_mission(TREE6, CONFIG)
    first, last = mission.visits[0].start_time, mission.visits[-1].end_time
    with pytest.raises(MissionError) as caught:
        load_mission(tmp_path / "m", CONFIG)
    message = caught.value.message
    assert message.startswith("imu.csv spans t=1700000000.")
    assert f"the images t={first:.6f} to {last:.6f} s" in message and "different clocks" in message


def test_a_log_that_overlaps_some_visits_still_loads(tmp_path: Path) -> None:
    shutil.copytree(TREE6, tmp_path / "m")
    mission = load_mission(TREE6, CONFIG)
    # The odometry starts half way through the mission: the early visits are not covered.
    half = 0.5 * (mission.visits[0].start_time + mission.visits[-1].end_time)
    lines = (tmp_path / "m" / "odometry.csv").read_text().splitlines()
    kept = [line for line in lines[1:] if float(line.split(",")[0]) >= half]
    (tmp_path / "m" / "odometry.csv").write_text("\n".join([lines[0], *kept]) + "\n")
    loaded = load_mission(tmp_path / "m", CONFIG)
    assert any("not covered by the odometry log" in w for w in loaded.warnings)


def test_a_bag_topic_on_another_clock_is_refused_naming_the_topic(tmp_path: Path) -> None:
    mission = load_mission(TREE6, CONFIG)
    imu = mission.imu
    shifted = HeadingLog(t=np.asarray(imu.t) + WALL, yaw_rad=imu.yaw_rad, source=imu.source)
    convert(dataclasses.replace(mission, imu=shifted), tmp_path / "m.mcap", "mcap", CONFIG)
    with pytest.raises(MissionError) as caught:
        load_mission(tmp_path / "m.mcap", CONFIG)
    message = caught.value.message
    assert message.startswith(f"topic {CONFIG.topics.imu} spans t=")
    assert f"to {mission.visits[-1].end_time:.6f} s: no overlap at all" in message
