"""What identification sees of one visit: the per-visit observation record.

A :class:`VisitObservation` gathers, for one visit, everything the identification core uses
apart from appearance: the exits seen (headings), the IMU heading at capture start, and what the
logs say about the drive from the previous visit (distance, dead-reckoned displacement, the
headings on leaving and on arriving). :func:`observe_motion` derives the drive from the IMU and
odometry logs (pure: arrays in, records out); missing logs leave the fields None.

Frames: headings are degrees, counter-clockwise seen from above, in the mission frame as the
IMU reports it (drift included); when a mission has no IMU, the exits are in the visit's own
frame (0 = body heading at capture start) and ``heading_deg`` is None.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipetopo.angles import circular_mean_deg, wrap180
from pipetopo.config import IdentifyConfig
from pipetopo.errors import MissionError
from pipetopo.mapping import conventions
from pipetopo.mission.logs import HeadingLog, OdometryLog, distance_at_m
from pipetopo.mission.model import Mission

if TYPE_CHECKING:  # the detector's module (and OpenCV) only where exits are found
    from pipetopo.geometry.detect_exits import Exit


@dataclass(frozen=True)
class VisitObservation:
    """One visit as the identification core sees it.

    Attributes
    ----------
    visit
        The visit's name.
    index
        Position in the mission, from 0.
    exits_deg
        Exit headings seen at this visit, degrees in [0, 360): mission frame (raw IMU, drift
        included) when ``heading_deg`` is known, else the visit's own frame (0 = body heading at
        capture start).
    heading_deg
        IMU body heading at capture start (deg, mission frame, unwrapped), or None (no IMU).
    time_s
        Capture start on the mission clock (s), or None.
    distance_m
        Odometry path length from the previous visit (m), or None (first visit, no odometry).
    odometry_m
        Cumulative odometry at capture start (m), or None.
    displacement_m
        Dead-reckoned displacement (dx, dy) from the previous visit (m, raw IMU mission frame),
        odometry increments integrated along the IMU heading; None without both logs.
    leave_heading_deg
        Travel heading (deg, raw IMU frame) just after leaving the previous visit, or None.
    arrive_heading_deg
        Travel heading (deg, raw IMU frame) just before arriving at this visit, or None.
    weight
        How much the visit's exits are trusted, in (0, 1]: the burst's ``Panorama.weight``
        (1.0, or ``stitch.open_burst_weight`` when the burst does not close the circle).
    closes_circle
        Whether the visit's burst covered the full circle (``Panorama.closes_circle``).
    exit_confidences, exit_widths_deg
        Per exit, in ``exits_deg`` order, the detector's confidence (0..1) and the opening's
        angular width at half depth (deg), or empty where not known (observations simulated
        from headings). A dip holding two pipe mouths a few degrees apart reads wider than one
        mouth (on rendered KY4 a median 55° against 39°, docs/exits_large.md), so
        identification may take a visit one exit short as a merged pair at its wide exits.
    leave_exit_width_deg
        Width at half depth (deg) of the previous visit's exit nearest ``leave_heading_deg``
        (within ``identify.departure_tolerance_deg``): how wide the dip the robot left by
        looked. None where widths or the leave heading are not known.
    """

    visit: str
    index: int
    exits_deg: tuple[float, ...]
    heading_deg: float | None = None
    time_s: float | None = None
    distance_m: float | None = None
    odometry_m: float | None = None
    displacement_m: tuple[float, float] | None = None
    leave_heading_deg: float | None = None
    arrive_heading_deg: float | None = None
    weight: float = 1.0
    closes_circle: bool = True
    exit_confidences: tuple[float, ...] = ()
    exit_widths_deg: tuple[float, ...] = ()
    leave_exit_width_deg: float | None = None

    def __post_init__(self) -> None:
        # Zero would leave a node exit with no heading at all; the weights scale evidence.
        if not 0.0 < self.weight <= 1.0:
            raise ValueError(f"visit {self.visit}: exits weight {self.weight} is not in (0, 1]")
        for name in ("exit_confidences", "exit_widths_deg"):
            values = getattr(self, name)
            if values and len(values) != len(self.exits_deg):
                raise ValueError(f"visit {self.visit}: {len(values)} {name} for {len(self.exits_deg)} exits")

    @property
    def has_imu(self) -> bool:
        return self.heading_deg is not None


def odometry_gap(observations: Sequence[VisitObservation]) -> str:
    """Why no drive between ``observations`` has an odometry length, for the warnings that say
    so (identification's, the schematic map's): ``"drives"`` where the log was read at some
    capture time but covers none of the drives, ``"times"`` where no visit has a capture time
    to read it at, else ``"log"`` (no log, or one that covers no capture time)."""
    if any(o.odometry_m is not None for o in observations):
        return "drives"
    if all(o.time_s is None for o in observations):
        return "times"
    return "log"


@dataclass(frozen=True)
class Drive:
    """The drive between two visits, from the logs.

    Attributes
    ----------
    distance_m
        Path length (m) or None.
    displacement_m
        (dx, dy) in metres, raw IMU mission frame, or None.
    leave_heading_deg, arrive_heading_deg
        Mean travel heading over the first / last ``window_m`` of the drive (deg), or None.
    """

    distance_m: float | None
    displacement_m: tuple[float, float] | None
    leave_heading_deg: float | None
    arrive_heading_deg: float | None


def held_heading_deg(
    imu: HeadingLog, t0: float, t1: float, bin_deg: float = 1.0, half_width_deg: float = 3.0
) -> float | None:
    """The heading the robot held longest between ``t0`` and ``t1`` (deg, IMU frame), or None.

    Without odometry the drive cannot be told from the turns in place at either end; but a
    robot drives a straight pipe at one heading for most of the time between two stops, so the
    heading held longest in the later half of that time (the peak of a circular, time-weighted
    histogram, refined by the mean of the samples near it) is the pipe's heading at both ends.
    """
    if t0 < imu.t[0] - 1.0 or t1 > imu.t[-1] + 1.0:
        return None  # the log does not cover the drive (a second's slack for its sample rate)
    # The later half only: a robot may wait long after a capture before it turns and drives,
    # and that wait would outweigh the drive; the settle before the next capture is short.
    inside = (imu.t >= 0.5 * (t0 + t1)) & (imu.t <= t1)
    if np.count_nonzero(inside) < 2:
        return None
    t = imu.t[inside]
    weight = np.gradient(t)  # each sample's share of the time, whatever the log rate
    degrees = np.mod(np.degrees(imu.yaw_rad[inside]), 360.0)
    bins = int(round(360.0 / bin_deg))
    histogram = np.bincount((degrees / bin_deg).astype(int) % bins, weights=weight, minlength=bins)
    reach = int(math.ceil(half_width_deg / bin_deg))
    kernel_sum = sum(np.roll(histogram, k) for k in range(-reach, reach + 1))
    peak = (int(np.argmax(kernel_sum)) + 0.5) * bin_deg
    near = np.abs(np.mod(degrees - peak + 180.0, 360.0) - 180.0) <= half_width_deg
    centre = circular_mean_deg(degrees[near], weight[near])
    # Mean shift in a narrower window: the peak's neighbourhood may reach a brief heading
    # nearby (a correction before the stop) that the held heading should not average in.
    for _ in range(5):
        if centre is None:
            return None
        offset = np.mod(degrees - centre + 180.0, 360.0) - 180.0
        near = np.abs(offset) <= 0.5 * half_width_deg
        centre = circular_mean_deg(degrees[near], weight[near])
    return centre


def observe_motion(
    imu: HeadingLog | None,
    odometry: OdometryLog | None,
    t0: float | None,
    t1: float | None,
    window_m: float,
) -> Drive:
    """Dead-reckon the drive from time ``t0`` (end of a visit) to ``t1`` (start of the next).

    Odometry increments are integrated along the IMU heading (midpoint of each increment).

    Parameters
    ----------
    imu, odometry
        The logs, either may be None.
    t0, t1
        Times on the mission clock (s); None gives an empty drive.
    window_m
        Path length (m) at each end of the drive over which the leave / arrive heading is
        averaged.

    Returns
    -------
    Drive
        Fields None where the logs do not tell; without odometry, the leave and arrive headings
        are both the heading held longest (:func:`held_heading_deg`).
    """
    if t0 is None or t1 is None or t1 < t0:
        return Drive(None, None, None, None)
    if odometry is None:
        held = held_heading_deg(imu, t0, t1) if imu is not None else None
        return Drive(None, None, held, held)
    t = odometry.t
    if t0 < t[0] - 1e-6 or t1 > t[-1] + 1e-6:
        return Drive(None, None, None, None)
    inside = (t > t0) & (t < t1)
    times = np.concatenate([[t0], t[inside], [t1]])
    distance = np.interp(times, t, odometry.distance_m)
    total = float(distance[-1] - distance[0])
    if imu is None:
        return Drive(total, None, None, None)
    if times[0] < imu.t[0] - 1e-6 or times[-1] > imu.t[-1] + 1e-6:
        return Drive(total, None, None, None)
    step = np.diff(distance)
    middle = 0.5 * (times[1:] + times[:-1])
    heading = np.interp(middle, imu.t, imu.yaw_rad)
    dx = float(np.sum(step * np.cos(heading)))
    dy = float(np.sum(step * np.sin(heading)))
    travelled = np.cumsum(step) - 0.5 * step
    head_deg = np.degrees(heading)
    window = max(window_m, 1e-9)
    leave = circular_mean_deg(head_deg, step * (travelled <= window))
    arrive = circular_mean_deg(head_deg, step * (travelled >= total - window))
    return Drive(total, (dx, dy), leave, arrive)


def _sorted_exits(
    found: Sequence[float] | Sequence[Exit],
) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """(headings in [0, 360), confidences, widths), sorted by heading; the last two empty for
    bare headings."""
    if found and all(hasattr(e, "heading_deg") for e in found):
        rows = sorted((float(e.heading_deg) % 360.0, float(e.confidence), float(e.width_deg)) for e in found)  # type: ignore[union-attr]
        return tuple(r[0] for r in rows), tuple(r[1] for r in rows), tuple(r[2] for r in rows)
    return tuple(sorted(float(h) % 360.0 for h in found)), (), ()  # type: ignore[arg-type]


def observe_mission(
    mission: Mission, exits: Sequence[Sequence[float] | Sequence[Exit] | None], config: IdentifyConfig
) -> tuple[VisitObservation, ...]:
    """The observation of every visit of a mission.

    Parameters
    ----------
    mission
        The mission (its logs are queried; no image is read).
    exits
        Per visit, the exits found: their headings (deg: mission frame when the IMU gave the
        panorama's heading, else the visit's own frame), or the detector's
        :class:`~pipetopo.geometry.detect_exits.Exit` records (their confidences and widths
        are kept too); None where the geometry failed.
    config
        The ``identify`` section (``leave_window_m``).

    Returns
    -------
    tuple of VisitObservation

    Raises
    ------
    ValueError
        If ``exits`` does not have one entry per visit.
    MissionError
        If the IMU's turns mirror the panoramas' (a clockwise heading, or pans of the wrong
        sign: :mod:`pipetopo.mapping.conventions`).
    """
    if len(exits) != len(mission.visits):
        raise ValueError(f"{len(exits)} exit lists for {len(mission.visits)} visits")
    observations: list[VisitObservation] = []
    previous_end: float | None = None
    for visit, found in zip(mission.visits, exits, strict=True):
        heading = mission.visit_heading_deg(visit)
        drive = (
            observe_motion(
                mission.imu, mission.odometry, previous_end, visit.start_time, config.leave_window_m
            )
            if visit.index > 0
            else Drive(None, None, None, None)
        )
        odometry = None
        if mission.odometry is not None and visit.start_time is not None:
            odometry = distance_at_m(mission.odometry, visit.start_time)
        headings, confidences, widths = _sorted_exits(found) if found is not None else ((), (), ())
        observations.append(
            VisitObservation(
                visit=visit.name,
                index=visit.index,
                exits_deg=headings,
                heading_deg=heading,
                time_s=visit.start_time,
                distance_m=drive.distance_m if visit.index > 0 else None,
                odometry_m=odometry,
                displacement_m=drive.displacement_m if heading is not None else None,
                leave_heading_deg=drive.leave_heading_deg if heading is not None else None,
                arrive_heading_deg=drive.arrive_heading_deg if heading is not None else None,
                exit_confidences=confidences,
                exit_widths_deg=widths,
                leave_exit_width_deg=_leave_width(
                    observations[-1] if observations else None,
                    drive.leave_heading_deg if heading is not None else None,
                    config.departure_tolerance_deg,
                ),
            )
        )
        previous_end = visit.end_time
    _check_turn_sense(mission, observations)
    return tuple(observations)


def _check_turn_sense(mission: Mission, observations: Sequence[VisitObservation]) -> None:
    """Refuse an IMU that turns clockwise against the panoramas (:mod:`.conventions`)."""
    if mission.imu is None:
        return
    following = [*observations[1:], None]
    fit = conventions.turn_sense_fit(
        [o.visit for o in observations],
        [o.heading_deg for o in observations],
        [o.exits_deg for o in observations],
        [o.arrive_heading_deg for o in observations],
        [n.leave_heading_deg if n is not None else None for n in following],
    )
    message = conventions.mirrored_message(fit, mission.imu.source)
    if message is not None:
        raise MissionError(message, mission.root)


def _leave_width(
    previous: VisitObservation | None, leave_deg: float | None, tolerance_deg: float
) -> float | None:
    """Width (deg) of ``previous``'s exit nearest the leave heading ``leave_deg`` (both in the
    raw IMU frame), within ``tolerance_deg``; None when not known."""
    if previous is None or leave_deg is None or not previous.exit_widths_deg:
        return None
    best: tuple[float, float] | None = None
    for e, w in zip(previous.exits_deg, previous.exit_widths_deg, strict=True):
        gap = abs(wrap180(e - leave_deg))
        if gap <= tolerance_deg and (best is None or gap < best[0]):
            best = (gap, w)
    return None if best is None else best[1]
