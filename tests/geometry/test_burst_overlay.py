"""Big or boxed overlays against the alignment, the kept warning and 2-image bursts (REV2 M1,
L1, F3).

A dark banner across the top of every image or uniform label boxes (as the blurred text of the
shared sewer-CCTV frames) are the same in every image: the alignment matched them (a zero
turn) and bursts did not close, with exits missed and image yaws up to 180° off. Every case is
checked against the true pans it was rendered with and the scene's true exits. (A guard for a
stall no check saw, REV2 M2, was tried and taken out: docs/benchmarks.md.)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipetopo.config import StitchConfig, default_config, load_config
from pipetopo.config.simulate import RenderConfig
from pipetopo.errors import StageError
from pipetopo.geometry import align, burst, burst_repeats, detect_exits, stitch
from tests.geometry.scenes import BODY_CAMERA as BODY
from tests.geometry.scenes import heading_errors
from tests.geometry.scenes import rendered_burst as _rendered


@pytest.fixture(scope="module")
def config() -> StitchConfig:
    return default_config().stitch


def _render(preset: str | None, walls: Path | None) -> RenderConfig:
    render = (load_config([preset]) if preset else default_config()).render
    return dataclasses.replace(render, wall_photos=str(walls)) if walls is not None else render


def _banner(image: np.ndarray) -> np.ndarray:
    """A dark bar over the top 26 rows with white text in it, as many CCTV recorders write."""
    image = image.copy()
    image[:26] = 20
    cv2.putText(image, "2026-03-02 12:34:56 RUN3 MH12->MH13 DIST 012.4m", (4, 18), 0, 0.45, 255, 1)
    return image


def _label_boxes(image: np.ndarray) -> np.ndarray:
    """Uniform grey boxes where blurred-out text was (the shared sewer-CCTV frames have them)."""
    image = image.copy()
    for row, col, height, width in ((8, 20, 12, 80), (25, 20, 10, 60), (240, 20, 10, 50), (20, 230, 10, 70)):
        image[row : row + height, col : col + width] = 170
    return image


def _exit_errors(panorama, scene, body: float) -> tuple[np.ndarray, int, int]:
    found = detect_exits.run(panorama, default_config().exits, body + 180.0)
    return heading_errors(np.array(found.headings_deg), np.mod([p.heading_deg for p in scene.pipes], 360.0))


def _assert_right(panorama, true: np.ndarray, scene, body: float) -> None:
    """Closed at full weight, every image's yaw within a degree, every exit within 3°."""
    assert panorama.closes_circle and panorama.weight == 1.0, panorama.warnings
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 1.0
    errors, missed, spurious = _exit_errors(panorama, scene, body)
    assert missed == 0 and spurious == 0 and float(np.max(errors)) < 3.0, (errors, missed, spurious)


@pytest.mark.parametrize("seed", [501, 503])
@pytest.mark.parametrize("overlay", [_banner, _label_boxes])
def test_a_big_overlay_does_not_drive_the_alignment(config: StitchConfig, seed: int, overlay) -> None:
    """Unlogged pans: before, the alignment locked onto the banner or the boxes (120-180° off)."""
    shot, true, body, scene = _rendered(seed, _render(None, None))
    panorama = stitch.run([overlay(image) for image in shot], np.arange(12) * 30.0, BODY, body, config, "o")
    assert not [w for w in panorama.warnings if "repeats image" in w], panorama.warnings
    _assert_right(panorama, true, scene, body)


@pytest.mark.parametrize("seed", [501, 502, 503])
@pytest.mark.parametrize("overlay", [_banner, _label_boxes])
def test_a_big_overlay_on_cctv_walls_does_not_drive_the_alignment(
    config: StitchConfig, shared_data: Path, seed: int, overlay
) -> None:
    """Dark, weakly textured sewer walls: before, the boxes dropped 2 real images as repeats
    (alike unshifted in them, compared with a moved NCC less them) and no burst closed."""
    shot, true, body, scene = _rendered(seed, _render(None, shared_data / "sewer-cctv"))
    panorama = stitch.run([overlay(image) for image in shot], np.arange(12) * 30.0, BODY, body, config, "c")
    assert not [w for w in panorama.warnings if "repeats image" in w], panorama.warnings
    _assert_right(panorama, true, scene, body)


