"""Real wall texture from pipe photos: the detail extracted, the tiles, the folder, the renders."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipetopo.config import RenderConfig, default_config, load_config
from pipetopo.errors import ConfigError
from pipetopo.geometry import detect_exits, stitch
from pipetopo.mission.model import Camera
from pipetopo.simulate import textures
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.photos import wall_details
from pipetopo.simulate.run import simulate
from tests.geometry.scenes import heading_errors, render_visit
from tests.simulate.test_render import TEE, brightness_by_heading, circular_difference_deg

STAIN_ANGLE_DEG = 70.0


def forward_photo(stain: bool = True, seed: int = 0) -> np.ndarray:
    """A synthetic CCTV frame (288 x 352, uint8): lamp-lit near wall falling off towards a dark
    far field at the centre, fine grain, and one dark stain on the near wall at STAIN_ANGLE_DEG
    (measured as cv2.warpPolar does: from +x, towards +y, i.e. clockwise on screen)."""
    height, width = 288, 352
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    centre_row, centre_col = 140.0, 180.0
    radius = np.hypot(rows - centre_row, cols - centre_col)
    image = 0.05 + 0.6 * np.clip(radius / 140.0, 0.0, 1.0) ** 2
    rng = np.random.default_rng(seed)
    image *= 1.0 + 0.05 * cv2.GaussianBlur(rng.standard_normal((height, width)), (0, 0), 1.5)
    if stain:
        angle = math.radians(STAIN_ANGLE_DEG)
        stain_row, stain_col = centre_row + 100.0 * math.sin(angle), centre_col + 100.0 * math.cos(angle)
        image *= 1.0 - 0.5 * np.exp(-((rows - stain_row) ** 2 + (cols - stain_col) ** 2) / (2 * 8.0**2))
    return np.clip(image * 255.0, 0, 255).astype(np.uint8)


def test_photo_detail_takes_out_the_lamp_and_keeps_the_stain() -> None:
    detail = textures.photo_detail(forward_photo())
    assert detail.shape[0] == 1024 and detail.dtype == np.float32
    assert abs(float(detail.mean())) < 0.02
    # The darkest part of the unwrapped wall is the stain, at its angle round the far field.
    row = int(np.argmin(cv2.GaussianBlur(detail, (0, 0), 3.0).min(axis=1)))
    assert circular_difference_deg(row / 1024 * 360.0, STAIN_ANGLE_DEG) < 5.0
    # Without the stain what is left is grain: the lamp's fall-off is gone.
    plain_detail = textures.photo_detail(forward_photo(stain=False))
    assert float(plain_detail.std()) < 0.06 < float(-detail.min())


def test_photo_tile_is_seamless_keeps_its_albedo_and_follows_the_seed() -> None:
    detail = textures.photo_detail(forward_photo())
    tile = textures.photo_tile(detail, 3, 1.0, math.pi * 0.2, 0.2 / 256, albedo=0.5)
    level = tile.levels[0].astype(np.float64)
    assert level.shape[0] % 16 == 0 and level.shape[1] % 16 == 0
    inner_u, seam_u = np.abs(np.diff(level, axis=1)).mean(), np.abs(level[:, 0] - level[:, -1]).mean()
    inner_v, seam_v = np.abs(np.diff(level, axis=0)).mean(), np.abs(level[0] - level[-1]).mean()
    assert seam_u < 1.5 * inner_u and seam_v < 1.5 * inner_v
    assert abs(level.mean() / textures.ALBEDO_SCALE - 0.5) < 0.05
    same = textures.photo_tile(detail, 3, 1.0, math.pi * 0.2, 0.2 / 256, albedo=0.5)
    other = textures.photo_tile(detail, 4, 1.0, math.pi * 0.2, 0.2 / 256, albedo=0.5)
    assert np.array_equal(same.levels[0], tile.levels[0])
    assert not np.array_equal(other.levels[0], tile.levels[0])


def test_a_bad_photo_folder_is_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="is not a folder"):
        wall_details(str(tmp_path / "absent"))
    with pytest.raises(ValueError, match=r"no \.png or \.jpg image"):
        wall_details(str(tmp_path))
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match=r"broken\.png"):
        wall_details(str(tmp_path))
    small = tmp_path / "small"
    small.mkdir()
    cv2.imwrite(str(small / "tiny.png"), np.zeros((20, 20), np.uint8))
    with pytest.raises(ValueError, match=r"tiny\.png.*64 x 64"):
        wall_details(str(small))


_ODD_FOLDER = """
import os, sys
import cv2, numpy as np
from pipetopo.simulate.photos import wall_details
from tests.simulate.test_photos import forward_photo

plain, odd = sys.argv[1], os.fsdecode(os.fsencode(sys.argv[1]) + b"-\\xfd")
for folder in (plain, odd):
    os.makedirs(folder)
    ok, png = cv2.imencode(".png", forward_photo())
    with open(os.path.join(folder, "frame.png"), "wb") as handle:
        handle.write(png.tobytes())
