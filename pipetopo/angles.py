"""Angles in degrees: wrapping and circular means, the one home for every module.

Headings are degrees counter-clockwise seen from above (mission frame unless a name says
otherwise). Python's float ``%`` and ``math.fmod`` + 360 give the same bits, so every former copy
of these helpers is replaced without changing a result (apart from ``-0.0``, now ``0.0``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["circular_mean_deg", "wrap180", "wrap360"]


def wrap180(angle_deg: float) -> float:
    """An angle (deg) wrapped to [-180, 180)."""
    return (angle_deg + 180.0) % 360.0 - 180.0


def wrap360(angle_deg: float) -> float:
    """An angle (deg) wrapped to [0, 360)."""
    value = float(angle_deg) % 360.0
    # A tiny negative angle rounds to 360.0 itself.
    return 0.0 if value >= 360.0 else value


def circular_mean_deg(
    angles_deg: Sequence[float] | np.ndarray,
    weights: Sequence[float] | np.ndarray | None = None,
    min_resultant: float = 1e-12,
) -> float | None:
    """Weighted circular mean of angles (deg), in (-180, 180].

    Parameters
    ----------
    angles_deg
        Shape (n,), degrees.
    weights
        Shape (n,), non-negative; None for equal weights.
    min_resultant
        Below this length of the summed unit vectors the mean is undefined (opposite angles).

    Returns
    -------
    float or None
        The mean (deg, not wrapped: ``wrap360`` it for [0, 360)), or None when there are no
        angles, the weights sum to zero or the resultant is shorter than ``min_resultant``.
    """
    angles = np.asarray(angles_deg, dtype=np.float64)
    weight = np.ones_like(angles) if weights is None else np.asarray(weights, dtype=np.float64)
    if angles.size == 0 or float(np.sum(weight)) <= 0.0:
        return None
    radians = np.radians(angles)
    c = float(np.sum(weight * np.cos(radians)))
    s = float(np.sum(weight * np.sin(radians)))
    if math.hypot(c, s) < min_resultant:
        return None
    return math.degrees(math.atan2(s, c))
