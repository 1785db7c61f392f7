"""Cylinder warp: headings per column, horizon row, occlusion and distortion, against analytic views."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from pipetopo.geometry.cylinder import (
    _levels_to_float,
    band_tables,
    cylinder_maps,
    levels_to_float,
    native_px_per_deg,
    seen_rows,
    warp,
    warp_band,
    warp_seen,
)
from pipetopo.mission.model import Camera
from tests.geometry.synthetic import WORLD_PX_PER_DEG, pinhole_view, world_texture


def _world_band(world: np.ndarray, headings_deg: np.ndarray, heights: np.ndarray) -> np.ndarray:
    columns = np.mod(-headings_deg * WORLD_PX_PER_DEG, world.shape[1]).astype(np.float32)
    rows = ((heights + 1.5) / 3.0 * (world.shape[0] - 1)).astype(np.float32)
    grid_c, grid_r = np.meshgrid(columns, rows)
    return cv2.remap(world, grid_c, grid_r, cv2.INTER_LINEAR)


@pytest.fixture(scope="module")
def world() -> np.ndarray:
    return world_texture(np.random.default_rng(7))


def test_columns_look_at_constant_degrees(world: np.ndarray) -> None:
    camera = Camera.from_hfov(320, 240, 80.0)
    maps = cylinder_maps(camera, 4.0)
    heading = 33.0
    cylinder = warp(pinhole_view(world, camera, heading), maps)
    height, width = maps.shape
    assert height % 2 == 1 and maps.centre_row == (height - 1) / 2
    columns = np.arange(width)
    headings = heading - (columns - maps.centre_col) / maps.px_per_deg
    heights = (np.arange(height) - maps.centre_row) / maps.px_per_rad
    expected = _world_band(world, headings, heights)
    inside = maps.valid.copy()
    inside[:, :3] = inside[:, -3:] = False
    error = np.abs(cylinder - expected)[inside]
    assert np.median(error) < 0.01


def test_occluded_rows_are_invalid() -> None:
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.25)
    maps = cylinder_maps(camera, native_px_per_deg(camera))
    centre = int(round(maps.centre_col))
    rows = np.flatnonzero(maps.valid[:, centre])
    bottom_height = (rows[-1] - maps.centre_row) / maps.px_per_rad
    visible = (240 * 0.75 - 0.5 - camera.cy) / camera.fy
    assert abs(bottom_height - visible) < 2.0 / maps.px_per_rad
    row0, row1, col0, col1 = maps.band
    assert maps.valid[row0:row1, col0:col1].all()


def test_distortion_is_undone(world: np.ndarray) -> None:
    distortion = (-0.25, 0.08, 0.0, 0.0, 0.0)
    camera = Camera.from_hfov(320, 240, 80.0, distortion=distortion)
    pinhole = Camera.from_hfov(320, 240, 80.0)
    heading = -20.0
    # The distorted image: each distorted pixel takes the ray its undistorted position sees.
    u, v = np.meshgrid(np.arange(320, dtype=np.float64), np.arange(240, dtype=np.float64))
    points = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    normalised = cv2.undistortPoints(points, camera.matrix, np.asarray(distortion)).reshape(240, 320, 2)
    x, y = normalised[..., 0], normalised[..., 1]
    theta = np.degrees(np.arctan(x))
    columns = np.mod(-(heading - theta) * WORLD_PX_PER_DEG, world.shape[1]).astype(np.float32)
    rows = ((y / np.sqrt(1 + x * x) + 1.5) / 3.0 * (world.shape[0] - 1)).astype(np.float32)
    distorted = cv2.remap(world, columns, rows, cv2.INTER_LINEAR)
    maps = cylinder_maps(camera, 4.0)
    warped = warp(distorted, maps)
    height, width = maps.shape
    headings = heading - (np.arange(width) - maps.centre_col) / maps.px_per_deg
    heights = (np.arange(height) - maps.centre_row) / maps.px_per_rad
    expected = _world_band(world, headings, heights)
    inside = maps.valid.copy()
    inside[:, :3] = inside[:, -3:] = False
    assert np.median(np.abs(warped - expected)[inside]) < 0.015
    # Barrel distortion widens the undistorted view beyond the pinhole's.
    assert width > cylinder_maps(pinhole, 4.0).shape[1]


def test_axis_centred_cylinder_matches_infinite_far_away() -> None:
    camera = Camera.from_hfov(160, 120, 80.0)
    far = cylinder_maps(camera, 2.0, 0.03, 1e6)
    infinite = cylinder_maps(camera, 2.0)
    assert far.shape == infinite.shape
    image = np.random.default_rng(3).random((120, 160)).astype(np.float32)
    both = far.valid & infinite.valid
    assert both.sum() > 0.98 * infinite.valid.sum()
    assert np.max(np.abs(warp(image, far) - warp(image, infinite))[both]) < 0.02
    with pytest.raises(ValueError, match="radius"):
        cylinder_maps(camera, 2.0, 0.05, 0.04)
    with pytest.raises(ValueError, match="px_per_deg"):
        cylinder_maps(camera, 0.0)
    assert math.isclose(native_px_per_deg(camera), camera.fx * math.pi / 180)


@pytest.mark.parametrize(
    ("distortion", "offset_m", "radius_m"),
    [
        ((0.0,) * 5, 0.0, math.inf),
        ((-0.3, 0.1, 0.0, 0.0, 0.0), 0.03, 0.2),
        ((0.1, 0.0, 0.001, -0.002, 0.0), 0.05, 0.6),
    ],
)
def test_the_band_alone_warps_to_the_same_pixels(
    distortion: tuple[float, ...], offset_m: float, radius_m: float
) -> None:
    camera = Camera.from_hfov(200, 150, 85.0, distortion=distortion, occluded_bottom=0.2)
    maps = cylinder_maps(camera, 2.5, offset_m, radius_m)
    row0, row1, col0, col1 = maps.band
    assert 0 < row1 - row0 < maps.shape[0] and 0 < col1 - col0 <= maps.shape[1]
    for seed in (1, 2):
        image = np.random.default_rng(seed).random((150, 200)).astype(np.float32)
        for source in (image, np.round(image * 255.0).astype(np.uint8)):  # uint8 warps in uint8
            band = warp_band(source, band_tables(camera, 2.5, offset_m, radius_m))
            assert band.dtype == np.float32
            assert np.array_equal(band, warp(source, maps)[row0:row1, col0:col1])


@pytest.mark.parametrize(
    ("distortion", "occluded"),
    [((0.0,) * 5, 0.15), ((-0.3, 0.1, 0.0, 0.0, 0.0), 0.0), ((0.2,) + (0.0,) * 4, 0.4)],
)
def test_the_warp_is_the_whole_remap_masked(distortion: tuple[float, ...], occluded: float) -> None:
    # warp() remaps only the bounding box of the valid pixels: the very pixels of remapping the
    # whole image and zeroing what the camera did not see.
    camera = Camera.from_hfov(200, 150, 85.0, distortion=distortion, occluded_bottom=occluded)
    maps = cylinder_maps(camera, 2.5)
    for seed in (1, 2):
        image = np.random.default_rng(seed).random((150, 200)).astype(np.float32)
        whole = cv2.remap(image, maps.map1, maps.map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        whole[~maps.valid] = 0.0
        warped = warp(image, maps)
        assert warped.dtype == np.float32 and warped.shape == maps.shape
        assert np.array_equal(warped, whole)
        assert np.all(warped[~maps.valid] == 0.0) and np.all(warped[maps.valid] > 0.0)


@pytest.mark.parametrize(
    ("distortion", "occluded"),
    [((0.0,) * 5, 0.15), ((-0.3, 0.1, 0.0, 0.0, 0.0), 0.0), ((0.2,) + (0.0,) * 4, 0.4)],
)
def test_the_seen_rows_warp_is_the_warp_on_every_valid_pixel(
    distortion: tuple[float, ...], occluded: float
) -> None:
    # warp_seen() leaves out the float copy and the masking: uint8 levels (float images as
    # float32) on the seen rows, whose valid pixels are warp()'s very values.
    camera = Camera.from_hfov(200, 150, 85.0, distortion=distortion, occluded_bottom=occluded)
    maps = cylinder_maps(camera, 2.5)
    rows = seen_rows(maps)
    valid = maps.valid[rows]
    assert np.all(valid.any(axis=1))
    for seed in (1, 2):
        image = np.random.default_rng(seed).random((150, 200)).astype(np.float32)
        for source in (image, np.round(image * 255.0).astype(np.uint8), image.astype(np.float64)):
            seen = warp_seen(source, maps)
            assert seen.shape == (rows.stop - rows.start, maps.shape[1])
            assert seen.dtype == (np.uint8 if source.dtype == np.uint8 else np.float32)
            whole = warp(source, maps)
            assert np.array_equal(levels_to_float(seen)[valid], whole[rows][valid])
            assert not np.any(whole[: rows.start]) and not np.any(whole[rows.stop :])


@pytest.mark.parametrize("axis_offset_m, radius_m", [(0.0, math.inf), (0.05, 0.4)])
def test_cached_tables_cannot_be_changed_by_a_caller(axis_offset_m: float, radius_m: float) -> None:
    # cylinder_maps is cached: one caller writing into its tables would change every later warp.
    maps = cylinder_maps(Camera.from_hfov(64, 48, 80.0), 1.5, axis_offset_m, radius_m)
    for table in (maps.map1, maps.map2, maps.valid, *band_tables(Camera.from_hfov(64, 48, 80.0), 1.5)):
        with pytest.raises(ValueError, match="read-only"):
            table.flat[0] = 0


@pytest.mark.parametrize("distortion", [(0.0,) * 5, (-0.3, 0.1, 0.0, 0.0, 0.0)])
def test_a_uint8_image_warps_to_whole_levels_within_half_a_level_of_its_float_warp(
    distortion: tuple[float, ...],
) -> None:
    # uint8 is interpolated in uint8 (rounded to a level); the float32 image / 255 exactly.
    maps = cylinder_maps(Camera.from_hfov(200, 150, 85.0, distortion=distortion, occluded_bottom=0.2), 2.5)
    for seed in (1, 2):
        levels = np.random.default_rng(seed).integers(0, 256, (150, 200)).astype(np.uint8)
        exact = warp(levels.astype(np.float32) / np.float32(255.0), maps)
        warped = warp(levels, maps)
        assert warped.dtype == np.float32 and warped.shape == maps.shape
        assert np.all(warped[~maps.valid] == 0.0)
        assert np.max(np.abs(warped - exact)) <= 0.5 / 255.0 + 1e-6
        levels_seen = warped.astype(np.float64) * 255.0
        assert np.max(np.abs(levels_seen - np.round(levels_seen))) < 1e-4  # whole levels


def test_uint8_levels_become_the_float_image_every_level() -> None:
    # The warps convert levels with OpenCV: the very float32 products numpy's conversion gives.
    levels = np.arange(256, dtype=np.uint8).reshape(16, 16)
    expected = levels.astype(np.float32) * np.float32(1.0 / 255.0)
    assert np.array_equal(_levels_to_float(levels), expected)
    target = np.zeros((20, 30), np.float32)
    _levels_to_float(levels, out=target[2:18, 5:21])  # a row-strided view is written in place
    assert np.array_equal(target[2:18, 5:21], expected) and target.sum() == expected.sum()
