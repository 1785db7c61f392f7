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


def _scale_csv(path: Path, factor: float, every: int = 1) -> None:
    lines = path.read_text().splitlines()
    rows = [
        f"{float(line.split(',', 1)[0]) * factor:.4f},{line.split(',', 1)[1]}" for line in lines[1::every]
    ]
    path.write_text("\n".join([lines[0], *rows]) + "\n")


def _clock_warnings(warnings) -> list[str]:
    return [w for w in warnings if " spans t=" in w or "have no sample within" in w]


def test_a_log_in_milliseconds_is_warned_of_naming_both_spans(tmp_path: Path) -> None:
    # Before: read silently; the map had 11 nodes for 6 (hu3 D11).
    shutil.copytree(TREE6, tmp_path / "m")
    _scale_csv(tmp_path / "m" / "imu.csv", 1000.0)
    warnings = _clock_warnings(load_mission(tmp_path / "m", CONFIG).warnings)
    assert warnings == [
        "imu.csv spans t=0 to 238632 s, 1006 times the images' t=1 to 238.132 s: are its times in "
        "milliseconds (or microseconds)? logs are stamped in seconds, on the images' clock"
    ]


def test_a_bag_topic_in_milliseconds_is_warned_of_naming_the_topic(tmp_path: Path) -> None:
    mission = load_mission(TREE6, CONFIG)
    odometry = mission.odometry
    scaled = dataclasses.replace(odometry, t=np.asarray(odometry.t) * 1000.0)
    convert(dataclasses.replace(mission, odometry=scaled), tmp_path / "m.mcap", "mcap", CONFIG)
    warnings = _clock_warnings(load_mission(tmp_path / "m.mcap", CONFIG).warnings)
    assert len(warnings) == 1 and warnings[0].startswith(f"topic {CONFIG.topics.odometry} spans t=0 to ")


def test_a_log_sampled_coarser_than_the_bursts_is_warned_of(tmp_path: Path) -> None:
    # One sample every 50 s in seconds (a 20 Hz log thinned 1000 times): the span fits, the
    # bursts (5.5 s) mostly fall between samples: t = 0, 50, ..., 200 covers 9 visits, and only
    # 0002 (47.6-53.1 s) and 0004 (95.1-100.6 s) hold one within 0.5 s.
    shutil.copytree(TREE6, tmp_path / "m")
    _scale_csv(tmp_path / "m" / "imu.csv", 1.0, every=1000)
    warnings = _clock_warnings(load_mission(tmp_path / "m", CONFIG).warnings)
    assert len(warnings) == 1
    assert warnings[0].startswith("imu.csv: 7 of the 9 visits it covers have no sample within 0.5 s")
    assert "(it samples every 50 s at the median)" in warnings[0]


@pytest.mark.parametrize("preset", ["default", "sim-easy", "sim-realistic", "sim-hard"])
@pytest.mark.parametrize("imu", ["yaw_rad", "quaternion", "gyro_z"])
def test_no_sample_or_simulated_mission_trips_the_clock_warnings(
    tmp_path: Path, preset: str, imu: str
) -> None:
    from pipetopo.config import load_config
    from pipetopo.simulate.layouts import random_layout
    from pipetopo.simulate.run import simulate
    from pipetopo.simulate.write import write_mission
    from tests.simulate.conftest import TINY, stand_in_render

    config = load_config(() if preset == "default" else (preset,), [*TINY, f"simulate.logs.imu={imu}"])
    sim = simulate(random_layout(7, 1, 5), config, 5, renderer=stand_in_render)
    write_mission(sim, tmp_path / "m")
    assert _clock_warnings(load_mission(tmp_path / "m", CONFIG).warnings) == []
    if preset == "default" and imu == "yaw_rad":
        for sample in (TREE6, REPO / "sample_missions" / "loop5"):
            assert _clock_warnings(load_mission(sample, CONFIG).warnings) == []


def _keep_plateau_ends(path: Path) -> None:
    """A log written on change (deadband-compressed): of each run of equal values only its first
    and last sample are kept, so nothing is logged while the robot stands (hu3 R3B-4)."""
    lines = path.read_text().splitlines()
    rows, values = lines[1:], [line.split(",")[1] for line in lines[1:]]
    kept = [
        row
        for i, row in enumerate(rows)
        if i in (0, len(rows) - 1) or values[i] != values[i - 1] or values[i] != values[i + 1]
    ]
    path.write_text("\n".join([lines[0], *kept]) + "\n")


def test_an_odometry_log_silent_while_the_robot_stands_is_not_warned_of(tmp_path: Path) -> None:
    # Before: "9 of the 11 visits it covers have no sample within 0.5 s of their burst (it
    # samples every 0.1 s at the median) ...; times in milliseconds?", on every command.
    shutil.copytree(TREE6, tmp_path / "m")
    _keep_plateau_ends(tmp_path / "m" / "odometry.csv")
    mission = load_mission(tmp_path / "m", CONFIG)
    assert mission.odometry.t.size < load_mission(TREE6, CONFIG).odometry.t.size - 900
    assert _clock_warnings(mission.warnings) == []
    convert(mission, tmp_path / "m.mcap", "mcap", CONFIG)  # a ROS node publishing only on change
    assert _clock_warnings(load_mission(tmp_path / "m.mcap", CONFIG).warnings) == []


def test_a_heading_log_written_on_change_is_not_warned_of(tmp_path: Path) -> None:
    # An IMU heading written when it moves 0.02 rad from the last written value: silent through
    # each burst (the camera turns, the body does not), 4774 samples -> 367.
    shutil.copytree(TREE6, tmp_path / "m")
    lines = (tmp_path / "m" / "imu.csv").read_text().splitlines()
    kept, last = [lines[1]], float(lines[1].split(",")[1])
    for line in lines[2:]:
        if abs(float(line.split(",")[1]) - last) > 0.02:
            kept.append(line)
            last = float(line.split(",")[1])
    (tmp_path / "m" / "imu.csv").write_text("\n".join([lines[0], *kept]) + "\n")
    mission = load_mission(tmp_path / "m", CONFIG)
    assert mission.imu.t.size < 400
    assert _clock_warnings(mission.warnings) == []


def test_a_fast_log_with_gaps_at_bursts_it_changes_across_is_warned_of_as_gaps() -> None:
    from pipetopo.mission.clocks import clock_warnings
    from pipetopo.mission.logs import OdometryLog

    visits = load_mission(TREE6, CONFIG).visits
    t = np.arange(0.0, visits[-1].end_time + 5.0, 0.1)
    near = np.zeros(t.size, dtype=bool)
    for visit in visits:
        near |= (t > visit.start_time - 1.0) & (t < visit.end_time + 1.0)
    t = t[~near]
    moving = OdometryLog(t=t, distance_m=0.3 * t)  # still driving across every gap: not a standstill
    warnings = clock_warnings(visits, {"odometry.csv": moving})
    assert len(warnings) == 1 and warnings[0].startswith("odometry.csv: 11 of the 11 visits it covers")
    assert "(it samples every 0.1 s at the median)" in warnings[0]
    assert warnings[0].endswith("gaps in the log?") and "milliseconds" not in warnings[0]
    # The same times, 3 cm a sample while driving and none across each gap (the robot stood).
    steps = np.where(np.diff(t) < 0.15, 0.03, 0.0)
    standing = OdometryLog(t=t, distance_m=np.concatenate([[0.0], np.cumsum(steps)]))
    assert clock_warnings(visits, {"odometry.csv": standing}) == []
