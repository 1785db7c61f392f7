"""A burned-in overlay kept out of the panorama: exits read past a large centred caption.

A caption over the middle of every image ("RUN 3", as REV2 drew it) is the same in all of them:
aligned less it, the burst closed right, but the composite painted the caption at every
image's place round the circle and the exit detector missed exits or read them 7-8° off.
Masked, every heading at the caption's rows is read from the images that see it elsewhere in
their view. Every case is checked against the scene's true exits.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from pipetopo.config import StitchConfig, default_config
from pipetopo.geometry import composite as blending
from pipetopo.geometry import detect_exits, stitch
from pipetopo.geometry.cylinder import cylinder_maps, seen_rows, warp_seen
from pipetopo.geometry.panorama import panorama_width
from pipetopo.mission.model import Camera
from tests.geometry.scenes import BODY_CAMERA as BODY
from tests.geometry.scenes import heading_errors
from tests.geometry.scenes import rendered_burst as _rendered


@pytest.fixture(scope="module")
def config() -> StitchConfig:
    return default_config().stitch


def _caption(image: np.ndarray) -> np.ndarray:
    """Large white text over the middle of the view (REV2's "big" overlay)."""
    image = image.copy()
    cv2.putText(image, "RUN 3", (60, 130), cv2.FONT_HERSHEY_SIMPLEX, 1.5, 255, 3)
    cv2.putText(image, "012.4m", (60, 200), cv2.FONT_HERSHEY_SIMPLEX, 1.2, 255, 2)
    return image


@pytest.mark.parametrize("seed", [501, 502, 503])
def test_exits_are_read_past_a_large_centred_caption(config: StitchConfig, seed: int) -> None:
    """Before: 1-2 of 3 exits missed or 7.8° off, at full weight."""
    shot, true, body, scene = _rendered(seed)
    panorama = stitch.run([_caption(image) for image in shot], np.arange(12) * 30.0, BODY, body, config, "c")
    assert panorama.closes_circle and panorama.weight == 1.0, panorama.warnings
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 1.0
    found = detect_exits.run(panorama, default_config().exits, body + 180.0)
    truth = np.mod([pipe.heading_deg for pipe in scene.pipes], 360.0)
    errors, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
    assert missed == 0 and spurious == 0 and float(np.max(errors)) < 5.0, (errors, missed, spurious)


def test_where_no_image_sees_past_the_overlay_the_warning_says_so(config: StitchConfig) -> None:
    """The caption's second line sits low, where every image that sees some headings has it."""
    shot, _, body, _ = _rendered(501)
    panorama = stitch.run([_caption(image) for image in shot], np.arange(12) * 30.0, BODY, body, config, "c")
    said = [w for w in panorama.warnings if "the overlay hides" in w]
    assert len(said) == 1 and "of the panorama from every image (in some rows of" in said[0], (
        panorama.warnings
    )
    share = float(said[0].split("hides ")[1].split("%")[0])
    assert 0.0 < share < 20.0  # the caption's low line, not the half circle of headings it spans


def test_a_burst_without_an_overlay_never_reaches_the_mask(config: StitchConfig, monkeypatch) -> None:
    """Under the static bound the stitch is the one before the mask: same calls, same bytes."""
    shot, _, body, _ = _rendered(502)
    before = stitch.run(shot, np.arange(12) * 30.0, BODY, body, config, "p")

    def refused(*args, **kwargs):
        raise AssertionError("the overlay mask was made for a burst without an overlay")

    monkeypatch.setattr(stitch, "overlay_mask", refused)
    monkeypatch.setattr(stitch, "composite_without", refused)
    after = stitch.run(shot, np.arange(12) * 30.0, BODY, body, config, "p")
    assert before.image.tobytes() == after.image.tobytes() and before.warnings == after.warnings


def _burst(seed: int, images: int = 8):
    """Random uint8 views of a textured strip turned 45° apiece, with a fixed bright square."""
    camera = Camera.from_hfov(160, 120, 80.0)
    width, px_per_deg = panorama_width(2.0)
    maps = cylinder_maps(camera, px_per_deg)
    rng = np.random.default_rng(seed)
    strip = cv2.GaussianBlur(rng.uniform(0, 255, (120, 720)), (0, 0), 2.0)
    views = [np.roll(strip, -90 * i, axis=1)[:, :160].astype(np.uint8) for i in range(images)]
    for view in views:
        view[50:70, 60:100] = 255
    return camera, maps, width, px_per_deg, views


def test_a_few_still_pixels_are_no_overlay() -> None:
    # REV4: the robot body's edge left 0.02 % of a burst still, and the flat field that comes
    # with a mask re-lit the whole panorama. A 3 x 3 fixed mark is no overlay to mask.
    _, maps, _, _, _ = _burst(3)
    strip = cv2.GaussianBlur(np.random.default_rng(3).uniform(0, 255, (120, 720)), (0, 0), 2.0)
    views = [np.roll(strip, -90 * i, axis=1)[:, :160].astype(np.uint8) for i in range(8)]
    for view in views:
        view[60:63, 80:83] = 255
    cylinders = {i: warp_seen(view, maps) for i, view in enumerate(views)}
    assert not blending.overlay_mask(cylinders, maps).any()


def test_the_overlay_mask_is_the_fixed_square_and_little_else() -> None:
    _, maps, _, _, views = _burst(3)
    cylinders = {i: warp_seen(view, maps) for i, view in enumerate(views)}
    mask = blending.overlay_mask(cylinders, maps)
    valid = maps.valid[seen_rows(maps)]
    assert mask.shape == valid.shape and not np.any(mask & ~valid)
    # Where the square lands on the cylinder: a view all 255 but the square, warped the same.
    marked = warp_seen(np.where(views[0] == 255, 255, 0).astype(np.uint8), maps) > 200
    assert np.all(mask[marked & valid])
    grown = cv2.dilate(marked.astype(np.uint8), np.ones((3, 3), dtype=np.uint8))
    assert np.count_nonzero(mask) < 1.5 * np.count_nonzero(grown)


def test_a_mask_that_hides_nothing_composites_as_before() -> None:
    """No pixel masked and flat gains of 1: the same panorama, byte for byte, hidden nowhere."""
    _, maps, width, px_per_deg, views = _burst(4)
    cylinders = {i: warp_seen(view, maps) for i, view in enumerate(views)}
    headings = {i: 45.0 * i + 0.3 * math.sin(i) for i in cylinders}
    gains = np.ones(len(views))
    args = (cylinders, maps, headings, gains, 10.0, width, px_per_deg, True)
    image, valid = blending.composite(*args)
    nothing = np.zeros(maps.valid[seen_rows(maps)].shape, dtype=bool)
    ones = np.ones(nothing.shape, dtype=np.float32)
    masked, masked_valid, hidden = blending.composite_without(*args, nothing, ones)
    assert image.tobytes() == masked.tobytes() and np.array_equal(valid, masked_valid)
    assert not hidden.any()


def test_the_masked_square_is_filled_from_the_other_views() -> None:
    """Every heading is seen by two views: the square's pixels come from the one without it."""
    _, maps, width, px_per_deg, views = _burst(5)
    cylinders = {i: warp_seen(view, maps) for i, view in enumerate(views)}
    headings = {i: 45.0 * i for i in cylinders}
    args = (cylinders, maps, headings, np.ones(len(views)), 10.0, width, px_per_deg, True)
    mask = blending.overlay_mask(cylinders, maps)
    image, valid = blending.composite(*args)
    masked, _, hidden = blending.composite_without(*args, mask, blending.flat_field(cylinders, maps, mask))
    clean = {i: warp_seen(view, maps) for i, view in enumerate(_views_without_square(5))}
    truth, _ = blending.composite(clean, maps, headings, np.ones(len(views)), 10.0, width, px_per_deg, True)
    inside = valid & ~hidden
    assert np.mean(np.abs(masked - truth)[inside]) < 0.25 * np.mean(np.abs(image - truth)[inside])


def _views_without_square(seed: int, images: int = 8) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    strip = cv2.GaussianBlur(rng.uniform(0, 255, (120, 720)), (0, 0), 2.0)
    return [np.roll(strip, -90 * i, axis=1)[:, :160].astype(np.uint8) for i in range(images)]


def test_the_kept_warning_quotes_what_rule_a_prime_decided_on(config: StitchConfig) -> None:
    """Pairs kept as they match a step on, less the caption, better than unshifted less it: the
    warning quotes those two (before: the raw 0.99 against 0.61, as if 0.61 had beaten it)."""
    shot, _, body, _ = _rendered(501)
    panorama = stitch.run([_caption(image) for image in shot], np.arange(12) * 30.0, BODY, body, config, "c")
    said = [w for w in panorama.warnings if "than unshifted" in w]
    assert len(said) == 1 and "less that, they match better a pan step on" in said[0], panorama.warnings
    moved, unshifted = (
        float(said[0].split(key)[1].split(")")[0]) for key in ("at least ", "than unshifted (NCC up to ")
    )
    assert moved > unshifted
    assert not [w for w in panorama.warnings if "but match better a pan step on" in w], panorama.warnings