def test_a_burst_without_an_overlay_aligns_on_its_views_as_they_are(config: StitchConfig) -> None:
    """No static part worth taking away: the share the views' mean holds stays far below the
    bound, so the stitch is what it was before the overlay rule."""
    shot, _, _, _ = _rendered(501, _render(None, None))
    scale = align.align_scale(BODY, config)
    bands = align.alignment_bands(shot, range(12), BODY, config, scale)
    assert burst_repeats.static_fraction(bands, range(12)) < 0.5 * burst_repeats.STATIC_ALIGN_FRACTION
    banner = align.alignment_bands([_banner(image) for image in shot], range(12), BODY, config, scale)
    assert burst_repeats.static_fraction(banner, range(12)) > burst_repeats.STATIC_ALIGN_FRACTION


def test_a_burst_aligned_less_its_overlay_says_so(config: StitchConfig) -> None:
    """Exits behind a big overlay can still be missed (a large centred caption): never silently."""
    shot, _, body, _ = _rendered(501, _render(None, None))
    plain = stitch.run(shot, np.arange(12) * 30.0, BODY, body, config, "p")
    banner = stitch.run([_banner(image) for image in shot], np.arange(12) * 30.0, BODY, body, config, "b")
    said = [w for w in banner.warnings if "the same in all images" in w]
    assert len(said) == 1 and "aligned on the views less it" in said[0], banner.warnings
    assert not [w for w in plain.warnings if "the same in all images" in w], plain.warnings


def _kept_by(warnings: tuple[str, ...]) -> tuple[bool, bool]:
    return (
        any("match better a pan step on" in w for w in warnings),
        any("only in what every image shows" in w for w in warnings),
    )


def test_the_kept_warning_names_each_pairs_evidence(config: StitchConfig) -> None:
    """Band-passed views sharing a strong fixed pattern: where they turned over texture, the
    warning says they matched a step on; where half the burst sees only fresh noise (a dark
    stretch of wall: nothing to match, alike only in the pattern), it says so instead of
    claiming a match (REV2 L1)."""
    rng = np.random.default_rng(7)
    scene = rng.normal(size=(20, 720))
    pattern = np.zeros((20, 120))
    pattern[2:5, 10:110] = 4.0 * rng.normal(size=(3, 100))
    views = {i: np.roll(scene, 90 * i, axis=1)[:, :120] + (1.0 + 0.1 * i) * pattern for i in range(8)}
    pans = np.arange(8) * 45.0
    turned = burst.plan_burst(pans, None, False, views, range(8), config, 2.0)
    assert turned.repeats == () and _kept_by(turned.warnings) == (True, False)
    dark = dict(views)
    for i in range(4, 8):
        dark[i] = rng.normal(size=(20, 120)) + pattern
    mixed = burst.plan_burst(pans, None, False, dark, range(8), config, 2.0)
    assert mixed.repeats == () and _kept_by(mixed.warnings) == (True, True), mixed.warnings


def test_a_two_image_burst_has_no_static_part_and_the_zero_shift_ncc_decides(config: StitchConfig) -> None:
    """Two images cannot tell an overlay from a repeat (each one's residual is the other's
    negative): no static part, and the plan judges the raw views (RFINAL F3)."""
    rng = np.random.default_rng(11)
    scene = rng.normal(size=(20, 720))
    views = {i: np.roll(scene, 90 * i, axis=1)[:, :120] for i in range(2)}
    assert burst_repeats.static_part(views, [0, 1]) is None
    assert burst_repeats.static_fraction(views, [0, 1]) == 0.0
    pans = np.array([0.0, 45.0])
    assert burst.plan_burst(pans, None, False, views, range(2), config, 2.0).repeats == ()
    twice = {0: views[0], 1: views[0] + 0.05 * rng.normal(size=(20, 120))}
    plan = burst.plan_burst(pans, None, False, twice, range(2), config, 2.0)
    assert plan.repeats == ((1, 0),) and plan.kept == (0,)
    with pytest.raises(StageError):
        stitch.run([np.full((240, 320), 100, np.uint8)] * 2, [0.0, 180.0], BODY, 0.0, config, "two")