assert np.array_equal(wall_details(odd)[0], wall_details(plain)[0])
"""


def test_a_photo_folder_whose_path_is_not_utf8_is_read(tmp_path: Path) -> None:
    # In a child process: cv2.imread on such a path (a str with a lone surrogate) segfaulted.
    import os
    import subprocess
    import sys

    from tests.conftest import REPO

    try:
        Path(os.fsdecode(os.fsencode(tmp_path) + b"/probe\xfd")).mkdir()
    except (OSError, UnicodeError):
        pytest.skip("this file system does not take file names that are not UTF-8")
    args = [sys.executable, "-c", _ODD_FOLDER, str(tmp_path / "photos")]
    done = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])


@pytest.fixture
def photo_folder(tmp_path: Path) -> Path:
    for seed in range(2):
        cv2.imwrite(str(tmp_path / f"frame{seed}.png"), forward_photo(seed=seed))
    return tmp_path


def test_photo_walls_change_the_look_not_the_geometry(photo_folder: Path, plain: RenderConfig) -> None:
    photos = replace(plain, wall_photos=str(photo_folder))
    profile = brightness_by_heading(TEE, photos, (0.01, -0.01, 0.0))
    procedural = brightness_by_heading(TEE, plain, (0.01, -0.01, 0.0))
    assert not np.allclose(profile, procedural)
    assert np.array_equal(profile, brightness_by_heading(TEE, photos, (0.01, -0.01, 0.0)))
    # The openings are still the darkest directions.
    smooth = np.convolve(np.concatenate([profile[-5:], profile, profile[:5]]), np.ones(5) / 5, "same")[5:-5]
    walls = [smooth[round(h) % 360] for h in (67.5, 192.5)]
    assert max(smooth[round(p.heading_deg) % 360] for p in TEE.pipes) < 0.6 * min(walls)


def test_exits_are_found_on_walls_textured_by_real_cctv_frames(shared_data: Path) -> None:
    if not (shared_data / "sewer-cctv").is_dir():
        pytest.skip("../shared/data/sewer-cctv is not present")
    config = default_config()
    settings = replace(config.render, wall_photos=str(shared_data / "sewer-cctv"))
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
    for seed in range(3):
        rng = np.random.default_rng(500 + seed)
        visit = render_visit(rng, replace(TEE, texture_seed=seed), camera, settings, off_centre_m=0.03)
        panorama = stitch.run(
            visit.images, visit.nominal_pans_deg, camera, visit.body_heading_deg, config.stitch, str(seed)
        )
        found = detect_exits.run(panorama, config.exits)
        errors, missed, spurious = heading_errors(np.array(found.headings_deg), visit.exit_headings_deg)
        assert (missed, spurious) == (0, 0), (seed, found.headings_deg, visit.exit_headings_deg)
        assert np.max(errors) < 3.0


def test_simulate_rejects_bad_render_settings_up_front(tmp_path: Path) -> None:
    layout = random_layout(3, 0, 1)
    with pytest.raises(ConfigError, match=r"render\.gamma must be positive"):
        simulate(layout, load_config(overrides=["render.gamma=-1"]), 1)
    with pytest.raises(ConfigError, match=r"render\.wall_photos: .* is not a folder"):
        simulate(layout, load_config(overrides=[f"render.wall_photos={tmp_path / 'absent'}"]), 1)


def test_an_off_centre_far_field_is_unwrapped_inside_the_frame() -> None:
    # A bend or a tilted camera puts the far field near an edge; no sample of the unwrapped
    # band may fall outside the frame (outside, OpenCV leaves the output unset or black).
    photo = np.full((288, 352), 130, np.uint8)
    cv2.circle(photo, (20, 20), 15, 10, -1)
    detail = textures.photo_detail(photo)
    assert np.isfinite(detail).all()
    assert float(np.abs(detail).max()) < 0.5
    assert np.array_equal(detail, textures.photo_detail(photo))


def test_a_photo_joint_is_a_ring_round_a_pipe_and_a_ledge_round_a_chamber() -> None:
    # A joint ring in a photo lies at one distance from the far field: one column of the detail.
    detail = np.zeros((1024, 128), np.float32)
    detail[:, 60:64] = -1.0
    pipe = textures.photo_tile(detail, 1, 1.0, 0.6, 0.001, albedo=0.5).levels[0].astype(np.float64)
    chamber = textures.photo_tile(detail, 1, 3.8, 1.2, 0.002, albedo=0.5, round_along_u=True)
    wall = chamber.levels[0].astype(np.float64)
    # Round a pipe (v) the ring is unbroken: every row of a dark column is dark, so columns vary
    # and rows do not; round a chamber (u) it is a horizontal ledge, not a full-height stripe.
    assert pipe.mean(axis=0).std() > 10 * pipe.mean(axis=1).std()
    assert wall.mean(axis=1).std() > 10 * wall.mean(axis=0).std()
