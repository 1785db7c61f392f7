"""Log queries against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipetopo.mission.logs import (
    HeadingLog,
    OdometryLog,
    RangeLog,
    TimeSeries,
    distance_between_m,
    heading_deg_at,
    heading_track_rad,
    ranges_at_m,
)


def test_heading_is_interpolated_and_none_outside() -> None:
    log = HeadingLog(t=np.array([0.0, 10.0]), yaw_rad=np.array([0.0, math.pi]))
    assert heading_deg_at(log, 5.0) == pytest.approx(90.0)
    assert heading_deg_at(log, -1.0) is None and heading_deg_at(log, 10.5) is None


def test_yaw_track_is_unwrapped_and_relative_to_the_first_sample() -> None:
    t = np.arange(5.0)
    wrapped = np.array([3.0, -3.1, -2.9, 3.0, 2.8])  # crosses +-pi twice
    yaw, source = heading_track_rad(t, yaw_rad=wrapped)
    assert source == "yaw_rad"
    expected = np.unwrap(wrapped) - wrapped[0]
    np.testing.assert_allclose(yaw, expected)
    assert np.max(np.abs(np.diff(yaw))) < 0.5


def test_quaternion_yaw_by_hand() -> None:
    angles = np.radians([10.0, 100.0, 179.0, -179.0])
    q = np.stack([np.cos(angles / 2), np.zeros(4), np.zeros(4), np.sin(angles / 2)], axis=1)
    yaw, _ = heading_track_rad(np.arange(4.0), quaternion=q)
    np.testing.assert_allclose(np.degrees(yaw), [0.0, 90.0, 169.0, 171.0], atol=1e-9)


def test_gyro_is_integrated_with_the_trapezoid_rule() -> None:
    t = np.array([0.0, 1.0, 3.0])
    yaw, source = heading_track_rad(t, gyro_z_rad_s=np.array([0.0, 1.0, 1.0]))
    assert source == "gyro_z"
    np.testing.assert_allclose(yaw, [0.0, 0.5, 2.5])


def test_distance_between_times() -> None:
    log = OdometryLog(t=np.array([0.0, 2.0, 4.0]), distance_m=np.array([0.0, 1.0, 4.0]))
    assert distance_between_m(log, 1.0, 3.0) == pytest.approx(2.5 - 0.5)
    assert distance_between_m(log, 1.0, 5.0) is None


def test_ranges_nearest_sample_within_tolerance() -> None:
    log = RangeLog(
        t=np.array([0.0, 1.0]),
        front_m=np.array([1.0, np.nan]),
        left_m=np.array([0.1, 0.2]),
        right_m=np.array([0.3, 0.4]),
    )
    near = ranges_at_m(log, 0.8)
    assert near is not None and math.isnan(near["front_m"]) and near["left_m"] == 0.2
    assert ranges_at_m(log, 0.1)["front_m"] == 1.0
    assert ranges_at_m(log, 3.0) is None


def test_logs_refuse_bad_arrays() -> None:
    with pytest.raises(ValueError, match="non-decreasing"):
        HeadingLog(t=np.array([1.0, 0.0]), yaw_rad=np.zeros(2))
    with pytest.raises(ValueError, match="shape of t"):
        OdometryLog(t=np.array([0.0, 1.0]), distance_m=np.zeros(3))
    log = HeadingLog(t=np.array([0.0, 1.0]), yaw_rad=np.zeros(2))
    with pytest.raises(ValueError):
        log.yaw_rad[0] = 1.0  # the arrays are read-only


def test_every_log_shares_the_time_series_checks() -> None:
    t = np.array([0.0, 2.0, 4.0])
    logs = [
        HeadingLog(t, np.zeros(3)),
        OdometryLog(t, np.arange(3.0)),
        RangeLog(t, np.ones(3), np.full(3, np.nan), np.ones(3)),
    ]
    for log in logs:
        assert isinstance(log, TimeSeries)
        assert log.span_s == (0.0, 4.0) and log.rate_hz == pytest.approx(0.5)
        for name in ("t", *log._series):
            with pytest.raises(ValueError):
                getattr(log, name)[0] = 1.0  # frozen: the arrays are read-only
    with pytest.raises(ValueError, match="range log: left_m must have the shape of t"):
        RangeLog(t, np.ones(3), np.ones(2), np.ones(3))
    with pytest.raises(ValueError, match="odometry log: t must be non-decreasing"):
        OdometryLog(t[::-1], np.arange(3.0))
    assert HeadingLog(np.array([5.0]), np.zeros(1)).rate_hz == 0.0


def test_impossible_samples_find_glitches_wherever_they_are() -> None:
    from pipetopo.mission.logs import impossible_samples

    t = np.arange(200) * 0.01  # 100 Hz: a heading step may be at most 0.25 rad
    heading = 0.5 * t  # a slow, steady turn
    assert not impossible_samples(t, heading, "heading").any()
    for where in (0, 57, 199):  # at the start, inside, at the end
        glitched = heading.copy()
        glitched[where] += 2.0
        assert list(np.flatnonzero(impossible_samples(t, glitched, "heading"))) == [where]
    # Headings that wrap at ±π are one turn, not a glitch.
    wrapped = np.angle(np.exp(1j * (3.0 + 2.0 * t)))
    assert not impossible_samples(t, wrapped, "heading").any()
    # Odometry: a dip and a jump are glitches; a reset half way makes half the log impossible.
    distance = 0.2 * t
    distance[[30, 120]] = [0.0, 50.0]
    assert list(np.flatnonzero(impossible_samples(t, distance, "distance"))) == [30, 120]
    reset = np.where(t < 1.0, 0.2 * t, 0.2 * t - 0.2)
    assert impossible_samples(t, reset, "distance").sum() >= 90


def test_a_slow_log_cannot_show_a_fast_turn() -> None:
    from pipetopo.mission.logs import impossible_samples

    t = np.arange(10.0)  # 1 Hz: 20 rad/s allows any heading between samples
    assert not impossible_samples(t, np.array([0.0, 3.0] * 5), "heading").any()
