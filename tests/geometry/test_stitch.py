"""Stitching: yaw and heading errors against analytic and rendered ground truth; bad input."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from pipetopo.config import StitchConfig, default_config, load_config
from pipetopo.errors import ConfigError, StageError
from pipetopo.geometry import align, burst_images, composite, stitch
from pipetopo.geometry.cylinder import cylinder_maps
from pipetopo.mission.model import Camera
from tests.geometry.scenes import random_scene, render_visit
from tests.geometry.synthetic import WORLD_PX_PER_DEG, burst, world_texture


@pytest.fixture(scope="module")
def config() -> StitchConfig:
    return default_config().stitch


@pytest.fixture(scope="module")
def world() -> np.ndarray:
    return world_texture(np.random.default_rng(11))


def _heading_offset(panorama: stitch.Panorama, world: np.ndarray, row: int) -> float:
    """The heading shift (deg) that best lines the panorama's row up with the world's horizon."""
    headings = panorama.column_heading_deg(np.arange(panorama.width))
    world_row = world[int(round(0.5 * (world.shape[0] - 1)))]
    best = (-2.0, 0.0)
    for offset in np.arange(-2.0, 2.001, 0.05):
        reference = world_row[np.mod(-(headings + offset) * WORLD_PX_PER_DEG, world.shape[1]).astype(int)]
        score = float(np.corrcoef(reference, panorama.image[row])[0, 1])
        if score > best[0]:
            best = (score, float(offset))
    assert best[0] > 0.8
    return best[1]


@pytest.mark.parametrize("images, step_sigma", [(12, 1.5), (6, 0.8), (36, 0.3)])
def test_pure_rotation_yaws_and_headings(
    world: np.ndarray, config: StitchConfig, images: int, step_sigma: float
) -> None:
    rng = np.random.default_rng(images)
    camera = Camera.from_hfov(320, 240, 80.0, occluded_bottom=0.15)
    step = 360.0 / images
    true_pans = np.concatenate([[0.0], np.cumsum(step + rng.normal(0, step_sigma, images - 1))])
    body = float(rng.uniform(0, 360))
    panorama = stitch.run(
        burst(world, camera, body, true_pans), np.arange(images) * step, camera, body, config, "v"
    )
    assert panorama.width == round(360 * panorama.px_per_deg)
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true_pans)) < 0.15
    assert abs(panorama.loop_residual_deg) < 0.5
    assert panorama.warnings == ()
    row = int(cylinder_maps(camera, panorama.px_per_deg).centre_row)
    assert abs(_heading_offset(panorama, world, row)) <= 0.1


def test_clockwise_burst(world: np.ndarray, config: StitchConfig) -> None:
    camera = Camera.from_hfov(320, 240, 80.0)
    pans = -np.arange(12) * 30.0
    panorama = stitch.run(burst(world, camera, 100.0, pans), pans, camera, 100.0, config, "cw")
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - pans)) < 0.1
    row = int(cylinder_maps(camera, panorama.px_per_deg).centre_row)
    assert abs(_heading_offset(panorama, world, row)) <= 0.1


def test_thesis_baseline_runs(world: np.ndarray, config: StitchConfig) -> None:
    camera = Camera.from_hfov(320, 240, 80.0, occluded_bottom=0.15)
    pans = np.arange(12) * 30.0
    thesis = dataclasses.replace(config, method="thesis")
    panorama = stitch.run(burst(world, camera, 0.0, pans), pans, camera, 0.0, thesis, "t")
    assert panorama.method == "thesis"
    assert panorama.image.shape == panorama.valid.shape
    assert panorama.width == round(360 * panorama.px_per_deg)
    # No cylinder: its yaws are rougher than the default's, but near the truth.
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - pans)) < 2.0


@pytest.mark.parametrize("seed, axis_offset", [(1, 0.0), (2, 0.0), (3, 0.03)])
def test_rendered_bursts(seed: int, axis_offset: float, config: StitchConfig) -> None:
    rng = np.random.default_rng(seed)
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
    settings = default_config().render
    visit = render_visit(
        rng,
        random_scene(rng, exits=3),
        camera,
        settings,
        off_centre_m=0.03,
        axis_offset_m=axis_offset,
        pan_sigma_deg=0.3,
    )
    logged = axis_offset > 0
    pans = visit.true_pans_deg + rng.normal(0, 0.05, 12) if logged else visit.nominal_pans_deg
    panorama = stitch.run(
        visit.images,
        pans,
        camera,
        visit.body_heading_deg,
        config,
        "r",
        pan_logged=logged,
        axis_offset_m=axis_offset,
    )
    errors = np.abs(np.array(panorama.image_yaw_deg) - visit.true_pans_deg)
    assert np.median(errors) < 0.3
    assert np.max(errors) < 0.8
    if not logged:
        assert abs(panorama.loop_residual_deg) < 1.5


def test_one_image_is_a_stage_error(config: StitchConfig) -> None:
    camera = Camera.from_hfov(64, 48, 80.0)
    with pytest.raises(StageError, match="1 image"):
        stitch.run([np.zeros((48, 64), np.uint8)], [0.0], camera, None, config, "one")


def test_too_few_images_for_the_field_of_view(world: np.ndarray, config: StitchConfig) -> None:
    camera = Camera.from_hfov(160, 120, 50.0)
    pans = np.arange(6) * 60.0
    with pytest.raises(StageError, match="does not cover 360"):
        stitch.run(burst(world, camera, 0.0, pans), pans, camera, None, config, "gap")


def test_a_short_burst_is_told_by_its_steps_not_their_median(world: np.ndarray, config: StitchConfig) -> None:
    # Before: "a 180.0° step between images" (the median of the cyclic 30° and 330° steps).
    camera = Camera.from_hfov(160, 120, 90.0)
    pans = np.array([0.0, 30.0])
    with pytest.raises(StageError) as refused:
        stitch.run(burst(world, camera, 0.0, pans), pans, camera, None, config, "0003")
    assert str(refused.value) == (
        "visit 0003: burst does not cover 360°: 2 images 30.0° apart see 120° of the circle "
        "with a 90.0° field of view (the widest gap between them 330.0°)"
    )


def test_blank_and_saturated_images_are_left_out(world: np.ndarray, config: StitchConfig) -> None:
    camera = Camera.from_hfov(160, 120, 80.0)
    pans = np.arange(12) * 30.0
    images = burst(world, camera, 0.0, pans)
    images[3] = np.full_like(images[3], 0.2)
    images[7] = np.ones_like(images[7])
    panorama = stitch.run(images, pans, camera, None, config, "bad")
    assert any("image 3 is blank" in w for w in panorama.warnings)
    assert any("image 7 is saturated" in w for w in panorama.warnings)
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - pans)) < 0.3


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_uint8_image_is_judged_as_its_float_image(seed: int, config: StitchConfig) -> None:
    # image_problem takes the uint8 image as decoded (OpenCV's spread away from the threshold):
    # the same verdicts and messages as for the float image, near the thresholds too.
    camera = Camera.from_hfov(64, 48, 80.0, occluded_bottom=0.15)
    rng = np.random.default_rng(seed)
    verdicts = set()
    for case in range(300):
        base = int(rng.integers(0, 256))
        image = np.full((48, 64), base, np.uint8)
        if case % 3 == 0:  # a spread around blank_std (1.02 of 255 levels)
            changed = rng.integers(0, image.size, int(rng.integers(0, 1500)))
            image.flat[changed] = np.clip(base + rng.choice([-2, -1, 1, 2], changed.size), 0, 255)
        elif case % 3 == 1:  # a share of full-scale pixels around saturated_fraction
            image = np.where(rng.random(image.shape) < rng.uniform(0.3, 0.7), 255, image).astype(np.uint8)
        else:
            image = rng.integers(0, 256, image.shape).astype(np.uint8)
        expected = stitch.image_problem(image.astype(np.float32) / np.float32(255.0), camera, config)
        assert stitch.image_problem(image, camera, config) == expected
        verdicts.add(None if expected is None else expected.split()[0])
    assert verdicts == {None, "blank", "saturated"}


def test_spreads_within_the_fallback_band_of_blank_std_are_judged_as_the_float_image(
    config: StitchConfig,
) -> None:
    # Two grey levels d apart, k pixels at the upper one: spreads stepping ~1e-5 relative through
    # blank_std, so many fall inside image_problem's 0.1 % band where the float check decides.
    camera = Camera.from_hfov(640, 480, 80.0, occluded_bottom=0.15)
    rows = max(1, int(round(camera.height * (1.0 - camera.occluded_bottom))))
    pixels, d = rows * camera.width, 3
    target = config.blank_std * 255.0 / d  # sqrt(p (1 - p)) at the threshold
    k0 = int(round(pixels * (1.0 - np.sqrt(1.0 - 4.0 * target**2)) / 2.0))
    inside = 0
    verdicts = set()
    for k in range(k0 - 120, k0 + 121, 3):
        image = np.full((camera.height, camera.width), 100, np.uint8)
        image.flat[:k] = 100 + d  # the first rows: all inside the rows judged
        spread = float(np.std(image[:rows].astype(np.float64))) / 255.0
        inside += abs(spread / config.blank_std - 1.0) < 1e-3
        expected = stitch.image_problem(image.astype(np.float32) / np.float32(255.0), camera, config)
        assert stitch.image_problem(image, camera, config) == expected
        verdicts.add(expected is None)
    assert inside >= 10 and verdicts == {True, False}


def test_bad_arrays_are_rejected(config: StitchConfig) -> None:
    camera = Camera.from_hfov(64, 48, 80.0)
    image = np.zeros((48, 64), np.uint8)
    with pytest.raises(ValueError, match="shape"):
        stitch.run([image, np.zeros((10, 10))], [0.0, 30.0], camera, None, config)
    with pytest.raises(ValueError, match="one value per image"):
        stitch.run([image, image], [0.0], camera, None, config)
    with pytest.raises(StageError, match="monotonic"):
        stitch.run([image] * 3, [0.0, 60.0, 30.0], camera, None, config)


@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan])
def test_non_finite_pixels_are_rejected_naming_the_image(
    world: np.ndarray, config: StitchConfig, bad: float
) -> None:
    camera = Camera.from_hfov(160, 120, 80.0)
    pans = np.arange(12) * 30.0
    images = [np.asarray(image, dtype=np.float32) for image in burst(world, camera, 0.0, pans)]
    images[7][10, 20] = bad
    with pytest.raises(ValueError, match="image 7 has 1 non-finite pixel"):
        stitch.run(images, pans, camera, None, config)


def test_only_the_kept_images_are_warped_after_the_pattern_check(
    world: np.ndarray, config: StitchConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    warped: list[int] = []
    real = burst_images.warp_seen
    monkeypatch.setattr(
        burst_images, "warp_seen", lambda image, maps: warped.append(image.shape[0]) or real(image, maps)
    )
    camera = Camera.from_hfov(160, 120, 80.0)
    pans = np.arange(12) * 30.0
    images = burst(world, camera, 0.0, pans)
    with pytest.raises(StageError, match="monotonic"):
        stitch.run(images, pans[[0, 2, 1, *range(3, 12)]], camera, None, config, pan_logged=True)
    assert warped == []
    # A stalled servo: image 4 logged at image 3's pan is left out, never warped.
    stalled = stitch.run(
        [*images[:4], images[3], *images[4:]],
        np.insert(pans, 4, 90.01),
        camera,
        None,
        config,
        pan_logged=True,
    )
    assert any("image 4 was logged at the pan of image 3" in w for w in stalled.warnings)
    assert len(warped) == 12


def test_shift_ncc_finds_a_known_shift() -> None:
    rng = np.random.default_rng(5)
    base = rng.random((20, 300))
    first, second = base[:, 50:250], base[:, 30:230]
    scores = stitch.shift_ncc(first, second, np.arange(-40, 41))
    assert int(np.arange(-40, 41)[np.argmax(scores)]) == 20
    assert scores.max() == pytest.approx(1.0)


def test_thesis_baseline_takes_the_burst_evidence(world: np.ndarray, config: StitchConfig) -> None:
    """The repeat check runs before either method: the thesis strip leaves a stall's repeat out."""
    camera = Camera.from_hfov(320, 240, 80.0, occluded_bottom=0.15)
    true = np.concatenate([np.arange(5) * 30.0, np.arange(4, 11) * 30.0])  # image 5 repeats image 4
    thesis = dataclasses.replace(config, method="thesis")
    panorama = stitch.run(burst(world, camera, 0.0, true), np.arange(12) * 30.0, camera, 0.0, thesis, "t")
    assert any("image 5 repeats image 4" in w for w in panorama.warnings)
    # The thesis takes its strip as 360° wide: yaws stretch by a few degrees, never by the 30°
    # step the repeat would put on every later image.
    yaws = np.array(panorama.image_yaw_deg)
    assert yaws[5] == yaws[4] and np.max(np.abs(yaws - true)) < 5.0


