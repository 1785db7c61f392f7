"""Time series logged between junctions and the queries the stages need.

Pure functions over frozen records: the CSV and MCAP readers build these, the stages query
them. Times are seconds on the mission clock; headings are unwrapped (they do not jump at
±180°) and expressed in the mission frame (0 at the first IMU sample, counter-clockwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np


def _frozen_array(values: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=np.float64)
    array.setflags(write=False)
    return array


def _check_times(t: np.ndarray, what: str) -> None:
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"{what}: t must be a non-empty 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{what}: t must be finite")
    if np.any(np.diff(t) < 0):
        raise ValueError(f"{what}: t must be non-decreasing")


@dataclass(frozen=True)
class TimeSeries:
    """What every log shares: sample times and value arrays of the same shape.

    Subclasses name their value fields in ``_series`` (each checked to have the shape of ``t``
    and frozen) and themselves in ``_what`` (the prefix of their error messages).

    Attributes
    ----------
    t
        Sample times, shape (n,), seconds, non-decreasing.
    """

    t: np.ndarray
    _what: ClassVar[str] = "time series"
    _series: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        _check_times(np.asarray(self.t), self._what)
        for name in self._series:
            values = getattr(self, name)
            if np.shape(values) != np.shape(self.t):
                raise ValueError(f"{self._what}: {name} must have the shape of t")
            object.__setattr__(self, name, _frozen_array(values))
        object.__setattr__(self, "t", _frozen_array(self.t))

    @property
    def span_s(self) -> tuple[float, float]:
        """First and last sample time (s)."""
        return float(self.t[0]), float(self.t[-1])

    @property
    def rate_hz(self) -> float:
        """Mean sample rate (Hz); 0 for a single sample."""
        duration = self.t[-1] - self.t[0]
        return float((self.t.size - 1) / duration) if duration > 0 else 0.0


@dataclass(frozen=True)
class HeadingLog(TimeSeries):
    """Robot heading over time.

    Attributes
    ----------
    t
        Sample times, shape (n,), seconds, non-decreasing.
    yaw_rad
        Unwrapped heading, shape (n,), radians, mission frame (0 at the first sample).
    source
        Which IMU variant it came from: ``yaw_rad``, ``quaternion`` or ``gyro_z``.
    """

    yaw_rad: np.ndarray
    source: str = "yaw_rad"
    _what: ClassVar[str] = "heading log"
    _series: ClassVar[tuple[str, ...]] = ("yaw_rad",)


@dataclass(frozen=True)
class OdometryLog(TimeSeries):
    """Cumulative path length from the wheel encoders.

    Attributes
    ----------
    t
        Sample times, shape (n,), seconds, non-decreasing.
    distance_m
        Cumulative path length, shape (n,), metres, non-decreasing.
    """

    distance_m: np.ndarray
    _what: ClassVar[str] = "odometry log"
    _series: ClassVar[tuple[str, ...]] = ("distance_m",)


@dataclass(frozen=True)
class RangeLog(TimeSeries):
    """Time-of-flight ranges; NaN where a sensor had no return.

    Attributes
    ----------
    t
        Sample times, shape (n,), seconds, non-decreasing.
    front_m, left_m, right_m
        Ranges, each shape (n,), metres, NaN for no return.
    """

    front_m: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray
    _what: ClassVar[str] = "range log"
    _series: ClassVar[tuple[str, ...]] = ("front_m", "left_m", "right_m")


def _interpolate(t: np.ndarray, values: np.ndarray, at: float) -> float:
    """Linear interpolation at one time by binary search: O(log n), where ``np.interp`` on a
    scalar walks its arrays (a 3-million-sample log costs milliseconds per query)."""
    right = int(np.searchsorted(t, at, side="right"))
    if right <= 0:
        return float(values[0])
    if right >= t.size:
        return float(values[-1])
    t0, t1 = t[right - 1], t[right]
    weight = 0.0 if t1 == t0 else (at - t0) / (t1 - t0)
    return float(values[right - 1] + weight * (values[right] - values[right - 1]))


def covers(log: TimeSeries, t: float, slack_s: float = 1e-6) -> bool:
    """Whether time ``t`` (s) lies within the log's span."""
    return bool(log.t[0] - slack_s <= t <= log.t[-1] + slack_s)


