"""The repeat check against what every image of a burst shows alike: a burned-in text overlay
(date, run, distance, as real sewer CCTV has) and the robot's body when the camera does not say
which rows it hides. Neither is evidence of a repeat; real repeats are still caught, and a
camera that never turned (a stalled servo, a frozen feed) still fails the visit loudly.

Every case is checked against the true pans it was rendered with and the scene's true exits.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from pipetopo.config import StitchConfig, default_config, load_config
from pipetopo.errors import StageError
from pipetopo.geometry import align, burst, burst_repeats, detect_exits, stitch
from pipetopo.mission import load_mission
from pipetopo.mission.model import Camera
from pipetopo.simulate.render import render_burst
from tests.geometry.scenes import heading_errors, random_scene

BODY = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
UNKNOWN = dataclasses.replace(BODY, occluded_bottom=0.0)  # as a ROS bag's CameraInfo gives it
TREE6 = Path(__file__).resolve().parents[2] / "sample_missions" / "tree6"


@pytest.fixture(scope="module")
def config() -> StitchConfig:
    return default_config().stitch


@pytest.fixture(scope="module", autouse=True)
def _renders_freed() -> Iterator[None]:
    """The cached renders (about 40 MB) are dropped once this module's tests are done."""
    yield
    _render_once.cache_clear()


def _overlaid(images: list[np.ndarray]) -> list[np.ndarray]:
    """The images with the same text burned in (white, as a CCTV recorder writes it)."""
    out = []
    for image in images:
        image = image.copy()
        for text, origin in (("2026-03-02 12:34  RUN3  MH12->MH13", (5, 15)), ("DIST 012.4m", (5, 60))):
            cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 255, 1)
        out.append(image)
    return out


def _rendered(seed: int, images: int, stalled: tuple[int, ...] = (), preset: str | None = None):
    """A rendered burst (the robot body in its bottom 15 %) whose servo did not turn before
    each image in ``stalled``, with the render settings of ``preset`` (default: the defaults);
    its true pans, body heading and scene. Copies of one render per arguments: the render is
    nearly all of these tests' time, and the overlay and logged variants reuse it."""
    shot, true, body, scene = _render_once(seed, images, stalled, preset)
    return [image.copy() for image in shot], true.copy(), body, scene


@functools.cache
def _render_once(seed: int, images: int, stalled: tuple[int, ...], preset: str | None):
    render = (load_config([preset]) if preset else default_config()).render
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, exits=3)
    steps = 360.0 / images + rng.normal(0.0, 0.3, images - 1)
    steps[[s - 1 for s in stalled]] = 0.0
    true = np.concatenate([[0.0], np.cumsum(steps)])
    body = float(scene.pipes[0].heading_deg + 180.0)
    shot = render_burst(scene, BODY, (0.01, -0.01), body, true, 0.0, render, rng)
    return shot, true, body, scene


def _exits_right(panorama, scene, body: float) -> bool:
    found = detect_exits.run(panorama, default_config().exits, body + 180.0)
    errors, missed, spurious = heading_errors(
        np.array(found.headings_deg), np.mod([p.heading_deg for p in scene.pipes], 360.0)
    )
    return missed == 0 and spurious == 0 and float(np.max(errors)) < 3.0


def _repeats(panorama) -> list[str]:
    return [w for w in panorama.warnings if "repeats image" in w]


@pytest.mark.parametrize("seed, images, logged", [(62, 12, False), (63, 36, True), (64, 6, False)])
def test_a_burned_in_overlay_keeps_every_image(
    config: StitchConfig, seed: int, images: int, logged: bool
) -> None:
    shot, true, body, scene = _rendered(seed, images)
    pans = true if logged else np.arange(images) * (360.0 / images)
    panorama = stitch.run(_overlaid(shot), pans, BODY, body, config, "o", pan_logged=logged)
    assert not _repeats(panorama), panorama.warnings
    assert panorama.closes_circle and panorama.weight == 1.0
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5
    assert _exits_right(panorama, scene, body)


@pytest.mark.parametrize("seed, logged", [(75, True), (75, False)])
def test_the_robot_body_in_view_keeps_every_image(config: StitchConfig, seed: int, logged: bool) -> None:
    """The camera as a ROS bag's CameraInfo gives it: no occluded_bottom, the body in every image."""
    shot, true, body, _ = _rendered(seed, 12)
    pans = true if logged else np.arange(12) * 30.0
    panorama = stitch.run(shot, pans, UNKNOWN, body, config, "b", pan_logged=logged)
    assert not _repeats(panorama), panorama.warnings
    assert panorama.closes_circle and panorama.weight == 1.0
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5


