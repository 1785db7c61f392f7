"""Random rendered junctions with known exits, for tests and the geometry benchmarks.

Everything is seeded: the same seed gives the same junction, pose and images.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pipetopo.config import RenderConfig
from pipetopo.evaluate.assign import assign_headings
from pipetopo.mission.model import Camera
from pipetopo.simulate.render import JunctionScene, PipeEnd, render_burst

MATERIALS = ("concrete", "clay", "brick")


@dataclass(frozen=True)
class RenderedVisit:
    """One rendered burst and its truth (headings in the mission frame = the render world frame)."""

    scene: JunctionScene
    images: list[np.ndarray]
    nominal_pans_deg: np.ndarray  # what the robot reports
    true_pans_deg: np.ndarray  # where the camera really pointed
    body_heading_deg: float
    offset_m: tuple[float, float]
    axis_offset_m: float
    camera: Camera

    @property
    def exit_headings_deg(self) -> np.ndarray:
        return np.sort(np.mod([p.heading_deg for p in self.scene.pipes], 360.0))


def random_scene(
    rng: np.random.Generator, exits: int | None = None, chamber: str | None = None, branch_45: bool = False
) -> JunctionScene:
    """A junction of 1..5 pipes at least 40° apart (45° when ``branch_45``), fitting or manhole."""
    count = int(exits if exits is not None else rng.integers(1, 6))
    chamber = chamber or ("manhole" if rng.random() < 0.4 else "fitting")
    main = float(rng.choice([0.15, 0.2, 0.225, 0.3]))
    headings: list[float] = []
    while len(headings) < count:
        # Draw the set again when the exits drawn so far leave no room for the rest.
        first = float(rng.uniform(0, 360))
        headings = [first]
        if branch_45 and count >= 2:
            headings.append(first + float(rng.choice([-45.0, 45.0])))
        for _ in range(200):
            if len(headings) == count:
                break
            candidate = float(rng.uniform(0, 360))
            if all(abs((candidate - h + 180) % 360 - 180) >= 50.0 for h in headings):
                headings.append(candidate)
    pipes = []
    for index, heading in enumerate(headings):
        diameter = main if index < 2 else float(rng.choice([0.1, 0.15, main]))
        pipes.append(PipeEnd(float(np.mod(heading, 360.0)), diameter, float(rng.uniform(3.0, 8.0))))
    radius = float(rng.uniform(0.4, 0.7)) if chamber == "manhole" else 0.0
    return JunctionScene(
        pipes=tuple(pipes),
        chamber=chamber,
        chamber_radius_m=radius,
        material=str(rng.choice(MATERIALS)),
        texture_seed=int(rng.integers(0, 2**31)),
        sediment=float(rng.uniform(0.0, 0.15)),
        joint_spacing_m=float(rng.choice([0.0, 1.0, 2.0])),
    )


def darker(settings: RenderConfig, factor: float, noise: float) -> RenderConfig:
    """Settings with the lamp scaled by ``factor`` and the sensor noise by ``noise``.

    The renderer's auto-exposure makes up for a weak lamp with gain, up to its limit, so a
    weak lamp gives noisier images as well as darker ones.
    """
    return dataclasses.replace(
        settings,
        lamp_power=settings.lamp_power * factor,
        noise_read=settings.noise_read * noise,
        noise_shot=settings.noise_shot * noise,
    )


def render_visit(
    rng: np.random.Generator,
    scene: JunctionScene,
    camera: Camera,
    settings: RenderConfig,
    images: int = 12,
    off_centre_m: float = 0.02,
    axis_offset_m: float = 0.0,
    pan_sigma_deg: float = 0.5,
) -> RenderedVisit:
    """Render a burst of ``images`` at equal nominal steps from an off-centre stop.

    The body points along a pipe (the robot arrived by it: entry = body + 180°) with a small
    error; the true pans wander from nominal by ``pan_sigma_deg`` per step.
    """
    step = 360.0 / images
    nominal = np.arange(images) * step
    errors = np.concatenate([[0.0], np.cumsum(rng.normal(0.0, pan_sigma_deg, images - 1))])
    true_pans = nominal + errors
    entry = scene.pipes[int(rng.integers(0, len(scene.pipes)))].heading_deg
    body = float(np.mod(entry + 180.0 + rng.normal(0.0, 3.0), 360.0))
    angle = float(rng.uniform(0, 2 * math.pi))
    radius = off_centre_m * math.sqrt(float(rng.uniform(0, 1)))
    offset = (radius * math.cos(angle), radius * math.sin(angle))
    burst = render_burst(scene, camera, offset, body, true_pans, axis_offset_m, settings, rng)
    return RenderedVisit(scene, burst, nominal, true_pans, body, offset, axis_offset_m, camera)


def heading_errors(detected: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Match detected to true headings (:func:`pipetopo.evaluate.assign.assign_headings`).

    Returns
    -------
    (errors, missed, spurious)
        Absolute errors (deg) of the matched pairs, true exits unmatched, detections unmatched.
    """
    rows, cols, errors = assign_headings(detected, truth)
    return errors, int(np.size(truth) - cols.size), int(np.size(detected) - rows.size)