def heading_deg_at(log: HeadingLog, t: float) -> float | None:
    """Heading at time ``t``, linearly interpolated.

    Parameters
    ----------
    log
        The heading log.
    t
        Time on the mission clock (s).

    Returns
    -------
    float or None
        Unwrapped heading in degrees (mission frame), or None outside the log's span.
    """
    if not covers(log, t):
        return None
    return math.degrees(_interpolate(log.t, log.yaw_rad, t))


def distance_at_m(log: OdometryLog, t: float) -> float | None:
    """Cumulative path length at time ``t`` (m), or None outside the log's span."""
    if not covers(log, t):
        return None
    return _interpolate(log.t, log.distance_m, t)


def distance_between_m(log: OdometryLog, t0: float, t1: float) -> float | None:
    """Path length driven between times ``t0`` and ``t1`` (m), or None if either is uncovered."""
    d0 = distance_at_m(log, t0)
    d1 = distance_at_m(log, t1)
    if d0 is None or d1 is None:
        return None
    return d1 - d0


def ranges_at_m(log: RangeLog, t: float, tolerance_s: float = 0.5) -> dict[str, float] | None:
    """Ranges of the sample nearest to time ``t``.

    Parameters
    ----------
    log
        The range log.
    t
        Time on the mission clock (s).
    tolerance_s
        The nearest sample must be at most this far from ``t``.

    Returns
    -------
    dict or None
        ``{"front_m", "left_m", "right_m"}`` in metres (NaN for no return), or None when no
        sample lies within the tolerance.
    """
    index = int(np.searchsorted(log.t, t))
    candidates = [i for i in (index - 1, index) if 0 <= i < log.t.size]
    best = min(candidates, key=lambda i: abs(log.t[i] - t))
    if abs(log.t[best] - t) > tolerance_s:
        return None
    return {
        "front_m": float(log.front_m[best]),
        "left_m": float(log.left_m[best]),
        "right_m": float(log.right_m[best]),
    }


def heading_track_rad(
    t: np.ndarray,
    yaw_rad: np.ndarray | None = None,
    quaternion: np.ndarray | None = None,
    gyro_z_rad_s: np.ndarray | None = None,
) -> tuple[np.ndarray, str]:
    """Turn any of the contract's three IMU variants into an unwrapped heading track.

    Parameters
    ----------
    t
        Sample times, shape (n,), seconds.
    yaw_rad
        Integrated heading, shape (n,), radians.
    quaternion
        Orientation quaternions, shape (n, 4), order ``w, x, y, z``.
    gyro_z_rad_s
        Yaw rate, shape (n,), rad/s, integrated with the trapezoid rule.

    Returns
    -------
    (yaw_rad, source)
        Unwrapped heading relative to the first sample (radians), and the variant used.
        The first of ``yaw_rad``, ``quaternion``, ``gyro_z_rad_s`` given is used.
    """
    t = np.asarray(t, dtype=np.float64)
    if yaw_rad is not None:
        raw, source = np.asarray(yaw_rad, dtype=np.float64), "yaw_rad"
    elif quaternion is not None:
        q = np.asarray(quaternion, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 4:
            raise ValueError(f"quaternion must have shape (n, 4), got {q.shape}")
        raw = quaternion_yaw_rad(q)
        source = "quaternion"
    elif gyro_z_rad_s is not None:
        rate = np.asarray(gyro_z_rad_s, dtype=np.float64)
        increments = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t)
        raw = np.concatenate([[0.0], np.cumsum(increments)])
        source = "gyro_z"
    else:
        raise ValueError("one of yaw_rad, quaternion or gyro_z_rad_s is needed")
    if source != "gyro_z":
        raw = np.unwrap(raw)
    return raw - raw[0], source


