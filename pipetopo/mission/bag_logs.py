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
from pipetopo.mission import logs as bounds
from pipetopo.mission.bounds import unwrap_pans
from pipetopo.mission.logs import HeadingLog, OdometryLog, RangeLog, heading_track_rad


def _drop_glitches(bad: np.ndarray, topic: str, bound: str, where: Path, warnings: list[str]) -> None:
    """The CSV readers' rule (pipetopo.mission.csvlogs): a few impossible samples are dropped and
    named, more than ``MAX_GLITCH_FRACTION`` of the log is an error."""
    count = int(np.count_nonzero(bad))
    if count == 0:
        return
    first = int(np.flatnonzero(bad)[0])
    if bounds.too_many_glitches(bad):
        raise MissionError(
            f"topic {topic}: {count} of {bad.size} samples are impossible for a pipe robot "
            f"({bound}), the first is message {first} in time order",
            where,
        )
    warnings.append(
        f"topic {topic}: {count} impossible sample(s) dropped ({bound}), the first is message "
        f"{first} in time order"
    )


def heading_log(
    t: np.ndarray,
    quaternions: np.ndarray,
    orientation_known: np.ndarray,
    gyro_z: np.ndarray,
    topic: str,
    where: Path,
    warnings: list[str],
) -> HeadingLog | None:
    """Heading from sensor_msgs/Imu: the orientation (w, x, y, z; shape (n, 4)) where every sample
    has one (``orientation_covariance[0] != -1`` and a non-zero quaternion), else
    angular_velocity.z (rad/s) integrated (trapezoid rule). ``t`` in seconds, shape (n,).

    Samples no pipe robot can produce are dropped as the CSV reader drops them (a yaw step beyond
    ``MAX_YAW_RATE_RAD_S``, a quaternion norm outside 0.5-2; a yaw rate beyond the bound).
    """
    if len(t) == 0:
        return None
    order = np.argsort(t, kind="stable")
    times, gyro = np.asarray(t, dtype=np.float64)[order], np.asarray(gyro_z, dtype=np.float64)[order]
    q = np.asarray(quaternions, dtype=np.float64)[order]
    norms = np.linalg.norm(q, axis=1)
    rate_bound = f"yaw rate over {bounds.MAX_YAW_RATE_RAD_S:g} rad/s"
    if np.all(orientation_known) and np.all(norms > 1e-9):
        if not np.all(np.isfinite(q)):
            raise MissionError(f"topic {topic}: orientation is not finite", where)
        unit, far = bounds.unit_quaternions(q)
        bad = bounds.glitches(times, bounds.quaternion_yaw_rad(unit), "heading", far)
        _drop_glitches(bad, topic, f"quaternion norm outside 0.5-2 or {rate_bound}", where, warnings)
        yaw, source = heading_track_rad(times[~bad], quaternion=unit[~bad])
    else:
        if not np.all(np.isfinite(gyro)):
            raise MissionError(f"topic {topic}: angular_velocity.z is not finite", where)
        degrees = bounds.gyro_degrees_message(times, gyro, "angular_velocity.z")
        if degrees is not None:
            raise MissionError(f"topic {topic}: {degrees}", where)
        bad = np.abs(gyro) > bounds.MAX_YAW_RATE_RAD_S
        _drop_glitches(bad, topic, rate_bound, where, warnings)
        yaw, source = heading_track_rad(times[~bad], gyro_z_rad_s=gyro[~bad])
    return HeadingLog(t=times[~bad], yaw_rad=yaw, source=source)


def odometry_log(
    t: np.ndarray, positions: np.ndarray, topic: str, where: Path, warnings: list[str]
) -> OdometryLog | None:
    """Path length of nav_msgs/Odometry's pose track (positions (n, 3), m): the summed lengths of
    its segments, from 0. Poses off every possible track (a jump faster than ``MAX_SPEED_M_S``)
    are dropped first, as the CSV reader drops such distances."""
    if len(t) == 0:
        return None
    order = np.argsort(t, kind="stable")
    times = np.asarray(t, dtype=np.float64)[order]
    xyz = np.asarray(positions, dtype=np.float64)[order]
    if not np.all(np.isfinite(xyz)):
        raise MissionError(f"topic {topic}: a pose position is not finite", where)
    bad = _off_track(times, xyz)
    _drop_glitches(bad, topic, f"a jump faster than {bounds.MAX_SPEED_M_S:g} m/s", where, warnings)
    times, xyz = times[~bad], xyz[~bad]
    steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    return OdometryLog(t=times, distance_m=np.concatenate([[0.0], np.cumsum(steps)]))


