"""The repeat check against what every image of a burst shows alike: a burned-in text overlay
(date, run, distance, as real sewer CCTV has) and the robot's body when the camera does not say
which rows it hides. Neither is evidence of a repeat; real repeats are still caught.

Every case is checked against the true pans it was rendered with and the scene's true exits.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from pipetopo.config import StitchConfig, default_config
from pipetopo.geometry import burst, detect_exits, stitch
from pipetopo.mission import load_mission
from pipetopo.mission.model import Camera
from pipetopo.simulate.render import render_burst
from tests.geometry.scenes import heading_errors, random_scene

BODY = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
TREE6 = Path(__file__).resolve().parents[2] / "sample_missions" / "tree6"


@pytest.fixture(scope="module")
def config() -> StitchConfig:
    return default_config().stitch


def _overlaid(images: list[np.ndarray]) -> list[np.ndarray]:
    """The images with the same text burned in (white, as a CCTV recorder writes it)."""
    out = []
    for image in images:
        image = image.copy()
        for text, origin in (("2026-03-02 12:34  RUN3  MH12->MH13", (5, 15)), ("DIST 012.4m", (5, 60))):
            cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 255, 1)
        out.append(image)
    return out


def _rendered(seed: int, images: int, stall: int | None = None):
    """A rendered burst (the robot body in its bottom 15 %), its true pans, body heading, scene."""
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, exits=3)
    steps = 360.0 / images + rng.normal(0.0, 0.3, images - 1)
    if stall is not None:
        steps[stall - 1] = 0.0
    true = np.concatenate([[0.0], np.cumsum(steps)])
    body = float(scene.pipes[0].heading_deg + 180.0)
    shot = render_burst(scene, BODY, (0.01, -0.01), body, true, 0.0, default_config().render, rng)
    return shot, true, body, scene


def _exits_right(panorama, scene, body: float) -> bool:
    found = detect_exits.run(panorama, default_config().exits, body + 180.0)
    errors, missed, spurious = heading_errors(
        np.array(found.headings_deg), np.mod([p.heading_deg for p in scene.pipes], 360.0)
    )
    return missed == 0 and spurious == 0 and float(np.max(errors)) < 3.0


@pytest.mark.parametrize("seed, images, logged", [(62, 12, False), (63, 36, True)])
def test_a_burned_in_overlay_keeps_every_image(
    config: StitchConfig, seed: int, images: int, logged: bool
) -> None:
    shot, true, body, scene = _rendered(seed, images)
    pans = true if logged else np.arange(images) * (360.0 / images)
    panorama = stitch.run(_overlaid(shot), pans, BODY, body, config, "o", pan_logged=logged)
    assert not any("repeats image" in w for w in panorama.warnings), panorama.warnings
    assert panorama.closes_circle and panorama.weight == 1.0
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5
    assert _exits_right(panorama, scene, body)


@pytest.mark.parametrize("seed, logged", [(75, True), (75, False)])
def test_the_robot_body_in_view_keeps_every_image(config: StitchConfig, seed: int, logged: bool) -> None:
    """The camera as a ROS bag's CameraInfo gives it: no occluded_bottom, the body in every image."""
    shot, true, body, _ = _rendered(seed, 12)
    unknown = dataclasses.replace(BODY, occluded_bottom=0.0)
    pans = true if logged else np.arange(12) * 30.0
    panorama = stitch.run(shot, pans, unknown, body, config, "b", pan_logged=logged)
    assert not any("repeats image" in w for w in panorama.warnings), panorama.warnings
    assert panorama.closes_circle and panorama.weight == 1.0
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5


@pytest.mark.parametrize("seed, stall", [(66, 4), (67, 9)])
def test_a_stall_under_an_overlay_is_still_a_repeat(config: StitchConfig, seed: int, stall: int) -> None:
    """Unlogged pans, the body in view and an overlay: the stall's repeat is found by its view."""
    shot, true, body, _ = _rendered(seed, 12, stall=stall)
    unknown = dataclasses.replace(BODY, occluded_bottom=0.0)
    panorama = stitch.run(_overlaid(shot), np.arange(12) * 30.0, unknown, body, config, "s")
    assert [w for w in panorama.warnings if "repeats image" in w] == [
        w for w in panorama.warnings if f"image {stall} repeats image {stall - 1}" in w
    ]
    assert any(f"image {stall} repeats image {stall - 1}" in w for w in panorama.warnings)
    assert "stitch.repeat_ncc" in next(w for w in panorama.warnings if "repeats image" in w)
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5


def test_a_frame_sent_twice_overrules_a_logged_pan(config: StitchConfig) -> None:
    """Logged pans moved a step, but image 5 is image 4's frame again: left out as a repeat."""
    shot, true, body, _ = _rendered(68, 12)
    shot = _overlaid(shot)
    shot[5] = shot[4].copy()
    panorama = stitch.run(shot, true, BODY, body, config, "t", pan_logged=True)
    assert any("image 5 repeats image 4" in w and "the logged pan moved" in w for w in panorama.warnings)
    yaws = np.array(panorama.image_yaw_deg)
    assert yaws[5] == yaws[4] and np.max(np.abs(np.delete(yaws - true, 5))) < 0.5


def test_static_pixels_are_no_evidence_in_the_plan(config: StitchConfig) -> None:
    """Band-passed views sharing a strong fixed pattern (at a gain that varies by image) are
    neighbours, not repeats; a view taken twice among them still is one, logged pans or not."""
    rng = np.random.default_rng(7)
    pattern = np.zeros((20, 200))
    pattern[2:5, 10:150] = 4.0 * rng.normal(size=(3, 140))
    bands = {i: rng.normal(size=(20, 200)) + (1.0 + 0.1 * i) * pattern for i in range(8)}
    pans = np.arange(8) * 45.0
    for logged in (False, True):
        plan = burst.plan_burst(pans, None, logged, bands, range(8), config)
        assert plan.repeats == () and plan.kept == tuple(range(8))
    # Without the static part left out every pair would look like a repeat.
    assert burst.zero_shift_ncc(bands[0], bands[1]) > config.repeat_ncc + 0.1
    stalled = dict(bands)
    stalled[4] = bands[3] + 0.6 * rng.normal(size=(20, 200))
    plan = burst.plan_burst(pans, None, False, stalled, range(8), config)
    assert plan.repeats == ((4, 3),)
    # A logged pan that moved is not overruled by a stall-like likeness, only by a frame sent twice.
    assert burst.plan_burst(pans, None, True, stalled, range(8), config).repeats == ()
    stalled[4] = bands[3].copy()
    assert burst.plan_burst(pans, None, True, stalled, range(8), config).repeats == ((4, 3),)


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
        assert not any("repeats image" in w for w in panorama.warnings), (visit.name, panorama.warnings)
        assert panorama.closes_circle and panorama.weight == 1.0
        assert np.max(np.abs(np.array(panorama.image_yaw_deg) - np.array(record["pans_deg"]))) < 0.5
