"""A small mission folder rendered for the geometry stage tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pipetopo.config import default_config
from pipetopo.mission.model import Camera
from tests.geometry.scenes import random_scene, render_visit

CAMERA = Camera.from_hfov(256, 192, 90.0, occluded_bottom=0.15)


def write_mission(root: Path, visits: int = 2, bad_visit: bool = True) -> dict[str, np.ndarray]:
    """Write a mission folder of ``visits`` rendered visits (+ a one-image visit); return true exits."""
    settings = default_config().render
    truth = {}
    # The mission frame is the IMU's first sample: make it the render world frame.
    lines = ["t,yaw_rad", "-5.000,0.0"]
    for index in range(visits):
        rng = np.random.default_rng(100 + index)
        visit = render_visit(rng, random_scene(rng, exits=2 + index), CAMERA, settings, off_centre_m=0.02)
        folder = root / "junctions" / f"{index:04d}"
        folder.mkdir(parents=True)
        rows = ["file,t,pan_deg"]
        start = 10.0 * index
        for i, (image, pan) in enumerate(zip(visit.images, visit.true_pans_deg, strict=True)):
            cv2.imwrite(str(folder / f"{i:03d}.png"), image)
            rows.append(f"{i:03d}.png,{start + 0.5 * i:.3f},{pan:.4f}")
        (folder / "frames.csv").write_text("\n".join(rows) + "\n")
        lines.append(f"{start - 1.0:.3f},{np.radians(visit.body_heading_deg):.9f}")
        lines.append(f"{start + 7.0:.3f},{np.radians(visit.body_heading_deg):.9f}")
        truth[folder.name] = visit.exit_headings_deg
    if bad_visit:
        folder = root / "junctions" / f"{visits:04d}"
        folder.mkdir(parents=True)
        cv2.imwrite(str(folder / "000.png"), np.full((CAMERA.height, CAMERA.width), 90, np.uint8))
    (root / "imu.csv").write_text("\n".join(lines) + "\n")
    (root / "mission.yaml").write_text(
        "format: pipetopo.mission/1\nname: geometry-test\npipe_diameter_m: 0.2\n"
        f"camera: {{width: {CAMERA.width}, height: {CAMERA.height}, hfov_deg: 90.0, occluded_bottom: 0.15}}\n"
        "capture: {yaw_step_deg: 30.0, axis_offset_m: 0.0}\n"
    )
    return truth


@pytest.fixture(scope="session")
def rendered_mission(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    root = tmp_path_factory.mktemp("mission")
    return root, write_mission(root)
