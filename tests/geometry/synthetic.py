"""Analytic test scenes: pinhole views sampled out of a known cylindrical world texture.

A pure rotation about the camera's optical centre, so every answer is known exactly.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipetopo.mission.model import Camera

WORLD_PX_PER_DEG = 20.0


def world_texture(
    rng: np.random.Generator,
    rows: int = 1200,
    dark_headings: tuple[float, ...] = (),
    dark_width_deg: float = 20.0,
) -> np.ndarray:
    """A random-texture cylinder, (rows, 360 * 20) float32 0..1; column c looks at heading -c/20.

    Rows span cylinder heights -1.5..1.5 (tan of elevation). ``dark_headings`` get dark
    openings (Gaussian in heading and height) like pipe exits.
    """
    width = int(360 * WORLD_PX_PER_DEG)
    noise = rng.random((rows // 8, width // 8)).astype(np.float32)
    texture = cv2.resize(noise, (width, rows), interpolation=cv2.INTER_CUBIC)
    fine = rng.random((rows, width)).astype(np.float32)
    texture = 0.35 + 0.3 * texture + 0.1 * cv2.GaussianBlur(fine, (0, 0), 2.0)
    if dark_headings:
        heading = -np.arange(width) / WORLD_PX_PER_DEG
        height = np.linspace(-1.5, 1.5, rows)[:, None]
        for centre in dark_headings:
            delta = np.mod(heading - centre + 180.0, 360.0) - 180.0
            hole = np.exp(-0.5 * (delta / (dark_width_deg / 2.355)) ** 2)[None, :]
            hole = hole * np.exp(-0.5 * (height / 0.35) ** 2)
            texture = texture * (1.0 - 0.95 * hole)
    return np.clip(texture, 0.0, 1.0).astype(np.float32)


def pinhole_view(world: np.ndarray, camera: Camera, heading_deg: float) -> np.ndarray:
    """The (H, W) float32 image a pinhole camera at ``heading_deg`` sees of ``world``."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    x = (u - camera.cx) / camera.fx
    y = (v - camera.cy) / camera.fy
    theta = np.degrees(np.arctan(x))
    heading = heading_deg - theta
    height = y / np.sqrt(1.0 + x * x)
    columns = np.mod(-heading * WORLD_PX_PER_DEG, world.shape[1])
    rows = (height + 1.5) / 3.0 * (world.shape[0] - 1)
    padded = np.concatenate([world, world[:, :1]], axis=1)
    return cv2.remap(
        padded,
        columns.astype(np.float32),
        rows.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REFLECT,
    )


def burst(
    world: np.ndarray, camera: Camera, body_heading_deg: float, pans_deg: np.ndarray
) -> list[np.ndarray]:
    """One view per pan."""
    return [pinhole_view(world, camera, body_heading_deg + pan) for pan in pans_deg]
