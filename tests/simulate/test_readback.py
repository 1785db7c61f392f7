"""The simulator refuses, before rendering, every mission pipetopo would refuse or could not map."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pipetopo.config import load_config, preset_names
from pipetopo.errors import ConfigError, StageError
from pipetopo.geometry.stitch import _check_pattern
from pipetopo.layout import Layout
from pipetopo.mission import load_mission
from pipetopo.mission.mission_yaml import read_header
from pipetopo.simulate.readback import check_readable, header
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission, write_mission_as
from tests.simulate.conftest import stand_in_render


def _never(*args, **kwargs):
    raise AssertionError("rendered before the settings were judged")


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        # Before: each was simulated (rc 0); validate then refused the mission, or build-map
        # failed every visit. (hu3 D8)
        (["simulate.camera.width=8"], "'simulate.camera.width' must be at least 16, got 8"),
        (
            ["simulate.capture.images=1"],
            "'simulate.capture.images': 1 image(s) of 30° steps cannot cover 360°",
        ),
        # The stitcher's own pattern test (pipetopo/geometry/stitch.py _check_pattern) words these.
        (
            ["simulate.capture.images=13"],
            "13 image(s) of 30° steps: camera pans span 360.0°, more than one turn",
        ),
        (["simulate.capture.images=2"], "2 image(s) of 30° steps: burst does not cover 360°"),
        # Images that only abut (benchmarks/startup.py's): no overlap, build-map failed 8 of tree6's
        # 11 visits. The stitcher's rule: the usual step must be under the field of view.
        (
            ["simulate.capture.images=4", "simulate.capture.yaw_step_deg=90"],
            "4 images 90.0° apart see 360° of the circle with a 90.0° field of view",
        ),
        (
            ["simulate.capture.images=3", "simulate.capture.yaw_step_deg=100"],
            "3 images 100.0° apart see 270° of the circle with a 90.0° field of view",
        ),
        (
            ["simulate.capture.yaw_step_deg=200", "simulate.capture.images=2"],
            "'simulate.capture.yaw_step_deg' must be 0.5 to 180°",
        ),
        (
            ["simulate.camera.occluded_bottom=0.6"],
            "'simulate.camera.occluded_bottom' (0.6) hides the horizon row",
        ),
        (["simulate.camera.hfov_deg=175"], "'simulate.camera.hfov_deg' must be at most 170.0"),
        (
            ["mission.max_visit_pixels=900000"],
            "12 images of 320x240 exceed mission.max_visit_pixels (900000)",
        ),
        (
            ["mission.max_image_pixels=70000"],
            "camera of 320x240 pixels exceeds mission.max_image_pixels (70000)",
        ),
    ],
)
def test_unreadable_or_unmappable_settings_are_refused_before_rendering(
    loop_layout: Layout, overrides: list[str], words: str
) -> None:
    with pytest.raises(ConfigError) as refused:
        simulate(loop_layout, load_config((), overrides), 0, renderer=_never)
    assert words in str(refused.value)


@pytest.mark.parametrize("preset", ["default", *preset_names()])
def test_every_preset_is_readable_and_its_header_is_what_is_written(
    loop_layout: Layout, tmp_path: Path, preset: str
) -> None:
    config = load_config(() if preset == "default" else (preset,))
    check_readable(config.simulate, config.mission)
    camera, capture = read_header(header(config.simulate), tmp_path / "mission.yaml", config.mission)
    small = load_config(
        () if preset == "default" else (preset,),
        ["simulate.camera.width=64", "simulate.camera.height=48"],
    )
    sim = simulate(loop_layout, small, 1, renderer=stand_in_render)
    write_mission(dataclasses.replace(sim, visits=sim.visits[:1]), tmp_path / "m")
    mission = load_mission(tmp_path / "m")
    assert mission.capture == capture
    assert (mission.camera.hfov_deg, mission.camera.occluded_bottom) == (
        camera.hfov_deg,
        camera.occluded_bottom,
    )
    assert not any("cover 360" in w for w in mission.warnings)


@pytest.mark.parametrize(
    "overrides",
    [
        # Before: refused for a closing gap as wide as the field of view, though the stitcher only
        # warns of it and maps an open panorama (validate warns; build-map maps tree6 exactly).
        ["simulate.capture.images=10"],
        ["simulate.capture.images=9"],
        ["simulate.capture.images=3"],
        ["simulate.capture.images=4", "simulate.capture.yaw_step_deg=80"],
    ],
)
def test_an_open_burst_the_stitcher_maps_is_simulated(
    loop_layout: Layout, tmp_path: Path, overrides: list[str]
) -> None:
    config = load_config((), ["simulate.camera.width=64", "simulate.camera.height=48", *overrides])
    camera, _ = read_header(header(config.simulate), tmp_path / "mission.yaml", config.mission)
    pans = np.arange(config.simulate.capture.images) * config.simulate.capture.yaw_step_deg
    warnings: list[str] = []
    _check_pattern(pans, camera, "0000", warnings)  # the stitcher takes it: an open panorama
    assert any("does not close the circle" in w for w in warnings)
    sim = simulate(loop_layout, config, 1, renderer=stand_in_render)
    write_mission(dataclasses.replace(sim, visits=sim.visits[:2]), tmp_path / "m")
    mission = load_mission(tmp_path / "m")
    assert [len(v.frames) for v in mission.visits] == [config.simulate.capture.images] * 2


def test_a_pattern_the_stitcher_fails_is_refused_as_the_stitcher_words_it(tmp_path: Path) -> None:
    config = load_config((), ["simulate.capture.images=2", "simulate.capture.yaw_step_deg=90"])
    camera, _ = read_header(header(config.simulate), tmp_path / "mission.yaml", config.mission)
    with pytest.raises(StageError) as stitcher:
        _check_pattern(np.array([0.0, 90.0]), camera, "0000", [])
    with pytest.raises(ConfigError) as refused:
        check_readable(config.simulate, config.mission)
    assert stitcher.value.message.removeprefix("visit 0000: ") in refused.value.message


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        # Before: every image was rendered, then the converter refused the folder it had written,
        # naming a temporary folder (.m.xxxx.folder/mission) that was gone. (R3B 6)
        (
            ["simulate.capture.image_time_s=4"],
            "'simulate.capture.image_time_s': images 4 s apart (image_time_s 4 s) are more than "
            "mission.visit_gap_s (3 s): a bag would split the burst of visit 0000",
        ),
        (
            ["simulate.capture.image_time_s=2", "simulate.errors.drop_frame_every=1"],
            "images 4 s apart (image_time_s 2 s, twice it across a frame "
            "'simulate.errors.drop_frame_every' drops)",
        ),
        (["mission.visit_gap_s=30"], "not more than mission.visit_gap_s (30 s): a bag would merge them"),
    ],
)
@pytest.mark.parametrize("form", ["mcap", "rosbag2"])
def test_a_timeline_a_bag_cannot_hold_is_refused_before_rendering(
    loop_layout: Layout, tmp_path: Path, overrides: list[str], words: str, form: str
) -> None:
    config = load_config((), ["simulate.camera.width=64", "simulate.camera.height=48", *overrides])
    sim = simulate(loop_layout, config, 0, renderer=_never)
    with pytest.raises(ConfigError) as refused:
        write_mission_as(sim, tmp_path / "m", form, mission_config=config.mission)
    assert words in str(refused.value)
    assert list(tmp_path.iterdir()) == []
