"""Do a burst's pans turn the way they are logged? Pairs that match only at the reversed step.

The stitcher aligns each pair of consecutive images within a few degrees of its nominal step
(frames.csv pan_deg, else capture.yaw_step_deg). Pans logged with the wrong sign put that
window on the wrong side: almost no pair matches, the nominal steps are kept, and the burst is
composited mirrored in order, its exits mirrored with it, with no error (HOSTILE H1). The same
pairs aligned at the reversed steps match where the sign is wrong and fail where it is right.

This module uses the alignment of :mod:`pipetopo.geometry.align` as it is (bands on the plain
cylinder, the same NCC search and peak rule); :mod:`pipetopo.pipeline.geometry_stage` calls it
for the visits whose stitch kept most nominal steps, and decides for the mission.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipetopo.config import StitchConfig
from pipetopo.geometry import align
from pipetopo.geometry.ncc import prepare_band
from pipetopo.geometry.panorama import nominal_steps
from pipetopo.mission.model import Camera

# The warning of the stitcher for each pair it could not align (stitch._stitch_cylinder).
UNRELIABLE = align.NO_MATCH
# A visit is checked when at least this share of its pairs kept the nominal step...
MIN_UNRELIABLE_SHARE = 0.5
# ...and says "reversed" when at least this many pairs match at the reversed steps and over
# twice as many as at the nominal ones (a dim burst of sample_missions/tree6 matches 2 of its
# 12 pairs at the right steps on the plain cylinder: a share of the pairs would miss it).
MIN_REVERSED_PAIRS = 2
# The mission's pans are refused when more than this share of its stitched visits are checked
# and their pairs match reversed in all at least this many times...
MISSION_SHARE = 0.5
MIN_MISSION_PAIRS = 6
# ... and in at least this share of the pairs checked: with the camera off its turning axis
# (8 cm) both step signs match by chance in about 1 % of pairs, and six such matches in 1,000
# pairs would refuse right pans (REV5: right missions at most 3.8 %, reversed ones 4.7 % to 75 %).
MIN_MISSION_SHARE = 0.1


@dataclass(frozen=True)
class StepCheck:
    """How many of a burst's cyclic pairs matched at the nominal and at the reversed steps.

    Attributes
    ----------
    pairs
        Cyclically consecutive pairs aligned (the burst's image count).
    nominal, reversed
        Pairs whose NCC peak was measured (not the nominal kept) at the logged steps, and at
        the same steps turned the other way.
    """

    pairs: int
    nominal: int
    reversed: int

    @property
    def says_reversed(self) -> bool:
        """Whether the pairs match the other way round (see the module's thresholds)."""
        return self.reversed >= MIN_REVERSED_PAIRS and self.reversed > 2 * self.nominal


def check_steps(
    images: Sequence[np.ndarray], pans_deg: Sequence[float], camera: Camera, config: StitchConfig
) -> StepCheck:
    """Align a burst's pairs at its nominal steps and at the reversed steps.

    Parameters
    ----------
    images
        n >= 2 greyscale images (camera.height, camera.width), uint8 or float 0..1, capture order.
    pans_deg
        (n,) pans (deg, CCW, relative to the body), logged or nominal.
    camera
        The junction camera.
    config
        The ``stitch:`` section (its alignment scale, band pass, ``search_deg`` and ``min_ncc``).
    """
    pans = np.asarray(pans_deg, dtype=np.float64)
    scale = align.align_scale(camera, config)
    usable = list(range(len(images)))
    views = [image if image.dtype == np.uint8 else np.asarray(image, dtype=np.float32) for image in images]
    raw = align.alignment_bands(views, usable, camera, config, scale)  # the plain cylinder
    bands = {i: prepare_band(band) for i, band in raw.items()}
    direction = 1.0 if np.sum(np.diff(pans)) >= 0 else -1.0
    nominal = nominal_steps(pans, direction)
    measured = [
        sum(p.measured for p in align.align_loop(bands, usable, steps, scale, config.search_deg, config))
        for steps in (nominal, -nominal)
    ]
    return StepCheck(len(usable), measured[0], measured[1])


def unreliable_share(warnings: Sequence[str], images: int) -> float:
    """The share of a burst's ``images`` pairs the stitcher's ``warnings`` say it could not align."""
    return sum(UNRELIABLE in w for w in warnings) / max(images, 1)


def mission_message(checks: dict[str, StepCheck], stitched: int, fix: str) -> str | None:
    """Why a mission's pans look reversed, or None.

    ``checks``: the :class:`StepCheck` of each visit checked (those whose stitch kept most
    nominal steps), by name; ``stitched``: the visits stitched; ``fix``: what to change, for
    the message. Decided for the mission, not per visit: most visits checked, and over all of
    them more than twice as many pairs matching reversed as at the logged steps, and at least
    ``MIN_MISSION_PAIRS`` and ``MIN_MISSION_SHARE`` of their pairs.
    """
    if stitched == 0 or len(checks) <= MISSION_SHARE * stitched:
        return None
    matched = sum(c.reversed for c in checks.values())
    nominal = sum(c.nominal for c in checks.values())
    pairs = sum(c.pairs for c in checks.values())
    if matched < max(MIN_MISSION_PAIRS, MIN_MISSION_SHARE * pairs) or matched <= 2 * nominal:
        return None
    named = [name for name, check in checks.items() if check.says_reversed] or list(checks)
    return (
        f"{len(checks)} of {stitched} visits' image pairs fail at the logged camera steps, and "
        f"{matched} of their {pairs} pairs match with the camera turning the other way ({nominal} "
        f"at the logged steps; visits {', '.join(named[:5])}{', ...' if len(named) > 5 else ''}): {fix}"
    )
