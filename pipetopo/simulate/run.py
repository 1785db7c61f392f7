"""The simulated robot: it drives a route through a layout, stops, turns its camera, logs.

:func:`simulate` is pure: it plans the route, draws every error, builds the timeline and the
logs, and returns a :class:`SimulatedMission` whose images are rendered on request
(:meth:`SimulatedMission.images`), so a mission of thousands of visits costs little memory.
:mod:`pipetopo.simulate.write` writes it out.

The robot at each visit: it stops up to ``errors.off_centre_m`` from the junction centre, its
body turned by a heading error from the pipe it came by; the camera turns about a vertical axis
``capture.axis_offset_m`` behind its optical centre through ``capture.images`` steps of
``capture.yaw_step_deg`` each with its own error; then the body turns in place to the pipe it
leaves by and drives along it. Images are rendered from the camera's actual pose, so an
off-centre stop shows true parallax.

Frames: the layout's ("world") frame for the truth of the scene; the mission frame for what
pipetopo estimates: origin at the entry node's centre, x along the robot's true heading at the
mission start (where the IMU reads 0). Randomness: one seeded stream per purpose (route, poses,
pans, IMU, odometry, ranges, each visit's rendering), so the same layout, configuration and
seed give the same mission, byte for byte.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from pipetopo.config import Config, SimulateConfig
from pipetopo.config.typed import check_bounds_of
from pipetopo.errors import ConfigError, LayoutError
from pipetopo.layout import Layout
from pipetopo.mission.model import Camera, CaptureSettings
from pipetopo.simulate import sensors
from pipetopo.simulate.layouts import exit_pattern
from pipetopo.simulate.photos import wall_details
from pipetopo.simulate.readback import check_readable
from pipetopo.simulate.render import JunctionScene, PipeEnd, validate_scene, validate_settings
from pipetopo.simulate.route import plan_route
from pipetopo.simulate.simulated import (
    STREAM_IMU,
    STREAM_ODOMETRY,
    STREAM_PAN,
    STREAM_RANGE,
    STREAM_ROUTE,
    NodeLook,
    Renderer,
    SimulatedMission,
    SimVisit,
    stream_rng,
)
from pipetopo.simulate.timeline import drive_route, footprints, range_log, stop_poses

__all__ = [
    "NodeLook",
    "Renderer",
    "SimVisit",
    "SimulatedMission",
    "check_settings",
    "junction_scene",
    "node_looks",
    "simulate",
]


def _node_hash(seed: int, node_id: str) -> int:
    digest = hashlib.sha256(f"pipetopo-sim:{seed}:{node_id}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def check_settings(settings: SimulateConfig) -> None:
    """Reject simulator settings that cannot be simulated, naming the key.

    The configuration's own bounds (pipetopo/config/simulate.py: positive sizes, rates, times; hfov_deg
    below 180; occluded_bottom as a mission.yaml may say) are checked as the loader checks them, for a
    section made without it; what follows is only what those bounds cannot say.

    Raises
    ------
    ConfigError
    """
    check_bounds_of(settings, "simulate.")
    errors = settings.errors
    for name in (
        "off_centre_m",
        "arrival_heading_deg",
        "pan_step_deg",
        "pan_log_deg",
        "imu_bias_deg_s",
        "imu_random_walk_deg_sqrt_s",
        "imu_noise_deg",
        "odometry_scale",
        "odometry_noise_m_sqrt_m",
        "range_noise_m",
    ):
        if not getattr(errors, name) >= 0:
            raise ConfigError(f"'simulate.errors.{name}' must be >= 0, got {getattr(errors, name)}")
    if (errors.drop_frame_every or errors.repeat_frame_every) and settings.capture.images < 3:
        raise ConfigError(
            "'simulate.errors.drop_frame_every' and 'repeat_frame_every' need 'simulate.capture.images' >= 3"
        )
    if settings.capture.yaw_step_deg == 0 or abs(settings.capture.yaw_step_deg) > 360:
        raise ConfigError("'simulate.capture.yaw_step_deg' must be non-zero and within ±360")
    if not settings.scene.materials:
        raise ConfigError("'simulate.scene.materials' must name at least one material")
    if not settings.scene.joint_spacing_m or any(j < 0 for j in settings.scene.joint_spacing_m):
        raise ConfigError("'simulate.scene.joint_spacing_m' must be a non-empty list of spacings >= 0")
    if not 0.0 <= settings.scene.sediment_max < 0.5:
        raise ConfigError("'simulate.scene.sediment_max' must be in [0, 0.5)")
    if not 0.0 <= settings.scene.lookalike_fraction <= 1.0:
        raise ConfigError("'simulate.scene.lookalike_fraction' must be in [0, 1]")
    if not 0.0 < settings.route.unexplored_bias <= 1.0:
        raise ConfigError("'simulate.route.unexplored_bias' must be in (0, 1]")


def node_looks(layout: Layout, settings: SimulateConfig, seed: int) -> dict[str, NodeLook]:
    """Each node's material, texture seed, chamber, sediment and joints, from the seed and its id.

    Nodes that share an exit pattern (up to rotation) with an earlier node copy its material,
    sediment and joints with probability ``scene.lookalike_fraction``: only their texture seed
    differs, so only their look tells them apart.
    """
    scene = settings.scene
    looks: dict[str, NodeLook] = {}
    first_of_pattern: dict[tuple[Any, ...], str] = {}
    for node in layout.nodes:
        rng = np.random.default_rng(_node_hash(seed, node.id))
        degree = layout.degree(node.id)
        many = scene.manhole_min_exits > 0 and degree >= scene.manhole_min_exits
        manhole = node.kind == "manhole" or many
        chamber = "manhole" if manhole else "fitting"
        texture_seed = int(rng.integers(0, 2**31 - 1))
        material = str(scene.materials[int(rng.integers(len(scene.materials)))])
        sediment = float(rng.uniform(0.0, scene.sediment_max))
        joints = float(scene.joint_spacing_m[int(rng.integers(len(scene.joint_spacing_m)))])
        copy_draw = float(rng.random())
        pattern = (
            exit_pattern(layout, node.id),
            chamber,
            tuple(sorted(round(e.pipe.diameter_m, 4) for e in layout.exits(node.id))),
        )
        original = first_of_pattern.get(pattern)
        lookalike_of = None
        if original is None:
            first_of_pattern[pattern] = node.id
        elif copy_draw < scene.lookalike_fraction:
            source = looks[original]
            material, sediment, joints = source.material, source.sediment, source.joint_spacing_m
            lookalike_of = original
        looks[node.id] = NodeLook(material, texture_seed, chamber, sediment, joints, lookalike_of)
    return looks


def junction_scene(layout: Layout, node_id: str, look: NodeLook, chamber_radius_m: float) -> JunctionScene:
    """The renderer's scene of one node: its pipes (world headings, diameters, lengths) and look."""
    pipes = tuple(PipeEnd(e.heading_deg, e.pipe.diameter_m, e.pipe.length_m) for e in layout.exits(node_id))
    widest = max(p.diameter_m for p in pipes)
    return JunctionScene(
        pipes=pipes,
        chamber=look.chamber,
        chamber_radius_m=max(chamber_radius_m, 0.5 * widest),
        material=look.material,
        texture_seed=look.texture_seed,
        sediment=look.sediment,
        joint_spacing_m=look.joint_spacing_m,
    )


