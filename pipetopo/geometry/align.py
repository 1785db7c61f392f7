"""Aligning a burst's images on projection cylinders, and closing the loop of their steps.

Used by the ``cylinder`` method of :mod:`pipetopo.geometry.stitch`: the alignment bands of the
cylinder images (:mod:`pipetopo.geometry.cylinder`) are band-passed, every cyclically
consecutive pair is aligned by NCC (:mod:`pipetopo.geometry.ncc`) around its nominal step,
the projection radius whose steps best add up to one turn is kept (:func:`best_radius`), and
the steps are fused with the nominal ones to add up to 360° exactly (:func:`close_loop`).
Angles in degrees (CCW positive), scales in pixels per degree, radii in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipetopo.config import StitchConfig
from pipetopo.geometry.cylinder import CylinderMaps, band_tables, native_px_per_deg, warp_band
from pipetopo.geometry.ncc import (
    PairAlignment,
    PreparedBand,
    parabolic_peak,
    shift_ncc_pairs,
)
from pipetopo.geometry.panorama import panorama_width
from pipetopo.mission.model import Camera

# The stitch warning's words for a pair whose step could not be measured (nominal step kept):
# the pipeline counts them, the pan-direction check reads them (geometry/turn_direction.py).
NO_MATCH = "no reliable match"


def prepare_for_alignment(cylinder: np.ndarray, maps: CylinderMaps, config: StitchConfig) -> np.ndarray:
    """The all-valid band of a cylinder image, binned over rows and band-pass filtered.

    The high-pass removes what turns with the camera (lamp beam, vignetting, exposure), which
    would otherwise pull every match towards zero shift; the light low-pass removes noise.
    """
    row0, row1, col0, col1 = maps.band
    return band_pass(cylinder[row0:row1, col0:col1], maps.px_per_deg, config)


def band_pass(band: np.ndarray, px_per_deg: float, config: StitchConfig) -> np.ndarray:
    """:func:`prepare_for_alignment` of a band already cut out of its cylinder image."""
    bins = max(1, config.align_row_bin)
    rows = max(1, band.shape[0] // bins)
    if rows != band.shape[0]:
        band = cv2.resize(band, (band.shape[1], rows), interpolation=cv2.INTER_AREA)
    large = max(config.highpass_deg * px_per_deg, 1.0)
    fine = cv2.GaussianBlur(band, (0, 0), config.smooth_px) if config.smooth_px > 0 else band
    coarse = cv2.GaussianBlur(band, (0, 0), sigmaX=large, sigmaY=large / bins)
    return fine - coarse


def _window(
    width: int, nominal_deg: float, search_deg: float, px_per_deg: float, config: StitchConfig
) -> np.ndarray | None:
    """The shifts (px) a pair's alignment tries, or None where the window is too narrow."""
    min_overlap = max(int(math.ceil(config.min_overlap_deg * px_per_deg)), 8)
    limit = width - min_overlap
    nominal_px = nominal_deg * px_per_deg
    low = int(math.floor(nominal_px - search_deg * px_per_deg)) - 1
    high = int(math.ceil(nominal_px + search_deg * px_per_deg)) + 1
    low, high = max(low, -limit), min(high, limit)
    return None if high - low < 3 else np.arange(low, high + 1)


def _peak(
    scores: np.ndarray, shifts: np.ndarray, nominal_deg: float, px_per_deg: float, config: StitchConfig
) -> PairAlignment:
    """The turn at the NCC peak, refined below a pixel; the nominal one for a weak or edge peak."""
    best = int(np.argmax(scores))
    peak = float(scores[best])
    if best == 0 or best == shifts.size - 1 or peak < config.min_ncc:
        return PairAlignment(nominal_deg, peak, False)
    offset = parabolic_peak(scores, best)
    return PairAlignment(float((shifts[best] + offset) / px_per_deg), peak, True)


