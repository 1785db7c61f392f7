"""Ray-cast rendering of junction images for the simulator.

The junction is a union of solids: each pipe a horizontal cylinder of its diameter whose axis
leaves the junction centre (the origin, z up, pipe axes at z = 0) at its heading and runs
``length_m``, after which it is open and unlit; in a fitting the pipes meet in a spherical core
as wide as the widest pipe, in a manhole they open into the wall of a vertical cylindrical
chamber whose floor lies just below the widest pipe's invert. Every pixel's ray from the
camera's actual optical centre is intersected with each solid (an entry/exit interval along the
ray); the interval containing the camera is grown through every interval that overlaps it, and
the ray leaves the union at the end of the grown interval. The surface point there is shaded by
the robot's own lamp at the camera: Lambertian, with a distance fall-off and a little ambient
light, so the openings where pipes run on read dark, as in real footage.

Wall textures (:mod:`pipetopo.simulate.textures`) are laid in each surface's own coordinates
(axial distance and arc length for a pipe), so they stay on the wall when the camera turns or
moves, and an off-centre camera sees true parallax. The camera model then adds vignetting,
veiling glare, optical blur, auto-exposure and its jitter between visits and images, sensor
noise, gamma, 8-bit quantisation and, optionally, JPEG compression; the robot body hides the
bottom rows. docs/realism.md compares the result with real sewer CCTV frames.

Frames: world frame of the junction (x, y horizontal, z up, headings counter-clockwise from x
seen from above); camera frame x right, y down, z along the optical axis, which is horizontal
at the camera heading. Image column u looks at heading ``camera_heading - atan((u - cx) / fx)``.

All functions are pure (no I/O) and deterministic for a given numpy Generator, but for reading
the photos ``render.wall_photos`` names, once per process (:mod:`pipetopo.simulate.photos`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pipetopo.config import RenderConfig
from pipetopo.mission.model import Camera
from pipetopo.simulate import textures
from pipetopo.simulate.camera_model import (
    auto_gain,
    body_top_row,
    optics,
    sensor_image,
    validate_settings,
    without_noise,
)
from pipetopo.simulate.junction import (
    CHAMBER_HEIGHT_M,
    CHAMBERS,
    FLOOR_STEP_M,
    MAX_PIPES,
    JunctionScene,
    PipeEnd,
    validate_scene,
)
from pipetopo.simulate.raycast import (
    LOW_CAP,
    WALL,
    Rays,
    Sphere,
    camera_rays,
    contains,
    exit_union,
    scene_solids,
    validate_camera,
)
from pipetopo.simulate.shading import Hits, scene_look, shade_chamber_wall, shade_core, shade_pipe_wall

__all__ = [
    "CHAMBERS",
    "CHAMBER_HEIGHT_M",
    "FLOOR_STEP_M",
    "MAX_PIPES",
    "JunctionScene",
    "PipeEnd",
    "burst_positions",
    "render_burst",
    "render_view",
    "straight_pipe_view",
    "validate_scene",
    "validate_settings",
    "without_noise",
]


def _world_directions(rays: Rays, heading_deg: float, count: int) -> np.ndarray:
    """The first ``count`` camera-frame rays turned into the world frame, shape (count, 3), for a
    horizontal optical axis at a heading (degrees)."""
    h = math.radians(heading_deg)
    forward = (math.cos(h), math.sin(h), 0.0)
    right = (math.sin(h), -math.cos(h), 0.0)  # heading - 90 degrees
    down = (0.0, 0.0, -1.0)
    rotation = np.array([right, down, forward], dtype=np.float32)  # rows: camera axes in world
    return rays.directions[:count] @ rotation


def _radiance(
    scene: JunctionScene,
    camera: Camera,
    position_m: tuple[float, float, float],
    camera_heading_deg: float,
    settings: RenderConfig,
) -> np.ndarray:
    """Linear radiance image of the junction, before the camera response (no noise).

    Returns
    -------
    ndarray, shape (H, W), float32
        Radiance in lamp units (a white wall at the lamp reference distance, head-on, is
        ``settings.lamp_power``); the occluded rows are the robot body.
    """
    validate_scene(scene)
    validate_camera(camera)
    origin = np.asarray(position_m, dtype=np.float64)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise ValueError(f"position_m must be three finite numbers, got {position_m!r}")
    shapes = scene_solids(scene)
    if not any(contains(shape, origin) for shape in shapes):
        raise ValueError(f"position_m {tuple(position_m)} is outside the junction's pipes")
    rays = camera_rays(camera)
    look = scene_look(scene, settings.texture_scale, settings.texture_contrast, settings.wall_photos)
    # Only the rows above the robot body are cast (rays are row-major).
    body_top = body_top_row(camera)
    seen = body_top * camera.width
    directions = _world_directions(rays, camera_heading_deg, seen)
    t, which, kind = exit_union(shapes, origin, directions)
    points = origin.astype(np.float32)[None, :] + t[:, None] * directions

    n_pipes = len(scene.pipes)
    albedo = np.zeros(t.shape, dtype=np.float32)
    cosine = np.zeros(t.shape, dtype=np.float32)
    focal = 0.5 * (camera.fx + camera.fy)
    widest = look.sources[int(np.argmax([p.diameter_m for p in scene.pipes]))][0]
    # A pipe's start cap lies inside the core or chamber, so a ray can only leave through it at
    # the rim, where the two touch: shade it as the core (fitting) or the floor (manhole).
    start_cap = (which < n_pipes) & (kind == LOW_CAP)
    which = np.where(start_cap, len(shapes) - 1, which)
    kind = np.where(start_cap & (scene.chamber == "manhole"), LOW_CAP, np.where(start_cap, WALL, kind))
    pixel_m = t / np.float32(focal)  # footprint of a pixel at normal incidence (m)
    for index, shape in enumerate(shapes):
        mine = which == index
        if isinstance(shape, Sphere):
            core = np.flatnonzero(mine)
            if core.size:
                hits = Hits(points[core], directions[core], pixel_m[core])
                albedo[core], cosine[core] = shade_core(shape, hits, look, widest, scene, settings)
            continue
        wall = np.flatnonzero(mine & (kind == WALL))
        if wall.size:
            hits = Hits(points[wall], directions[wall], pixel_m[wall])
            if index < n_pipes:
                albedo[wall], cosine[wall] = shade_pipe_wall(shape, index, hits, look, scene, settings)
            else:
                albedo[wall], cosine[wall] = shade_chamber_wall(shape, hits, look)
        floor = np.flatnonzero(mine & (kind == LOW_CAP))
        if floor.size:
            # Only the chamber's floor is a closed cap (pipes start inside the core or chamber).
            cosine[floor] = np.abs(directions[floor, 2])
            footprint = pixel_m[floor] / np.maximum(cosine[floor], 0.05)
            albedo[floor] = 0.7 * textures.sample(
                look.chamber_floor, points[floor, 0], points[floor, 1], footprint
            )
        # HIGH_CAP: an open far end of a pipe or the chamber's open shaft: no surface, no light.

    distance = np.maximum(t, np.float32(0.2 * settings.lamp_reference_m))
    falloff = (np.float32(settings.lamp_reference_m) / distance) ** np.float32(settings.falloff_exponent)
    beam = rays.cos_axis[:seen] ** np.float32(settings.lamp_beam_exponent)
    irradiance = np.float32(settings.lamp_power) * (beam * cosine * falloff + np.float32(settings.ambient))
    image = np.empty((camera.height, camera.width), dtype=np.float32)
    image.reshape(-1)[:seen] = albedo * irradiance
    if body_top < camera.height:
        # The robot body: dark, matt, barely lit, a little brighter towards its top edge.
        rows = np.linspace(1.0, 0.6, camera.height - body_top, dtype=np.float32)[:, None]
        image[body_top:, :] = np.float32(settings.body_level) * rows
    return image


def render_view(
    scene: JunctionScene,
    camera: Camera,
    position_m: tuple[float, float, float],
    camera_heading_deg: float,
    settings: RenderConfig,
    rng: np.random.Generator,
    exposure: float = 1.0,
) -> np.ndarray:
    """Render one image of a junction.

    Parameters
    ----------
    scene
        The junction.
    camera
        Intrinsics, distortion and the occluded bottom fraction.
    position_m
        Optical centre (m), junction frame: junction centre at the origin, z up, pipe axes at
        z = 0. Must lie inside the pipes or chamber.
    camera_heading_deg
        Heading of the (horizontal) optical axis, degrees, world frame, counter-clockwise.
    settings
        The ``render`` configuration.
    rng
        Source of sensor noise (drawn only when noise is on).
    exposure
        Extra gain for this image, on top of ``settings.exposure`` and the auto-exposure (which
        meters this image alone).

    Returns
    -------
    ndarray, shape (camera.height, camera.width), uint8
        The greyscale image as the camera delivers it.

    Raises
    ------
    ValueError
        On a bad scene (naming the field, e.g. ``scene.pipes[0].diameter_m``), bad settings,
        bad camera, or a position outside the junction.
    """
    validate_settings(settings)
    signal = optics(_radiance(scene, camera, position_m, camera_heading_deg, settings), camera, settings)
    return sensor_image(signal, settings, exposure * auto_gain([signal], camera, settings), rng)


def burst_positions(
    robot_xy_m: tuple[float, float],
    body_heading_deg: float,
    pans_deg: Sequence[float],
    axis_offset_m: float,
    camera_height_m: float,
) -> list[tuple[tuple[float, float, float], float]]:
    """Optical centre and camera heading of every image of a burst.

    Returns
    -------
    list of ((x, y, z), heading_deg)
        Image i's optical centre is ``robot_xy + axis_offset * dir(body + pan_i)`` at
        ``camera_height_m``; its heading ``body + pan_i`` (degrees, world frame).
    """
    poses = []
    for pan in pans_deg:
        heading = body_heading_deg + float(pan)
        h = math.radians(heading)
        x = robot_xy_m[0] + axis_offset_m * math.cos(h)
        y = robot_xy_m[1] + axis_offset_m * math.sin(h)
        poses.append(((x, y, camera_height_m), heading))
    return poses


def render_burst(
    scene: JunctionScene,
    camera: Camera,
    robot_xy_m: tuple[float, float],
    body_heading_deg: float,
    pans_deg: Sequence[float],
    axis_offset_m: float,
    settings: RenderConfig,
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """Render a visit's burst: one image per camera pan.

    Auto-exposure meters the whole burst once (as a camera that holds its exposure through
    the turn), then jitters it per visit and, less, per image (``exposure_jitter_*``).

    Parameters
    ----------
    scene
        The junction.
    camera
        The junction camera.
    robot_xy_m
        Position of the camera's turning axis (m), junction frame.
    body_heading_deg
        Robot body heading (degrees, world frame).
    pans_deg
        Camera pan of each image relative to the body (degrees, + = counter-clockwise).
    axis_offset_m
        Distance of the optical centre in front of the turning axis (m).
    settings
        The ``render`` configuration; the optical centre is at ``settings.camera_height_m``.
    rng
        Source of the visit's exposure jitter, each image's exposure jitter and sensor noise.

    Returns
    -------
    list of ndarray, each (camera.height, camera.width) uint8
        The images in pan order.

    Raises
    ------
    ValueError
        As :func:`render_view`, for any image's pose or the scene or settings.
    """
    validate_settings(settings)
    poses = burst_positions(robot_xy_m, body_heading_deg, pans_deg, axis_offset_m, settings.camera_height_m)
    signals = [
        optics(_radiance(scene, camera, position, heading, settings), camera, settings)
        for position, heading in poses
    ]
    visit_gain = auto_gain(signals, camera, settings)
    visit_gain *= math.exp(settings.exposure_jitter_visit * float(rng.standard_normal()))
    images = []
    for signal in signals:
        gain = visit_gain * math.exp(settings.exposure_jitter_image * float(rng.standard_normal()))
        images.append(sensor_image(signal, settings, gain, rng))
    return images


def straight_pipe_view(
    camera: Camera,
    settings: RenderConfig,
    rng: np.random.Generator,
    diameter_m: float = 0.3,
    length_m: float = 40.0,
    material: str = "concrete",
    texture_seed: int = 0,
    sediment: float = 0.05,
    joint_spacing_m: float = 1.0,
    offset_m: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Look down a straight pipe from near its axis, as a CCTV survey camera does.

    Parameters
    ----------
    camera
        The camera.
    settings
        The ``render`` configuration (its ``camera_height_m`` is not used here).
    rng
        Source of sensor noise.
    diameter_m, length_m
        The pipe (m); the camera stands at its closed start and looks along it.
    material, texture_seed, sediment, joint_spacing_m
        As in :class:`JunctionScene`.
    offset_m
        Camera offset from the axis (m): sideways (positive to the left) and up.

    Returns
    -------
    ndarray, shape (camera.height, camera.width), uint8
    """
    scene = JunctionScene(
        pipes=(PipeEnd(0.0, diameter_m, length_m),),
        chamber="fitting",
        chamber_radius_m=0.0,
        material=material,
        texture_seed=texture_seed,
        sediment=sediment,
        joint_spacing_m=joint_spacing_m,
    )
    return render_view(scene, camera, (0.0, offset_m[0], offset_m[1]), 0.0, settings, rng)
