"""mission.yaml's mapping checked: cameras within the physical bounds (pipetopo/mission/mission_yaml.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipetopo.mission.mission_yaml import parse_camera


@pytest.mark.parametrize(
    "camera",
    [
        {"width": 640, "height": 480, "hfov_deg": 80.0},
        {"width": 640, "height": 480, "hfov_deg": 160.0, "occluded_bottom": 0.3},
        {
            "width": 1280,
            "height": 720,
            "fx": 700.0,
            "fy": 705.0,
            "cx": 652.3,
            "cy": 361.8,
            "distortion": [-0.25, 0.07, 0.001, -0.0005, -0.009],
        },  # a typical wide-angle calibration
        {
            "width": 640,
            "height": 480,
            "fx": 260.0,
            "fy": 260.0,
            "cx": 330.0,
            "cy": 235.0,
            "distortion": [-0.28, 0.07, 0.0, 0.0, 0.0, 0.05, 0.01, 0.0],
        },  # rational model
        {"width": 32, "height": 24, "hfov_deg": 100.0, "occluded_bottom": 0.125},
    ],
)
def test_plausible_cameras_pass_the_physical_bounds(camera: dict) -> None:
    parsed = parse_camera(camera, Path("mission.yaml"))
    assert parsed.width == camera["width"]
