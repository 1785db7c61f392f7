"""A second pass with the headings of the whole mission: the IMU drift estimated offline.

The search corrects the IMU heading drift online, from a rate estimated at the revisits it has
seen so far: early in a long mission the rate is barely known, and what the correction misses
then stays in the nodes mapped meanwhile (rendered KY4: 39° between the first junctions and
those mapped after visit 400). The mission is offline and whole, so after a first pass the
drift is estimated over all its revisits at once (:func:`pipetopo.mapping.headings.estimate_drift`),
the observations are turned by it, and the search runs again on them. Pure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from pipetopo.angles import wrap360
from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.evidence import rotate
from pipetopo.mapping.identify.state import Identification
from pipetopo.mapping.observe import VisitObservation

__all__ = ["fold", "heading_corrections", "turned"]


def heading_corrections(
    first: Identification, observations: Sequence[VisitObservation], config: IdentifyConfig
) -> np.ndarray | None:
    """Per visit, degrees to add to the raw IMU headings (drift removed), from a first pass.

    Returns
    -------
    ndarray, shape (n_visits,), or None
        None when some visit has no IMU heading (there is no drift to remove), or when the
        drift the first pass left stays under ``reheading_min_deg`` at every visit.
    """
    if len(observations) < 2 or not all(o.has_imu for o in observations):
        return None
    # Imported here: mapping.headings imports this package.
    from pipetopo.mapping.headings import estimate_drift

    left = estimate_drift(first, observations, config)
    if float(np.max(np.abs(left))) < config.reheading_min_deg:
        return None  # the online estimate held: a second smoothing would only add its own error
    online = np.array([d.drift_deg for d in first.decisions])
    return online - left


def turned(observations: Sequence[VisitObservation], corrections: np.ndarray) -> list[VisitObservation]:
    """The observations with every heading (exits, body, travel, displacement) turned by the
    visit's correction (deg, counter-clockwise)."""
    out = []
    for o, c in zip(observations, corrections.tolist(), strict=True):
        out.append(
            replace(
                o,
                exits_deg=tuple(wrap360(e + c) for e in o.exits_deg),
                heading_deg=None if o.heading_deg is None else o.heading_deg + c,
                leave_heading_deg=None if o.leave_heading_deg is None else o.leave_heading_deg + c,
                arrive_heading_deg=None if o.arrive_heading_deg is None else o.arrive_heading_deg + c,
                displacement_m=None if o.displacement_m is None else rotate(o.displacement_m, c),
            )
        )
    return out


def fold(identification: Identification, corrections: np.ndarray) -> Identification:
    """A pass over turned observations, expressed against the raw ones again: each decision's
    drift and rotation include the visit's correction (map-frame records are unchanged)."""
    decisions = tuple(
        replace(d, drift_deg=d.drift_deg + c, rotation_deg=d.rotation_deg + c)
        for d, c in zip(identification.decisions, corrections.tolist(), strict=True)
    )
    return replace(identification, decisions=decisions)
