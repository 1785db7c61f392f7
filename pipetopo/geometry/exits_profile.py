"""The ``profile`` exit method (the default): dark dips of a circular brightness profile.

A circular brightness profile over heading: the log of the mean brightness of a band of
rows around the horizon (where every horizontal pipe's open end lies), per panorama column.
Exits are its minima that stand out from the walls either side by at least ``min_depth``
(topographic prominence, computed with the profile rolled so that it wraps at 0/360°) and
lie at least ``min_darkness`` below the profile's upper quartile, the lit walls (an open
pipe end shows its unlit far field; a stain or a shaded stretch of wall is only darker than
its neighbours). Two pipe ends that abut, as a 45° branch does in a fitting, may be parted
by a web barely brighter than their floors: a shallower dip (``split_depth``) counts when
its floor is as dark as a far field (``split_darkness``). Exits are found
at a coarse smoothing scale and placed at a fine one: the heading is the vertex of a
parabola fitted to the dip's floor (sub-pixel; the floor's middle where it is flat), the
pipe's dark far end, which lies on its axis however far off-centre the robot stopped (the
walls either side, and a manhole opening's rim, shift with the stop). The floor's extent
and the width at half depth are measured on the coarse profile (the width less the
smoothing kernel's own), so no exit width is assumed (it depends on pipe diameter and
chamber) and sensor noise on a dark floor neither narrows an exit nor moves it. A dip whose
darkness reaches far more above and below the horizon than its width (``max_aspect``) is a
joint, seam or shadow edge running the height of the wall, not a pipe's open end. A dip
both less dark than the entry pipe's open end (``wall_mark_entry_ratio``; the robot came by
that pipe, so this visit shows how dark an open end is) and no darker than the darkest
patch of its size elsewhere on the wall by more than ``wall_mark_contrast`` is a stain or a
cluster of spots, not an exit; either cue alone keeps it.

:class:`ProfileMethod` is this method behind :class:`pipetopo.geometry.detect_exits.ExitMethod`;
the rest are its steps, pure functions of the panorama (float 0..1 grey, its valid mask).
"""

from __future__ import annotations

import itertools
import math

import cv2
import numpy as np

from pipetopo.config import ExitsConfig
from pipetopo.geometry.stitch import Panorama

# (x_centre, strength, width_px) per exit: panorama columns (fractional), method-specific, pixels.
Found = list[tuple[float, float, float]]


