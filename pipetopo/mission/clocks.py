"""The images and the logs of a mission must share a clock: checked at load, in every form.

A recorder that stamps images in simulation time and the IMU in wall time (or a log copied from
another day) gives logs that overlap no image at all: every heading and distance looked up for a
visit would be clamped to the log's first or last sample. That is refused at load, naming both
time ranges, instead of one "not covered" warning per visit and a map built on nothing. A log
that overlaps the images but whose times are in another unit (milliseconds) is warned of
(:func:`clock_warnings`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from pipetopo.errors import MissionError
from pipetopo.mission.logs import (
    DISTANCE_NOISE_M,
    YAW_NOISE_RAD,
    HeadingLog,
    OdometryLog,
    TimeSeries,
)
from pipetopo.mission.model import Visit


def image_span(visits: Iterable[Visit]) -> tuple[float, float] | None:
    """First and last capture time (s) of the visits that have times, or None."""
    timed = [v for v in visits if v.has_times]
    if not timed:
        return None
    return min(v.start_time for v in timed), max(v.end_time for v in timed)


def check_clocks(visits: Iterable[Visit], logs: Mapping[str, TimeSeries | None], where: Path) -> None:
    """Refuse a log whose time range and the images' share no instant.

    Parameters
    ----------
    visits
        The mission's visits (those without capture times are not compared).
    logs
        Each log by the name to give it in the message (``imu.csv``, ``topic /imu``); None
        where absent.
    where
        The file or folder the error names.

    Raises
    ------
    MissionError
        Naming the log, its range and the images' range (s).
    """
    span = image_span(visits)
    if span is None:
        return
    first, last = span
    for name, log in logs.items():
        if log is None:
            continue
        start, end = float(log.t[0]), float(log.t[-1])
        if end < first or start > last:
            raise MissionError(
                f"{name} spans t={start:.6f} to {end:.6f} s but the images t={first:.6f} to "
                f"{last:.6f} s: no overlap at all, so the log and the images are on different "
                "clocks (e.g. one in simulation time, one in wall time) or from different "
                "recordings; stamp both with one clock",
                where,
            )


# A log records the mission: the drive in, the bursts, the drive out, a few times the images'
# span. A log in milliseconds spans 1000 times the mission, in microseconds a million times:
# a hundredfold leaves a decade below the smallest such slip...
MAX_SPAN_RATIO = 100.0
# ...and an hour beyond the images keeps a short mission's long drive to its one junction
# (a ten-minute drive to a five-second burst is 120 times) from being taken for one.
MAX_BEYOND_S = 3600.0
# Every sample within this much of a burst counts as the burst's: a log at 1 Hz or faster (the
# slowest the reader's rate checks have in mind, pipetopo/mission/logs.py) always has one.
BURST_MARGIN_S = 0.5


def _still(log: TimeSeries) -> tuple[np.ndarray, float] | None:
    """The log's value and the change within its noise that is no change (a standstill), or None.

    A log written on change (or deadband-compressed) is silent while its value stands: odometry
    while the wheels stand, a heading while the body does not turn (the camera turns alone).
    """
    if isinstance(log, OdometryLog):
        return np.asarray(log.distance_m, dtype=np.float64), DISTANCE_NOISE_M
    if isinstance(log, HeadingLog):
        return np.asarray(log.yaw_rad, dtype=np.float64), YAW_NOISE_RAD
    return None


def _unsampled(visits: list[Visit], log: TimeSeries, t: np.ndarray, step: float) -> list[Visit]:
    """The visits no sample of ``log`` (times ``t``, median interval ``step``, s) lies within
    BURST_MARGIN_S of (their burst), except, in a log sampled faster than that margin, those it
    is silent across because its value did not change (the samples either side of the gap within
    its noise): interpolating across such a gap is exact. In a slower log an equal value either
    side proves nothing."""
    starts = np.array([v.start_time for v in visits]) - BURST_MARGIN_S
    ends = np.array([v.end_time for v in visits]) + BURST_MARGIN_S
    before = np.searchsorted(t, starts, side="left")
    inside = np.searchsorted(t, ends, side="right") - before
    missed = inside == 0
    still = _still(log)
    if still is not None and visits and step <= BURST_MARGIN_S:
        values, noise = still
        last = np.clip(before - 1, 0, t.size - 1)  # the last sample before the gap, the next after it
        following = np.clip(before, 0, t.size - 1)
        missed &= np.abs(values[following] - values[last]) > noise
    return [visit for visit, miss in zip(visits, missed, strict=True) if miss]


def clock_warnings(visits: Iterable[Visit], logs: Mapping[str, TimeSeries | None]) -> list[str]:
    """Warn of a log whose times do not fit the images' though they overlap (a unit slip).

    A log far longer than the images (over MAX_SPAN_RATIO times their span, and over
    MAX_BEYOND_S beyond them) is named with the likely slip; otherwise a log whose samples miss
    most visits' bursts (more than half of the visits it covers) is named with its median
    sampling interval: every heading or distance at those visits is interpolated across it.

    Parameters
    ----------
    visits
        The mission's visits (those without capture times are not compared).
    logs
        Each log by the name to give it (``imu.csv``, ``topic /imu``); None where absent.
    """
    timed = [v for v in visits if v.has_times]
    if not timed:
        return []
    first, last = min(v.start_time for v in timed), max(v.end_time for v in timed)
    found = []
    for name, log in logs.items():
        if log is None or len(log.t) < 2:
            continue
        t = np.asarray(log.t, dtype=np.float64)
        start, end = float(t[0]), float(t[-1])
        beyond = max(first - start, end - last)
        if end - start > MAX_SPAN_RATIO * (last - first) and beyond > MAX_BEYOND_S:
            found.append(
                f"{name} spans t={start:.6g} to {end:.6g} s, {(end - start) / max(last - first, 1e-9):.0f} "
                f"times the images' t={first:.6g} to {last:.6g} s: are its times in milliseconds "
                "(or microseconds)? logs are stamped in seconds, on the images' clock"
            )
            continue
        covered = [v for v in timed if start <= v.start_time and v.end_time <= end]
        step = float(np.median(np.diff(t)))
        missed = _unsampled(covered, log, t, step)
        if covered and 2 * len(missed) > len(covered):
            # Only a log sampled slower than the margin can be a unit slip; a fast one has gaps.
            slow = step > BURST_MARGIN_S
            found.append(
                f"{name}: {len(missed)} of the {len(covered)} visits it covers have no sample within "
                f"{BURST_MARGIN_S:g} s of their burst{'' if slow else ' though its value changes across it'} "
                f"(it samples every {step:.3g} s at the median): their headings or distances are "
                f"interpolated across the gaps; {'times in milliseconds?' if slow else 'gaps in the log?'}"
            )
    return found


def bag_log_names(
    chosen: Mapping[str, str], imu: TimeSeries | None, odometry: TimeSeries | None, ranges: TimeSeries | None
) -> dict[str, TimeSeries | None]:
    """A bag's logs by their topics (``chosen``: role -> topic, as ``mission.topics`` resolved)."""
    ranged = ", ".join(name for role, name in sorted(chosen.items()) if role.startswith("range_"))
    return {
        f"topic {chosen.get('imu')}": imu,
        f"topic {chosen.get('odometry')}": odometry,
        f"the range topics ({ranged})": ranges,
    }