def simulate(
    layout: Layout, config: Config, seed: int = 0, renderer: Renderer | None = None, start: str | None = None
) -> SimulatedMission:
    """Simulate a mission over ``layout``.

    Parameters
    ----------
    layout
        The network (connected; every node of 1 to 8 exits, as the renderer draws).
    config
        The whole configuration: its ``simulate`` and ``render`` sections are used.
    seed
        Seed of every random choice.
    renderer
        Replaces :func:`pipetopo.simulate.render.render_burst` (same signature), e.g. a fast
        stand-in for tests.
    start
        Start node; default the layout's entry.

    Returns
    -------
    SimulatedMission

    Raises
    ------
    LayoutError
        If a node cannot be reached or cannot be rendered (naming it).
    ConfigError
        If a simulator or render setting is out of range (the mission reader's bounds included:
        :func:`pipetopo.simulate.readback.check_readable`), or render.wall_photos names no
        readable photos.
    """
    settings = config.simulate
    check_settings(settings)
    check_readable(settings, config.mission)  # never a mission pipetopo refuses, nor one it cannot map
    try:
        validate_settings(config.render)
        if config.render.wall_photos:
            wall_details(config.render.wall_photos)  # read once here, so a bad folder stops no render
    except ValueError as err:
        raise ConfigError(str(err)) from err
    looks = node_looks(layout, settings, seed)
    scenes = {}
    for node in layout.nodes:
        scene = junction_scene(layout, node.id, looks[node.id], settings.scene.chamber_radius_m)
        try:
            validate_scene(scene)
        except ValueError as err:
            raise LayoutError(f"node {node.id} cannot be simulated: {err}") from err
        scenes[node.id] = scene
    route = plan_route(
        layout, settings.route.rule, stream_rng(seed, STREAM_ROUTE), settings.route.unexplored_bias, start
    )
    camera = Camera.from_hfov(
        settings.camera.width,
        settings.camera.height,
        settings.camera.hfov_deg,
        tuple(settings.camera.distortion),
        settings.camera.occluded_bottom,
    )
    capture = CaptureSettings(settings.capture.yaw_step_deg, settings.capture.axis_offset_m)
    offsets, heading_errors = stop_poses(route, scenes, settings, seed)
    timeline = drive_route(
        layout, route, scenes, settings, offsets, heading_errors, stream_rng(seed, STREAM_PAN), seed
    )
    errors, end_t, visits = settings.errors, timeline.end_t, timeline.visits

    # The logs, each from the true motion with its own errors.
    key_t = np.array([k[0] for k in timeline.yaw_keys])
    key_yaw = np.array([k[1] for k in timeline.yaw_keys])
    imu_t = sensors.sample_times(end_t, settings.logs.imu_rate_hz)
    yaw_logged = sensors.imu_heading(imu_t, key_t, key_yaw, errors, stream_rng(seed, STREAM_IMU))
    imu_columns = sensors.imu_columns(imu_t, yaw_logged, settings.logs.imu)
    odometry_t = sensors.sample_times(end_t, settings.logs.odometry_rate_hz)
    distance_t = np.array([k[0] for k in timeline.distance_keys])
    distance_m = np.array([k[1] for k in timeline.distance_keys])
    odometry_m = sensors.odometry_distance(
        odometry_t, distance_t, distance_m, errors, stream_rng(seed, STREAM_ODOMETRY)
    )
    range_t, ranges = range_log(
        timeline.phases,
        footprints(layout, scenes),
        key_t,
        key_yaw,
        end_t,
        settings,
        stream_rng(seed, STREAM_RANGE),
    )

    entry = layout.node(route.steps[0].node)
    return SimulatedMission(
        name=f"sim-{layout.name}-s{seed}",
        robot=settings.robot,
        seed=int(seed),
        layout=layout,
        route=route,
        camera=camera,
        capture=capture,
        visits=tuple(visits),
        looks=looks,
        mission_heading_deg=float(visits[0].body_heading_deg),
        origin_m=(entry.x, entry.y),
        imu=tuple(imu_columns.items()),
        odometry_t_s=odometry_t,
        odometry_m=odometry_m,
        range_t_s=range_t,
        range_m=ranges,
        settings=settings,
        render_settings=config.render,
        renderer=renderer,
    )