@pytest.mark.parametrize("seed, stall", [(66, 4), (67, 9)])
def test_a_stall_under_an_overlay_is_still_a_repeat(config: StitchConfig, seed: int, stall: int) -> None:
    """Unlogged pans, the body in view and an overlay: the stall's repeat is found by its view."""
    shot, true, body, _ = _rendered(seed, 12, (stall,))
    panorama = stitch.run(_overlaid(shot), np.arange(12) * 30.0, UNKNOWN, body, config, "s")
    said = _repeats(panorama)
    assert len(said) == 1 and f"image {stall} repeats image {stall - 1}" in said[0], said
    assert "stitch.repeat_ncc" in said[0]
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5


def _planned(shot: list[np.ndarray], pans: np.ndarray, camera: Camera, config: StitchConfig, logged: bool):
    """The burst's plan as the stitcher makes it (bands on the infinite cylinder)."""
    scale = align.align_scale(camera, config)
    images = [image.astype(np.float32) / 255.0 for image in shot]
    bands = align.alignment_bands(images, range(len(shot)), camera, config, scale)
    return burst.plan_burst(pans, None, logged, bands, range(len(shot)), config, scale)


@pytest.mark.parametrize("seed", [301, 305, 71])
@pytest.mark.parametrize(
    "images, fraction", [(12, 0.5), (12, 0.6), (12, 0.7), (12, 0.9), (36, 0.6), (36, 0.8)]
)
@pytest.mark.parametrize("overlay", [False, True])
def test_a_stall_of_most_of_a_burst_is_found(
    config: StitchConfig, seed: int, images: int, fraction: float, overlay: bool
) -> None:
    """Stalls of 50-90 % of a burst's steps (the burst's mean is then mostly the repeated view,
    which a static part taken from it would explain away): every repeat is found."""
    stalled = tuple(range(1, round(fraction * (images - 1)) + 1))
    shot, _, _, _ = _rendered(seed, images, stalled)
    shot = _overlaid(shot) if overlay else shot
    plan = _planned(shot, np.arange(images) * (360.0 / images), BODY, config, False)
    assert plan.repeats == tuple((i, 0) for i in stalled)


@pytest.mark.parametrize("overlay", [False, True])
def test_a_stall_whose_view_is_the_static_part_is_found(config: StitchConfig, overlay: bool) -> None:
    """9 of 11 steps stalled: 10 of the 12 images are one view, which is then nearly all of the
    burst's static part; the first pair keeps about a tenth of its power less that part and
    looks alike only in it, until the burst is judged again without the repeats found."""
    stalled = tuple(range(1, 10))
    shot, _, _, _ = _rendered(200, 12, stalled)
    shot = _overlaid(shot) if overlay else shot
    plan = _planned(shot, np.arange(12) * 30.0, BODY, config, False)
    assert plan.repeats == tuple((i, 0) for i in stalled)


@pytest.mark.parametrize("images", [12, 36])
@pytest.mark.parametrize("overlay", [False, True])
def test_a_servo_that_never_turned_fails_the_visit(config: StitchConfig, images: int, overlay: bool) -> None:
    """Every step stalled (a dead servo), pans unlogged: every image after the first is a
    repeat and the visit fails with the stage's error, not a made-up panorama."""
    shot, _, body, _ = _rendered(80 + images, images, tuple(range(1, images)))
    shot = _overlaid(shot) if overlay else shot
    with pytest.raises(StageError, match="one image sees"):
        stitch.run(shot, np.arange(images) * (360.0 / images), BODY, body, config, "d")


@pytest.mark.parametrize("frame", [0, 5])
@pytest.mark.parametrize("logged", [True, False])
def test_a_frozen_feed_fails_the_visit(config: StitchConfig, frame: int, logged: bool) -> None:
    """The driver sent one frame twelve times while the logged pans moved: a loud failure."""
    shot, true, body, _ = _rendered(90 + frame, 12)
    frozen = [shot[frame].copy() for _ in shot]
    pans = true if logged else np.arange(12) * 30.0
    plan = _planned(frozen, pans, BODY, config, logged)
    assert plan.repeats == tuple((i, 0) for i in range(1, 12))
    with pytest.raises(StageError, match="one image sees"):
        stitch.run(frozen, pans, BODY, body, config, "f", pan_logged=logged)