@pytest.mark.parametrize("start", [0, 17, 70, 99])
def test_a_wrapped_add_is_the_fancy_indexed_add_bit_for_bit(start: int) -> None:
    rng = np.random.default_rng(start)
    target = rng.random((5, 100), dtype=np.float32)
    image = rng.random((5, 40), dtype=np.float32) * np.float32(3.7)
    expected = target.copy()
    expected[:, np.mod(start + np.arange(40), 100)] += image
    composite.add_wrapped(target, image, start)
    assert np.array_equal(target, expected)
    whole = np.zeros((5, 100), dtype=np.float32)
    composite.add_wrapped(whole, image[:, :1].repeat(100, axis=1), start)
    assert np.array_equal(whole, image[:, :1].repeat(100, axis=1))


def _keys_aligner(
    keys: dict[float, tuple[int, float]], calls: list[float], pairs: int = 12
) -> Callable[[float], align.OnCylinder]:
    def align_on(radius: float) -> align.OnCylinder:
        calls.append(radius)
        return align.OnCylinder(keys[radius], [None] * pairs, {})  # type: ignore[list-item]

    return align_on


def _chosen(keys: dict[float, tuple[int, float]], config: StitchConfig, pairs: int = 12) -> dict[str, tuple]:
    """The key each ``stitch.parallax_search`` keeps, and the radii it aligned on."""
    radii = [np.inf, *sorted((r for r in keys if np.isfinite(r)), reverse=True)]  # any configured order
    chosen = {}
    for search in ("all", "nearest-first"):
        calls: list[float] = []
        scan = dataclasses.replace(config, parallax_search=search)
        chosen[search] = (align.best_radius(_keys_aligner(keys, calls, pairs), radii, scan).key, calls)
    return chosen