def _off_track(t: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Poses no robot reaches from its neighbours: a step longer than MAX_SPEED dt + noise.

    A teleported pose makes two long steps (there and back): the pose between them is the one
    dropped, where its neighbours are within reach of each other.
    """
    bad = np.zeros(t.size, dtype=bool)
    if t.size < 3:
        return bad
    reach = bounds.MAX_SPEED_M_S * np.diff(t) + bounds.DISTANCE_NOISE_M
    long = np.linalg.norm(np.diff(xyz, axis=0), axis=1) > reach
    for i in np.flatnonzero(long[:-1] & long[1:]):
        span = bounds.MAX_SPEED_M_S * (t[i + 2] - t[i]) + bounds.DISTANCE_NOISE_M
        if np.linalg.norm(xyz[i + 2] - xyz[i]) <= span:
            bad[i + 1] = True
    return bad


def range_log(series: dict[str, tuple[np.ndarray, np.ndarray]]) -> RangeLog | None:
    """One RangeLog of the front, left and right Range topics (times s, ranges m).

    The first present topic's times are the log's; the others take their nearest sample within
    half that topic's median interval (NaN where none, and NaN for no return: inf or NaN).
    """
    present = [k for k in ("front_m", "left_m", "right_m") if k in series and len(series[k][0])]
    if not present:
        return None
    order = np.argsort(series[present[0]][0], kind="stable")
    t = np.asarray(series[present[0]][0], dtype=np.float64)[order]
    columns = {}
    for key in ("front_m", "left_m", "right_m"):
        if key not in present:
            columns[key] = np.full(t.size, np.nan)
            continue
        own = np.argsort(series[key][0], kind="stable")
        times = np.asarray(series[key][0], dtype=np.float64)[own]
        values = np.asarray(series[key][1], dtype=np.float64)[own]
        values = np.where(np.isfinite(values), values, np.nan)
        gaps = np.diff(times)
        tolerance = 0.5 * float(np.median(gaps)) if gaps.size else math.inf
        index = np.clip(np.searchsorted(times, t), 0, times.size - 1)
        before = np.clip(index - 1, 0, times.size - 1)
        nearest = np.where(np.abs(times[before] - t) <= np.abs(times[index] - t), before, index)
        columns[key] = np.where(np.abs(times[nearest] - t) <= max(tolerance, 1e-9), values[nearest], np.nan)
    return RangeLog(t=t, **columns)


def pans_deg(pan_t: np.ndarray, pan_rad: np.ndarray, frame_t: np.ndarray) -> np.ndarray | None:
    """Camera pan (deg) at each frame time, interpolated in the JointState log (unwrapped over the
    samples that span the visit), or None when the log does not cover the visit."""
    if pan_t.size == 0 or frame_t[0] < pan_t[0] - 1e-6 or frame_t[-1] > pan_t[-1] + 1e-6:
        return None
    first = max(int(np.searchsorted(pan_t, frame_t[0], side="right")) - 1, 0)
    last = min(int(np.searchsorted(pan_t, frame_t[-1], side="left")) + 1, pan_t.size)
    t, values = pan_t[first:last], unwrap_pans(pan_rad[first:last], turn=2.0 * math.pi)
    if t.size == 1:
        return np.full(frame_t.size, math.degrees(float(values[0])))
    return np.degrees(np.interp(frame_t, t, values))


def partial_pan_note(pan_t: np.ndarray, frame_t: np.ndarray, topic: str, visit: str) -> str | None:
    """Say so where a per-image pan log skips some images of a visit (their pans are interpolated).

    A pan log is per image where every sample within the visit lies at an image's stamp (as
    pipetopo writes it, one JointState per logged image); images without a sample of their own
    then get :func:`pans_deg`'s interpolation, which a later conversion would keep as logged.
    ``pan_t``, ``frame_t``: sorted times (s). None when nothing is interpolated that way.
    """
    tolerance = 1e-6  # s: stamps are nanoseconds, times their float seconds
    inside = pan_t[(pan_t >= frame_t[0] - tolerance) & (pan_t <= frame_t[-1] + tolerance)]
    if inside.size == 0:
        return None
    nearest = np.abs(frame_t[:, None] - inside[None, :]) <= tolerance
    if not nearest.any(axis=0).all():
        return None  # samples between the images: a joint log at its own rate, interpolation is right
    missing = np.flatnonzero(~nearest.any(axis=1))
    if missing.size == 0:
        return None
    shown = ", ".join(str(int(i)) for i in missing[:8]) + (" ..." if missing.size > 8 else "")
    return (
        f"visit {visit}: {topic} logs the pan of {frame_t.size - missing.size} of its "
        f"{frame_t.size} images; image(s) {shown} have none and get pans interpolated between "
        "their neighbours (a conversion keeps those as logged pans)"
    )
