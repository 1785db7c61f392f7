"""Zero-mean NCC of two images over their overlap, for every horizontal shift (FFT along rows).

Shared by the stitcher's alignment (:mod:`pipetopo.geometry.stitch`) and the burst checks
(:mod:`pipetopo.geometry.burst`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class PairAlignment:
    """The measured turn between two images of a burst."""

    step_deg: float  # measured turn from the first to the second image (deg, CCW)
    ncc: float  # peak zero-mean NCC, -1..1
    measured: bool  # False when the nominal step was kept (no overlap, weak or edge peak)


@dataclass(frozen=True)
class PreparedBand:
    """What :func:`shift_ncc` computes of one image, kept to pair it with several others.

    An image aligned with both its neighbours (every image of a burst) can be prepared once:
    :func:`shift_ncc_prepared` of two prepared images gives exactly :func:`shift_ncc`'s numbers.
    """

    shape: tuple[int, int]  # (h, w) of the image
    length: int  # FFT length (cv2.getOptimalDFTSize(2 * w))
    spectrum: np.ndarray  # (h, length) float64: each row's real DFT, OpenCV's packed (CCS) layout
    sums: np.ndarray  # (w + 1,) float64: prefix sums of the column sums
    squares: np.ndarray  # (w + 1,) float64: prefix sums of the column sums of squares


def prepare_band(image: np.ndarray) -> PreparedBand:
    """Row spectra and column prefix sums of a (h, w) float image, every pixel valid."""
    if image.ndim != 2:
        raise ValueError(f"prepare_band needs a 2-D array, got shape {image.shape}")
    a = image.astype(np.float64)
    length = cv2.getOptimalDFTSize(2 * a.shape[1])
    # OpenCV's row DFTs: about 4x faster than numpy's rfft at these sizes (docs/speed.md).
    padded = cv2.copyMakeBorder(a, 0, 0, 0, length - a.shape[1], cv2.BORDER_CONSTANT, value=0.0)
    spectrum = cv2.dft(padded, flags=cv2.DFT_ROWS)
    return PreparedBand(a.shape, length, spectrum, _prefix(a.sum(axis=0)), _prefix((a * a).sum(axis=0)))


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
    return shift_ncc_prepared(prepare_band(first), prepare_band(second), shifts)


def shift_ncc_prepared(first: PreparedBand, second: PreparedBand, shifts: np.ndarray) -> np.ndarray:
    """:func:`shift_ncc` of two images from their :func:`prepare_band` (the same numbers)."""
    if first.shape != second.shape:
        raise ValueError(f"shift_ncc needs two equal 2-D arrays, got {first.shape} and {second.shape}")
    # The summed cross-power back to shifts: the rows' cross-correlation.
    inverse = cv2.DFT_INVERSE | cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE
    cross = cv2.dft(_summed_cross(first, second), flags=inverse).ravel()
    sums = (first.sums, first.squares, second.sums, second.squares)
    return _ncc(cross, first.length, *sums, first.shape, shifts)


def shift_ncc_pairs(
    pairs: Sequence[tuple[PreparedBand, PreparedBand]], shifts: Sequence[np.ndarray]
) -> list[np.ndarray]:
    """:func:`shift_ncc_prepared` of every pair at its own shifts: the same numbers, with one
    inverse DFT and one NCC pass for all the pairs (equally sized, equally long transforms)."""
    if not pairs:
        return []
    first = pairs[0][0]
    if any(a.shape != first.shape or b.shape != first.shape or b.length != first.length for a, b in pairs):
        raise ValueError("shift_ncc_pairs needs equal 2-D arrays, all prepared alike")
    summed = np.empty((len(pairs), first.length))
    for k, (a, b) in enumerate(pairs):  # pair by pair: each product stays in the cache
        summed[k] = _summed_cross(a, b)[0]
    cross = cv2.dft(summed, flags=cv2.DFT_INVERSE | cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE | cv2.DFT_ROWS)
    # Every pair's shifts padded to the longest with its last one: element-wise the same NCC.
    sizes = [np.size(d) for d in shifts]
    padded = np.empty((len(pairs), max(sizes)), dtype=np.int64)
    for row, d, n in zip(padded, shifts, sizes, strict=True):
        row[:n] = d
        row[n:] = row[n - 1]
    firsts, seconds = [a for a, _ in pairs], [b for _, b in pairs]
    sums = [
        np.stack([getattr(x, name) for x in side])
        for side in (firsts, seconds)
        for name in ("sums", "squares")
    ]
    scores = _ncc(cross, first.length, *sums, first.shape, padded)
    return [row[:n] for row, n in zip(scores, sizes, strict=True)]


def _summed_cross(first: PreparedBand, second: PreparedBand) -> np.ndarray:
    """The cross-power spectrum of every row pair, summed over the rows: (1, length) float64."""
    product = cv2.mulSpectrums(second.spectrum, first.spectrum, cv2.DFT_ROWS, conjB=True)
    return cv2.reduce(product, 0, cv2.REDUCE_SUM, dtype=cv2.CV_64F)


def _prefix(values: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(values)])


def _ncc(
    cross: np.ndarray,
    length: int,
    sa: np.ndarray,
    saa: np.ndarray,
    sb: np.ndarray,
    sbb: np.ndarray,
    shape: tuple[int, ...],
    shifts: np.ndarray,
) -> np.ndarray:
    """NCC per shift from the rows' summed cross-correlation ((length,), circular) and both
    images' column prefix sums ((w + 1,)); or of n pairs at once: (n, length), (n, w + 1) and
    (n, k) shifts."""
    height, width = shape
    shifts = np.asarray(shifts, dtype=np.int64)
    if np.any(np.abs(shifts) >= width):
        raise ValueError(f"shifts must be smaller than the width {width}")
    cross = _gather(cross, np.mod(shifts, length))
    b0, b1 = np.maximum(0, shifts), np.minimum(width, width + shifts)
    a0, a1 = b0 - shifts, b1 - shifts
    count = (b1 - b0) * float(height)
    sum_a, sum_b = _gather(sa, a1) - _gather(sa, a0), _gather(sb, b1) - _gather(sb, b0)
    var_a = _gather(saa, a1) - _gather(saa, a0) - sum_a * sum_a / count
    var_b = _gather(sbb, b1) - _gather(sbb, b0) - sum_b * sum_b / count
    cov = cross - sum_a * sum_b / count
    denominator = np.sqrt(np.maximum(var_a, 0.0) * np.maximum(var_b, 0.0))
    return np.where(denominator > 1e-12, cov / np.maximum(denominator, 1e-12), 0.0)


def _gather(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``values[index]`` of a 1-D array, or row by row of an (n, m) one with (n, k) indices."""
    if values.ndim == 1:
        return values[index]
    return values[np.arange(values.shape[0])[:, None], index]


def parabolic_peak(values: np.ndarray, index: int) -> float:
    """Sub-sample offset (-0.5..0.5) of a peak from the parabola through its neighbours."""
    if index <= 0 or index >= values.size - 1:
        return 0.0
    left, centre, right = values[index - 1], values[index], values[index + 1]
    curvature = left - 2.0 * centre + right
    if curvature >= 0:
        return 0.0
    return float(np.clip(0.5 * (left - right) / curvature, -0.5, 0.5))
