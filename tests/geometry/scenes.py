"""The geometry tests' scenes now live in the library (pipetopo.simulate.scenes), where the
benchmarks take them from too; this name stays for the tests that import it, with the rendered
burst the overlay tests share."""

from __future__ import annotations

import numpy as np

from pipetopo.config import RenderConfig, default_config
from pipetopo.mission.model import Camera
from pipetopo.simulate.render import JunctionScene, render_burst
from pipetopo.simulate.scenes import (  # noqa: F401
    MATERIALS,
    RenderedVisit,
    darker,
    heading_errors,
    random_scene,
    render_visit,
)

# The overlay tests' camera: the robot's body in the bottom 15 % of every view.
BODY_CAMERA = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)


def rendered_burst(
    seed: int, render: RenderConfig | None = None, stalled: tuple[int, ...] = ()
) -> tuple[list[np.ndarray], np.ndarray, float, JunctionScene]:
    """A 12-image burst of a random 3-exit scene seen by :data:`BODY_CAMERA`, whose servo did
    not turn before each image in ``stalled``: the uint8 images, true pans (deg), body heading
    (deg) and scene. ``render``: the default configuration's when None."""
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, exits=3)
    steps = 30.0 + rng.normal(0.0, 0.3, 11)
    steps[[s - 1 for s in stalled]] = 0.0
    true = np.concatenate([[0.0], np.cumsum(steps)])
    body = float(scene.pipes[0].heading_deg + 180.0)
    render = render if render is not None else default_config().render
    shot = render_burst(scene, BODY_CAMERA, (0.01, -0.01), body, true, 0.0, render, rng)
    shot = [np.asarray(image) for image in shot]
    if shot[0].dtype != np.uint8:
        shot = [np.clip(np.rint(image * 255), 0, 255).astype(np.uint8) for image in shot]
    return shot, true, body, scene
