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
the rest are its steps, pure functions of the panorama (float 0..1 grey, its valid mask); the
darkness against the lit walls that the aspect and wall-mark tests take is in
:mod:`pipetopo.geometry.exits_darkness`.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from pipetopo.config import ExitsConfig
from pipetopo.geometry.exits_darkness import RowDarkness, drop_wall_marks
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
        found = drop_wall_marks(found, panorama, rows, config, entry_heading_deg, stripes)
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
