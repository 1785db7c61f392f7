"""Simulated proprioceptive sensors: IMU heading, wheel odometry, time-of-flight ranges.

Each model takes the robot's true motion (piecewise-linear key points of heading and path
length over time) and returns what the sensor logs, with the configured errors. The range
model casts horizontal rays against the true 2-D shape of the junction the robot is nearest:
a disc (the fitting's core or the manhole chamber) and one strip per pipe (its width the pipe
diameter), the same solids the renderer draws, cut at the pipe axes' height.

Frames: headings in radians or degrees as named, counter-clockwise seen from above; the IMU's
heading is 0 at its first sample (the mission frame). Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipetopo.config import SimErrorsConfig

_TOUCH_M = 1e-6


def sample_times(t_end: float, rate_hz: float) -> np.ndarray:
    """Sample times ``0, 1/rate, ...`` up to and including ``t_end`` (s), shape (n,)."""
    if rate_hz <= 0.0:
        raise ValueError(f"a sample rate must be positive, got {rate_hz}")
    count = int(math.floor(t_end * rate_hz + 1e-9)) + 1
    t = np.arange(count, dtype=np.float64) / rate_hz
    if t[-1] < t_end - 1e-9:
        t = np.append(t, t_end)
    return t


def imu_heading(
    t: np.ndarray,
    key_t: np.ndarray,
    key_yaw_deg: np.ndarray,
    errors: SimErrorsConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """The logged heading: truth, plus a gyro bias, an angle random walk and white noise.

    Parameters
    ----------
    t
        Sample times (s), shape (n,), starting at 0.
    key_t, key_yaw_deg
        The true heading's key points (s; deg, unwrapped, world frame), shape (k,) each;
        linear in between.
    errors
        ``imu_bias_deg_s`` (drawn once), ``imu_random_walk_deg_sqrt_s``, ``imu_noise_deg``.
    rng
        The IMU's random source.

    Returns
    -------
    ndarray, shape (n,)
        Heading in radians, mission frame (the true heading at t = 0 is 0), unwrapped.
    """
    truth = np.interp(t, key_t, key_yaw_deg) - key_yaw_deg[0]
    bias = errors.imu_bias_deg_s * float(rng.standard_normal())
    dt = np.diff(t, prepend=t[0])
    walk = np.cumsum(errors.imu_random_walk_deg_sqrt_s * np.sqrt(dt) * rng.standard_normal(t.size))
    noise = errors.imu_noise_deg * rng.standard_normal(t.size)
    return np.radians(truth + bias * t + walk + noise)


def imu_columns(t: np.ndarray, yaw_rad: np.ndarray, variant: str) -> dict[str, np.ndarray]:
    """The columns of imu.csv for one variant (contract section 1a).

    Parameters
    ----------
    t, yaw_rad
        Sample times (s) and logged heading (rad), shape (n,) each.
    variant
        ``yaw_rad``; ``quaternion`` (qw, qx, qy, qz of a rotation about z); ``gyro_z`` (yaw
        rate by central differences, so the reader's trapezoid integration gives the heading
        back within the noise).

    Returns
    -------
    dict of column name -> ndarray (n,)
    """
    if variant == "yaw_rad":
        return {"t": t, "yaw_rad": yaw_rad}
    if variant == "quaternion":
        half = 0.5 * yaw_rad
        zero = np.zeros_like(yaw_rad)
        return {"t": t, "qw": np.cos(half), "qx": zero, "qy": zero, "qz": np.sin(half)}
    if variant == "gyro_z":
        return {"t": t, "gyro_z_rad_s": np.gradient(yaw_rad, t)}
    raise ValueError(f"IMU variant must be yaw_rad, quaternion or gyro_z, got {variant!r}")


def odometry_distance(
    t: np.ndarray,
    key_t: np.ndarray,
    key_distance_m: np.ndarray,
    errors: SimErrorsConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """The logged cumulative path length: truth times a scale error, plus random-walk noise.

    Parameters
    ----------
    t
        Sample times (s), shape (n,).
    key_t, key_distance_m
        True cumulative path length key points (s; m, non-decreasing), shape (k,) each.
    errors
        ``odometry_scale`` (drawn once) and ``odometry_noise_m_sqrt_m``.

    Returns
    -------
    ndarray, shape (n,)
        Non-decreasing distance (m), 0 at t = 0; it only grows while the robot moves.
    """
    truth = np.interp(t, key_t, key_distance_m)
    steps = np.diff(truth, prepend=truth[0])
    scale = 1.0 + errors.odometry_scale * float(rng.standard_normal())
    noise = errors.odometry_noise_m_sqrt_m * np.sqrt(steps) * rng.standard_normal(t.size)
    measured = np.maximum(steps * scale + noise, 0.0)
    return np.cumsum(measured)


@dataclass(frozen=True)
class Footprint:
    """A junction's horizontal cross-section at the pipe axes, in its own frame (centre = 0).

    Attributes
    ----------
    core_radius_m
        Radius of the central disc: the widest pipe's radius (fitting) or the chamber's.
    headings_deg, radii_m, lengths_m
        Each pipe's direction (deg, world frame), half-width and length (m), shape (p,).
    beyond_m
        How far a ray that leaves a pipe's far end still travels (the far junction's core
        radius), shape (p,).
    """

    core_radius_m: float
    headings_deg: np.ndarray
    radii_m: np.ndarray
    lengths_m: np.ndarray
    beyond_m: np.ndarray


def _strip_intervals(
    origin: np.ndarray, direction: np.ndarray, heading_deg: float, radius: float, length: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entry and exit ray parameters of a strip (a pipe from 0 to ``length``), shape (n,) each,
    and whether the exit is through the far end."""
    h = math.radians(heading_deg)
    axis = np.array([math.cos(h), math.sin(h)])
    normal = np.array([-math.sin(h), math.cos(h)])
    along0, along_d = origin @ axis, direction @ axis
    side0, side_d = origin @ normal, direction @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        a1 = np.where(along_d != 0, (0.0 - along0) / along_d, -np.inf)
        a2 = np.where(along_d != 0, (length - along0) / along_d, np.inf)
        s1 = np.where(side_d != 0, (-radius - side0) / side_d, -np.inf)
        s2 = np.where(side_d != 0, (radius - side0) / side_d, np.inf)
    # Rays parallel to a slab: inside for ever or never.
    inside_along = (along0 >= 0.0) & (along0 <= length)
    inside_side = np.abs(side0) <= radius
    a_lo = np.where(along_d != 0, np.minimum(a1, a2), np.where(inside_along, -np.inf, np.inf))
    a_hi = np.where(along_d != 0, np.maximum(a1, a2), np.where(inside_along, np.inf, -np.inf))
    s_lo = np.where(side_d != 0, np.minimum(s1, s2), np.where(inside_side, -np.inf, np.inf))
    s_hi = np.where(side_d != 0, np.maximum(s1, s2), np.where(inside_side, np.inf, -np.inf))
    t_in = np.maximum(a_lo, s_lo)
    t_out = np.minimum(a_hi, s_hi)
    through_end = (along_d > 0) & (a_hi <= s_hi)
    return t_in, t_out, through_end


