"""Compositing: the unmasked seen-rows warps blend to the very panorama of the masked float warps."""

from __future__ import annotations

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
    # warp_seen, unmasked, give every bit of the panorama (and the gains) the float warps give.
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
    assert np.array_equal(gains, exposure_gains(masked, usable, steps, maps))
    made = composite(unmasked, maps, headings, gains, 40.0, width, px_per_deg, feather)
    expected = composite(masked, maps, headings, gains, 40.0, width, px_per_deg, feather)
    assert np.array_equal(made[0], expected[0]) and np.array_equal(made[1], expected[1])
    assert made[1].any() and np.all(made[0][~made[1]] == 0.0)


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
