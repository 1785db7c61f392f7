"""Warping junction images onto a vertical cylinder, so that pixels per degree are constant.

One remap does everything: it undistorts (``camera.distortion``), projects onto a cylinder
around the camera's turning axis and marks what the image really saw (inside the frame and
above the robot body's ``occluded_bottom`` rows). The maps depend only on the camera and the
scale, so they are computed once per camera and cached.

Cylinder image frame: column ``j`` looks ``(j - centre_col) / px_per_deg`` degrees to the right
(clockwise) of the optical axis; row ``i`` is at height ``(i - centre_row) / px_per_rad`` on a
unit cylinder (``tan`` of the elevation, positive down, like image ``y``). The horizontal and
vertical scales agree at the optical axis, so the cylinder image looks like the original there.
The rows are symmetric about the horizon: row ``(height - 1) / 2`` is elevation 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from pipetopo.mission.model import Camera


@dataclass(frozen=True, eq=False)
class CylinderMaps:
    """Precomputed remap tables from a camera image to its cylinder image.

    Compared and hashed by identity (:func:`cylinder_maps` returns one object per camera and
    scale), so what is derived from the maps can be cached on them.

    Attributes
    ----------
    map1, map2
        OpenCV fixed-point remap tables (``cv2.convertMaps``), for an output of shape
        (height, width); read-only, like ``valid``.
    valid
        (height, width) bool: cylinder pixels the camera saw (inside the frame, not occluded).
    px_per_deg
        Horizontal scale, pixels per degree of heading.
    centre_col, centre_row
        Cylinder coordinates of the optical axis (pixels, fractional).
    band
        ``(row0, row1, col0, col1)``: the largest rectangle of rows x columns that is valid in
        every pixel, used for alignment (half-open ranges).
    """

    map1: np.ndarray
    map2: np.ndarray
    valid: np.ndarray
    px_per_deg: float
    centre_col: float
    centre_row: float
    band: tuple[int, int, int, int]

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of the cylinder image."""
        return self.valid.shape  # type: ignore[return-value]

    @property
    def px_per_rad(self) -> float:
        """Scale in pixels per radian (horizontal) and per unit cylinder height (vertical)."""
        return self.px_per_deg * 180.0 / math.pi


# One grey level of a uint8 image in float32 0..1 (the stitcher's own conversion of an image).
_LEVEL = np.float32(1.0 / 255.0)


