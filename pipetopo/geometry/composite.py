"""Placing a burst's cylinder images on the panorama: exposure gains, feathered blending, gaps,
and a burned-in overlay's pixels left out where other images see past them.

Used by the ``cylinder`` method of :mod:`pipetopo.geometry.stitch`; images are the rows of their
cylinder warps that hold valid pixels, unmasked (:func:`pipetopo.geometry.cylinder.warp_seen`:
uint8 levels or float32 0..1), headings in degrees (mission frame, CCW).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from pipetopo.geometry.cylinder import CylinderMaps, seen_rows


def _gains(
    means_first: np.ndarray, means_second: np.ndarray, pairs: list[tuple[int, int]], count: int
) -> np.ndarray:
    """Per-image exposure gains from overlap means, least squares in log space, mean log gain 0."""
    rows = []
    rhs = []
    for (i, j), m_i, m_j in zip(pairs, means_first, means_second, strict=True):
        if m_i > 1e-4 and m_j > 1e-4:
            row = np.zeros(count)
            row[i], row[j] = 1.0, -1.0
            rows.append(row)
            rhs.append(math.log(m_j / m_i))
    rows.append(np.full(count, 1.0))
    rhs.append(0.0)
    solution, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    return np.exp(solution)


def exposure_gains(
    cylinders: dict[int, np.ndarray], usable: list[int], steps: np.ndarray, maps: CylinderMaps
) -> np.ndarray:
    """Per-usable-image gains that equalise the mean brightness of every overlap.

    ``cylinders``: :func:`pipetopo.geometry.cylinder.warp_seen` images; only ``maps.band`` (every
    pixel valid) is read. Means are taken on the 0..1 scale (uint8 levels / 255), so a burst may
    mix dtypes and the darkness cut-off of ``_gains`` means the same for both.
    """
    row0, row1, col0, col1 = maps.band
    start = seen_rows(maps).start
    count = len(usable)
    bands = {i: cylinders[i][row0 - start : row1 - start, col0:col1] for i in usable}
    scale = {i: 1.0 / 255.0 if bands[i].dtype == np.uint8 else 1.0 for i in usable}
    firsts, seconds, pairs = [], [], []
    for k in range(count):
        i, j = usable[k], usable[(k + 1) % count]
        shift = int(round(steps[k] * maps.px_per_deg))
        overlap = (col1 - col0) - abs(shift)
        if overlap <= 0:
            continue
        a, b = bands[i], bands[j]
        if shift >= 0:
            firsts.append(cv2.mean(a[:, :overlap])[0] * scale[i])
            seconds.append(cv2.mean(b[:, shift : shift + overlap])[0] * scale[j])
        else:
            firsts.append(cv2.mean(a[:, -shift : -shift + overlap])[0] * scale[i])
            seconds.append(cv2.mean(b[:, :overlap])[0] * scale[j])
        pairs.append((k, (k + 1) % count))
    return _gains(np.array(firsts), np.array(seconds), pairs, count)


@functools.lru_cache(maxsize=16)
def feather_weights(maps: CylinderMaps) -> np.ndarray:
    """Blend weights: distance to the nearest invalid pixel, so seams fade across overlaps.

    (h, w) float32, read-only; computed once per maps (a camera and scale).
    """
    padded = np.pad(maps.valid.astype(np.uint8), 1)
    distance = cv2.distanceTransform(padded, cv2.DIST_L2, 3)[1:-1, 1:-1]
    weights = distance.astype(np.float32)
    weights.setflags(write=False)
    return weights


@functools.lru_cache(maxsize=16)
def _valid_weights(maps: CylinderMaps) -> np.ndarray:
    """Unfeathered blend weights: 1 on valid pixels, 0 elsewhere (read-only float32)."""
    weights = maps.valid.astype(np.float32)
    weights.setflags(write=False)
    return weights


# Rows blended at a time: a strip's accumulators (2 x 64 x 2011 float32 at 640x480) stay in the
# CPU cache while every image is added; the whole accumulators did not (docs/speed.md).
STRIP_ROWS = 64


@dataclass(frozen=True)
class _Placement:
    """Where and how one cylinder image is added to the panorama."""

    cylinder: np.ndarray  # warp_seen image: uint8 levels or float32 0..1
    scale: float  # gain, divided by 255 for levels
    kernel: np.ndarray | None  # (1, 2) float32 sub-pixel shift along rows, None for a whole pixel
    start: int  # panorama column of the image's column 0 (0 <= start < width)


# An overlay pixel changes across the burst by less than this fraction of the burst's median
# per-pixel change (std): burned-in text is constant in levels, a turning view is not (no pixel
# of 12 overlay-free tune renders is under it; docs/benchmarks.md, "A caption in the composite").
OVERLAY_CHANGE_FRACTION = 0.1
# ... grown by this many pixels: the warp's interpolation mixes the text's edges with the view.
OVERLAY_GROW_PX = 1
# Fewer still pixels than this share of the valid ones are no overlay to mask (a large caption
# is 7 %; the robot body's edge, 0.02 %, would re-light the whole panorama by the flat field).
OVERLAY_MIN_SHARE = 0.002
# The lamp's and the lens's fall-off is smooth: :func:`flat_field` is smoothed by a Gaussian of
# this fraction of the cylinder image's width (sigma).
FLAT_SIGMA_FRACTION = 1.0 / 16.0


def overlay_mask(cylinders: dict[int, np.ndarray], maps: CylinderMaps) -> np.ndarray:
    """Where every image of a burst shows the same thing: its burned-in overlay, by cylinder pixel.

    ``cylinders``: the kept images' :func:`pipetopo.geometry.cylinder.warp_seen` images (uint8
    levels or float32 0..1; all in the camera's own cylinder coordinates, so a static overlay
    falls on the same pixel of each). Returns a bool (seen rows, cylinder width) mask: valid
    pixels whose standard deviation across the images (on the 0..1 scale, no exposure gains:
    burned-in text is not exposed) is under ``OVERLAY_CHANGE_FRACTION`` of the median over
    valid pixels, grown by ``OVERLAY_GROW_PX``. Nothing is masked for fewer than three images, a
    burst that does not change at all (a frozen feed: nothing to fill the headings from), or
    still pixels under ``OVERLAY_MIN_SHARE`` of the valid ones.
    """
    valid = maps.valid[seen_rows(maps)]
    if len(cylinders) < 3:
        return np.zeros(valid.shape, dtype=bool)
    total = np.zeros(valid.shape, dtype=np.float64)
    squares = np.zeros_like(total)
    for cylinder in cylinders.values():
        view = cylinder.astype(np.float64) * (1.0 / 255.0 if cylinder.dtype == np.uint8 else 1.0)
        total += view
        squares += view * view
    mean = total / len(cylinders)
    change = np.sqrt(np.maximum(squares / len(cylinders) - mean * mean, 0.0))
    typical = float(np.median(change[valid])) if valid.any() else 0.0
    if typical <= 1e-6:
        return np.zeros(valid.shape, dtype=bool)
    still = ((change < OVERLAY_CHANGE_FRACTION * typical) & valid).astype(np.uint8)
    if still.sum() < OVERLAY_MIN_SHARE * valid.sum():
        return np.zeros(valid.shape, dtype=bool)
    size = 2 * OVERLAY_GROW_PX + 1
    grown = cv2.dilate(still, np.ones((size, size), dtype=np.uint8)) > 0
    return grown & valid


def flat_field(cylinders: dict[int, np.ndarray], maps: CylinderMaps, overlay: np.ndarray) -> np.ndarray:
    """Per-pixel gains that take the lamp's fall-off and the lens's vignetting out of a burst.

    Both stay where they are in every image while the view turns, so a heading filled from an
    image's edge (where the overlay hid it from the images that saw it centred) reads darker
    than its neighbours. ``cylinders`` as for :func:`overlay_mask`, ``overlay`` its mask.
    Returns (seen rows, cylinder width) float32 gains: the median of the smoothed per-pixel
    mean of the images (over valid pixels off the overlay) over that smoothed mean; 1 where
    nothing was measured.
    """
    valid = maps.valid[seen_rows(maps)]
    usable = (valid & ~overlay).astype(np.float32)
    mean = np.zeros(valid.shape, dtype=np.float32)
    for cylinder in cylinders.values():
        mean += cylinder.astype(np.float32) * (1.0 / 255.0 if cylinder.dtype == np.uint8 else 1.0)
    mean *= usable / len(cylinders)
    # Normalised smoothing: the overlay's and the invalid pixels' gaps are filled from around.
    sigma = FLAT_SIGMA_FRACTION * valid.shape[1]
    light = cv2.GaussianBlur(mean, (0, 0), sigma)
    cover = cv2.GaussianBlur(usable, (0, 0), sigma)
    smooth = np.divide(light, cover, out=np.zeros_like(light), where=cover > 1e-3)
    measured = (smooth > 1e-3) & valid
    if not measured.any():
        return np.ones(valid.shape, dtype=np.float32)
    reference = np.float32(np.median(smooth[measured]))
    return np.divide(reference, smooth, out=np.ones_like(smooth), where=measured)


def composite(
    cylinders: dict[int, np.ndarray],
    maps: CylinderMaps,
    headings: dict[int, float],
    gains: np.ndarray,
    heading_left: float,
    width: int,
    px_per_deg: float,
    feather: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Place every cylinder image on the panorama at its heading and blend them.

    ``cylinders``: :func:`pipetopo.geometry.cylinder.warp_seen` images (finite), by image: the
    rows some pixel is valid in, unmasked, as every pixel outside ``maps.valid`` weighs 0; rows
    no image saw are left out of the sums (adding zeros changes no float), so the panorama is 0
    and invalid there. Returns the (maps.shape[0], width) float32 panorama in 0..1 and its
    bool valid mask. Blended ``STRIP_ROWS`` rows at a time (every operation is row by row).
    """
    placed = _blend(cylinders, maps, headings, gains, heading_left, width, px_per_deg, feather, None, None)
    return placed[0], placed[1]


