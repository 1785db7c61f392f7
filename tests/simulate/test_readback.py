"""The simulator refuses, before rendering, every mission pipetopo would refuse or could not map."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from pipetopo.config import load_config, preset_names
from pipetopo.errors import ConfigError
from pipetopo.layout import Layout
from pipetopo.mission import load_mission
from pipetopo.mission.mission_yaml import read_header
from pipetopo.simulate.readback import check_readable, header
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission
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
            "'simulate.capture.images': 1 image(s) of 30° steps leave a 360° gap",
        ),
        (["simulate.capture.images=9"], "9 image(s) of 30° steps leave a 120° gap, not under the 90°"),
        (["simulate.capture.images=13"], "13 images of 30° steps turn 360°, a full turn or more"),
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