# Keys (unmatched pairs, |loop sum - 360°|) recorded on every radius of rendered bursts
# (reviewer R1's runs under `all`, docs/speed.md): the key is not unimodal along the radii.
RECORDED = {
    # seed 770807, 12 logged pans, 3 cm axis offset: 0.1 and 0.15 m are degenerate cylinders
    # (every pair unmatched), the best radius lies beyond them.
    "770807": (
        12,
        {
            np.inf: (0, 23.675),
            0.1: (12, 0.0),
            0.15: (12, 0.0),
            0.25: (0, 19.995),
            0.4: (0, 3.592),
            0.7: (0, 8.082),
            1.5: (0, 16.405),
        },
    ),
    # seed 770717, 6 unlogged pans, 5 cm offset: integer unmatched counts tie before the best.
    "770717": (
        6,
        {
            np.inf: (5, 2.140),
            0.15: (2, 15.525),
            0.25: (2, 16.608),
            0.4: (2, 1.145),
            0.7: (5, 1.816),
            1.5: (5, 0.556),
        },
    ),
    # Made up: one minimum near, in the middle, far; a tie kept at the nearer radius.
    "near": (
        12,
        {np.inf: (12, 0.0), 0.1: (4, 3.9), 0.15: (8, 2.0), 0.25: (10, 3.3), 0.4: (11, 2.6), 0.7: (12, 0.0)},
    ),
    "middle": (
        12,
        {np.inf: (11, 3.3), 0.1: (6, 13.6), 0.15: (1, 4.7), 0.25: (6, 7.3), 0.4: (9, 3.9), 0.7: (8, 9.7)},
    ),
    "tie": (
        12,
        {np.inf: (6, 24.4), 0.1: (2, 36.6), 0.15: (2, 4.5), 0.25: (1, 25.9), 0.4: (3, 24.8), 0.7: (3, 33.3)},
    ),
    "infinity": (
        12,
        {np.inf: (0, 0.2), 0.1: (9, 0.0), 0.15: (7, 0.0), 0.25: (5, 0.0), 0.4: (4, 0.0), 0.7: (6, 0.0)},
    ),
}


