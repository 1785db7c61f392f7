"""The images and the logs of a mission must share a clock: checked at load, in every form.

A recorder that stamps images in simulation time and the IMU in wall time (or a log copied from
another day) gives logs that overlap no image at all: every heading and distance looked up for a
visit would be clamped to the log's first or last sample. That is refused at load, naming both
time ranges, instead of one "not covered" warning per visit and a map built on nothing.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

from pipetopo.errors import MissionError
from pipetopo.mission.logs import TimeSeries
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
