"""Do the IMU and the panoramas turn the same way? A check of the mission's sign conventions.

At each junction the IMU says how the robot's travel turned from arriving to leaving; the
panorama shows the pipes it arrived by and left by. Both are angles in the body frame at the
capture, counter-clockwise by the contract. Where the IMU's heading is clockwise (yaw_rad of the
opposite sign), or the camera's pans are (frames.csv pan_deg, capture.yaw_step_deg), the
arrival and departure the IMU gives are mirrored in the body frame: they fall where the panorama
has no pipe, and where the mirror image of the junction has one. A junction symmetric about the
robot's axis (a T entered by its stem) fits both ways and says nothing; the others vote.

Pure: angle arrays in, a :class:`TurnSenseFit` out (pipetopo.mapping.observe calls it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pipetopo.angles import wrap180

# A pipe the IMU says was driven must be within this of an exit seen (deg): the identification's
# own tolerance on an IMU heading against an exit (identify.imu_tolerance_deg, 20°)...
FIT_DEG = 20.0
# ...and, to vote, the mirror reading must miss every exit by twice that.
MISS_DEG = 40.0
# The mirror reading wins a mission where at least this many pipes vote for it...
MIN_VOTES = 3
# ...and the reading as logged gets at most this share of the votes (else the panoramas are
# merely poor, not mirrored).
MAX_LOGGED_SHARE = 0.2


@dataclass(frozen=True)
class TurnSenseFit:
    """How many driven pipes fit the logged turn sense better, how many the mirrored one.

    Attributes
    ----------
    logged, mirrored
        Votes: pipes (an arrival or a departure at a visit) that fit an exit seen within
        ``FIT_DEG`` as logged while the mirror misses by ``MISS_DEG``, and the reverse.
    mirrored_visits
        Names of the visits whose pipes voted for the mirror (for messages).
    """

    logged: int
    mirrored: int
    mirrored_visits: tuple[str, ...] = ()

    @property
    def mirrored_wins(self) -> bool:
        """Whether the IMU and the panoramas turn opposite ways (see the module's thresholds)."""
        votes = self.logged + self.mirrored
        return self.mirrored >= MIN_VOTES and self.logged <= MAX_LOGGED_SHARE * votes


def _nearest_deg(angle: float, exits: Sequence[float]) -> float:
    return min((abs(wrap180(angle - e)) for e in exits), default=math.inf)


def turn_sense_fit(
    names: Sequence[str],
    heading_deg: Sequence[float | None],
    exits_deg: Sequence[Sequence[float]],
    arrive_deg: Sequence[float | None],
    leave_deg: Sequence[float | None],
) -> TurnSenseFit:
    """Count the driven pipes that fit the IMU's turn sense as logged, and mirrored.

    Parameters
    ----------
    names
        The visits' names, shape (n,).
    heading_deg
        Body heading at each capture start (deg, IMU frame), or None (no IMU there).
    exits_deg
        Exits seen at each visit (deg, IMU frame: the body heading plus each exit's angle in
        the panorama).
    arrive_deg
        Travel heading on arriving at each visit (deg, IMU frame), or None.
    leave_deg
        Travel heading on leaving each visit (deg, IMU frame; the next drive's first metres),
        or None (the last visit).

    Returns
    -------
    TurnSenseFit
    """
    logged = mirrored = 0
    voted: list[str] = []
    for i, name in enumerate(names):
        h, exits = heading_deg[i], exits_deg[i]
        if h is None or not exits:
            continue
        # The pipes driven, as angles in the body frame: the arrival behind, the departure.
        driven = [
            d - h
            for d in ((arrive_deg[i] + 180.0) if arrive_deg[i] is not None else None, leave_deg[i])
            if d is not None
        ]
        body_exits = [e - h for e in exits]
        for angle in driven:
            as_logged, mirror = _nearest_deg(angle, body_exits), _nearest_deg(-angle, body_exits)
            if as_logged <= FIT_DEG and mirror > MISS_DEG:
                logged += 1
            elif mirror <= FIT_DEG and as_logged > MISS_DEG:
                mirrored += 1
                if name not in voted:
                    voted.append(name)
    return TurnSenseFit(logged, mirrored, tuple(voted))


def mirrored_message(fit: TurnSenseFit, source: str) -> str | None:
    """Why the IMU and the panoramas look to turn opposite ways, or None.

    ``source``: the IMU variant (``HeadingLog.source``: ``yaw_rad``, ``quaternion``, ``gyro_z``),
    named in the fix.
    """
    if not fit.mirrored_wins:
        return None
    column = {"yaw_rad": "yaw_rad", "gyro_z": "gyro_z_rad_s"}.get(source, "heading")
    visits = ", ".join(fit.mirrored_visits[:5]) + (", ..." if len(fit.mirrored_visits) > 5 else "")
    return (
        f"the IMU heading turns the other way from the panoramas: {fit.mirrored} pipes driven "
        f"(visits {visits}) lie where the mirror image of the junction has an exit, {fit.logged} "
        "where the panorama has one; headings are counter-clockwise: negate the IMU's "
        f"{column} (x -1), or if it is right, the camera pans (frames.csv pan_deg, "
        "capture.yaw_step_deg) turn the other way"
    )