def quaternion_yaw_rad(q: np.ndarray) -> np.ndarray:
    """Yaw (rad, about z, counter-clockwise, in -pi..pi) of quaternions (n, 4), order ``w, x, y, z``.

    The one home of the conversion: imu.csv's quaternion variant, the bag's Imu.orientation
    and :func:`heading_track_rad` all use it.
    """
    w, x, y, z = np.asarray(q, dtype=np.float64).T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def unit_quaternions(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions (n, 4) scaled to unit length, and the mask of those too far from one.

    A norm outside 0.5-2 is no rotation give or take a scaling error (an impossible sample):
    such a row is marked and replaced by the identity so that its yaw is defined.
    """
    q = np.asarray(q, dtype=np.float64)
    with np.errstate(over="ignore"):
        norms = np.linalg.norm(q, axis=1)
    far = ~((norms > 0.5) & (norms < 2.0))
    unit = np.where(far[:, None], np.array([1.0, 0.0, 0.0, 0.0]), q / np.where(far, 1.0, norms)[:, None])
    return unit, far


# ---------------------------------------------------------------------------------------------
# Physical bounds of a pipe robot's logs (docs/usage.md gives each with its reason)
# ---------------------------------------------------------------------------------------------

MAX_ABS_TIME_S = 1e10  # seconds: Unix time is 1.8e9; 1e10 is the year 2286 (nanoseconds are 1e18)
MAX_YAW_RATE_RAD_S = 20.0  # a crawler turns at under 2 rad/s; 20 rad/s is three turns a second
MAX_SPEED_M_S = 5.0  # pipe robots drive at well under 1 m/s
MAX_DISTANCE_M = 1e6  # a thousand kilometres of pipe in one mission is not a mission
MAX_RANGE_M = 100.0  # time-of-flight sensors reach tens of metres
MAX_ABS_YAW_RAD = 1e4  # an unwrapped heading of 1600 turns
YAW_NOISE_RAD = 0.05  # tolerance on a heading step, beyond the rate bound
DISTANCE_NOISE_M = 0.05  # tolerance on an odometry step (encoder noise)
MAX_GLITCH_FRACTION = 0.1  # more impossible samples than this and the log itself is wrong


def _wrap(angle: np.ndarray | float) -> np.ndarray:
    return np.mod(np.asarray(angle) + math.pi, 2.0 * math.pi) - math.pi


def step_bounds_ok(t0: np.ndarray, v0: np.ndarray, t1: np.ndarray, v1: np.ndarray, kind: str) -> np.ndarray:
    """Whether going from samples (t0, v0) to (t1, v1) is physically possible.

    ``kind`` is ``"heading"`` (rad; differences wrapped, |step| <= MAX_YAW_RATE dt + noise, not
    checkable beyond half a turn) or ``"distance"`` (m; 0 <= step <= MAX_SPEED dt + noise).
    """
    dt = np.abs(np.asarray(t1) - np.asarray(t0))
    if kind == "heading":
        allowed = MAX_YAW_RATE_RAD_S * dt + YAW_NOISE_RAD
        return (allowed >= math.pi) | (np.abs(_wrap(np.asarray(v1) - np.asarray(v0))) <= allowed)
    step = np.asarray(v1) - np.asarray(v0)
    return (step >= 0.0) & (step <= MAX_SPEED_M_S * dt + DISTANCE_NOISE_M)


def glitches(t: np.ndarray, values: np.ndarray, kind: str, pre_bad: np.ndarray) -> np.ndarray:
    """Samples out of their value bound (``pre_bad``, bool (n,)) or off every possible track.

    The one glitch rule of the CSV and bag readers (see :func:`too_many_glitches` for when a
    log is refused instead). ``t`` (s) and ``values`` as :func:`impossible_samples`'s.
    """
    keep = np.flatnonzero(~pre_bad)
    bad = np.array(pre_bad, dtype=bool)
    if keep.size:
        ok = step_bounds_ok(t[keep][:-1], values[keep][:-1], t[keep][1:], values[keep][1:], kind)
        if np.count_nonzero(~ok) > 2 * MAX_GLITCH_FRACTION * t.size + 2:
            # Past twice the allowed glitches the log is refused anyway: no track search.
            bad[keep[1:][~ok]] = True
            return bad
        bad[keep[impossible_samples(t[keep], values[keep], kind)]] = True
    return bad


def too_many_glitches(bad: np.ndarray) -> bool:
    """Whether a log's impossible samples (bool (n,)) are more than a glitch: the log is wrong."""
    return int(np.count_nonzero(bad)) > MAX_GLITCH_FRACTION * bad.size


def impossible_samples(t: np.ndarray, values: np.ndarray, kind: str) -> np.ndarray:
    """Samples that no physically possible track passes through (a glitch), as a bool mask.

    A track is grown from an anchor where three steps in a row are possible, forwards and
    backwards, accepting each sample reachable from the last accepted one. Linear for a clean
    log (one vectorised pass); the loop runs only where some step is impossible.

    Parameters
    ----------
    t
        Sample times (s), shape (n,), non-decreasing.
    values
        Heading (rad) or cumulative distance (m), shape (n,).
    kind
        ``"heading"`` or ``"distance"`` (see :func:`step_bounds_ok`).
    """
    t = np.asarray(t, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    bad = np.zeros(t.size, dtype=bool)
    if t.size < 2:
        return bad
    ok = step_bounds_ok(t[:-1], values[:-1], t[1:], values[1:], kind)
    if ok.all():
        return bad
    run = np.convolve(ok.astype(np.int8), np.ones(3, dtype=np.int8), mode="valid") if ok.size >= 3 else ok
    good_runs = np.flatnonzero(run == (3 if ok.size >= 3 else 1))
    anchor = int(good_runs[0]) if good_runs.size else 0
    for order in (range(anchor + 1, t.size), range(anchor - 1, -1, -1)):
        last = anchor
        for j in order:
            first, second = (last, j) if j > last else (j, last)
            if step_bounds_ok(t[first], values[first], t[second], values[second], kind):
                last = j
            else:
                bad[j] = True
    return bad


# A heading logged in degrees turns tens of "radians" at every junction (a right angle is 90):
# over one second a crawler turns under 2 rad, the bound of 20 rad/s allows it in a single
# step, but no robot keeps 10 rad/s up for a whole second; a real turn logged in degrees does
# (45 deg/s is 45 "rad" a second) whatever the sample rate.
MAX_SUSTAINED_TURN_RAD = 10.0  # in any one second of the log
SUSTAINED_WINDOW_S = 1.0
# ... and does so at this many separate turns, this far apart (s): a log in degrees turns so at
# every junction, a glitch of a few samples or a gyro pinned at full scale does once (REV5).
MIN_FAST_TURNS = 2
TURNS_APART_S = 5.0
_SPIKE_FILTER = 5  # samples: a median over five removes glitches of up to two samples


def running_median(values: np.ndarray) -> np.ndarray:
    """The median of each ``_SPIKE_FILTER`` consecutive values, shape (n - 4,): the series less
    its glitches of up to two samples (n >= 5)."""
    windows = np.lib.stride_tricks.sliding_window_view(np.asarray(values, dtype=np.float64), _SPIKE_FILTER)
    return np.median(windows, axis=1)


def _window_turns(t: np.ndarray, yaw_rad: np.ndarray, unwrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """(window start times (s), absolute heading change within ``SUSTAINED_WINDOW_S`` (rad)),
    each shape (m,), of the heading less its glitches (a running median over five samples)."""
    t = np.asarray(t, dtype=np.float64)
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    if t.size < _SPIKE_FILTER + 1:
        return t[:1], np.zeros(min(t.size, 1))
    smooth = running_median(np.unwrap(yaw) if unwrap else yaw)
    times = t[_SPIKE_FILTER // 2 : _SPIKE_FILTER // 2 + smooth.size]
    ends = np.searchsorted(times, times + SUSTAINED_WINDOW_S, side="right") - 1
    return times, np.abs(smooth[ends] - smooth)


def fastest_sustained_turn(t: np.ndarray, yaw_rad: np.ndarray, unwrap: bool = True) -> tuple[float, float]:
    """The largest heading change within ``SUSTAINED_WINDOW_S`` of a log, and where it starts.

    Parameters
    ----------
    t
        Sample times (s), shape (n,), non-decreasing.
    yaw_rad
        The heading column as logged (rad; wrapped or not), shape (n,). Unwrapped (unless
        ``unwrap`` is False: a gyro's integral never wraps), then a running median over five
        samples removes isolated glitches before the windows.

    Returns
    -------
    (turn_rad, t_s)
        The absolute change (rad) and the window's start time (s); (0, t[0]) for short logs.
    """
    times, change = _window_turns(t, yaw_rad, unwrap)
    if not change.size:
        return 0.0, 0.0
    best = int(np.argmax(change))
    return float(change[best]), float(times[best])


def fast_turns(t: np.ndarray, yaw_rad: np.ndarray, unwrap: bool = True) -> int:
    """How many separate turns (windows over ``MAX_SUSTAINED_TURN_RAD``, more than
    ``TURNS_APART_S`` from the last such window) a log makes; arguments as
    :func:`fastest_sustained_turn`'s."""
    return _count_fast(*_window_turns(t, yaw_rad, unwrap))


def _count_fast(times: np.ndarray, change: np.ndarray) -> int:
    starts = times[change > MAX_SUSTAINED_TURN_RAD]
    if not starts.size:
        return 0
    return 1 + int(np.count_nonzero(np.diff(starts) > TURNS_APART_S))


def degrees_message(t: np.ndarray, yaw_rad: np.ndarray, column: str, rate: bool = False) -> str | None:
    """Why a heading column looks like degrees, or None.

    ``t`` (s) and ``yaw_rad`` (the heading as logged, rad, shape (n,); for a gyro, its rate
    integrated: ``rate`` True, not unwrapped) as :func:`fastest_sustained_turn`'s; over the bound
    at ``MIN_FAST_TURNS`` separate turns (:func:`fast_turns`). The message names the column,
    the turn and the fix, for the readers' MissionError.
    """
    times, change = _window_turns(t, yaw_rad, unwrap=not rate)
    turns = _count_fast(times, change)
    if turns < MIN_FAST_TURNS:
        return None
    best = int(np.argmax(change))
    turn, start = float(change[best]), float(times[best])
    unit, fix = ("deg/s", "rad/s") if rate else ("degrees", "radians")
    return (
        f"column '{column}' turns {turn:.0f} rad within {SUSTAINED_WINDOW_S:g} s from t={start:.3f} s, "
        f"and over {MAX_SUSTAINED_TURN_RAD:g} rad at {turns} separate times (no robot keeps up "
        f"{MAX_SUSTAINED_TURN_RAD:g} rad/s for a second): it looks like {unit}; convert it to {fix} "
        "(x pi/180)"
    )


def gyro_degrees_message(t: np.ndarray, rate: np.ndarray, column: str) -> str | None:
    """:func:`degrees_message` of a gyro log: ``t`` (s) and ``rate`` (its yaw rate as logged,
    rad/s, shape (n,)), integrated less its glitches (a running median of the rate: a glitch of
    1e3 rad/s integrated would be a turn); None for logs too short to filter."""
    if t.size <= _SPIKE_FILTER:
        return None
    middle = t[_SPIKE_FILTER // 2 : t.size - _SPIKE_FILTER // 2]
    track = heading_track_rad(middle, gyro_z_rad_s=running_median(rate))[0]
    return degrees_message(middle, track, column, rate=True)