def _levels_to_float(levels: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """uint8 levels times ``_LEVEL`` as float32 (into ``out`` if given): numpy's products,
    every one of the 256 checked, by OpenCV in about half the time."""
    done = cv2.multiply(levels, 1.0, dst=out, scale=float(_LEVEL), dtype=cv2.CV_32F)
    if out is not None and done is not out:  # OpenCV wrote elsewhere (not for a row-strided view)
        out[...] = done
    return done if out is None else out


def native_px_per_deg(camera: Camera) -> float:
    """The camera's own resolution at the optical axis, in pixels per degree."""
    return camera.fx * math.pi / 180.0


def _undistorted_extent(camera: Camera) -> tuple[float, float, float, float]:
    """Normalised undistorted bounds of the image: (x_left, x_right, y_top, y_bottom).

    x bounds are taken over the left/right edges, y bounds over the top/bottom edges along
    the optical axis column (where the cylinder is tallest).
    """
    if not camera.has_distortion:
        return (
            (-0.5 - camera.cx) / camera.fx,
            (camera.width - 0.5 - camera.cx) / camera.fx,
            (-0.5 - camera.cy) / camera.fy,
            (camera.height - 0.5 - camera.cy) / camera.fy,
        )
    rows = np.linspace(-0.5, camera.height - 0.5, 64)
    cols = np.linspace(-0.5, camera.width - 0.5, 64)
    left = np.stack([np.full_like(rows, -0.5), rows], axis=1)
    right = np.stack([np.full_like(rows, camera.width - 0.5), rows], axis=1)
    top = np.array([[camera.cx, -0.5]])
    bottom = np.array([[camera.cx, camera.height - 0.5]])
    points = np.concatenate([left, right, top, bottom, np.stack([cols, np.full_like(cols, camera.cy)], 1)])
    undistorted = cv2.undistortPoints(
        points.reshape(-1, 1, 2).astype(np.float64), camera.matrix, np.asarray(camera.distortion)
    ).reshape(-1, 2)
    n = rows.size
    return (
        float(np.min(undistorted[:n, 0])),
        float(np.max(undistorted[n : 2 * n, 0])),
        float(undistorted[2 * n, 1]),
        float(undistorted[2 * n + 1, 1]),
    )


def _largest_valid_band(valid: np.ndarray, centre_row: float) -> tuple[int, int, int, int]:
    """Rows and columns of the largest all-valid rectangle around the optical axis row."""
    row = int(round(min(max(centre_row, 0), valid.shape[0] - 1)))
    cols = np.flatnonzero(valid[row])
    if cols.size == 0:
        return (0, 0, 0, 0)
    col0, col1 = int(cols[0]), int(cols[-1]) + 1
    full = np.all(valid[:, col0:col1], axis=1)
    if not full[row]:
        return (row, row + 1, col0, col1)
    row0 = row
    while row0 > 0 and full[row0 - 1]:
        row0 -= 1
    row1 = row + 1
    while row1 < full.size and full[row1]:
        row1 += 1
    return (row0, row1, col0, col1)


@functools.lru_cache(maxsize=64)
def cylinder_maps(
    camera: Camera, px_per_deg: float, axis_offset_m: float = 0.0, radius_m: float = math.inf
) -> CylinderMaps:
    """Remap tables that undistort and warp a camera image onto the cylinder.

    With the default infinite radius the cylinder is centred on the optical centre: exact for
    distant things (the open ends of pipes). A finite ``radius_m`` centres it on the turning
    axis instead, ``axis_offset_m`` behind the optical centre, and projects onto a wall at that
    radius: images then differ by a pure shift for things at that distance, which is what
    alignment needs when the optical centre swings round with the camera (parallax).

    Parameters
    ----------
    camera
        The junction camera (intrinsics, distortion, occluded bottom fraction).
    px_per_deg
        Horizontal scale of the cylinder image, pixels per degree (> 0).
    axis_offset_m
        Distance of the optical centre in front of the turning axis (m); used only with a
        finite ``radius_m``.
    radius_m
        Radius of the projection cylinder around the turning axis (m, > axis_offset_m), or
        infinity.

    Returns
    -------
    CylinderMaps
        Cached per (camera, scale): computing them costs a few milliseconds, applying them one.
    """
    if not px_per_deg > 0:
        raise ValueError(f"px_per_deg must be positive, got {px_per_deg}")
    scale = px_per_deg * 180.0 / math.pi
    x_left, x_right, y_top, y_bottom = _undistorted_extent(camera)
    half_angle = max(math.atan(-x_left), math.atan(x_right))
    width = int(math.ceil(2.0 * half_angle * scale)) + 1
    centre_col = (width - 1) / 2.0
    # Rows symmetric about the horizon, so row (height - 1) / 2 is elevation 0 for every camera.
    centre_row = max(math.ceil(-y_top * scale), math.ceil(y_bottom * scale))
    height = 2 * centre_row + 1
    theta = (np.arange(width, dtype=np.float64) - centre_col) / scale
    tall = (np.arange(height, dtype=np.float64) - centre_row) / scale
    theta_grid, tall_grid = np.meshgrid(theta, tall)
    if math.isinf(radius_m):
        x_norm = np.tan(theta_grid)
        y_norm = tall_grid / np.cos(theta_grid)
    else:
        if not radius_m > abs(axis_offset_m):
            raise ValueError(f"radius_m ({radius_m}) must exceed the axis offset ({axis_offset_m})")
        # The wall point at angle theta (right of the axis) seen from the optical centre.
        forward = radius_m * np.cos(theta_grid) - axis_offset_m
        x_norm = radius_m * np.sin(theta_grid) / forward
        y_norm = tall_grid * radius_m / forward
    if camera.has_distortion:
        points = np.stack([x_norm, y_norm, np.ones_like(x_norm)], axis=-1).reshape(-1, 1, 3)
        projected, _ = cv2.projectPoints(
            points, np.zeros(3), np.zeros(3), camera.matrix, np.asarray(camera.distortion)
        )
        map_x = projected[:, 0, 0].reshape(height, width)
        map_y = projected[:, 0, 1].reshape(height, width)
    else:
        map_x = camera.fx * x_norm + camera.cx
        map_y = camera.fy * y_norm + camera.cy
    visible_rows = camera.height * (1.0 - camera.occluded_bottom)
    valid = (map_x >= -0.5) & (map_x <= camera.width - 0.5) & (map_y >= -0.5) & (map_y <= visible_rows - 0.5)
    map1, map2 = cv2.convertMaps(map_x.astype(np.float32), map_y.astype(np.float32), cv2.CV_16SC2)
    for table in (map1, map2, valid):  # cached and shared: no caller may change them
        table.setflags(write=False)
    band = _largest_valid_band(valid, centre_row)
    return CylinderMaps(map1, map2, valid, float(px_per_deg), centre_col, float(centre_row), band)


def warp(image: np.ndarray, maps: CylinderMaps) -> np.ndarray:
    """Warp one camera image onto the cylinder.

    Parameters
    ----------
    image
        (camera.height, camera.width) greyscale: uint8 (0..255), or float32 0..1 (other dtypes
        are converted to float32).
    maps
        From :func:`cylinder_maps` for the image's camera.

    Returns
    -------
    ndarray, float32, shape ``maps.shape``
        The cylinder image in 0..1; pixels outside ``maps.valid`` are 0. A uint8 image is
        interpolated in uint8 (OpenCV's vectorised path, about twice as fast as float32;
        docs/speed.md), so its values are whole grey levels / 255: within half a grey level
        (rounding, plus OpenCV's float rounding: 0.50002/255 measured) of the float image's warp.
    """
    image = np.asarray(image)
    rows, cols, map1, map2, unseen = _seen_tables(maps)
    warped = np.zeros(maps.shape, dtype=np.float32)
    # Only the rectangle round the valid pixels is warped: remap is per output pixel.
    seen = warped[rows, cols]
    if image.dtype == np.uint8:
        levels = cv2.remap(image, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        _levels_to_float(levels, out=seen)
    else:
        source = np.asarray(image, dtype=np.float32)
        done = cv2.remap(source, map1, map2, cv2.INTER_LINEAR, dst=seen, borderMode=cv2.BORDER_REPLICATE)
        if done is not seen:  # OpenCV wrote elsewhere (it should not for a row-strided view)
            seen[...] = done
    np.copyto(seen, 0.0, where=unseen)
    return warped


def warp_seen(image: np.ndarray, maps: CylinderMaps) -> np.ndarray:
    """Warp one camera image onto the rows of its cylinder image that hold valid pixels, unmasked.

    What :func:`warp` computes (the same ``image`` and ``maps``), without its float copy and its
    masking, for a caller that weighs every pixel outside ``maps.valid`` by 0 anyway (the
    composite's feather weights). Returns an array of shape (rows of :func:`seen_rows`,
    ``maps.shape[1]``): uint8 levels for a uint8 image (:func:`levels_to_float` of them is
    ``warp``'s float image), float32 0..1 otherwise; equal to ``warp(image, maps)[seen_rows(maps)]``
    so on every pixel of ``maps.valid`` (remap is per output pixel); the other pixels hold what
    the replicated border gave, not 0.
    """
    image = np.asarray(image)
    rows = seen_rows(maps)
    map1, map2 = maps.map1[rows], maps.map2[rows]  # whole rows of C-contiguous tables: contiguous
    if image.dtype != np.uint8:
        image = np.asarray(image, dtype=np.float32)
    return cv2.remap(image, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def levels_to_float(levels: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """uint8 levels as float32 0..1 (into ``out`` if given), the very values :func:`warp` gives
    them; a float32 array is returned as it is."""
    if levels.dtype == np.uint8:
        return _levels_to_float(levels, out)
    return np.asarray(levels, dtype=np.float32)


def seen_rows(maps: CylinderMaps) -> slice:
    """The rows of the cylinder image holding valid pixels, first to last (at least one row)."""
    return _seen_tables(maps)[0]


@functools.lru_cache(maxsize=16)
def _seen_tables(maps: CylinderMaps) -> tuple[slice, slice, np.ndarray, np.ndarray, np.ndarray]:
    """The remap tables cropped to the bounding rectangle of ``maps.valid`` and the invalid
    pixels inside it: what :func:`warp` needs, once per maps."""
    rows = np.flatnonzero(maps.valid.any(axis=1))
    cols = np.flatnonzero(maps.valid.any(axis=0))
    if rows.size == 0:
        rows = cols = np.array([0])
    box = (slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1))
    tables = [np.ascontiguousarray(a[box]) for a in (maps.map1, maps.map2, ~maps.valid)]
    for table in tables:
        table.setflags(write=False)
    return box[0], box[1], tables[0], tables[1], tables[2]


@functools.lru_cache(maxsize=64)
def band_tables(
    camera: Camera, px_per_deg: float, axis_offset_m: float = 0.0, radius_m: float = math.inf
) -> tuple[np.ndarray, np.ndarray]:
    """The remap tables of :func:`cylinder_maps` cropped to its ``band`` (contiguous copies).

    Alignment uses only the band, so warping just these rows and columns gives the very same
    band pixels (remap is per output pixel) for a fraction of the cost. Cached like the maps.
    """
    maps = cylinder_maps(camera, px_per_deg, axis_offset_m, radius_m)
    row0, row1, col0, col1 = maps.band
    map1 = np.ascontiguousarray(maps.map1[row0:row1, col0:col1])
    map2 = np.ascontiguousarray(maps.map2[row0:row1, col0:col1])
    map1.setflags(write=False)
    map2.setflags(write=False)
    return map1, map2


def warp_band(image: np.ndarray, tables: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Warp one camera image onto the band of its cylinder image only.

    Parameters
    ----------
    image
        (camera.height, camera.width) greyscale, uint8 or float32 0..1 (as :func:`warp`).
    tables
        From :func:`band_tables` for the image's camera and cylinder.

    Returns
    -------
    ndarray, float32, shape (row1 - row0, col1 - col0) of ``maps.band``
        Equal to ``warp(image, maps)[row0:row1, col0:col1]`` (every band pixel is valid).
    """
    image = np.asarray(image)
    if image.dtype == np.uint8:
        levels = cv2.remap(image, tables[0], tables[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return _levels_to_float(levels)
    source = np.asarray(image, dtype=np.float32)
    return cv2.remap(source, tables[0], tables[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
