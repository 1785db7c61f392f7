"""The junction renderer against geometry: exits, rotation, parallax, distortion, lamp fall-off."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from pipetopo.config import RenderConfig, load_config
from pipetopo.mission.model import Camera
from pipetopo.simulate import textures
from pipetopo.simulate.render import (
    JunctionScene,
    PipeEnd,
    render_burst,
    render_view,
    straight_pipe_view,
)

TEE = JunctionScene(
    pipes=(PipeEnd(0.0, 0.2, 6.0), PipeEnd(135.0, 0.2, 6.0), PipeEnd(250.0, 0.15, 6.0)),
    chamber="fitting",
    chamber_radius_m=0.0,
    material="concrete",
    texture_seed=11,
    sediment=0.05,
    joint_spacing_m=1.0,
)
MANHOLE = replace(
    TEE,
    pipes=(
        PipeEnd(20.0, 0.2, 6.0),
        PipeEnd(110.0, 0.3, 6.0),
        PipeEnd(200.0, 0.2, 6.0),
        PipeEnd(300.0, 0.2, 6.0),
    ),
    chamber="manhole",
    chamber_radius_m=0.5,
    material="brick",
)


def small_camera(**kwargs: object) -> Camera:
    return Camera.from_hfov(160, 120, 70.0, **kwargs)  # type: ignore[arg-type]


def circular_difference_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def brightness_by_heading(
    scene: JunctionScene, settings: RenderConfig, position: tuple[float, float, float]
) -> np.ndarray:
    """Mean grey level per 1-degree heading bin, from the central columns of 36 views 10 deg apart."""
    camera = small_camera()
    rng = np.random.default_rng(0)
    sums = np.zeros(360)
    counts = np.zeros(360)
    columns = np.arange(camera.width)
    headings_in_view = -np.degrees(np.arctan((columns - camera.cx) / camera.fx))
    central = np.abs(headings_in_view) <= 6.0
    rows = slice(int(0.3 * camera.height), int(0.7 * camera.height))
    for step in range(36):
        heading = 10.0 * step
        image = render_view(scene, camera, position, heading, settings, rng).astype(np.float64)
        profile = image[rows].mean(axis=0)
        bins = np.round(heading + headings_in_view[central]).astype(int) % 360
        np.add.at(sums, bins, profile[central])
        np.add.at(counts, bins, 1)
    assert np.all(counts > 0)
    return sums / counts


@pytest.mark.parametrize("scene", [TEE, MANHOLE], ids=["fitting", "manhole"])
def test_darkest_directions_are_the_exits(scene: JunctionScene, plain: RenderConfig) -> None:
    profile = brightness_by_heading(scene, plain, (0.01, -0.01, 0.0))
    smooth = np.convolve(np.concatenate([profile[-5:], profile, profile[:5]]), np.ones(5) / 5, "same")[5:-5]
    exits = [p.heading_deg for p in scene.pipes]
    found = []
    remaining = smooth.copy()
    for _ in exits:
        darkest = int(np.argmin(remaining))
        found.append(float(darkest))
        for offset in range(-40, 41):  # suppress this opening before looking for the next
            remaining[(darkest + offset) % 360] = np.inf
    for exit_heading in exits:
        nearest = min(circular_difference_deg(exit_heading, f) for f in found)
        assert nearest <= 3.0, (exit_heading, sorted(found))
    # The openings are much darker than the walls between them.
    between = (67.5, 192.5) if scene is TEE else (65.0, 155.0)
    walls = [smooth[round(h) % 360] for h in between]
    assert max(smooth[round(h) % 360] for h in exits) < 0.6 * min(walls)


def rotation_homography(camera: Camera, turn_deg: float) -> np.ndarray:
    """Pixel map from an image to the image after the camera turns left by turn_deg about its centre."""
    a = math.radians(turn_deg)
    # Camera frame x right, y down, z forward: turning left (counter-clockwise from above) moves a
    # fixed direction towards +x by the angle, a rotation about the camera's y axis.
    rotation = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])
    return camera.matrix @ rotation @ np.linalg.inv(camera.matrix)


def warped_residual(first: np.ndarray, second: np.ndarray, homography: np.ndarray) -> float:
    """Mean absolute difference between second and first warped by homography, over the overlap."""
    size = (first.shape[1], first.shape[0])
    warped = cv2.warpPerspective(first.astype(np.float32), homography, size, flags=cv2.INTER_LINEAR)
    mask = cv2.warpPerspective(np.ones_like(first, np.float32), homography, size, flags=cv2.INTER_NEAREST)
    inner = cv2.erode(mask, np.ones((5, 5), np.uint8)) > 0
    return float(np.abs(warped - second.astype(np.float32))[inner].mean())


def test_pure_rotation_shifts_content_by_the_expected_pixels(plain: RenderConfig) -> None:
    # The lamp beam and the vignetting turn with the camera; without them, what the camera sees
    # after a turn about its optical centre is the same scene, re-projected.
    unshaded = replace(plain, lamp_beam_exponent=0.0, vignetting=0.0)
    camera = Camera.from_hfov(320, 240, 70.0)
    rng = np.random.default_rng(0)
    position = (0.02, 0.01, 0.0)
    before = render_view(TEE, camera, position, 60.0, unshaded, rng)
    after = render_view(TEE, camera, position, 64.0, unshaded, rng)
    # Near the image centre the turn is a horizontal shift of fx * tan(4 deg) to the right.
    centre = (slice(70, 170), slice(110, 210))
    (dx, dy), _ = cv2.phaseCorrelate(
        before[centre].astype(np.float64),
        after[centre].astype(np.float64),
        np.hanning(100)[:, None] * np.hanning(100)[None, :],
    )
    assert dx == pytest.approx(camera.fx * math.tan(math.radians(4.0)), abs=0.5)
    assert abs(dy) < 0.5
    # Over the whole image the turn is exactly the rotation homography (up to resampling).
    moved = warped_residual(before, after, rotation_homography(camera, 4.0))
    unmoved = float(np.abs(before.astype(np.float32) - after.astype(np.float32)).mean())
    assert moved < 1.5 and moved < 0.15 * unmoved


def test_wall_texture_moves_with_a_translation_along_the_pipe(plain: RenderConfig) -> None:
    # On the axis of a straight pipe, looking square at its wall (distance r for every ray in
    # the central column's plane), a step dx along the axis moves the wall by fx * dx / r pixels.
    unshaded = replace(plain, lamp_beam_exponent=0.0, vignetting=0.0)
    straight = replace(TEE, pipes=(PipeEnd(0.0, 0.2, 6.0), PipeEnd(180.0, 0.2, 6.0)))
    camera = Camera.from_hfov(320, 240, 70.0)
    rng = np.random.default_rng(0)
    step = 0.008
    before = render_view(straight, camera, (0.05, 0.0, 0.0), 90.0, unshaded, rng).astype(np.float64)
    after = render_view(straight, camera, (0.05 + step, 0.0, 0.0), 90.0, unshaded, rng).astype(np.float64)
    band = (slice(100, 140), slice(60, 260))
    window = np.hanning(40)[:, None] * np.hanning(200)[None, :]
    (dx, dy), _ = cv2.phaseCorrelate(before[band], after[band], window)
    # Camera right is +x at heading 90: the camera moves right, the wall moves left.
    assert dx == pytest.approx(-camera.fx * step / 0.1, abs=0.6)
    assert abs(dy) < 0.5


def best_rotation_residual(first: np.ndarray, second: np.ndarray, camera: Camera) -> float:
    """Smallest warp residual of second against first over camera turns of -3..3 deg."""
    return min(
        warped_residual(first, second, rotation_homography(camera, turn))
        for turn in np.arange(-3.0, 3.01, 0.25)
    )


def test_off_centre_position_gives_parallax_that_no_rotation_explains(plain: RenderConfig) -> None:
    camera = small_camera()
    rng = np.random.default_rng(0)
    # Looking at the wall of the manhole chamber between two pipes.
    reference = render_view(MANHOLE, camera, (0.0, 0.0, 0.0), 65.0, plain, rng)
    turned = render_view(MANHOLE, camera, (0.0, 0.0, 0.0), 66.5, plain, rng)
    moved = render_view(MANHOLE, camera, (0.03, -0.03, 0.0), 65.0, plain, rng)
    rotation_only = best_rotation_residual(reference, turned, camera)
    parallax = best_rotation_residual(reference, moved, camera)
    assert rotation_only < 1.5
    assert parallax > 3.0 * rotation_only


def test_distortion_matches_opencv_projection(plain: RenderConfig) -> None:
    distortion = (-0.25, 0.06, 0.001, -0.002, 0.0)
    pinhole = small_camera()
    distorted_camera = small_camera(distortion=distortion)
    rng = np.random.default_rng(0)
    straight = render_view(TEE, pinhole, (0.0, 0.0, 0.0), 30.0, plain, rng).astype(np.float32)
    bent = render_view(TEE, distorted_camera, (0.0, 0.0, 0.0), 30.0, plain, rng).astype(np.float32)
    assert float(np.abs(straight - bent).mean()) > 4.0
    # Each undistorted pixel's ray, projected by OpenCV's forward model, lands where the
    # distorted image shows the same thing.
    v, u = np.mgrid[10:110:3, 10:150:3]
    rays = np.stack([(u - pinhole.cx) / pinhole.fx, (v - pinhole.cy) / pinhole.fy, np.ones(u.shape)], -1)
    projected, _ = cv2.projectPoints(
        rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), pinhole.matrix, np.asarray(distortion)
    )
    map_x = projected[:, 0, 0].astype(np.float32).reshape(u.shape)
    map_y = projected[:, 0, 1].astype(np.float32).reshape(u.shape)
    inside = (map_x > 1) & (map_x < 158) & (map_y > 1) & (map_y < 118)
    sampled = cv2.remap(bent, map_x, map_y, cv2.INTER_LINEAR)
    errors = np.abs(sampled - straight[v, u])[inside]
    assert inside.mean() > 0.8
    assert float(np.median(errors)) < 1.5 and float(errors.mean()) < 3.0


def test_same_seed_gives_identical_bytes_and_other_seeds_differ() -> None:
    settings = replace(load_config().render, jpeg_quality=80)
    camera = small_camera(occluded_bottom=0.2)
    args = (TEE, camera, (0.01, 0.0), 15.0, [0.0, 60.0, 120.0], 0.03, settings)
    first = render_burst(*args, np.random.default_rng(7))
    again = render_burst(*args, np.random.default_rng(7))
    other = render_burst(*args, np.random.default_rng(8))
    assert [a.tobytes() for a in first] == [b.tobytes() for b in again]
    assert all(a.dtype == np.uint8 and a.shape == (120, 160) for a in first)
    assert any(a.tobytes() != b.tobytes() for a, b in zip(first, other, strict=True))
    # Exposure changes between visits: the same images from two visits differ in mean level.
    assert abs(float(np.mean(first)) - float(np.mean(other))) > 0.5


def test_a_weaker_lamp_gives_noisier_images_not_darker_ones() -> None:
    # Auto-exposure brings both to the same level; past the exposure-time limit the extra gain
    # is analog and amplifies the sensor noise too.
    settings = replace(load_config().render, exposure_jitter_visit=0.0, exposure_jitter_image=0.0)
    camera = small_camera()
    levels, noise = [], []
    for power in (1.0, 0.1):
        lamp = replace(settings, lamp_power=power)
        first, second = (
            render_view(MANHOLE, camera, (0.0, 0.0, 0.0), 65.0, lamp, np.random.default_rng(seed)).astype(
                float
            )
            for seed in (1, 2)
        )
        levels.append(first.mean())
        noise.append((first - second).std())
    assert levels[1] == pytest.approx(levels[0], rel=0.1)
    assert noise[1] > 2.0 * noise[0]


def test_occluded_rows_are_the_robot_body(plain: RenderConfig) -> None:
    camera = small_camera(occluded_bottom=0.25)
    rng = np.random.default_rng(0)
    views = [render_view(TEE, camera, (0.0, 0.0, 0.0), heading, plain, rng) for heading in (0.0, 90.0, 200.0)]
    top = camera.height - 30
    for image in views:
        body, wall = image[top:].astype(float), image[:top].astype(float)
        assert body.max() < 0.5 * wall.mean()
        assert body.std() < 0.1 * wall.std()
    # The body is fixed to the camera: it does not change as the camera turns, the wall does.
    assert all(np.array_equal(views[0][top:], v[top:]) for v in views[1:])
    assert not np.array_equal(views[0][: top - 1], views[1][: top - 1])


def test_brightness_follows_the_lamp_fall_off(plain: RenderConfig) -> None:
    # A dead end closes in a hemisphere of the pipe's radius about the junction centre: from a
    # point on the axis, the wall straight behind is head-on at distance r + x.
    linear = replace(
        plain,
        gamma=1.0,
        ambient=0.0,
        vignetting=0.0,
        lamp_beam_exponent=0.0,
        exposure=1.2,
        texture_contrast=0.0,
        joint_depth=0.0,
    )
    dead_end = replace(TEE, pipes=(PipeEnd(0.0, 0.3, 5.0),), sediment=0.0)
    camera = small_camera()
    rng = np.random.default_rng(0)
    near = render_view(dead_end, camera, (-0.04, 0.0, 0.0), 180.0, linear, rng).astype(float)
    far = render_view(dead_end, camera, (0.04, 0.0, 0.0), 180.0, linear, rng).astype(float)
    centre = (slice(59, 61), slice(79, 81))
    expected = ((0.15 + 0.04) / (0.15 - 0.04)) ** linear.falloff_exponent
    assert near[centre].mean() / far[centre].mean() == pytest.approx(expected, rel=0.05)
    # Down a straight pipe the wall darkens towards the vanishing point.
    view = straight_pipe_view(camera, plain, rng, diameter_m=0.3, sediment=0.0).astype(float)
    yy, xx = np.mgrid[0 : camera.height, 0 : camera.width]
    radius = np.hypot(xx - camera.cx, yy - camera.cy)
    rings = [view[(radius >= a) & (radius < a + 10)].mean() for a in (0, 15, 30, 45)]
    assert all(b > a for a, b in itertools.pairwise(rings))


def test_texture_seed_changes_the_look_but_not_the_geometry(plain: RenderConfig) -> None:
    camera = small_camera()
    rng = np.random.default_rng(0)
    first = render_view(TEE, camera, (0.0, 0.0, 0.0), 10.0, plain, rng).astype(np.float32)
    twin = render_view(replace(TEE, texture_seed=12), camera, (0.0, 0.0, 0.0), 10.0, plain, rng)
    assert float(np.abs(first - twin).mean()) > 2.0
    # The opening of the pipe at heading 0 is where the geometry puts it, in both.
    expected_column = camera.cx + camera.fx * math.tan(math.radians(10.0))
    for image in (first, twin.astype(np.float32)):
        _, _, darkest, _ = cv2.minMaxLoc(cv2.GaussianBlur(image, (0, 0), 4)[:90])
        assert darkest[0] == pytest.approx(expected_column, abs=3.0)
        assert darkest[1] == pytest.approx(camera.cy, abs=3.0)


@pytest.mark.parametrize(
    ("scene", "field"),
    [
        (replace(TEE, pipes=()), "scene.pipes"),
        (replace(TEE, pipes=(PipeEnd(0.0, 0.0, 3.0),)), r"scene.pipes\[0\].diameter_m"),
        (
            replace(TEE, pipes=(PipeEnd(0.0, 0.2, 3.0), PipeEnd(90.0, -0.1, 3.0))),
            r"scene.pipes\[1\].diameter_m",
        ),
        (replace(TEE, pipes=(PipeEnd(0.0, 0.2, 0.0),)), r"scene.pipes\[0\].length_m"),
        (replace(TEE, material="marble"), "scene.material"),
        (replace(TEE, chamber="vault"), "scene.chamber"),
        (replace(MANHOLE, chamber_radius_m=0.1), "scene.chamber_radius_m"),
    ],
)
def test_bad_scene_is_rejected_naming_the_field(
    scene: JunctionScene, field: str, plain: RenderConfig
) -> None:
    with pytest.raises(ValueError, match=field):
        render_view(scene, small_camera(), (0.0, 0.0, 0.0), 0.0, plain, np.random.default_rng(0))


def test_bad_pose_and_settings_are_rejected(plain: RenderConfig) -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="outside"):
        render_view(TEE, small_camera(), (0.0, 0.5, 0.0), 0.0, plain, rng)
    with pytest.raises(ValueError, match=r"render\.gamma"):
        render_view(TEE, small_camera(), (0.0, 0.0, 0.0), 0.0, replace(plain, gamma=0.0), rng)


@pytest.mark.parametrize("material", ["concrete", "clay", "brick", "sediment"])
def test_texture_tiles_wrap_without_a_seam(material: str) -> None:
    tile = textures.wall_tile(material, 3, 1.0, math.pi * 0.2, 0.2 / 256)
    level = tile.levels[0].astype(np.float64)
    inner_u = np.abs(np.diff(level, axis=1)).mean()
    seam_u = np.abs(level[:, 0] - level[:, -1]).mean()
    inner_v = np.abs(np.diff(level, axis=0)).mean()
    seam_v = np.abs(level[0] - level[-1]).mean()
    assert seam_u < 1.3 * inner_u and seam_v < 1.3 * inner_v


def test_materials_differ_as_concrete_clay_and_brick_do() -> None:
    args = (3, 1.0, math.pi * 0.2, 0.2 / 256)
    tiles = {
        m: textures.wall_tile(m, *args).levels[0].astype(np.float64) / textures.ALBEDO_SCALE
        for m in ("concrete", "clay", "brick")
    }
    roughness = {m: np.abs(np.diff(t, axis=1)).mean() / t.mean() for m, t in tiles.items()}
    assert roughness["clay"] < 0.8 * roughness["concrete"]
    # Brick courses run along the pipe (u): the mean over u, across the circumference, dips at
    # the mortar every course, so its spectrum peaks at the number of courses round the pipe.
    across = tiles["brick"].mean(axis=1)
    spectrum = np.abs(np.fft.rfft(across - across.mean()))
    courses = round(math.pi * 0.2 / textures.BRICK_COURSE_M)
    assert int(np.argmax(spectrum[1:])) + 1 in (courses, 2 * courses)


def test_texture_lookup_averages_distant_wall() -> None:
    tile = textures.wall_tile("concrete", 3, 1.0, math.pi * 0.2, 0.2 / 256)
    rng = np.random.default_rng(0)
    u = rng.uniform(0.0, 1.0, 4000)
    v = rng.uniform(0.0, 0.6, 4000)
    texel = tile.texel_u_m
    near = textures.sample(tile, u, v, np.full(u.shape, texel))
    far = textures.sample(tile, u, v, np.full(u.shape, 16 * texel))
    assert near.mean() == pytest.approx(far.mean(), rel=0.05)
    assert far.std() < 0.7 * near.std()
    # Exact texel centres read back the stored texels at level 0.
    rows, cols = rng.integers(0, tile.levels[0].shape[0], 50), rng.integers(0, tile.levels[0].shape[1], 50)
    exact = textures.sample(tile, cols * tile.texel_u_m, rows * tile.texel_v_m, np.full(50, texel))
    assert np.allclose(exact, tile.levels[0][rows, cols] / textures.ALBEDO_SCALE, atol=1e-4)
