"""Exit detection: counts and headings against rendered junctions with known exits."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
import pytest

from pipetopo.config import ExitsConfig, default_config
from pipetopo.geometry import detect_exits, stitch
from pipetopo.geometry.detect_exits import clock_position
from pipetopo.mission.model import Camera
from tests.geometry.scenes import darker, heading_errors, random_scene, render_visit
from tests.geometry.synthetic import burst, world_texture

CAMERA = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)


@pytest.fixture(scope="module")
def config() -> ExitsConfig:
    return default_config().exits


def _detect(
    seed: int,
    settings_factor: float = 1.0,
    noise: float = 1.0,
    method: str = "profile",
    **scene_options: object,
) -> tuple[np.ndarray, detect_exits.Exits]:
    rng = np.random.default_rng(seed)
    config = default_config()
    settings = darker(config.render, settings_factor, noise)
    scene = random_scene(rng, **scene_options)  # type: ignore[arg-type]
    visit = render_visit(
        rng, scene, CAMERA, settings, off_centre_m=0.03, axis_offset_m=0.03, pan_sigma_deg=0.3
    )
    pans = visit.true_pans_deg + rng.normal(0.0, 0.05, visit.true_pans_deg.size)
    panorama = stitch.run(
        visit.images,
        pans,
        CAMERA,
        visit.body_heading_deg,
        config.stitch,
        str(seed),
        pan_logged=True,
        axis_offset_m=0.03,
    )
    exits_config = dataclasses.replace(config.exits, method=method)
    return visit.exit_headings_deg, detect_exits.run(panorama, exits_config, visit.body_heading_deg + 180.0)


def test_counts_and_headings_over_random_junctions() -> None:
    errors = []
    for seed in range(20, 28):
        truth, found = _detect(seed)
        matched, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
        assert (missed, spurious) == (0, 0), f"seed {seed}: true {truth}, found {found.headings_deg}"
        assert found.dead_end == (truth.size == 1)
        errors.extend(matched)
    assert np.max(errors) < 5.0
    assert np.median(errors) < 1.5


def test_forty_five_degree_branch() -> None:
    truth, found = _detect(31, exits=3, branch_45=True, chamber="fitting")
    matched, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
    assert (missed, spurious) == (0, 0), f"true {truth}, found {found.headings_deg}"
    assert np.max(matched) < 5.0


def test_forty_five_degree_branch_in_a_manhole() -> None:
    # Broad wall shading here dips about 0.55 below its neighbours but is not dark against the
    # chamber (exits.min_darkness): it must not pass as a fifth exit.
    truth, found = _detect(32, exits=4, branch_45=True, chamber="manhole")
    matched, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
    assert (missed, spurious) == (0, 0), f"true {truth}, found {found.headings_deg}"
    assert np.max(matched) < 5.0


def test_dark_noisy_junction() -> None:
    truth, found = _detect(41, settings_factor=0.3, noise=3.0, exits=3)
    matched, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
    assert (missed, spurious) == (0, 0)
    assert np.max(matched) < 5.0


def test_template_baseline_finds_manhole_openings() -> None:
    truth, found = _detect(33, method="template", exits=3, chamber="manhole")
    assert found.method == "template"
    assert found.profile.shape[0] > 0
    matched, _, _ = heading_errors(np.array(found.headings_deg), truth)
    assert matched.size >= 1 and np.median(matched) < 10.0


def test_exit_straddling_the_seam(config: ExitsConfig) -> None:
    world = world_texture(np.random.default_rng(2), dark_headings=(0.4, 130.0, 250.0))
    camera = Camera.from_hfov(320, 240, 80.0)
    pans = np.arange(12) * 30.0
    panorama = stitch.run(burst(world, camera, 0.0, pans), pans, camera, 0.0, default_config().stitch, "s")
    # Put the seam (column 0) right on the first exit.
    seam = dataclasses.replace(
        panorama,
        image=np.roll(
            panorama.image,
            -int(panorama.px_per_deg * (panorama.heading_left_deg - 0.4) % panorama.width),
            axis=1,
        ),
    )
    seam = dataclasses.replace(seam, heading_left_deg=0.4, valid=np.ones_like(seam.valid))
    found = detect_exits.run(seam, config, entry_heading_deg=130.0)
    matched, missed, spurious = heading_errors(np.array(found.headings_deg), np.array([0.4, 130.0, 250.0]))
    assert (missed, spurious) == (0, 0)
    assert np.max(matched) < 1.0
    assert all(0.0 <= h < 360.0 for h in found.headings_deg)
    entry = [e for e in found.exits if abs(e.heading_deg - 130.0) < 2]
    assert entry and entry[0].clock is not None and abs(entry[0].clock - 12.0) < 0.1


def test_clock_positions() -> None:
    assert clock_position(90.0, 180.0) == pytest.approx(3.0)
    assert clock_position(270.0, 180.0) == pytest.approx(9.0)
    assert clock_position(0.0, 180.0) == pytest.approx(6.0)
    assert clock_position(181.0, 180.0) == pytest.approx(12.0 - 1.0 / 30.0)
    assert clock_position(179.0, 180.0) == pytest.approx(12.0 + 1.0 / 30.0)
    assert clock_position(10.0, None) is None


def test_every_configurable_method_is_one_module_chosen_by_name() -> None:
    configurable = typing.get_args(typing.get_type_hints(ExitsConfig)["method"])
    assert sorted(detect_exits.METHODS) == sorted(configurable)
    assert all(detect_exits.method_named(name).name == name for name in configurable)
    with pytest.raises(ValueError, match="unknown exit method 'hough'; methods: profile, template"):
        detect_exits.method_named("hough")


def test_blank_panorama_has_no_exits(config: ExitsConfig) -> None:
    panorama = stitch.Panorama(
        "b", np.full((50, 360), 0.5, np.float32), np.ones((50, 360), bool), 1.0, 0.0, (0.0,), 0.0, "cylinder"
    )
    assert detect_exits.run(panorama, config).exits == ()
    with pytest.raises(ValueError, match="equal 2-D"):
        detect_exits.run(dataclasses.replace(panorama, valid=np.ones((5, 5), bool)), config)


def _drawn_panorama(
    openings: list[tuple[float, float, float]],
    stripes: tuple[tuple[float, float], ...] = (),
    px_per_deg: float = 2.0,
) -> stitch.Panorama:
    """A lit wall (brightness 0.6) with round dark openings and full-height dark stripes.

    ``openings``: (heading, diameter, brightness on the axis) in deg, deg, 0..1, darkening
    from the rim inwards; ``stripes``: (heading, width) in deg, brightness 0.2. Column x
    looks at heading -x / px_per_deg.
    """
    height, width = 181, int(360 * px_per_deg)
    image = np.full((height, width), 0.6, np.float32)
    heading = np.mod(-np.arange(width) / px_per_deg, 360.0)
    elevation = (np.arange(height) - (height - 1) / 2.0) / px_per_deg
    for centre, diameter, brightness in openings:
        delta = np.mod(heading - centre + 180.0, 360.0) - 180.0
        radius2 = (delta[None, :] ** 2 + elevation[:, None] ** 2) / (diameter / 2.0) ** 2
        # Darkest on the pipe's axis (its far field), the wall's brightness at the rim.
        bowl = 0.6 * (brightness / 0.6) ** (1.0 - np.minimum(radius2, 1.0))
        image = np.where(radius2 <= 1.0, np.minimum(image, bowl), image).astype(np.float32)
    for centre, stripe_width in stripes:
        delta = np.abs(np.mod(heading - centre + 180.0, 360.0) - 180.0)
        image[:, delta <= stripe_width / 2.0] = 0.2
    valid = np.ones_like(image, bool)
    return stitch.Panorama("drawn", image, valid, px_per_deg, 0.0, (0.0,), 0.0, "cylinder")


def test_noise_in_an_exit_floor_does_not_narrow_it(config: ExitsConfig) -> None:
    # A dark, noisy exit floor: a sensor-noise minimum a degree wide in the middle of a 24°
    # opening must not be taken for the floor the exit's width is measured from (it was: the
    # exit then measured 2° wide and was dropped as a stain).
    panorama = _drawn_panorama([(100.0, 24.0, 0.12), (250.0, 24.0, 0.12)])
    column = int(round((360.0 - 100.0) * panorama.px_per_deg))
    image = panorama.image.copy()
    image[:, column - 1 : column + 1] = 0.01
    found = detect_exits.run(dataclasses.replace(panorama, image=image), config)
    matched, missed, spurious = heading_errors(np.array(found.headings_deg), np.array([100.0, 250.0]))
    assert (missed, spurious) == (0, 0), found.headings_deg
    assert np.max(matched) < 1.0
    noisy, clean = sorted(found.exits, key=lambda e: e.heading_deg)
    assert noisy.width_deg > 0.7 * clean.width_deg


@pytest.mark.parametrize("stripe_heading", [200.0, 0.0], ids=["wall", "on-the-seam"])
def test_a_dark_vertical_stripe_is_not_an_exit(config: ExitsConfig, stripe_heading: float) -> None:
    # A joint, image seam or shadow edge running the whole height is as dark and as wide as a
    # small pipe opening at the horizon, but no pipe end is ten times taller than wide.
    panorama = _drawn_panorama([(100.0, 30.0, 0.05)], stripes=((stripe_heading, 9.0),))
    found = detect_exits.run(panorama, config)
    assert len(found.exits) == 1 and abs(found.exits[0].heading_deg - 100.0) < 1.0
    # A small round opening there, as tall as wide, is one.
    round_opening = _drawn_panorama([(100.0, 30.0, 0.05), (stripe_heading, 14.0, 0.1)])
    assert len(detect_exits.run(round_opening, config).exits) == 2


def _abutting_pair(floor: float, diameter: float, first: float = 78.0) -> stitch.Panorama:
    """Two pipe ends 45° apart whose dark mouths overlap: the web between them is where each is
    least dark, about log(0.6 / floor) * (22.5 / (diameter / 2)) ** 2 above the floors (the
    second floor a little brighter: two equal dips would each be the other's equal)."""
    return _drawn_panorama([(first, diameter, floor), ((first + 45.0) % 360.0, diameter, 1.15 * floor)])


@pytest.mark.parametrize("first", [78.0, 338.0], ids=["wall", "across-the-seam"])
def test_abutting_pipe_ends_are_two_exits(config: ExitsConfig, first: float) -> None:
    # Floors 2.5 below the walls (log), the web between them only 0.4 above the floors: less
    # than min_depth, but both floors are a pipe's far field (exits.split_darkness).
    found = detect_exits.run(_abutting_pair(floor=0.05, diameter=112.0, first=first), config)
    truth = np.array([first, (first + 45.0) % 360.0])
    matched, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
    assert (missed, spurious) == (0, 0), found.headings_deg
    assert np.max(matched) < 3.0
    # The same 0.4 web between floors only 1.0 below the walls (shading, stains) parts nothing.
    assert len(detect_exits.run(_abutting_pair(floor=0.22, diameter=71.0, first=first), config).exits) == 1


@pytest.mark.parametrize("first", [78.0, 350.0], ids=["wall", "across-the-seam"])
@pytest.mark.parametrize("floor", [0.13, 0.17], ids=["1.5-below", "1.25-below"])
def test_pipes_24_degrees_apart_with_dim_floors_are_two_exits(
    config: ExitsConfig, first: float, floor: float
) -> None:
    # Rendered Anytown's junction of 7 pipes: two 24° apart whose overlapping mouths leave a web
    # under 0.25 between floors only 1.15-1.27 below the walls; with split_depth 0.25 and
    # split_darkness 1.4 they were one exit at 4 of its 7 visits (docs/exits_large.md).
    found = detect_exits.run(
        _drawn_panorama([(first, 40.0, floor), ((first + 24.0) % 360.0, 40.0, 1.15 * floor)]), config
    )
    matched, missed, spurious = heading_errors(
        np.array(found.headings_deg), np.array([first, (first + 24.0) % 360.0])
    )
    assert (missed, spurious) == (0, 0), found.headings_deg
    assert np.max(matched) < 3.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_flat_noisy_floor_is_placed_at_its_middle(config: ExitsConfig, seed: int) -> None:
    # A wide far field (a pipe opening right beside the camera, as in a fitting) is a flat floor
    # on which sensor noise, not the pipe, puts the lowest point: a fit to the noise dip placed
    # one benchmark exit 17° off. Here the floor spans 60°, with column noise, a darker notch
    # 12° off its middle and a brighter spike between, too low to part two exits.
    panorama = _drawn_panorama([(100.0, 80.0, 0.1), (250.0, 30.0, 0.1)])
    heading = np.mod(-np.arange(panorama.width) / panorama.px_per_deg, 360.0)
    offset = np.mod(heading - 100.0 + 180.0, 360.0) - 180.0
    rows = np.abs(np.arange(panorama.image.shape[0]) - (panorama.image.shape[0] - 1) / 2.0)
    inside = (np.abs(offset) <= 30.0)[None, :] & (rows <= 30.0 * panorama.px_per_deg)[:, None]
    rng = np.random.default_rng(seed)
    gain = np.exp(rng.normal(0.0, 0.1, panorama.width))
    side = float(rng.choice([-1.0, 1.0]))
    gain[np.abs(offset - side * 12.0) <= 0.75] *= 0.7  # the notch
    gain[np.abs(offset - side * 6.0) <= 0.75] *= 1.25  # the spike: no web between two exits
    image = np.where(inside, 0.1 * gain[None, :], panorama.image).astype(np.float32)
    found = detect_exits.run(dataclasses.replace(panorama, image=image), config)
    errors, missed, spurious = heading_errors(np.array(found.headings_deg), np.array([100.0, 250.0]))
    assert (missed, spurious) == (0, 0), found.headings_deg
    assert np.max(errors) < 3.0, found.headings_deg


def _marked(panorama: stitch.Panorama, marks: list[tuple[float, float, float, float]]) -> stitch.Panorama:
    """``panorama`` with round marks on its wall: (heading, elevation, diameter, albedo factor)
    in deg, deg, deg, 0..1; a mark multiplies the wall's brightness, as a stain does."""
    height, width = panorama.image.shape
    heading = np.mod(-np.arange(width) / panorama.px_per_deg, 360.0)
    elevation = (np.arange(height) - (height - 1) / 2.0) / panorama.px_per_deg
    image = panorama.image.copy()
    for centre, up, diameter, factor in marks:
        delta = np.mod(heading - centre + 180.0, 360.0) - 180.0
        inside = (delta[None, :] ** 2 + (elevation[:, None] - up) ** 2) <= (diameter / 2.0) ** 2
        image = np.where(inside, image * factor, image).astype(np.float32)
    return dataclasses.replace(panorama, image=image)


@pytest.mark.parametrize("stain_heading", [200.0, 0.0], ids=["wall", "on-the-seam"])
def test_a_wall_mark_like_the_walls_own_is_not_an_exit(config: ExitsConfig, stain_heading: float) -> None:
    # A stain on the horizon, 9° wide and 2.5 times darker than the wall: as dark and as wide
    # as a small pipe's open end by the profile. The entry pipe (100°: the robot came by it)
    # shows how dark an open end is on this visit; the same stain's twins up and down the wall
    # show how dark the wall's own marks are. Under both, it is a mark.
    pipes = _drawn_panorama([(100.0, 30.0, 0.02), (300.0, 24.0, 0.03)])
    stain = (stain_heading, 0.0, 9.0, 0.4)
    twins = [(160.0, 30.0, 9.0, 0.4), (250.0, -28.0, 9.0, 0.4)]
    marked = _marked(pipes, [stain, *twins])
    truth = np.array([100.0, 300.0])

    found = detect_exits.run(marked, config, entry_heading_deg=100.0)
    errors, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
    assert (missed, spurious) == (0, 0), found.headings_deg
    assert np.max(errors) < 1.0
    # Without the test, without an entry heading to measure against, or with no exit within
    # 30° of the entry heading (the entry pipe was not found), the stain is an exit.
    without = dataclasses.replace(config, wall_mark_entry_ratio=0.0)
    assert len(detect_exits.run(marked, without, 100.0).exits) == 3
    assert len(detect_exits.run(marked, config).exits) == 3
    assert len(detect_exits.run(marked, config, 140.0).exits) == 3
    # Either cue alone keeps it: a lone dark disc on a clean wall, or one as dark as a far field
    # among marks as dark, is as much a pipe end as one view can tell.
    assert len(detect_exits.run(_marked(pipes, [stain]), config, 100.0).exits) == 3
    far_field = [(m[0], m[1], m[2], 0.04) for m in [stain, *twins]]
    assert len(detect_exits.run(_marked(pipes, far_field), config, 100.0).exits) == 3


def test_a_joint_does_not_set_the_walls_bar(config: ExitsConfig) -> None:
    # A full-height joint is set aside by max_aspect; were it taken for the wall's darkest
    # mark, a faint pipe end (a quarter as dark as the entry's) would fall under both bars.
    panorama = _drawn_panorama([(100.0, 30.0, 0.02), (300.0, 16.0, 0.25)], stripes=((200.0, 8.0),))
    found = detect_exits.run(panorama, config, entry_heading_deg=100.0)
    errors, missed, spurious = heading_errors(np.array(found.headings_deg), np.array([100.0, 300.0]))
    assert (missed, spurious) == (0, 0), found.headings_deg
    assert np.max(errors) < 1.0
