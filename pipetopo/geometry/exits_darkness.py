"""Darkness against the lit walls, for the ``profile`` exit method: an exit's core per row (how far
it reaches above and below the horizon: the ``max_aspect`` test) and the wall-mark test.

Darkness is log brightness below a row's lit walls (:class:`RowDarkness`). A dip both less dark
than the entry pipe's open end (``wall_mark_entry_ratio``) and no darker than the darkest patch
of its size elsewhere on the wall by more than ``wall_mark_contrast`` is a stain or a cluster of
spots, not an exit (:func:`drop_wall_marks`). Pure functions of the panorama (float 0..1 grey,
its valid mask); columns and widths in panorama pixels, headings in degrees.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pipetopo.config import ExitsConfig
from pipetopo.geometry.stitch import Panorama

if TYPE_CHECKING:
    from pipetopo.geometry.exits_profile import Found


def upper_quartiles(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H,) float64 ``np.percentile(values[r][valid[r]], 75)`` of every row ``r`` of an (H, N)
    array, bit for bit; NaN for a row with no valid value.

    The rows are sorted together (NumPy's vectorised sort: a tenth of what the percentile's
    own partitions along the moved axis cost, docs/speed.md) and ``np.percentile`` is taken of
    each row's few middle order statistics only: with ``n`` valid values its linear method
    reads order statistics ``floor(0.75 (n - 1))`` and the next, ``0.75 (n - 1) = 3q + 0.75 r``
    for ``n - 1 = 4q + r``, so the ``r + 1`` values from order ``3q`` on hold both at the same
    interpolation fraction (``0.75 r`` in them). Rows holding a non-finite valid value are
    passed to ``np.percentile`` whole.
    """
    valid = np.ascontiguousarray(valid)  # (a strided view counts and masks at half the speed)
    counts = np.count_nonzero(valid, axis=1)
    result = np.full(values.shape[0], np.nan)
    # A contiguous copy, the invalid ones as +inf, sorted in place: last in every row.
    ordered = np.array(values, dtype=np.result_type(values.dtype, np.float32))
    np.copyto(ordered, np.inf, where=~valid)
    ordered.sort(axis=1)
    rows = np.flatnonzero(counts > 0)
    last = ordered[rows, counts[rows] - 1]
    for row in rows[~np.isfinite(last)]:  # a NaN sorts after the fill, an inf with it
        result[row] = np.percentile(values[row][valid[row]], 75)
    rows = rows[np.isfinite(last)]
    remainders = (counts[rows] - 1) % 4
    for remainder in range(4):
        chosen = rows[remainders == remainder]
        if chosen.size:
            start = 3 * ((counts[chosen] - 1) // 4)
            window = ordered[chosen[:, None], start[:, None] + np.arange(remainder + 1)]
            result[chosen] = np.percentile(window, 75, axis=1)
    return result


class RowDarkness:
    """Darkness of a panorama's pixels against the lit walls of their rows: an exit's core per
    row, on the horizon, how far it reaches up and down, and the whole image.

    Darkness of a pixel is the upper quartile of its row's log brightness (that elevation's lit
    walls, taken over every fourth column) less its own log brightness, so the wall's fall-off
    with elevation is taken out.
    """

    def __init__(self, panorama: Panorama, floor: float) -> None:
        self.image, self.valid, self.floor = panorama.image, panorama.valid, floor
        sample, sample_valid = panorama.image[:, ::4], panorama.valid[:, ::4]
        # The log of a percentile is the percentile of the logs (to within the interpolation
        # between two neighbouring samples): one log per row, not one per pixel.
        quartile = upper_quartiles(sample, sample_valid)
        for row in np.flatnonzero(~sample_valid.any(axis=1) & panorama.valid.any(axis=1)):
            # None of the row's every-fourth columns is covered: all of its pixels.
            quartile[row] = np.percentile(panorama.image[row, panorama.valid[row]], 75)
        self.reference = np.log(quartile + floor)
        self.horizon = int(round((panorama.image.shape[0] - 1) / 2.0))
        # An exit's core is asked for by the aspect test and again by the wall-mark test.
        self._cores: dict[tuple[int, float], np.ndarray] = {}

    def core_darkness(self, column: int, width_px: float) -> np.ndarray:
        """(H,) darkness of the exit's core (its middle half) per row; NaN where no pixel is valid.

        Parameters
        ----------
        column
            Panorama column of the exit's centre.
        width_px
            The exit's width at half depth (pixels).
        """
        key = (int(column), float(width_px))
        if key not in self._cores:
            self._cores[key] = self._core_darkness(*key)
        return self._cores[key]

    def _core_darkness(self, column: int, width_px: float) -> np.ndarray:
        half = max(1, int(round(width_px / 4.0)))
        columns = np.arange(column - half, column + half + 1) % self.image.shape[1]
        core_valid = self.valid[:, columns]
        counts = core_valid.sum(axis=1)
        log_core = np.log(self.image[:, columns].astype(np.float64) + self.floor)
        with np.errstate(invalid="ignore"):
            core_mean = np.where(counts > 0, np.where(core_valid, log_core, 0.0).sum(axis=1) / counts, np.nan)
        darkness = self.reference - core_mean
        darkness.setflags(write=False)  # kept and shared between the callers
        return darkness

    def horizon_darkness(self, column: int, width_px: float) -> float:
        """Darkness of the exit's core on the horizon (the rows within 2 of it; NaN if none valid)."""
        return self._at_horizon(self.core_darkness(column, width_px))

    def _at_horizon(self, darkness: np.ndarray) -> float:
        near = darkness[max(0, self.horizon - 2) : self.horizon + 3]
        near = near[np.isfinite(near)]
        return float(near.mean()) if near.size else math.nan

    def image_darkness(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) darkness of every pixel (0 where invalid) and (H, W) bool where it is known."""
        # In place: the same operations as reference - log(image + floor), in one (H, W) array.
        darkness = self.image.astype(np.float64)
        darkness += self.floor
        with np.errstate(divide="ignore", invalid="ignore"):
            np.log(darkness, out=darkness)
            np.subtract(self.reference[:, None], darkness, out=darkness)
        known = self.valid & np.isfinite(darkness)
        np.copyto(darkness, 0.0, where=~known)
        return darkness, known

    def extent_px(self, column: int, width_px: float) -> float:
        """Rows above plus below the horizon where the exit's core is at least half as dark.

        Half its darkness against the lit walls, not half its depth as for the width: measured
        so on 900 rendered visits a full-height stripe read 14 times taller than wide and pipe
        ends at most 2.4 (by half depth: 3.5 and 2.0, too close for one threshold).

        Parameters
        ----------
        column
            Panorama column of the exit's centre.
        width_px
            The exit's width at half depth (pixels); the core is its middle half.
        """
        darkness = self.core_darkness(column, width_px)
        at_horizon = self._at_horizon(darkness)
        if not at_horizon > 0:
            return 0.0
        inside = np.isfinite(darkness) & (darkness >= 0.5 * at_horizon)
        up = self.horizon
        while up > 0 and inside[up - 1]:
            up -= 1
        down = self.horizon
        while down < inside.size - 1 and inside[down + 1]:
            down += 1
        return float(down - up)


# An exit within this of the entry heading is the entry pipe's open end (deg): the robot stops
# roughly along the pipe it came by; farther off, the entry pipe was not found as an exit.
_ENTRY_REACH_DEG = 30.0


def _box_means(values: np.ndarray, known: np.ndarray, size: int) -> np.ndarray:
    """(H, W) mean of the ``known`` ``values`` over the size x size square around every pixel
    (centred for odd ``size``; OpenCV's anchor for even), wrapping round the columns; NaN unless
    more than 80 % of the square is ``known``."""
    width = values.shape[1]
    kept = slice(size, size + width)
    padded = np.concatenate([values[:, -size:], values, values[:, :size]], axis=1)
    weight = np.concatenate([known[:, -size:], known, known[:, :size]], axis=1).view(np.uint8)
    # In place (OpenCV filters row by row through its own buffers): one 8 MB array less to fault in.
    border = cv2.BORDER_CONSTANT
    total = cv2.boxFilter(padded, -1, (size, size), dst=padded, normalize=False, borderType=border)[:, kept]
    # The counts as int32 sums of uint8: exactly the float64 sums of 0s and 1s, for less.
    count = cv2.boxFilter(weight, cv2.CV_32S, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    count = count[:, kept]
    # In place in the filter's own output: a fresh (H, W) float64 array costs its page faults.
    enough = count > 0.8 * size * size
    np.divide(total, count, out=total, where=enough)
    np.copyto(total, np.nan, where=~enough)
    return total


def wall_contrast(
    darkness: np.ndarray,
    known: np.ndarray,
    horizon: int,
    column: int,
    width_px: float,
    exit_columns: list[int],
    exit_widths_px: list[float],
) -> float:
    """How much darker an exit is than the darkest mark on the visit's own wall.

    A constant-false-alarm-rate test: the mean darkness of a square of side half the exit's
    width centred on it, over the largest mean of such a square on the wall away from the
    horizon (its centre farther than half the exit's width plus half the square) and from every
    excluded stretch of columns (its centre farther than that stretch's width plus half the
    square: a mouth's rim lies about 1.4 half-widths from its centre).

    Parameters
    ----------
    darkness, known
        (H, W) darkness of every pixel (log brightness below its row's lit walls) and where it is
        known, from ``RowDarkness.image_darkness``.
    horizon
        The horizon's row.
    column, width_px
        The exit's centre column and width at half depth (pixels).
    exit_columns, exit_widths_px
        Centre columns and widths (pixels) of the stretches to leave out: every exit found, this
        one included, and the dark full-height stripes ``max_aspect`` set aside.

    Returns
    -------
    float
        The ratio; inf where the exit's own square is under 80 % known or no square of the
        wall is darker than its row's lit walls (a clean wall gives a huge finite ratio).
    """
    height, width = darkness.shape
    size = max(3, int(round(width_px / 2.0)))
    means = _box_means(darkness, known, size)
    away_rows = np.abs(np.arange(height) - horizon) > width_px / 2.0 + size / 2.0
    away_columns = np.ones(width, dtype=bool)
    columns = np.arange(width)
    for other_column, other_width in zip(exit_columns, exit_widths_px, strict=True):
        distance = np.abs(np.mod(columns - other_column + width / 2.0, width) - width / 2.0)
        away_columns &= distance > other_width + size / 2.0
    wall = means[np.ix_(away_rows, away_columns)]
    wall = wall[np.isfinite(wall)]
    darkest = float(wall.max()) if wall.size else 0.0
    own = float(means[horizon, column % width])
    return own / darkest if darkest > 0 and math.isfinite(own) else math.inf


def entry_exit_index(
    headings_deg: list[float] | tuple[float, ...], entry_heading_deg: float | None
) -> int | None:
    """Index of the exit that is the entry pipe's open end: the one nearest the entry heading,
    if within ``_ENTRY_REACH_DEG``; None when there is none (or no entry heading)."""
    if entry_heading_deg is None or not headings_deg:
        return None
    distances = np.abs(np.mod(np.asarray(headings_deg) - entry_heading_deg + 180.0, 360.0) - 180.0)
    entry = int(np.argmin(distances))
    return entry if distances[entry] <= _ENTRY_REACH_DEG else None


def drop_wall_marks(
    found: Found,
    panorama: Panorama,
    rows: RowDarkness,
    config: ExitsConfig,
    entry_heading_deg: float | None,
    stripes: Found,
) -> Found:
    """The exits less any that is a mark on the wall by both of two cues of this very visit.

    The entry pipe (:func:`entry_exit_index`) is an open pipe end for certain; its far field is
    as dark as this visit's lamp, exposure and noise let an open end be. A mark (stain, spot
    cluster, shadow) darkens the wall only by its albedo. An exit is dropped when it is both
    less dark than ``wall_mark_entry_ratio`` times the entry's end and less than
    ``wall_mark_contrast`` times as dark as the darkest patch of its size elsewhere on the wall
    (:func:`wall_contrast`; the ``stripes`` ``max_aspect`` set aside are not wall marks of a
    size to compare with). Unchanged when the test is off, there is no entry heading, one exit
    only, or no exit within ``_ENTRY_REACH_DEG`` of the entry heading.
    """
    if config.wall_mark_entry_ratio <= 0 or len(found) < 2:
        return found
    width = panorama.width
    headings = [float(panorama.column_heading_deg(x)) for x, _, _ in found]
    entry = entry_exit_index(headings, entry_heading_deg)
    if entry is None:
        return found
    columns = [int(round(x)) % width for x, _, _ in found]
    widths = [w for _, _, w in found]
    left_out = columns + [int(round(x)) % width for x, _, _ in stripes]
    left_out_widths = widths + [w for _, _, w in stripes]
    reference = rows.horizon_darkness(columns[entry], widths[entry])
    if not reference > 0:
        return found
    image: tuple[np.ndarray, np.ndarray] | None = None  # built for the first exit that needs it
    kept = []
    for index, exit_ in enumerate(found):
        if (
            index != entry
            and rows.horizon_darkness(columns[index], widths[index])
            < config.wall_mark_entry_ratio * reference
        ):
            if image is None:
                image = rows.image_darkness()
            if (
                wall_contrast(*image, rows.horizon, columns[index], widths[index], left_out, left_out_widths)
                < config.wall_mark_contrast
            ):
                continue
        kept.append(exit_)
    return kept
