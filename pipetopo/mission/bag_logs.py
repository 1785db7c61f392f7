"""The logs of a mission bag as the model's log records (contract section 1b).

Samples collected from messages (times in seconds on the mission clock) become the same
:class:`HeadingLog`, :class:`OdometryLog` and :class:`RangeLog` the CSV reader builds, so every
stage after reading is unchanged.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipetopo.errors import MissionError
from pipetopo.mission.logs import HeadingLog, OdometryLog, RangeLog, heading_track_rad


def _sorted(t: list[float], *columns: list) -> tuple[np.ndarray, ...]:
    times = np.asarray(t, dtype=np.float64)
    order = np.argsort(times, kind="stable")
    return (times[order], *(np.asarray(c, dtype=np.float64)[order] for c in columns))


def heading_log(
    t: list[float],
    quaternions: list[tuple[float, float, float, float]],
    orientation_known: list[bool],
    gyro_z: list[float],
    topic: str,
    where: Path,
) -> HeadingLog | None:
    """Heading from sensor_msgs/Imu: the orientation (w, x, y, z) where every sample has one
    (``orientation_covariance[0] != -1`` and a non-zero quaternion), else angular_velocity.z
    integrated (trapezoid rule)."""
    if not t:
        return None
    times, gyro = _sorted(t, gyro_z)
    q = np.asarray(quaternions, dtype=np.float64)[np.argsort(np.asarray(t), kind="stable")]
    norms = np.linalg.norm(q, axis=1)
    known = np.asarray(orientation_known, dtype=bool)
    if known.all() and np.all(norms > 1e-9):
        yaw, source = heading_track_rad(times, quaternion=q / norms[:, None])
    else:
        if not np.all(np.isfinite(gyro)):
            raise MissionError(f"topic {topic}: angular_velocity.z is not finite", where)
        yaw, source = heading_track_rad(times, gyro_z_rad_s=gyro)
    if not np.all(np.isfinite(yaw)):
        raise MissionError(f"topic {topic}: orientation is not finite", where)
    return HeadingLog(t=times, yaw_rad=yaw, source=source)


def odometry_log(
    t: list[float], positions: list[tuple[float, float, float]], topic: str, where: Path
) -> OdometryLog | None:
    """Path length of nav_msgs/Odometry's pose track: the summed lengths of its segments (m, from 0)."""
    if not t:
        return None
    order = np.argsort(np.asarray(t), kind="stable")
    times = np.asarray(t, dtype=np.float64)[order]
    xyz = np.asarray(positions, dtype=np.float64)[order]
    if not np.all(np.isfinite(xyz)):
        raise MissionError(f"topic {topic}: a pose position is not finite", where)
    steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    return OdometryLog(t=times, distance_m=np.concatenate([[0.0], np.cumsum(steps)]))


def range_log(series: dict[str, tuple[list[float], list[float]]]) -> RangeLog | None:
    """One RangeLog of the front, left and right Range topics.

    The first present topic's times are the log's; the others take their nearest sample within
    half that topic's median interval (NaN where none, and NaN for no return: inf or NaN).
    """
    present = [k for k in ("front_m", "left_m", "right_m") if series.get(k) and series[k][0]]
    if not present:
        return None
    reference = series[present[0]]
    t, _ = _sorted(*reference)
    columns = {}
    for key in ("front_m", "left_m", "right_m"):
        if key not in present:
            columns[key] = np.full(t.size, np.nan)
            continue
        times, values = _sorted(*series[key])
        values = np.where(np.isfinite(values), values, np.nan)
        gaps = np.diff(times)
        tolerance = 0.5 * float(np.median(gaps)) if gaps.size else math.inf
        index = np.clip(np.searchsorted(times, t), 0, times.size - 1)
        before = np.clip(index - 1, 0, times.size - 1)
        nearest = np.where(np.abs(times[before] - t) <= np.abs(times[index] - t), before, index)
        picked = values[nearest]
        columns[key] = np.where(np.abs(times[nearest] - t) <= max(tolerance, 1e-9), picked, np.nan)
    return RangeLog(t=t, **columns)


def pans_deg(pan_t: np.ndarray, pan_rad: np.ndarray, frame_t: np.ndarray) -> np.ndarray | None:
    """Camera pan (deg) at each frame time, interpolated in the JointState log (unwrapped over the
    samples that span the visit), or None when the log does not cover the visit."""
    if pan_t.size == 0 or frame_t[0] < pan_t[0] - 1e-6 or frame_t[-1] > pan_t[-1] + 1e-6:
        return None
    first = max(int(np.searchsorted(pan_t, frame_t[0], side="right")) - 1, 0)
    last = min(int(np.searchsorted(pan_t, frame_t[-1], side="left")) + 1, pan_t.size)
    t, values = pan_t[first:last], np.unwrap(pan_rad[first:last])
    if t.size == 1:
        return np.full(frame_t.size, math.degrees(float(values[0])))
    return np.degrees(np.interp(frame_t, t, values))