def _disc_interval(origin: np.ndarray, direction: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    b = np.sum(origin * direction, axis=-1)
    c = np.sum(origin * origin, axis=-1) - radius * radius
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    t_in = np.where(disc >= 0, -b - root, np.inf)
    t_out = np.where(disc >= 0, -b + root, -np.inf)
    return t_in, t_out


def cast_rays(footprint: Footprint, origin_m: np.ndarray, heading_deg: np.ndarray) -> np.ndarray:
    """Distance along horizontal rays to the first wall.

    Parameters
    ----------
    footprint
        The junction.
    origin_m
        Ray origins (m), junction frame, shape (n, 2); each must lie inside the footprint.
    heading_deg
        Ray directions (deg, world frame), shape (n,).

    Returns
    -------
    ndarray, shape (n,)
        Distance (m). A ray leaving by a pipe's open far end goes on ``beyond_m`` more.
    """
    origin = np.asarray(origin_m, dtype=np.float64).reshape(-1, 2)
    angle = np.radians(np.asarray(heading_deg, dtype=np.float64).reshape(-1))
    direction = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    intervals = [
        (
            *_disc_interval(origin, direction, footprint.core_radius_m),
            np.zeros(len(angle), bool),
            np.zeros(len(angle)),
        )
    ]
    for k in range(footprint.headings_deg.size):
        t_in, t_out, end = _strip_intervals(
            origin,
            direction,
            float(footprint.headings_deg[k]),
            float(footprint.radii_m[k]),
            float(footprint.lengths_m[k]),
        )
        intervals.append((t_in, t_out, end, np.full(len(angle), footprint.beyond_m[k])))
    reach = np.zeros(len(angle))
    extra = np.zeros(len(angle))
    # Grow the free stretch from the origin through every solid it overlaps.
    for _ in range(len(intervals)):
        for t_in, t_out, end, beyond in intervals:
            grows = (t_in <= reach + _TOUCH_M) & (t_out > reach)
            reach = np.where(grows, t_out, reach)
            extra = np.where(grows, np.where(end, beyond, 0.0), extra)
    return reach + extra


def add_range_noise(
    ranges: np.ndarray, errors: SimErrorsConfig, max_m: float, rng: np.random.Generator
) -> np.ndarray:
    """True ranges (m) with Gaussian noise; NaN (no return) beyond ``max_m``."""
    noisy = ranges + errors.range_noise_m * rng.standard_normal(ranges.shape)
    noisy = np.maximum(noisy, 0.0)
    return np.where(ranges > max_m, np.nan, noisy)
