"""Fixtures of the simulator tests: a tiny camera, a quick stand-in renderer, a tee layout."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest
import yaml

from pipetopo.config import Config, RenderConfig, load_config
from pipetopo.layout import Layout, parse_layout
from pipetopo.simulate.render import without_noise

# 64 x 48 images and 6 of them per visit keep every rendered test fast.
TINY = [
    "simulate.camera.width=64",
    "simulate.camera.height=48",
    "simulate.capture.images=6",
    "simulate.capture.yaw_step_deg=60.0",
]
TINY_SETS = [arg for item in TINY for arg in ("--set", item)]  # as --set options

# A tee with a side branch and a loop: A (entry) - B; B - C (dead end north); B - D; D - E (dead
# end); D - F - B closes a loop (F is a bend).
LOOP_LAYOUT = """
format: pipetopo.layout/1
name: loop
nodes:
  - {id: A, x: 0.0, y: 0.0, kind: entry}
  - {id: B, x: 3.0, y: 0.0, kind: junction}
  - {id: C, x: 3.0, y: 3.0, kind: dead_end}
  - {id: D, x: 6.0, y: 0.0, kind: junction}
  - {id: E, x: 9.0, y: 0.0, kind: dead_end}
  - {id: F, x: 4.5, y: -2.5, kind: bend}
pipes:
  - {id: P1, from: A, to: B, diameter_m: 0.2}
  - {id: P2, from: B, to: C, diameter_m: 0.2}
  - {id: P3, from: B, to: D, diameter_m: 0.2}
  - {id: P4, from: D, to: E, diameter_m: 0.2}
  - {id: P5, from: D, to: F, diameter_m: 0.2}
  - {id: P6, from: F, to: B, diameter_m: 0.2}
"""


def stand_in_render(
    scene,
    camera,
    robot_xy_m,
    body_heading_deg: float,
    pans_deg: Sequence[float],
    axis_offset_m: float,
    settings,
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """A fast deterministic stand-in for render_burst: grey levels from the scene and pose."""
    base = (scene.texture_seed % 97) + len(scene.pipes)
    shape = (camera.height, camera.width)
    return [
        np.clip(base + (body_heading_deg + pan) % 90 + rng.normal(0, 3, shape), 0, 255).astype(np.uint8)
        for pan in pans_deg
    ]


@pytest.fixture
def loop_layout() -> Layout:
    return parse_layout(yaml.safe_load(LOOP_LAYOUT))


@pytest.fixture
def tiny_config() -> Config:
    return load_config([], TINY)


def config_with(*overrides: str, presets: Sequence[str] = ()) -> Config:
    return load_config(list(presets), [*TINY, *overrides])


@pytest.fixture(scope="module")
def plain() -> RenderConfig:
    """Default render settings with every random, lossy and per-image adaptive step off."""
    settings = without_noise(load_config().render)
    return replace(settings, auto_exposure_percentile=0.0, exposure=1.5, flare=0.0, blur_sigma_px=0.0)
