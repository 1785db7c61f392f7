"""A heading logged in degrees is refused at load, naming the file and the fix (HOSTILE H2)."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from pipetopo.mission.logs import fast_turns, fastest_sustained_turn

SAMPLES = Path(__file__).resolve().parents[2] / "sample_missions"


def _scaled_copy(name: str, out: Path, column: str, factor: float, file: str = "imu.csv") -> Path:
    """A copy of a sample mission with one column of one log multiplied by ``factor``."""
    mission = out / name
    shutil.copytree(SAMPLES / name, mission)
    rows = list(csv.reader((mission / file).open()))
    index = rows[0].index(column)
    for row in rows[1:]:
        row[index] = repr(float(row[index]) * factor)
    with (mission / file).open("w", newline="") as handle:
        csv.writer(handle).writerows(rows)
    return mission


@pytest.mark.parametrize("name", ["tree6", "loop5"])
def test_yaw_in_degrees_is_refused_naming_the_fix(tmp_path: Path, name: str) -> None:
    mission = _scaled_copy(name, tmp_path, "yaw_rad", 180.0 / math.pi)
    with pytest.raises(MissionError, match="looks like degrees; convert it to radians") as caught:
        load_mission(mission)
    assert caught.value.path == mission / "imu.csv"


def test_yaw_in_degrees_exits_2_through_the_cli(tmp_path: Path) -> None:
    mission = _scaled_copy("tree6", tmp_path, "yaw_rad", 180.0 / math.pi)
    result = CliRunner().invoke(cli, ["-q", "build-map", str(mission), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert "imu.csv" in result.output and "degrees" in result.output
    assert not (tmp_path / "o" / "map.json").exists()


@pytest.mark.parametrize("name", ["tree6", "loop5"])
def test_the_samples_in_radians_are_read(name: str) -> None:
    assert load_mission(SAMPLES / name).imu is not None


def _imu_at(rate_hz: float, turn_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """A log of four 90-degree turns (rad) at ``turn_rate`` rad/s, sampled at ``rate_hz``."""
    t = np.arange(0.0, 60.0, 1.0 / rate_hz)
    yaw = np.zeros_like(t)
    for start in (5.0, 20.0, 35.0, 50.0):
        yaw += np.clip((t - start) * turn_rate, 0.0, math.pi / 2)
    return t, yaw


@pytest.mark.parametrize("rate_hz", [5.0, 10.0, 20.0, 200.0])
def test_a_fast_turn_in_radians_passes_and_in_degrees_not(rate_hz: float) -> None:
    t, yaw = _imu_at(rate_hz, turn_rate=2.0)  # a crawler's fastest
    assert fastest_sustained_turn(t, yaw)[0] <= 2.0 + 1e-9
    # The simulator's 45 deg/s. At 5 Hz a turn of 30 deg/s steps 6 "rad" a sample, which
    # unwrapping folds to -0.28: a log that slow and that coarse is not caught (docs/usage.md).
    degrees = np.degrees(_imu_at(rate_hz, turn_rate=math.radians(45.0))[1])
    assert fastest_sustained_turn(t, degrees)[0] > 10.0


def test_glitches_of_two_samples_are_not_a_unit() -> None:
    t, yaw = _imu_at(20.0, turn_rate=1.0)
    for i in range(50, t.size, 97):
        yaw[i : i + 2] += 3.0  # spikes the glitch rule drops
    assert fastest_sustained_turn(t, yaw)[0] < 2.0


def test_gyro_in_degrees_per_second_is_refused(tmp_path: Path) -> None:
    mission = tmp_path / "tree6"
    shutil.copytree(SAMPLES / "tree6", mission)
    t, yaw = _imu_at(20.0, turn_rate=0.8)
    rate = np.degrees(np.gradient(yaw, t))
    np.savetxt(
        mission / "imu.csv", np.column_stack([t, rate]), delimiter=",", header="t,gyro_z_rad_s", comments=""
    )
    with pytest.raises(MissionError, match="looks like deg/s; convert it to rad/s"):
        load_mission(mission)


def test_pans_in_radians_are_named_in_the_warning(tmp_path: Path) -> None:
    mission = tmp_path / "tree6"
    shutil.copytree(SAMPLES / "tree6", mission)
    for frames in (mission / "junctions").glob("*/frames.csv"):
        rows = list(csv.reader(frames.open()))
        index = rows[0].index("pan_deg")
        for row in rows[1:]:
            row[index] = repr(math.radians(float(row[index])))
        with frames.open("w", newline="") as handle:
            csv.writer(handle).writerows(rows)
    warnings = load_mission(mission).warnings
    assert any("11 of those visits' frames.csv pan_deg look like radians" in w for w in warnings), warnings
    assert not any("look like radians" in w for w in load_mission(SAMPLES / "tree6").warnings)


def test_a_gyro_glitch_is_dropped_not_taken_for_degrees(tmp_path: Path) -> None:
    mission = tmp_path / "tree6"
    shutil.copytree(SAMPLES / "tree6", mission)
    t, yaw = _imu_at(20.0, turn_rate=0.8)
    rate = np.gradient(yaw, t)
    rate[300] = 1000.0  # one impossible sample: 50 rad if integrated
    table = np.column_stack([t, rate])
    np.savetxt(mission / "imu.csv", table, delimiter=",", header="t,gyro_z_rad_s", comments="")
    loaded = load_mission(mission)
    assert any("1 impossible sample(s) dropped" in w for w in loaded.warnings), loaded.warnings


def _with_imu(tmp_path: Path, header: str, t: np.ndarray, values: np.ndarray) -> Path:
    mission = tmp_path / "tree6"
    shutil.copytree(SAMPLES / "tree6", mission)
    np.savetxt(mission / "imu.csv", np.column_stack([t, values]), delimiter=",", header=header, comments="")
    return mission


def test_one_run_of_glitches_is_not_a_unit(tmp_path: Path) -> None:
    # REV5: a gyro pinned at full scale for 0.35 s, and five garbage headings, each once: they
    # turn over 10 rad in a second, but at one time, where a log in degrees does so at every turn.
    t, yaw = _imu_at(100.0, turn_rate=0.8)
    rate = np.gradient(yaw, t)
    rate[4000:4035] = math.radians(2000.0)
    assert fastest_sustained_turn(t, np.cumsum(rate) * 0.01, unwrap=False)[0] > 10.0
    loaded = load_mission(_with_imu(tmp_path / "gyro", "t,gyro_z_rad_s", t, rate))
    assert any("35 impossible sample(s) dropped" in w for w in loaded.warnings), loaded.warnings
    t, yaw = _imu_at(20.0, turn_rate=0.8)
    yaw[600:605] = [-346.5, -274.3, -46.5, 351.9, 150.2]
    assert fast_turns(t, yaw) <= 1
    load_mission(_with_imu(tmp_path / "yaw", "t,yaw_rad", t, yaw))


@pytest.mark.parametrize("rate_hz", [1.0, 2.0, 8.0])
def test_a_slow_gyro_log_in_degrees_per_second_is_refused(tmp_path: Path, rate_hz: float) -> None:
    # A gyro's integral never wraps: unwrapping it folded a 1-8 Hz log's steps (REV5).
    t, yaw = _imu_at(rate_hz, turn_rate=math.radians(45.0))
    rate = np.degrees(np.gradient(yaw, t))
    assert fast_turns(t, yaw * 180.0 / math.pi, unwrap=False) == 4
    with pytest.raises(MissionError, match=r"at 4 separate times .* looks like deg/s"):
        load_mission(_with_imu(tmp_path, "t,gyro_z_rad_s", t, rate))