def close_loop(
    steps_deg: np.ndarray,
    measured: np.ndarray,
    nominal_deg: np.ndarray,
    direction: float,
    pan_sigma_deg: float,
    min_step_sigma_deg: float,
    parallax: bool = False,
) -> tuple[np.ndarray, float]:
    """Fuse measured and nominal steps and make them add up to one full turn.

    The measured steps' own uncertainty is judged from how far their loop misses 360° (the
    residual spread over ``n`` independent steps) and from how far they stray from the nominal
    steps beyond the nominal steps' own uncertainty; each step is then the inverse-variance
    mean of its measurement and its nominal pan, and what is still missing from 360° is spread
    in proportion to each step's variance (unmeasured steps take most of it).

    Parameters
    ----------
    steps_deg
        (n,) signed measured turns between cyclically consecutive images (deg); unmeasured
        entries hold the nominal step.
    measured
        (n,) bool: which steps were measured.
    nominal_deg
        (n,) signed nominal (or logged) turns (deg).
    direction
        +1 for a counter-clockwise burst, -1 for clockwise.
    pan_sigma_deg
        Standard deviation of a nominal step's error (deg).
    min_step_sigma_deg
        Floor of a measured step's standard deviation (deg).
    parallax
        Whether the optical centre swings round with the camera: measured steps may then close
        the loop and still be wrong, so their disagreement with the nominal steps counts too.

    Returns
    -------
    (steps, residual)
        Corrected steps (deg, signed, summing to ``direction * 360``) and the measured loop's
        residual (deg: how much more than a full turn the measured steps add up to).
    """
    n = steps_deg.size
    residual = float(np.sum(steps_deg) - direction * 360.0) * direction
    count = max(int(np.count_nonzero(measured)), 1)
    # The measurements' own error: how far their loop misses a turn; with parallax also how far
    # they stray from the nominal steps beyond the nominal steps' own error (the loop can
    # close with every step wrong), the larger of the two.
    measured_sigma = max(abs(residual) / math.sqrt(count), min_step_sigma_deg)
    if parallax:
        disagreement = float(np.sum(((steps_deg - nominal_deg) ** 2)[measured]) / count)
        measured_sigma = max(measured_sigma, math.sqrt(max(disagreement - pan_sigma_deg**2, 0.0)))
    weight_nominal = 1.0 / pan_sigma_deg**2
    weight_measured = np.where(measured, 1.0 / measured_sigma**2, 0.0)
    fused = (weight_measured * steps_deg + weight_nominal * nominal_deg) / (weight_measured + weight_nominal)
    variance = 1.0 / (weight_measured + weight_nominal)
    missing = float(np.sum(fused) - direction * 360.0)
    corrected = fused - missing * variance / np.sum(variance)
    assert corrected.size == n
    return corrected, residual


def alignment_bands(
    images: list[np.ndarray],
    indices: Sequence[int],
    camera: Camera,
    config: StitchConfig,
    px_per_deg: float,
    axis_offset_m: float = 0.0,
    radius_m: float = math.inf,
) -> dict[int, np.ndarray]:
    """Band-passed cylinder bands (:func:`prepare_for_alignment`) of the images named, by index."""
    # Only the band is warped: the same pixels as cutting it out of the whole cylinder image.
    tables = band_tables(camera, px_per_deg, axis_offset_m if not math.isinf(radius_m) else 0.0, radius_m)
    return {i: band_pass(warp_band(images[i], tables), px_per_deg, config) for i in indices}


