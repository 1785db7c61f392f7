"""Zero-mean NCC of two images over their overlap, for every horizontal shift (FFT along rows).

Shared by the stitcher's alignment (:mod:`pipetopo.geometry.stitch`) and the burst checks
(:mod:`pipetopo.geometry.burst`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class PairAlignment:
    """The measured turn between two images of a burst."""

    step_deg: float      # measured turn from the first to the second image (deg, CCW)
    ncc: float           # peak zero-mean NCC, -1..1
    measured: bool       # False when the nominal step was kept (no overlap, weak or edge peak)


def shift_ncc(first: np.ndarray, second: np.ndarray, shifts: np.ndarray) -> np.ndarray:
    """Zero-mean NCC of two equally sized images over their overlap, for horizontal shifts.

    Shift ``d`` means ``second[r, j]`` sees what ``first[r, j - d]`` sees (content moves
    right by ``d`` pixels). Means and variances are taken over the overlap of each shift.

    Parameters
    ----------
    first, second
        (h, w) float arrays, every pixel valid.
    shifts
        (k,) integer shifts in pixels, each with ``|d| < w``.

    Returns
    -------
    ndarray, shape (k,)
        NCC in -1..1 per shift (0 where an overlap has no variance).
    """
    if first.shape != second.shape or first.ndim != 2:
        raise ValueError(f"shift_ncc needs two equal 2-D arrays, got {first.shape} and {second.shape}")
    height, width = first.shape
    shifts = np.asarray(shifts, dtype=np.int64)
    if np.any(np.abs(shifts) >= width):
        raise ValueError(f"shifts must be smaller than the width {width}")
    length = cv2.getOptimalDFTSize(2 * width)
    a = first.astype(np.float64)
    b = second.astype(np.float64)
    spectrum = np.sum(np.fft.rfft(b, length, axis=1) * np.conj(np.fft.rfft(a, length, axis=1)), axis=0)
    cross = np.fft.irfft(spectrum, length)[np.mod(shifts, length)]
    prefix = lambda v: np.concatenate([[0.0], np.cumsum(v)])  # noqa: E731
    sa, saa = prefix(a.sum(axis=0)), prefix((a * a).sum(axis=0))
    sb, sbb = prefix(b.sum(axis=0)), prefix((b * b).sum(axis=0))
    b0, b1 = np.maximum(0, shifts), np.minimum(width, width + shifts)
    a0, a1 = b0 - shifts, b1 - shifts
    count = (b1 - b0) * float(height)
    sum_a, sum_b = sa[a1] - sa[a0], sb[b1] - sb[b0]
    var_a = saa[a1] - saa[a0] - sum_a * sum_a / count
    var_b = sbb[b1] - sbb[b0] - sum_b * sum_b / count
    cov = cross - sum_a * sum_b / count
    denominator = np.sqrt(np.maximum(var_a, 0.0) * np.maximum(var_b, 0.0))
    return np.where(denominator > 1e-12, cov / np.maximum(denominator, 1e-12), 0.0)


def parabolic_peak(values: np.ndarray, index: int) -> float:
    """Sub-sample offset (-0.5..0.5) of a peak from the parabola through its neighbours."""
    if index <= 0 or index >= values.size - 1:
        return 0.0
    left, centre, right = values[index - 1], values[index], values[index + 1]
    curvature = left - 2.0 * centre + right
    if curvature >= 0:
        return 0.0
    return float(np.clip(0.5 * (left - right) / curvature, -0.5, 0.5))


