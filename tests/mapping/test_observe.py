"""Dead reckoning of the drive between visits from the IMU and odometry logs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipetopo.mapping.observe import held_heading_deg, observe_motion
from pipetopo.mission.logs import HeadingLog, OdometryLog


def l_shaped_drive() -> tuple[HeadingLog, OdometryLog]:
    # 2 m east (heading 0), turn on the spot, 3 m north (heading 90°), at 0.5 m/s, 10 Hz.
    t = np.arange(0.0, 14.0 + 1e-9, 0.1)
    distance = np.clip(0.5 * t, 0.0, 2.0) + np.clip(0.5 * (t - 6.0), 0.0, 3.0)
    yaw = np.where(t < 4.0, 0.0, np.where(t < 6.0, (t - 4.0) / 2.0 * math.pi / 2, math.pi / 2))
    return HeadingLog(t, yaw), OdometryLog(t, distance)


def test_l_shaped_drive() -> None:
    imu, odometry = l_shaped_drive()
    drive = observe_motion(imu, odometry, 0.0, 14.0, window_m=0.3)
    assert drive.distance_m == pytest.approx(5.0)
    assert drive.displacement_m == pytest.approx((2.0, 3.0), abs=0.03)
    assert drive.leave_heading_deg == pytest.approx(0.0, abs=1e-6)
    assert drive.arrive_heading_deg == pytest.approx(90.0, abs=1e-6)


def test_missing_logs_degrade() -> None:
    imu, odometry = l_shaped_drive()
    no_imu = observe_motion(None, odometry, 0.0, 14.0, 0.3)
    assert no_imu.distance_m == pytest.approx(5.0)
    assert no_imu.displacement_m is None and no_imu.leave_heading_deg is None
    no_odometry = observe_motion(imu, None, 0.0, 14.0, 0.3)
    assert no_odometry.distance_m is None and no_odometry.displacement_m is None
    # The heading held longest (8 s at 90° against 4 s at 0°) stands for both ends.
    assert no_odometry.leave_heading_deg == pytest.approx(90.0, abs=1e-6)
    assert no_odometry.arrive_heading_deg == pytest.approx(90.0, abs=1e-6)
    assert observe_motion(None, None, 0.0, 14.0, 0.3).leave_heading_deg is None
    assert observe_motion(imu, odometry, None, 14.0, 0.3).distance_m is None
    assert observe_motion(imu, odometry, 0.0, 99.0, 0.3).distance_m is None  # outside the log


def test_held_heading_wraps_and_ignores_the_turns() -> None:
    # A 150° turn in place through 0/360° (3 s), then 20 s of driving at 350° with 0.3° noise,
    # then a small correction; at an uneven log rate.
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(0.0, 25.0, 600))
    yaw_deg = np.where(t < 3.0, 140.0 + (t / 3.0) * 210.0, 350.0 + rng.normal(0.0, 0.3, t.size))
    yaw_deg = np.where(t > 23.0, 355.0, yaw_deg)
    imu = HeadingLog(t, np.radians(yaw_deg))
    held = held_heading_deg(imu, 0.0, 25.0)
    assert held is not None and abs((held - 350.0 + 180.0) % 360.0 - 180.0) < 0.2
    assert held_heading_deg(imu, 30.0, 40.0) is None


def test_held_heading_is_not_the_wait_after_a_capture() -> None:
    # 60 s still at 90° after the capture, then a 40 s drive at 359.6°: the drive is the pipe.
    t = np.arange(0.0, 100.0, 0.1)
    imu = HeadingLog(t, np.radians(np.where(t < 60.0, 90.0, 359.6)))
    held = held_heading_deg(imu, 0.0, 100.0)
    assert held is not None and abs((held - 359.6 + 180.0) % 360.0 - 180.0) < 0.1
    # Outside the log: no answer rather than a guess from part of the drive.
    assert held_heading_deg(imu, 50.0, 120.0) is None


def test_detected_exits_keep_their_confidence_and_width_in_heading_order(tmp_path) -> None:
    from pipetopo.config import load_config
    from pipetopo.geometry.detect_exits import Exit
    from pipetopo.mapping.observe import VisitObservation, observe_mission
    from pipetopo.mission import load_mission
    from tests.geometry.conftest import write_mission

    write_mission(tmp_path, visits=3)  # and a one-image visit
    mission = load_mission(tmp_path)
    # Out of heading order, one past 360°: sorted by heading, each keeps its own width.
    found = [Exit(370.0, 0.9, 30.0, None), Exit(200.0, 0.6, 55.0, None), Exit(90.0, 0.8, 40.0, None)]
    config = load_config([], []).identify
    with_exits = observe_mission(mission, [found, None, [90.0, 10.0], None], config)
    assert with_exits[0].exits_deg == (10.0, 90.0, 200.0)
    assert with_exits[0].exit_widths_deg == (30.0, 40.0, 55.0)
    assert with_exits[0].exit_confidences == (0.9, 0.8, 0.6)
    assert with_exits[1].exits_deg == () and with_exits[1].exit_widths_deg == ()
    # Bare headings (simulated observations) give the same exits, nothing else.
    assert with_exits[2].exits_deg == (10.0, 90.0) and with_exits[2].exit_confidences == ()
    headings_only = observe_mission(mission, [[370.0, 200.0, 90.0], None, [90.0, 10.0], None], config)
    assert [o.exits_deg for o in headings_only] == [o.exits_deg for o in with_exits]
    with pytest.raises(ValueError, match="exit_widths_deg"):
        VisitObservation("v", 0, (10.0, 90.0), exit_widths_deg=(30.0,))


def test_the_leave_width_is_that_of_the_previous_visits_exit_nearest_the_leave_heading() -> None:
    from pipetopo.mapping.observe import VisitObservation, _leave_width

    previous = VisitObservation("0000", 0, (10.0, 100.0, 350.0), exit_widths_deg=(40.0, 70.0, 55.0))
    assert _leave_width(previous, 95.0, 30.0) == 70.0
    assert _leave_width(previous, 2.0, 30.0) == 40.0  # 8° from 10°, 12° from 350°
    assert _leave_width(previous, 200.0, 30.0) is None  # no exit within 30°
    assert _leave_width(VisitObservation("0000", 0, (10.0,)), 10.0, 30.0) is None  # no widths