def align_loop(
    bands: dict[int, PreparedBand],
    usable: list[int],
    nominal: np.ndarray,
    px_per_deg: float,
    search: float,
    config: StitchConfig,
) -> list[PairAlignment]:
    """Align every cyclically consecutive pair of usable images on one projection cylinder.

    ``bands``: :func:`pipetopo.geometry.ncc.prepare_band` of each image's band-passed band. Each
    pair's turn is its NCC peak within ``search`` deg of its nominal step, refined below a pixel
    (the nominal step for a weak or edge peak); the NCCs of all the pairs are computed together
    (:func:`pipetopo.geometry.ncc.shift_ncc_pairs`).
    """
    count = len(usable)
    pairs = [(bands[usable[k]], bands[usable[(k + 1) % count]]) for k in range(count)]
    steps = [float(nominal[k]) for k in range(count)]
    windows = [_window(a.shape[1], steps[k], search, px_per_deg, config) for k, (a, _) in enumerate(pairs)]
    tried = [k for k in range(count) if windows[k] is not None]
    scores = dict(
        zip(tried, shift_ncc_pairs([pairs[k] for k in tried], [windows[k] for k in tried]), strict=True)
    )
    return [
        _peak(scores[k], windows[k], steps[k], px_per_deg, config)
        if k in scores
        else PairAlignment(steps[k], 0.0, False)
        for k in range(count)
    ]


@dataclass(frozen=True)
class OnCylinder:
    """The alignment of a burst on one projection cylinder: its ranking key (unmeasured
    pairs, |loop sum - 360°|), the pairs and the prepared bands."""

    key: tuple[int, float]
    pairs: list[PairAlignment]
    bands: dict[int, PreparedBand]


def best_radius(
    align_on: Callable[[float], OnCylinder], radii: list[float], config: StitchConfig
) -> OnCylinder:
    """The alignment of the radius whose steps best close the loop (fewest unmeasured pairs,
    then the smallest miss; the first in ``radii`` on a tie).

    ``align_on`` aligns the burst on the cylinder of one radius (m, ``math.inf`` for the plain
    one); ``radii`` as :func:`radii_tried` gives them. ``stitch.parallax_search``: ``all``
    aligns on every radius; ``nearest-first`` on infinity and then the finite radii from the
    nearest wall outwards, stopping after two consecutive finite radii that do not improve on
    the best finite one so far. A cylinder on which no pair matches (radii just beyond twice
    the axis offset) is no evidence either way and is not counted. The key is not unimodal
    along the radii, so this is a rule checked against ``all``, not a guarantee: it made the
    same choice on every recorded and held-out burst (docs/speed.md).
    """
    tried = {math.inf: align_on(math.inf)}
    finite = sorted(r for r in radii if not math.isinf(r))
    if config.parallax_search == "all":
        tried.update((r, align_on(r)) for r in finite)
    else:
        best: tuple[int, float] | None = None
        misses = 0
        for radius in finite:
            result = tried[radius] = align_on(radius)
            if result.pairs and result.key[0] >= len(result.pairs):
                continue  # every pair unmatched: a degenerate cylinder
            if best is None or result.key < best:
                best, misses = result.key, 0
            else:
                misses += 1
                if misses >= 2:
                    break
    return min((tried[r] for r in radii if r in tried), key=lambda result: result.key)


def radii_tried(axis_offset_m: float, config: StitchConfig) -> list[float]:
    """Projection radii tried for alignment (m): infinity, and with the optical centre off the
    turning axis the configured wall distances beyond twice the offset."""
    radii = [math.inf]
    if abs(axis_offset_m) > 1e-6:
        radii += [r for r in config.parallax_radii_m if r > 2.0 * abs(axis_offset_m)]
    return radii


def panorama_scale(camera: Camera, config: StitchConfig) -> tuple[int, float]:
    """The panorama's width (px) and exact scale (px/deg)."""
    requested = config.px_per_deg if config.px_per_deg is not None else native_px_per_deg(camera)
    return panorama_width(requested)


def align_scale(camera: Camera, config: StitchConfig) -> float:
    """Scale of the alignment bands (px/deg): no more than a few pixels per degree, as the peak
    is refined below a pixel."""
    requested = config.px_per_deg if config.px_per_deg is not None else native_px_per_deg(camera)
    return min(panorama_width(requested)[1], config.align_max_px_per_deg)
