"""The identification's warnings say what is missing and why, and only when it is missing."""

from __future__ import annotations

import dataclasses

from pipetopo.config import default_config
from pipetopo.mapping import identify
from tests.mapping.identify.handmade import observe

POSITIONS = {"A": (0.0, 0.0), "B": (10.0, 0.0), "C": (10.0, 8.0)}
PIPES = [("A", "B"), ("B", "C")]
ROUTE = ["A", "B", "C", "B", "A"]
CONFIG = default_config().identify


def _odometry_warnings(observations) -> list[str]:
    result = identify.run(observations, CONFIG)
    return [w for w in result.warnings if "odometry" in w]


def test_a_first_visit_without_capture_time_is_not_a_mission_without_odometry() -> None:
    # Before: "no odometry: no pipe lengths and no dead-reckoned positions", read off the first
    # visit alone, though every drive after it has its length.
    observations = observe(POSITIONS, PIPES, ROUTE)
    observations[0] = dataclasses.replace(observations[0], time_s=None, odometry_m=None)
    assert all(o.distance_m is not None for o in observations[1:])
    assert _odometry_warnings(observations) == []
    # The pipes have their lengths all the same.
    result = identify.run(observations, CONFIG)
    assert sorted(round(e.length_sum / e.length_count) for e in result.edges) == [8, 10]


def test_no_capture_times_are_named_as_the_reason() -> None:
    observations = [
        dataclasses.replace(o, time_s=None, odometry_m=None, distance_m=None, displacement_m=None)
        for o in observe(POSITIONS, PIPES, ROUTE)
    ]
    assert _odometry_warnings(observations) == [
        "no odometry between visits (the visits have no capture times to read the odometry at): "
        "no pipe lengths and no dead-reckoned positions"
    ]


def test_no_odometry_reading_with_capture_times() -> None:
    observations = [
        dataclasses.replace(o, odometry_m=None, distance_m=None, displacement_m=None)
        for o in observe(POSITIONS, PIPES, ROUTE)
    ]
    assert _odometry_warnings(observations) == [
        "no odometry between visits (no odometry log, or one that covers no capture time): "
        "no pipe lengths and no dead-reckoned positions"
    ]


def test_readings_at_the_visits_but_none_of_the_drives_are_named() -> None:
    # The log read at each capture start, but none of the drives between visits (as
    # build_map's test of the same case): no pipe lengths, though the first visit has a reading.
    observations = [
        dataclasses.replace(o, distance_m=None, displacement_m=None) for o in observe(POSITIONS, PIPES, ROUTE)
    ]
    assert observations[0].odometry_m is not None
    assert _odometry_warnings(observations) == [
        "no odometry between visits (the odometry log covers none of the drives between visits): "
        "no pipe lengths and no dead-reckoned positions"
    ]


def _imu_warnings(observations) -> list[str]:
    return [w for w in identify.run(observations, CONFIG).warnings if "IMU" in w]


def test_the_imu_warning_reads_every_visit() -> None:
    # Before: read off the first visit alone: "no IMU heading" for a mission whose first visit
    # lacked a heading (no capture time), and nothing where a later visit lacked one.
    observations = observe(POSITIONS, PIPES, ROUTE)
    assert _imu_warnings(observations) == []
    first_only = [dataclasses.replace(observations[0], heading_deg=None), *observations[1:]]
    assert _imu_warnings(first_only) == [
        "1 of 5 visits has no IMU heading (visit 0000): its exits are aligned by appearance and "
        "exit pattern only"
    ]
    later = [*observations[:3], *(dataclasses.replace(o, heading_deg=None) for o in observations[3:])]
    assert _imu_warnings(later)[0].startswith("2 of 5 visits have no IMU heading (visit 0003, 0004)")
    none = [dataclasses.replace(o, heading_deg=None) for o in observations]
    assert _imu_warnings(none) == ["no IMU heading: exits are aligned by appearance and exit pattern only"]