def circular_smooth(values: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing of a circular 1-D array (sigma in samples; 0 = unchanged)."""
    if sigma <= 0:
        return values.astype(np.float64)
    radius = int(math.ceil(4 * sigma))
    if radius >= values.size:
        radius = values.size - 1
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.concatenate([values[-radius:], values, values[:radius]]).astype(np.float64)
    return np.convolve(padded, kernel, mode="valid")


def band_profile(
    panorama: Panorama, band_deg: float, min_valid_fraction: float
) -> tuple[np.ndarray, np.ndarray]:
    """Mean brightness of the horizon band per column.

    Returns
    -------
    (profile, known)
        (W,) float64 mean brightness of the valid pixels of rows within ``band_deg`` of the
        horizon (gaps filled by circular linear interpolation), and (W,) bool: columns with at
        least ``min_valid_fraction`` of the band valid.
    """
    height, width = panorama.image.shape
    centre = (height - 1) / 2.0
    half = math.tan(math.radians(band_deg)) * panorama.px_per_deg * 180.0 / math.pi
    row0 = max(0, int(math.floor(centre - half)))
    row1 = min(height, int(math.ceil(centre + half)) + 1)
    image = panorama.image[row0:row1].astype(np.float64)
    valid = panorama.valid[row0:row1]
    count = valid.sum(axis=0)
    total = np.where(valid, image, 0.0).sum(axis=0)
    known = count >= max(1, min_valid_fraction * (row1 - row0))
    profile = np.zeros(width)
    profile[known] = total[known] / count[known]
    if not known.any():
        return profile, known
    if not known.all():
        x = np.arange(width)
        good = np.flatnonzero(known)
        profile = np.interp(x, good, profile[good], period=width)
    return profile, known


def log_floor(brightness: np.ndarray) -> float:
    """What is added to brightness before its log: a thousandth of the band profile's 99th
    percentile (at least 1e-4), so sensor black does not read infinitely dark."""
    return max(float(np.percentile(brightness, 99)) * 1e-3, 1e-4)


def _crossing(values: np.ndarray, start: int, level: float, step: int) -> float:
    """Fractional index where ``values`` first rises to ``level`` walking from ``start``."""
    index = start
    for _ in range(values.size - 1):
        nxt = index + step
        if nxt < 0 or nxt >= values.size:
            return float(index)
        if values[nxt] >= level:
            rise = values[nxt] - values[index]
            fraction = (level - values[index]) / rise if rise > 0 else 0.0
            return index + step * float(np.clip(fraction, 0.0, 1.0))
        index = nxt
    return float(index)


def _floor_centre(
    profile: np.ndarray,
    bottom: int,
    depth: float,
    fraction: float,
    bounds: tuple[int, int],
    outline: np.ndarray,
) -> float:
    """Heading (fractional index) of a pipe's far end: the vertex of a parabola fitted to the
    dip's floor, or the floor's middle where the floor is flat.

    The floor is where the dip lies within ``fraction`` of its depth above its lowest point,
    between ``bounds`` (indices, inclusive: the webs to the neighbouring exits). Its middle is
    the pipe's open far end, which lies on the pipe's axis whatever the stop's offset; the
    walls either side, at different distances from an off-centre camera, skew the dip's upper
    flanks, and the parabola uses none of them.

    Parameters
    ----------
    profile
        (W,) the fine profile (log brightness), on which the floor is fitted.
    bottom
        Index of the floor's lowest point on ``profile``.
    depth
        The dip's depth (natural log), measured on ``outline``.
    fraction
        ``exits.floor_fraction``.
    bounds
        (left, right) indices the floor may not pass.
    outline
        (W,) the coarse profile the dip was found on: the floor's extent is measured there, as
        its depth and width are, since sensor noise on a dark floor (a wide far field) breaks the
        fine profile's floor into pieces, and a fit to the piece holding the lowest noise dip
        puts the exit anywhere on it (17° off on one benchmark visit).
    """
    level = outline[bottom] + fraction * depth
    left = max(_crossing(outline, bottom, level, -1), float(bounds[0]))
    right = min(_crossing(outline, bottom, level, +1), float(bounds[1]))
    index = np.arange(int(math.floor(left)), int(math.ceil(right)) + 1)
    index = index[(index >= 0) & (index < profile.size)]
    # Fit the fine profile where it lies on the floor: not its noise spikes, nor the flanks that
    # the coarse outline's smoothing takes into the floor.
    on_floor = index[profile[index] <= profile[bottom] + fraction * depth]
    if on_floor.size >= 3:
        index = on_floor
    if index.size < 3:
        return float(np.clip(bottom, bounds[0], bounds[1]))
    middle = (left + right) / 2.0
    coefficients, covariance = np.polyfit(index - bottom, profile[index], 2, cov="unscaled")
    curvature, slope, _ = coefficients
    # A flat floor (a wide far field) has no vertex but the noise's: unless the fit's curvature
    # stands three standard errors (from its residuals) clear of zero, the floor's middle is
    # the estimate.
    residual = profile[index] - np.polyval(coefficients, index - bottom)
    variance = float(residual @ residual) / max(index.size - 3, 1)
    if curvature <= 3.0 * math.sqrt(max(float(covariance[0, 0]) * variance, 0.0)):
        return middle
    return float(np.clip(bottom - slope / (2.0 * curvature), left, right))


def _webs(rolled: np.ndarray, columns: list[int]) -> list[int]:
    """The wall between each pair of neighbouring dips: the brightest column between them.

    ``rolled`` is the negated coarse profile rolled to start and end at its brightest column,
    which bounds the first and last dip; ``columns`` are the dips' columns in ascending order.
    Returns ``len(columns) + 1`` columns: dip i lies between webs i and i + 1.
    """
    ends = [0, *columns, rolled.size - 1]
    return [a + int(np.argmin(rolled[a : b + 1])) for a, b in itertools.pairwise(ends)]


class RowDarkness:
    """Darkness of a panorama's pixels against the lit walls of their rows: an exit's core per
    row, on the horizon, how far it reaches up and down, and the whole image.

    Darkness of a pixel is the upper quartile of its row's log brightness (that elevation's lit
    walls, taken over every fourth column) less its own log brightness, so the wall's fall-off
    with elevation is taken out.
    """

    def __init__(self, panorama: Panorama, floor: float) -> None:
        self.image, self.valid, self.floor = panorama.image, panorama.valid, floor
        height = panorama.image.shape[0]
        sample, sample_valid = panorama.image[:, ::4], panorama.valid[:, ::4]
        # The log of a percentile is the percentile of the logs (to within the interpolation
        # between two neighbouring samples): one log per row, not one per pixel.
        quartile = np.full(height, np.nan)
        full = sample_valid.all(axis=1)
        if full.any():
            quartile[full] = np.percentile(sample[full], 75, axis=1)
        for row in np.flatnonzero(~full & panorama.valid.any(axis=1)):
            # A row only partly covered; if none of its every-fourth columns is, all of it.
            if sample_valid[row].any():
                quartile[row] = np.percentile(sample[row, sample_valid[row]], 75)
            else:
                quartile[row] = np.percentile(panorama.image[row, panorama.valid[row]], 75)
        self.reference = np.log(quartile + floor)
        self.horizon = int(round((height - 1) / 2.0))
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
        with np.errstate(divide="ignore", invalid="ignore"):
            darkness = self.reference[:, None] - np.log(self.image.astype(np.float64) + self.floor)
        known = self.valid & np.isfinite(darkness)
        return np.where(known, darkness, 0.0), known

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
    padded = np.concatenate([values[:, -size:], values, values[:, :size]], axis=1)
    weight = np.concatenate([known[:, -size:], known, known[:, :size]], axis=1).astype(np.float64)
    total = cv2.boxFilter(padded, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    count = cv2.boxFilter(weight, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(count > 0.8 * size * size, total / count, np.nan)
    return means[:, size : size + width]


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


def _drop_wall_marks(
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


def profile_exits(
    panorama: Panorama, config: ExitsConfig, entry_heading_deg: float | None = None
) -> tuple[Found, np.ndarray]:
    """(x_centre, depth, width_px) of each exit, and the log-brightness profile."""
    brightness, known = band_profile(panorama, config.band_deg, config.min_valid_fraction)
    width = brightness.size
    floor = log_floor(brightness)
    profile = np.log(brightness + floor)
    if not known.any():
        return [], profile
    scales = [s * panorama.px_per_deg for s in config.smooth_deg] or [0.0]
    coarse = circular_smooth(profile, scales[0])
    fine = circular_smooth(profile, scales[-1])
    # Roll the brightest column to the ends so that prominence wraps correctly round 0/360°.
    shift = int(np.argmax(coarse))
    rolled = np.roll(-coarse, -shift)
    rolled = np.append(rolled, rolled[0])
    min_distance = max(1, int(round(config.min_separation_deg * panorama.px_per_deg)))
    # Imported here: scipy.signal costs about a second of every start-up that never finds exits.
    from scipy.signal import find_peaks

    peaks, properties = find_peaks(
        rolled, prominence=min(config.min_depth, config.split_depth), distance=min_distance
    )
    kernel_fwhm = 2.0 * math.sqrt(2.0 * math.log(2.0)) * scales[0]
    rows: RowDarkness | None = None  # built for the first candidate that gets that far
    found: Found = []
    stripes: Found = []  # set aside by max_aspect
    # The lit walls' brightness, against which an exit's floor must be dark: the upper quartile
    # (a median would sit in the exits where they fill half the circle, as 45° fittings do).
    reference = float(np.percentile(fine[known], 75))
    fine_rolled = np.roll(fine, -shift)
    fine_rolled = np.append(fine_rolled, fine_rolled[0])
    candidates = []  # (peak, bottom, depth, width): rolled columns, log brightness, pixels
    dip_webs = _webs(rolled, [int(p) for p in peaks])
    for index, (peak, depth) in enumerate(zip(peaks, properties["prominences"], strict=True)):
        # The exit's floor on the fine scale: the lowest point near the coarse minimum, on this
        # side of the webs to the neighbouring dips.
        reach = max(2, int(round(scales[0] * 2)))
        lo, hi = max(dip_webs[index], peak - reach), min(dip_webs[index + 1], peak + reach) + 1
        bottom = lo + int(np.argmin(fine_rolled[lo:hi]))
        if reference - fine_rolled[bottom] < config.min_darkness:
            continue
        if depth < config.min_depth and reference - fine_rolled[bottom] < config.split_darkness:
            # A shallow dip counts only as one of two pipe ends that abut (their web is lit
            # obliquely, barely brighter than their floors): its floor is a far field.
            continue
        # Width at half depth on the coarse profile the depth was measured on (the fine one's
        # noise dips below its true floor and narrows the dip), less the smoothing kernel's own
        # width (FWHM widths add in quadrature: exact for a bowl-shaped dip; one with a sharp
        # rim reads up to about 1.5° narrower near min_width_deg).
        half_level = -rolled[peak] + 0.5 * depth
        coarse_width = _crossing(-rolled, peak, half_level, +1) - _crossing(-rolled, peak, half_level, -1)
        exit_width = math.sqrt(max(coarse_width**2 - kernel_fwhm**2, 0.0))
        if exit_width < config.min_width_deg * panorama.px_per_deg:
            continue
        candidates.append((int(peak), bottom, float(depth), exit_width))
    webs = _webs(rolled, [c[0] for c in candidates])
    for index, (_, bottom, depth, exit_width) in enumerate(candidates):
        # The heading is the middle of the exit's floor, which ends at the web to either
        # neighbour: a dip holding an abutting pipe's end must not take that end's floor too.
        centre = _floor_centre(
            fine_rolled, bottom, depth, config.floor_fraction, (webs[index], webs[index + 1]), -rolled
        )
        centre = np.mod(centre + shift, width)
        if not known[int(centre) % width]:
            continue
        if rows is None:
            rows = RowDarkness(panorama, floor)
        if rows.extent_px(int(round(centre)) % width, exit_width) > config.max_aspect * exit_width:
            stripes.append((float(centre), float(depth), float(exit_width)))
            continue
        found.append((float(centre), float(depth), float(exit_width)))
    if rows is not None:
        found = _drop_wall_marks(found, panorama, rows, config, entry_heading_deg, stripes)
    return found, profile


class ProfileMethod:
    """``exits.method: profile``: :func:`profile_exits`, confidence 0.5 at ``min_depth``."""

    name = "profile"

    def find(
        self, panorama: Panorama, config: ExitsConfig, entry_heading_deg: float | None
    ) -> tuple[Found, np.ndarray]:
        """(x_centre, confidence, width_px) of each exit and the (W,) log-brightness profile."""
        found, profile = profile_exits(panorama, config, entry_heading_deg)
        return [
            (x, depth**2 / (depth**2 + config.min_depth**2), width_px) for x, depth, width_px in found
        ], profile


PROFILE = ProfileMethod()
