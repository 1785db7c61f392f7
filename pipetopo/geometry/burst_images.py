"""A burst's images before stitching: checked, screened and warped.

:func:`check_inputs` rejects bad arrays up front; :func:`screen_images` leaves out blank and
saturated images and warps the rest's alignment bands on the infinite cylinder;
:func:`warp_kept` makes the other warps of the kept images (the bands at the other projection
radii and the panorama-scale cylinder images). :mod:`pipetopo.geometry.stitch` runs them.

Frames and units as :mod:`pipetopo.geometry.stitch`: pans in degrees (CCW), images (H, W).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipetopo.config import StitchConfig
from pipetopo.errors import StageError
from pipetopo.geometry import align
from pipetopo.geometry.cylinder import band_tables, cylinder_maps, warp_band, warp_seen
from pipetopo.mission.model import Camera

__all__ = ["Warped", "as_float", "check_inputs", "image_problem", "screen_images", "warp_kept"]


def as_float(image: np.ndarray) -> np.ndarray:
    """An (H, W) image as float32 in 0..1: uint8 scaled by 1/255, any other dtype cast as is."""
    if image.dtype == np.uint8:
        # One pass; the same float32 products as astype(float32) * float32(1 / 255).
        return np.multiply(image, np.float32(1.0 / 255.0), dtype=np.float32)
    return np.asarray(image, dtype=np.float32)


def image_problem(image: np.ndarray, camera: Camera, config: StitchConfig) -> str | None:
    """Why an image cannot be used for stitching (blank or saturated), or None.

    Parameters
    ----------
    image
        (H, W) greyscale: float32 in 0..1, or uint8 (the same answer as for its float32
        image ``image / 255``).
    camera
        The camera, for the occluded rows (ignored by the check).
    config
        ``blank_std`` and ``saturated_fraction`` thresholds.
    """
    rows = max(1, int(round(camera.height * (1.0 - camera.occluded_bottom))))
    seen = image[:rows]
    if seen.dtype == np.uint8:
        # 255 is the only level at or above 254.5/255; OpenCV's float64 spread decides as
        # np.std of the float image does except within 0.1 % of the threshold, where (and for
        # the message) the float image's own is taken.
        saturated = np.count_nonzero(seen == 255) / seen.size
        if saturated > config.saturated_fraction:
            return f"saturated ({saturated:.0%} of pixels at full scale)"
        if float(cv2.meanStdDev(seen)[1][0, 0]) / 255.0 > config.blank_std * 1.001:
            return None
        seen = as_float(seen)
    # The count over the size: np.mean of the mask's exact float64 sum, at half the cost.
    saturated = np.count_nonzero(seen >= 254.5 / 255.0) / seen.size
    if saturated > config.saturated_fraction:
        return f"saturated ({saturated:.0%} of pixels at full scale)"
    spread = float(np.std(seen))
    if spread < config.blank_std:
        return f"blank (grey-level spread {spread * 255:.2f}/255)"
    return None


def check_inputs(
    images: Sequence[np.ndarray], pans_deg: Sequence[float], camera: Camera, visit: str
) -> tuple[list[np.ndarray], np.ndarray]:
    """Validate the arrays (shapes, finite pixels and pans); return them (as given, not yet
    converted to float) and the pans as a float64 array."""
    pans = np.asarray(pans_deg, dtype=np.float64)
    if pans.ndim != 1 or pans.size != len(images):
        raise ValueError(f"pans_deg must have one value per image ({len(images)}), got shape {pans.shape}")
    if not np.all(np.isfinite(pans)):
        raise ValueError("pans_deg must be finite")
    arrays = []
    for index, image in enumerate(images):
        array = np.asarray(image)
        if array.shape != (camera.height, camera.width):
            raise ValueError(
                f"image {index} has shape {array.shape}, the camera is ({camera.height}, {camera.width})"
            )
        # One inf or NaN would spread through the warps, the gains and the blend.
        if array.dtype.kind in "fc" and not np.all(np.isfinite(array)):
            bad = int(np.count_nonzero(~np.isfinite(array)))
            raise ValueError(f"image {index} has {bad} non-finite pixel(s) (NaN or inf)")
        arrays.append(array)
    if len(images) < 2:
        raise StageError(f"visit {visit}: a burst of {len(images)} image(s) cannot cover 360°")
    return arrays, pans


@dataclass(frozen=True)
class Warped:
    """The warps of a burst's kept images, by image index.

    Attributes
    ----------
    bands
        Per projection radius warped up front (m, ``math.inf`` first;
        :func:`pipetopo.geometry.align.radii_tried`): image index -> (band rows, band columns)
        float32 band-passed alignment band (:func:`pipetopo.geometry.align.alignment_bands`).
        The infinite cylinder's also holds the usable images the plan left out (repeats).
    cylinders
        Image index -> the panorama-scale cylinder image's rows that hold valid pixels
        (:func:`pipetopo.geometry.cylinder.warp_seen`: uint8 levels for a uint8 image, else
        float32 0..1; unmasked, the composite weighs pixels outside ``maps.valid`` by 0).
    axis_offset_m
        As given to :func:`run` (m).
    scale
        The bands' scale (px/deg, `pipetopo.geometry.align.align_scale`).
    """

    bands: dict[float, dict[int, np.ndarray]]
    cylinders: dict[int, np.ndarray]
    axis_offset_m: float
    scale: float


def screen_images(
    arrays: list[np.ndarray], camera: Camera, config: StitchConfig, scale: float, warnings: list[str]
) -> tuple[list[np.ndarray], list[int], dict[int, np.ndarray]]:
    """The images to warp (H, W): uint8 as given (warped in uint8,
    :func:`pipetopo.geometry.cylinder.warp`), float images as float32 (0..1), other integer types
    cast to float32 as they are (uint16 in 0..65535: :func:`as_float`); the usable ones
    (blank and saturated ones left out, said in ``warnings``) and their band-passed bands on the
    infinite cylinder, by index (``scale``: their px/deg, `pipetopo.geometry.align.align_scale`)."""
    table = band_tables(camera, scale, 0.0, math.inf)
    sources: list[np.ndarray] = []
    usable: list[int] = []
    bands: dict[int, np.ndarray] = {}
    for index, array in enumerate(arrays):
        image = array if array.dtype == np.uint8 else as_float(array)
        sources.append(image)
        problem = image_problem(image, camera, config)
        if problem is not None:
            warnings.append(f"image {index} is {problem}; left out")
            continue
        usable.append(index)
        bands[index] = align.band_pass(warp_band(image, table), scale, config)
    return sources, usable, bands


def warp_kept(
    sources: list[np.ndarray],
    kept: list[int],
    infinite: dict[int, np.ndarray],
    camera: Camera,
    config: StitchConfig,
    axis_offset_m: float,
    scale: float,
) -> Warped:
    """The cylinder method's other warps of the kept images, one image at a time: every warp
    of an image reads it while it is in the CPU cache (docs/speed.md). ``infinite``: the bands
    of :func:`screen_images`, at ``scale`` (px/deg) as the others."""
    radii = align.radii_tried(axis_offset_m, config)[1:]
    if config.parallax_search != "all":  # the radii every nearest-first scan aligns on
        radii = sorted(radii)[:2]
    tables = {r: band_tables(camera, scale, axis_offset_m, r) for r in radii}
    maps = cylinder_maps(camera, align.panorama_scale(camera, config)[1])
    bands: dict[float, dict[int, np.ndarray]] = {math.inf: infinite, **{r: {} for r in radii}}
    cylinders: dict[int, np.ndarray] = {}
    for index in kept:
        image = sources[index]
        for radius, table in tables.items():
            bands[radius][index] = align.band_pass(warp_band(image, table), scale, config)
        cylinders[index] = warp_seen(image, maps)
    return Warped(bands, cylinders, axis_offset_m, scale)
