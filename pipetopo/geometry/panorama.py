"""A visit's 360° panorama (what the stitching methods return) and the pan bookkeeping they share.

Frames: yaws are the camera's pan relative to the robot body at capture start (deg, CCW);
panorama column ``x`` looks at heading ``heading_left_deg - x / px_per_deg`` (mission frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Panorama:
    """A visit's unrolled 360° panorama.

    Attributes
    ----------
    visit
        The visit's name.
    image
        (H, W) float32 in 0..1; ``W = round(360 * px_per_deg)``; wraps cyclically; row
        ``(H - 1) / 2`` is the horizon (elevation 0), where the open ends of pipes lie.
    valid
        (H, W) bool: pixels some image covered (inside its frame and not occluded).
    px_per_deg
        Pixels per degree of heading (exactly ``W / 360``).
    heading_left_deg
        Mission-frame heading of column 0 in [0, 360); column ``x`` looks at
        ``heading_left_deg - x / px_per_deg``.
    image_yaw_deg
        Estimated pan of every image (deg, CCW, relative to the body heading at capture start).
    loop_residual_deg
        How far the aligned steps missed one full turn before the residual was spread (deg).
    method
        ``stitch.method`` that made it.
    warnings
        Problems that did not stop the panorama (fallback steps, left-out images, gaps, a
        broken capture pattern).
    closes_circle
        Whether the images overlap all round the turn and, for unlogged pans, nothing says the
        capture pattern broke without being recovered; False for a burst with a gap (a stall or
        a dropped frame the field of view cannot bridge) or whose strong matches contradict its
        pattern with no closed set of steps (:class:`pipetopo.geometry.burst.PatternCheck`):
        its headings past the break are less sure. Weak or missing matches alone (a dark,
        noisy burst) do not open a burst.
    weight
        How much the later stages should trust the panorama's headings: 1 for a closed
        burst, ``stitch.open_burst_weight`` for one that does not close the circle.
    """

    visit: str
    image: np.ndarray
    valid: np.ndarray
    px_per_deg: float
    heading_left_deg: float
    image_yaw_deg: tuple[float, ...]
    loop_residual_deg: float
    method: str
    warnings: tuple[str, ...] = ()
    closes_circle: bool = True
    weight: float = 1.0

    @property
    def width(self) -> int:
        """Panorama width in pixels (one full turn)."""
        return int(self.image.shape[1])

    def column_heading_deg(self, x: np.ndarray | float) -> np.ndarray | float:
        """Mission-frame heading (deg, [0, 360)) that column ``x`` (fractional allowed) looks at."""
        return np.mod(self.heading_left_deg - np.asarray(x) / self.px_per_deg, 360.0)

    def heading_column(self, heading_deg: np.ndarray | float) -> np.ndarray | float:
        """Column (fractional, [0, W)) that looks at mission-frame ``heading_deg``: the inverse
        of :meth:`column_heading_deg`."""
        return np.mod(self.heading_left_deg - np.asarray(heading_deg), 360.0) * self.px_per_deg


def panorama_width(px_per_deg: float) -> tuple[int, float]:
    """Width of a full turn in pixels and the exact scale it implies (``width / 360``)."""
    width = max(int(round(360.0 * px_per_deg)), 36)
    return width, width / 360.0


def nominal_steps(pans: np.ndarray, direction: float) -> np.ndarray:
    """Turn from image i to image i+1 (cyclic, the last one closes the loop), deg, signed."""
    return np.append(np.diff(pans), direction * 360.0 - (pans[-1] - pans[0]))


def all_yaws(yaw: dict[int, float], pans: np.ndarray) -> tuple[float, ...]:
    """Yaw of every image: measured ones as given, left-out ones by the nominal pan offset."""
    known = sorted(yaw)
    result = []
    for i in range(pans.size):
        if i in yaw:
            result.append(yaw[i])
        else:
            nearest = min(known, key=lambda k: abs(k - i))
            result.append(yaw[nearest] + float(pans[i] - pans[nearest]))
    return tuple(float(v) for v in result)