def composite_without(
    cylinders: dict[int, np.ndarray],
    maps: CylinderMaps,
    headings: dict[int, float],
    gains: np.ndarray,
    heading_left: float,
    width: int,
    px_per_deg: float,
    feather: bool,
    overlay: np.ndarray,
    flat: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`composite` without the ``overlay`` pixels (an :func:`overlay_mask`, (seen rows,
    cylinder width) bool) of every image wherever another image sees the panorama pixel
    without them; a pixel no image sees so is blended from every image that sees it (the
    overlay stays in it). ``flat``: None or a :func:`flat_field` (seen rows, cylinder width),
    multiplied into every image in both blends (so a fill from an image's darker edge matches
    its neighbours). Returns the panorama and valid mask as :func:`composite` and the
    (maps.shape[0], width) bool panorama pixels seen only through the overlay."""
    placing = (cylinders, maps, headings, gains, heading_left, width, px_per_deg, feather)
    placed = _blend(*placing, overlay, flat)
    assert placed[2] is not None
    return placed[0], placed[1], placed[2]


def _blend(
    cylinders: dict[int, np.ndarray],
    maps: CylinderMaps,
    headings: dict[int, float],
    gains: np.ndarray,
    heading_left: float,
    width: int,
    px_per_deg: float,
    feather: bool,
    overlay: np.ndarray | None,
    flat: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`composite` and, with ``overlay``, :func:`composite_without` (its third array)."""
    height, cyl_width = maps.shape
    rows = seen_rows(maps)
    for i, cylinder in cylinders.items():
        if cylinder.shape != (rows.stop - rows.start, cyl_width):  # e.g. a full-height warp()
            raise ValueError(f"composite: image {i} is {cylinder.shape}, not warp_seen's rows")
    weights = (feather_weights(maps) if feather else _valid_weights(maps))[rows]
    clean = None if overlay is None else np.where(overlay, np.float32(0.0), weights)
    panorama = np.zeros((height, width), dtype=np.float32)
    valid = np.zeros((height, width), dtype=bool)
    placements = []
    for i, cylinder in cylinders.items():
        # Column j of image i lands at x = (heading_left - heading_i) * ppd + j - centre_col.
        start = float(np.mod((heading_left - headings[i]) * px_per_deg - maps.centre_col, width))
        whole = math.floor(start)
        fraction = start - whole
        # (1 - f) x[j] + f x[j - 1] along rows, 0 before column 0: placed f pixels further right.
        kernel = np.array([[fraction, 1.0 - fraction]], dtype=np.float32) if fraction > 1e-6 else None
        scale = float(gains[i]) / 255.0 if cylinder.dtype == np.uint8 else float(gains[i])
        placements.append(_Placement(cylinder, scale, kernel, whole % width))
    columns = np.arange(cyl_width) if cyl_width > width else None
    total = np.empty((min(STRIP_ROWS, weights.shape[0]), width), dtype=np.float32)
    weight_sum = np.empty_like(total)
    image = np.empty((total.shape[0], cyl_width), dtype=np.float32)
    clean_sums = (np.empty_like(total), np.empty_like(total))
    hidden = None if clean is None else np.zeros((height, width), dtype=bool)
    for row0 in range(0, weights.shape[0], STRIP_ROWS):
        strip = slice(row0, min(row0 + STRIP_ROWS, weights.shape[0]))
        count = strip.stop - strip.start
        sums = (total[:count], weight_sum[:count])
        flat_strip = None if flat is None else flat[strip]
        _add_strip(placements, strip, weights[strip], sums, image[:count], columns, flat_strip)
        out = slice(rows.start + strip.start, rows.start + strip.stop)
        seen = np.greater(sums[1], 1e-3, out=valid[out])
        # total / max(weight_sum, 1e-6) where valid, 0 elsewhere, clipped to 0..1 (in place).
        blended = panorama[out]
        np.divide(sums[0], np.maximum(sums[1], np.float32(1e-6), out=sums[1]), out=blended, where=seen)
        if clean is not None:
            kept = (clean_sums[0][:count], clean_sums[1][:count])
            _add_strip(placements, strip, clean[strip], kept, image[:count], columns, flat_strip)
            # The same guard as ``seen``: a clean pixel of any weight replaces the overlay.
            clear = np.greater(kept[1], 1e-3)
            np.divide(kept[0], np.maximum(kept[1], np.float32(1e-6)), out=blended, where=clear)
            np.logical_and(seen, ~clear, out=hidden[out])
        np.clip(blended, 0.0, 1.0, out=blended)
    return panorama, valid, hidden


def _add_strip(
    placements: list[_Placement],
    strip: slice,
    weights: np.ndarray,
    sums: tuple[np.ndarray, np.ndarray],
    image: np.ndarray,
    columns: np.ndarray | None,
    flat: np.ndarray | None = None,
) -> None:
    """Zero the (rows, width) weighted sum and weight sum of one strip of rows and add every
    image's rows ``strip`` into them; ``image``: a (rows, cylinder width) float32 buffer;
    ``flat``: None or the strip's (rows, cylinder width) float32 gains for every image."""
    total, weight_sum = sums
    total.fill(0.0)
    weight_sum.fill(0.0)
    for place in placements:
        # levels * (gain / 255) * weights in one pass: 0 weights make 0 of what lies outside
        # the valid pixels.
        done = cv2.multiply(place.cylinder[strip], weights, dst=image, scale=place.scale, dtype=cv2.CV_32F)
        if flat is not None:
            done = cv2.multiply(done, flat, dst=done)
        placed, weight = done, weights
        if place.kernel is not None:
            placed = cv2.filter2D(done, -1, place.kernel, anchor=(1, 0), borderType=cv2.BORDER_CONSTANT)
            weight = cv2.filter2D(weights, -1, place.kernel, anchor=(1, 0), borderType=cv2.BORDER_CONSTANT)
        if columns is None:
            add_wrapped(total, placed, place.start)
            add_wrapped(weight_sum, weight, place.start)
        else:  # an image wider than the panorama wraps onto itself: columns land twice
            target = (slice(None), np.mod(place.start + columns, total.shape[1]))
            np.add.at(total, target, placed)  # unbuffered: `+=` would keep one of the twice-landed
            np.add.at(weight_sum, target, weight)


def add_wrapped(target: np.ndarray, image: np.ndarray, start: int) -> None:
    """``target[:, (start + j) % width] += image[:, j]`` in place, as at most two slices.

    The same float32 additions as the fancy-indexed form, without its gather and scatter;
    needs ``image`` no wider than ``target`` and ``0 <= start < width``.
    """
    width, columns = target.shape[1], image.shape[1]
    first = min(columns, width - start)
    _add_into(target[:, start : start + first], image[:, :first])
    if first < columns:
        _add_into(target[:, : columns - first], image[:, first:])


def _add_into(view: np.ndarray, values: np.ndarray) -> None:
    """``view += values`` by OpenCV (the same IEEE additions, about twice numpy's speed on a
    row-strided view)."""
    done = cv2.add(view, values, dst=view)
    if done is not view:  # OpenCV wrote elsewhere (it should not for a row-strided view)
        view[...] = done


def gap_warning(valid: np.ndarray, px_per_deg: float, heading_left: float, warnings: list[str]) -> None:
    covered = valid.any(axis=0)
    if not covered.all():
        missing = int(np.count_nonzero(~covered))
        first = int(np.flatnonzero(~covered)[0])
        warnings.append(
            f"panorama has {missing / px_per_deg:.1f}° of headings no image covered "
            f"(from heading {np.mod(heading_left - first / px_per_deg, 360.0):.1f}°)"
        )


def hidden_warning(hidden: np.ndarray, px_per_deg: float, warnings: list[str]) -> None:
    """Say how much of the panorama an overlay hides from every image, and across how many
    degrees of headings: ``hidden`` as :func:`composite_without` gives it. The share comes
    first: a caption's low rows can span half the circle while hiding 2 % of the panorama."""
    columns = int(np.count_nonzero(hidden.any(axis=0)))
    if columns:
        share = float(np.count_nonzero(hidden)) / hidden.size
        warnings.append(
            f"the overlay hides {share:.1%} of the panorama from every image (in some rows of "
            f"{columns / px_per_deg:.0f}° of headings): the panorama shows it there; elsewhere it "
            "is filled from images that see past it"
        )