@pytest.mark.parametrize("name", list(RECORDED))
def test_nearest_first_scan_keeps_what_trying_every_radius_keeps(config: StitchConfig, name: str) -> None:
    pairs, keys = RECORDED[name]
    chosen = _chosen(keys, config, pairs)
    assert chosen["all"][0] == chosen["nearest-first"][0] == min(keys.values())
    assert sorted(chosen["all"][1]) == sorted(keys)
    assert chosen["nearest-first"][1][0] == np.inf


def test_nearest_first_scan_stops_after_two_radii_worse_than_the_best(config: StitchConfig) -> None:
    # Degenerate radii (every pair unmatched) are passed over, not counted.
    keys = {
        np.inf: (3, 9.0),
        0.1: (12, 0.0),
        0.15: (1, 5.0),
        0.25: (12, 0.0),
        0.4: (1, 6.0),
        0.7: (2, 0.5),
        1.5: (0, 0.1),
    }
    assert _chosen(keys, config)["nearest-first"] == ((1, 5.0), [np.inf, 0.1, 0.15, 0.25, 0.4, 0.7])


def test_nearest_first_parallax_search_where_the_choice_matters(config: StitchConfig) -> None:
    # Seed 770717 (R1): with unlogged pans at a 5 cm offset the radius decides the yaws; a scan
    # stopping at the first tie kept 0.15 m (yaw error median 0.20°), every radius 0.4 m (0.05°).
    rng = np.random.default_rng(770717)
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
    visit = render_visit(
        rng,
        random_scene(rng),
        camera,
        default_config().render,
        images=6,
        off_centre_m=0.03,
        axis_offset_m=0.05,
        pan_sigma_deg=1.0,
    )
    panorama = stitch.run(
        visit.images, visit.nominal_pans_deg, camera, visit.body_heading_deg, config, "r", axis_offset_m=0.05
    )
    errors = np.mod(np.array(panorama.image_yaw_deg) - visit.true_pans_deg + 180.0, 360.0) - 180.0
    assert np.median(np.abs(errors - np.median(errors))) < 0.1


@pytest.mark.parametrize("radii", ["[0.1, 0.1]", "[0.4, 0.25]", "[0, 0.1]", "[-0.1, 0.2]"])
def test_parallax_radii_must_be_strictly_increasing_and_positive(radii: str) -> None:
    with pytest.raises(ConfigError, match=r"stitch\.parallax_radii_m"):
        load_config(overrides=[f"stitch.parallax_radii_m={radii}"])


def test_no_parallax_radii_is_no_parallax_search() -> None:
    config = load_config(overrides=["stitch.parallax_radii_m=[]"]).stitch
    assert align.radii_tried(0.05, config) == [np.inf]
