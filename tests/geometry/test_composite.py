"""Compositing: the unmasked seen-rows warps blend to the panorama of the masked float warps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipetopo.geometry.composite import add_wrapped, composite, exposure_gains
from pipetopo.geometry.cylinder import cylinder_maps, seen_rows, warp, warp_seen
from pipetopo.geometry.panorama import panorama_width
from pipetopo.mission.model import Camera


@pytest.mark.parametrize(("distortion", "feather"), [((0.0,) * 5, True), ((-0.3, 0.1, 0.0, 0.0, 0.0), False)])
def test_seen_rows_warps_composite_as_the_masked_float_warps(
    distortion: tuple[float, ...], feather: bool
) -> None:
    # The composite weighs what lies outside the valid pixels by 0: the uint8 levels of
    # warp_seen, unmasked, give the panorama (and the gains) the masked float warps give, but
    # for float32 rounding (levels * (gain / 255) * weight in one product against three).
    camera = Camera.from_hfov(200, 150, 85.0, distortion=distortion, occluded_bottom=0.2)
    width, px_per_deg = panorama_width(2.5)
    maps = cylinder_maps(camera, px_per_deg)
    rows = seen_rows(maps)
    rng = np.random.default_rng(11)
    images = {i: rng.integers(0, 256, (150, 200), dtype=np.uint8) for i in range(6)}
    usable = list(images)
    steps = np.full(6, 60.0) + rng.normal(0.0, 0.7, 6)
    steps -= (steps.sum() - 360.0) / 6
    headings = {i: 17.0 + float(np.sum(steps[:i])) for i in usable}
    masked = {i: warp(image, maps)[rows] for i, image in images.items()}  # float32, 0 outside valid
    unmasked = {i: warp_seen(image, maps) for i, image in images.items()}  # uint8, not masked
    assert any(np.any(unmasked[i][~maps.valid[rows]]) for i in usable)  # the masking is really left out
    gains = exposure_gains(unmasked, usable, steps, maps)
    assert np.allclose(gains, exposure_gains(masked, usable, steps, maps), rtol=1e-6, atol=0.0)
    assert np.std(np.log(gains)) > 1e-3  # the gains are not all 1
    made = composite(unmasked, maps, headings, gains, 40.0, width, px_per_deg, feather)
    expected = composite(masked, maps, headings, gains, 40.0, width, px_per_deg, feather)
    assert np.array_equal(made[1], expected[1]) and made[1].any()
    assert np.max(np.abs(made[0] - expected[0])) < 1e-6 and np.all(made[0][~made[1]] == 0.0)


def test_a_sub_pixel_placement_moves_the_content_by_that_fraction() -> None:
    # An image placed a quarter pixel further right: 3/4 of each pixel and 1/4 of its left neighbour.
    camera = Camera.from_hfov(120, 90, 70.0)
    width, px_per_deg = panorama_width(2.0)
    maps = cylinder_maps(camera, px_per_deg)
    image = np.random.default_rng(5).integers(0, 256, (90, 120), dtype=np.uint8)
    seen = {0: warp_seen(image, maps)}
    whole = composite(seen, maps, {0: 0.0}, np.ones(1), 0.0, width, px_per_deg, False)[0]
    moved = composite(seen, maps, {0: -0.25 / px_per_deg}, np.ones(1), 0.0, width, px_per_deg, False)[0]
    rows = seen_rows(maps)
    inner = maps.valid[rows][:, 1:] & maps.valid[rows][:, :-1]  # both neighbours valid
    start = round(-maps.centre_col) % width
    columns = (start + 1 + np.arange(maps.shape[1] - 1)) % width
    expected = 0.25 * whole[rows][:, (columns - 1) % width] + 0.75 * whole[rows][:, columns]
    assert np.allclose(moved[rows][:, columns][inner], expected[inner], atol=1e-6)


def test_add_wrapped_adds_in_place_across_the_seam() -> None:
    rng = np.random.default_rng(3)
    target = rng.random((4, 20)).astype(np.float32)
    image = rng.random((4, 7)).astype(np.float32)
    for start in (0, 5, 13, 19):
        expected = target.copy()
        expected[:, (start + np.arange(7)) % 20] += image
        before = target.copy()
        add_wrapped(target, image, start)
        assert np.array_equal(target, expected)
        target = before


@pytest.mark.parametrize("strip_rows", [1, 7, 1000])
def test_the_panorama_does_not_depend_on_the_strips_it_is_blended_in(
    strip_rows: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    camera = Camera.from_hfov(160, 120, 85.0, occluded_bottom=0.2)
    width, px_per_deg = panorama_width(2.5)
    maps = cylinder_maps(camera, px_per_deg)
    rng = np.random.default_rng(21)
    seen = {i: warp_seen(rng.integers(0, 256, (120, 160), dtype=np.uint8), maps) for i in range(4)}
    args = (
        maps,
        {i: 90.0 * i + 0.37 for i in seen},
        np.array([1.0, 1.1, 0.9, 1.05]),
        12.0,
        width,
        px_per_deg,
        True,
    )
    expected = composite(seen, *args)
    assert seen_rows(maps).stop - seen_rows(maps).start > 64  # the default blends several strips
    monkeypatch.setattr("pipetopo.geometry.composite.STRIP_ROWS", strip_rows)
    made = composite(seen, *args)
    assert np.array_equal(made[1], expected[1])
    assert np.max(np.abs(made[0] - expected[0])) < 1e-6


def test_gains_read_uint8_and_float_images_on_one_scale() -> None:
    # Means are compared on 0..1 whatever the dtype: a burst may mix uint8 and float images, and
    # an overlap too dark to weigh (a near-black frame, mean level below 1e-4 of full scale) is
    # left out of the fit for both, not given a gain of thousands when the images are uint8.
    camera = Camera.from_hfov(200, 150, 85.0, occluded_bottom=0.2)
    _, px_per_deg = panorama_width(2.5)
    maps = cylinder_maps(camera, px_per_deg)
    rng = np.random.default_rng(5)
    images = {i: rng.integers(60, 200, (150, 200), dtype=np.uint8) for i in range(6)}
    black = np.zeros((150, 200), np.uint8)
    black.flat[rng.choice(black.size, black.size // 400, replace=False)] = 1  # 0.25 % at level 1
    images[2] = black
    usable = list(images)
    steps = np.full(6, 60.0)
    as_uint8 = {i: warp_seen(image, maps) for i, image in images.items()}
    as_float = {i: (warp_seen(image, maps) / 255.0).astype(np.float32) for i, image in images.items()}
    mixed = {i: as_float[i] if i % 2 else as_uint8[i] for i in usable}
    expected = exposure_gains(as_float, usable, steps, maps)
    assert expected[2] == pytest.approx(1.0, abs=0.2)  # its overlaps left out: no gain of its own
    assert np.allclose(exposure_gains(as_uint8, usable, steps, maps), expected, rtol=1e-6, atol=0.0)
    assert np.allclose(exposure_gains(mixed, usable, steps, maps), expected, rtol=1e-6, atol=0.0)


def test_an_image_wider_than_the_panorama_adds_both_columns_that_land_on_one() -> None:
    # Columns j and j + width of one image land on the same panorama column: both are blended
    # (a buffered `+=` on repeated indices kept only the last).
    camera = Camera.from_hfov(200, 150, 85.0)
    _, px_per_deg = panorama_width(2.5)
    maps = cylinder_maps(camera, px_per_deg)
    rows = seen_rows(maps)
    cyl_width = maps.shape[1]
    width = cyl_width - 12  # a panorama narrower than one image: 12 columns land twice
    image = np.tile(np.linspace(10, 250, camera.width).astype(np.uint8), (camera.height, 1))
    cylinder = warp_seen(image, maps)
    # A heading that places the image on whole pixels (no sub-pixel shift to model here).
    heading = (math.ceil(maps.centre_col) - maps.centre_col) / px_per_deg
    placed_at = float(np.mod(-heading * px_per_deg - maps.centre_col, width))
    start = math.floor(placed_at)
    assert placed_at - start <= 1e-6
    panorama, valid = composite({0: cylinder}, maps, {0: heading}, np.ones(1), 0.0, width, px_per_deg, False)
    levels = cylinder.astype(np.float64) / 255.0
    weight = maps.valid[rows].astype(np.float64)
    total, weights = np.zeros((levels.shape[0], width)), np.zeros((levels.shape[0], width))
    for j in range(cyl_width):
        total[:, (start + j) % width] += levels[:, j] * weight[:, j]
        weights[:, (start + j) % width] += weight[:, j]
    seen = weights > 1e-3
    expected = np.where(seen, total / np.maximum(weights, 1e-6), 0.0)
    assert np.array_equal(valid[rows], seen)
    assert np.max(np.abs(panorama[rows] - expected)) < 1e-5


def test_composite_refuses_images_that_are_not_warp_seen_rows() -> None:
    camera = Camera.from_hfov(200, 150, 85.0, occluded_bottom=0.2)
    width, px_per_deg = panorama_width(2.5)
    maps = cylinder_maps(camera, px_per_deg)
    full = warp(np.full((150, 200), 100, np.uint8), maps)  # every row, not only those seen
    with pytest.raises(ValueError, match="image 0"):
        composite({0: full}, maps, {0: 0.0}, np.ones(1), 0.0, width, px_per_deg, False)