@pytest.mark.parametrize("overlay", [False, True])
def test_a_dead_servo_under_fresh_sensor_noise_fails_the_visit(config: StitchConfig, overlay: bool) -> None:
    """sim-hard's renderer gives each image its own noise and flicker: less the static part (the
    one view) only noise is left, which correlates with nothing. Without evidence that the
    camera turned anywhere that is no reason to keep a pair (REV2 H1: a full-weight panorama
    with no exits)."""
    shot, _, body, _ = _rendered(545, 12, tuple(range(1, 12)), preset="sim-hard")
    shot = _overlaid(shot) if overlay else shot
    with pytest.raises(StageError, match="one image sees"):
        stitch.run(shot, np.arange(12) * 30.0, BODY, body, config, "d")


def test_a_frozen_feed_resent_with_fresh_noise_is_no_good_visit(config: StitchConfig) -> None:
    """One frame resent twelve times, each with fresh sensor noise (sigma 16 grey levels), the
    logged pans moving."""
    shot, true, body, _ = _rendered(401, 12)
    rng = np.random.default_rng(1400)
    frozen = [np.clip(shot[5] + rng.normal(0.0, 16.0, shot[5].shape), 0, 255).astype(np.uint8) for _ in shot]
    try:
        panorama = stitch.run(frozen, true, BODY, body, config, "f", pan_logged=True)
    except StageError:
        return
    assert not (panorama.closes_circle and panorama.weight == 1.0), "a frozen feed passed as a good visit"


def test_a_frame_sent_twice_is_a_repeat_whatever_the_log(config: StitchConfig) -> None:
    """Logged pans moved a step, but image 5 is image 4's frame again (under an overlay)."""
    shot, true, body, _ = _rendered(68, 12)
    shot = _overlaid(shot)
    shot[5] = shot[4].copy()
    panorama = stitch.run(shot, true, BODY, body, config, "t", pan_logged=True)
    assert [w.split(" (")[0] for w in _repeats(panorama)] == ["image 5 repeats image 4"]
    yaws = np.array(panorama.image_yaw_deg)
    assert yaws[5] == yaws[4] and np.max(np.abs(np.delete(yaws - true, 5))) < 0.5


def test_without_the_scale_the_zero_shift_score_decides(config: StitchConfig) -> None:
    """Band-passed views sharing a strong fixed pattern: with their scale given, the plan sees
    them turn and keeps them; without it (no motion evidence), they are repeats as before."""
    rng = np.random.default_rng(7)
    scene = rng.normal(size=(20, 720))  # one turn at 2 px/deg
    pattern = np.zeros((20, 120))
    pattern[2:5, 10:110] = 4.0 * rng.normal(size=(3, 100))
    # Each view 60° wide, 45° a step (content moves right by the turn), the pattern on top.
    views = {i: np.roll(scene, 90 * i, axis=1)[:, :120] + (1.0 + 0.1 * i) * pattern for i in range(8)}
    pans = np.arange(8) * 45.0
    assert burst_repeats.zero_shift_ncc(views[0], views[1]) > config.repeat_ncc + 0.1
    kept = burst.plan_burst(pans, None, False, views, range(8), config, 2.0)
    assert kept.repeats == () and any("match better a pan step on" in w for w in kept.warnings)
    assert len(burst.plan_burst(pans, None, False, views, range(8), config).repeats) == 7


@pytest.mark.parametrize("case", ["overlay", "body"])
def test_the_sample_mission_keeps_every_image(config: StitchConfig, case: str) -> None:
    """tree6 (11 visits, 132 images, logged pans) with an overlay burned in, or read without
    ``occluded_bottom``: every image kept, every visit closed, each image's yaw from truth."""
    mission = load_mission(TREE6)
    truth = yaml.safe_load((TREE6 / "truth.yaml").read_text())["visit_truth"]
    camera = mission.camera if case == "overlay" else dataclasses.replace(mission.camera, occluded_bottom=0.0)
    for visit, record in zip(mission.visits, truth, strict=True):
        images = [frame.load("uint8") for frame in visit.frames]
        if case == "overlay":
            images = _overlaid(images)
        panorama = stitch.run(images, visit.pans_deg, camera, 0.0, config, visit.name, pan_logged=True)
        assert not _repeats(panorama), (visit.name, panorama.warnings)
        assert panorama.closes_circle and panorama.weight == 1.0
        assert np.max(np.abs(np.array(panorama.image_yaw_deg) - np.array(record["pans_deg"]))) < 0.5
