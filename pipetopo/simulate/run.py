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
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipetopo.config import Config, RenderConfig, SimulateConfig
from pipetopo.errors import ConfigError, LayoutError
from pipetopo.layout import Layout, wrap_deg
from pipetopo.mission.model import Camera, CaptureSettings
from pipetopo.simulate import sensors
from pipetopo.simulate.layouts import exit_pattern
from pipetopo.simulate.photos import wall_details
from pipetopo.simulate.render import JunctionScene, PipeEnd, validate_scene, validate_settings
from pipetopo.simulate.route import Route, plan_route

# Independent random streams, one per purpose (SeedSequence spawn keys).
STREAM_ROUTE, STREAM_POSE, STREAM_PAN, STREAM_IMU, STREAM_ODOMETRY, STREAM_RANGE, STREAM_RENDER = range(7)
# Broken capture patterns (errors.drop_frame_every, repeat_frame_every), one stream per visit.
STREAM_BURST_FAULT = 7
# The optical centre keeps at least this far inside the junction's core (m).
INSIDE_MARGIN_M = 0.005

Renderer = Callable[..., list[np.ndarray]]


def _rng(seed: int, stream: int, *more: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), stream, *more]))


def _signed_deg(angle: float) -> float:
    """An angle in degrees mapped to (-180, 180]."""
    wrapped = wrap_deg(angle)
    return wrapped - 360.0 if wrapped > 180.0 else wrapped


def _node_hash(seed: int, node_id: str) -> int:
    digest = hashlib.sha256(f"pipetopo-sim:{seed}:{node_id}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


@dataclass(frozen=True)
class SimVisit:
    """One simulated stop: where the robot really was and what it logged.

    Attributes
    ----------
    name
        Visit folder name (``0000`` ...).
    index
        Position in the mission, from 0.
    node, arrive_via, leave_via
        The layout node and the pipes it came and leaves by (None at the ends).
    frame_times_s
        Capture time of each image written (s, mission clock), shape (images,), less a dropped
        frame (``errors.drop_frame_every``).
    pans_deg
        True camera pan of each image written relative to the body (deg, + = counter-clockwise).
    pans_logged_deg
        The pans as logged (with encoder error), or None when pans are not logged.
    body_heading_deg
        True body heading during the capture (deg, world frame, unwrapped along the mission).
    offset_m
        Turning axis position relative to the node centre (m, world frame axes).
    distance_m
        True path length driven since the previous visit (m; 0 for the first).
    scene
        The junction as the renderer draws it (pipes in world-frame headings).
    """

    name: str
    index: int
    node: str
    arrive_via: str | None
    leave_via: str | None
    frame_times_s: tuple[float, ...]
    pans_deg: tuple[float, ...]
    pans_logged_deg: tuple[float, ...] | None
    body_heading_deg: float
    offset_m: tuple[float, float]
    distance_m: float
    scene: JunctionScene

    @property
    def start_time_s(self) -> float:
        return self.frame_times_s[0]


@dataclass(frozen=True)
class NodeLook:
    """How one node of the layout looks (recorded in truth.yaml).

    Attributes
    ----------
    material, texture_seed, chamber, sediment, joint_spacing_m
        As in :class:`~pipetopo.simulate.render.JunctionScene`.
    lookalike_of
        The earlier node of the same exit pattern whose material, sediment and joints this
        one copies (only the texture differs), or None.
    """

    material: str
    texture_seed: int
    chamber: str
    sediment: float
    joint_spacing_m: float
    lookalike_of: str | None


@dataclass(frozen=True)
class SimulatedMission:
    """A whole simulated mission, images rendered on request.

    Attributes
    ----------
    name, robot
        For mission.yaml.
    seed
        The seed it was made with.
    layout, route
        The network and the route driven.
    camera, capture
        The junction camera and its turning (as written to mission.yaml).
    visits
        Every stop, in order.
    looks
        Per node id, how it looks.
    mission_heading_deg, origin_m
        The mission frame in the world frame: heading of its x axis (deg) and its origin (m).
    imu
        imu.csv's columns (name, values), in order.
    odometry_t_s, odometry_m
        odometry.csv (s; m), shape (n,) each.
    range_t_s, range_m
        range.csv: times (s), shape (n,), and front, left, right ranges (m, NaN = no
        return), shape (n, 3).
    settings
        The ``simulate`` configuration.
    render_settings
        The ``render`` configuration.
    """

    name: str
    robot: str
    seed: int
    layout: Layout
    route: Route
    camera: Camera
    capture: CaptureSettings
    visits: tuple[SimVisit, ...]
    looks: dict[str, NodeLook]
    mission_heading_deg: float
    origin_m: tuple[float, float]
    imu: tuple[tuple[str, np.ndarray], ...]
    odometry_t_s: np.ndarray
    odometry_m: np.ndarray
    range_t_s: np.ndarray
    range_m: np.ndarray
    settings: SimulateConfig
    render_settings: RenderConfig
    renderer: Renderer | None = field(default=None, repr=False, compare=False)

    def images(self, visit: SimVisit) -> list[np.ndarray]:
        """Render one visit's burst from the camera's actual poses.

        Returns
        -------
        list of ndarray, each (camera.height, camera.width) uint8
            In capture order. The same visit always gives the same images.
        """
        renderer = self.renderer
        if renderer is None:
            from pipetopo.simulate.render import render_burst

            renderer = render_burst
        return renderer(
            visit.scene, self.camera, visit.offset_m, visit.body_heading_deg,
            visit.pans_deg, self.capture.axis_offset_m, self.render_settings,
            _rng(self.seed, STREAM_RENDER, visit.index),
        )

    def to_mission_heading(self, world_deg: float) -> float:
        """A world-frame heading in the mission frame (deg, [0, 360))."""
        return wrap_deg(world_deg - self.mission_heading_deg)

    def to_mission_xy(self, world_xy: tuple[float, float]) -> tuple[float, float]:
        """A world-frame position (m) in the mission frame (m)."""
        return self._rotate((world_xy[0] - self.origin_m[0], world_xy[1] - self.origin_m[1]))

    def truth(self, layout_file: str = "layout.yaml") -> dict[str, Any]:
        """truth.yaml's content (contract section 3 plus per-visit truth).

        Extra keys beyond ``format``, ``layout``, ``visits``: ``seed``, ``mission_frame``
        (the mission frame in the layout's), ``visit_truth`` (per visit, mission frame:
        true exits and the pipes they lead into, the entry pipe's heading, body heading,
        position of the turning axis and of the node, off-centre offset, pans, distance
        driven since the previous visit) and ``nodes`` (each node's look).
        """
        entries = []
        start_heading = self.visits[0].body_heading_deg
        for visit in self.visits:
            node = self.layout.node(visit.node)
            exits = sorted(
                (self.to_mission_heading(e.heading_deg), e.pipe.id, e.to) for e in self.layout.exits(node.id)
            )
            offset = self._rotate(visit.offset_m)
            axis = self.to_mission_xy((node.x + visit.offset_m[0], node.y + visit.offset_m[1]))
            entry = None
            if visit.arrive_via is not None:
                entry = self.to_mission_heading(self.layout.pipe(visit.arrive_via).heading_at(node.id))
            entries.append({
                "visit": visit.name,
                "node": visit.node,
                "arrive_via": visit.arrive_via,
                "leave_via": visit.leave_via,
                "start_time_s": _r(visit.start_time_s),
                "body_heading_deg": _r(wrap_deg(visit.body_heading_deg - self.mission_heading_deg)),
                "body_heading_unwrapped_deg": _r(visit.body_heading_deg - start_heading),
                "entry_heading_deg": None if entry is None else _r(entry),
                "exits_deg": [_r(h) for h, _, _ in exits],
                "exit_pipes": [p for _, p, _ in exits],
                "exit_nodes": [n for _, _, n in exits],
                "position_m": [_r(axis[0]), _r(axis[1])],
                "node_position_m": [_r(v) for v in self.to_mission_xy((node.x, node.y))],
                "offset_m": [_r(offset[0]), _r(offset[1])],
                "pans_deg": [_r(p) for p in visit.pans_deg],
                "distance_m": _r(visit.distance_m),
            })
        return {
            "format": "pipetopo.truth/1",
            "layout": layout_file,
            "visits": [v.node for v in self.visits],
            "seed": self.seed,
            "route_rule": self.route.rule,
            "mission_frame": {
                "origin_node": self.visits[0].node,
                "origin_m": [_r(self.origin_m[0]), _r(self.origin_m[1])],
                "heading_deg": _r(self.mission_heading_deg),
            },
            "visit_truth": entries,
            "nodes": {
                node_id: {
                    "material": look.material, "texture_seed": look.texture_seed,
                    "chamber": look.chamber, "sediment": _r(look.sediment),
                    "joint_spacing_m": look.joint_spacing_m, "lookalike_of": look.lookalike_of,
                }
                for node_id, look in self.looks.items()
            },
        }

    def _rotate(self, vector: tuple[float, float]) -> tuple[float, float]:
        """A world-frame vector in the mission frame's axes."""
        angle = math.radians(self.mission_heading_deg)
        c, s = math.cos(angle), math.sin(angle)
        return (c * vector[0] + s * vector[1], -s * vector[0] + c * vector[1])


def _r(value: float) -> float:
    """Rounded for the truth file: 1e-6 of a unit is far below any error we measure."""
    rounded = round(float(value), 6)
    return 0.0 if rounded == 0.0 else rounded


def check_settings(settings: SimulateConfig) -> None:
    """Reject simulator settings that cannot be simulated, naming the key.

    Raises
    ------
    ConfigError
    """
    positive = {
        "camera.width": settings.camera.width, "camera.height": settings.camera.height,
        "capture.images": settings.capture.images, "capture.image_time_s": settings.capture.image_time_s,
        "capture.settle_time_s": settings.capture.settle_time_s,
        "motion.drive_speed_m_s": settings.motion.drive_speed_m_s,
        "motion.turn_rate_deg_s": settings.motion.turn_rate_deg_s,
        "logs.imu_rate_hz": settings.logs.imu_rate_hz,
        "logs.odometry_rate_hz": settings.logs.odometry_rate_hz,
        "logs.range_rate_hz": settings.logs.range_rate_hz, "logs.range_max_m": settings.logs.range_max_m,
        "scene.chamber_radius_m": settings.scene.chamber_radius_m,
    }
    for key, value in positive.items():
        if not value > 0:
            raise ConfigError(f"'simulate.{key}' must be positive, got {value}")
    errors = settings.errors
    for name in ("off_centre_m", "arrival_heading_deg", "pan_step_deg", "pan_log_deg", "imu_bias_deg_s",
                 "imu_random_walk_deg_sqrt_s", "imu_noise_deg", "odometry_scale", "odometry_noise_m_sqrt_m",
                 "range_noise_m"):
        if not getattr(errors, name) >= 0:
            raise ConfigError(f"'simulate.errors.{name}' must be >= 0, got {getattr(errors, name)}")
    if (errors.drop_frame_every or errors.repeat_frame_every) and settings.capture.images < 3:
        raise ConfigError("'simulate.errors.drop_frame_every' and 'repeat_frame_every' need "
                          "'simulate.capture.images' >= 3")
    if settings.capture.yaw_step_deg == 0 or abs(settings.capture.yaw_step_deg) > 360:
        raise ConfigError("'simulate.capture.yaw_step_deg' must be non-zero and within ±360")
    if settings.capture.axis_offset_m < 0:
        raise ConfigError("'simulate.capture.axis_offset_m' must be >= 0")
    if not 0.0 < settings.camera.hfov_deg < 180.0:
        raise ConfigError("'simulate.camera.hfov_deg' must be in (0, 180)")
    if not 0.0 <= settings.camera.occluded_bottom < 1.0:
        raise ConfigError("'simulate.camera.occluded_bottom' must be in [0, 1)")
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
    if not 1 <= settings.output.jpeg_quality <= 100:
        raise ConfigError("'simulate.output.jpeg_quality' must be in 1..100")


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
        pattern = (exit_pattern(layout, node.id), chamber,
                   tuple(sorted(round(e.pipe.diameter_m, 4) for e in layout.exits(node.id))))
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
        pipes=pipes, chamber=look.chamber, chamber_radius_m=max(chamber_radius_m, 0.5 * widest),
        material=look.material, texture_seed=look.texture_seed, sediment=look.sediment,
        joint_spacing_m=look.joint_spacing_m,
    )


def _core_radius(scene: JunctionScene) -> float:
    widest = 0.5 * max(p.diameter_m for p in scene.pipes)
    return scene.chamber_radius_m if scene.chamber == "manhole" else widest


def _footprints(layout: Layout, scenes: dict[str, JunctionScene]) -> dict[str, sensors.Footprint]:
    cores = {node_id: _core_radius(scene) for node_id, scene in scenes.items()}
    result = {}
    for node_id in scenes:
        exits = layout.exits(node_id)
        result[node_id] = sensors.Footprint(
            core_radius_m=cores[node_id],
            headings_deg=np.array([e.heading_deg for e in exits]),
            radii_m=np.array([0.5 * e.pipe.diameter_m for e in exits]),
            lengths_m=np.array([e.pipe.length_m for e in exits]),
            beyond_m=np.array([cores.get(e.to, 0.5 * e.pipe.diameter_m) for e in exits]),
        )
    return result


@dataclass(frozen=True)
class _Phase:
    """A stretch of the timeline spent in one junction's frame (for the range sensors)."""

    t0: float
    t1: float
    node: str
    start_xy: tuple[float, float]
    end_xy: tuple[float, float]
    heading_deg: float | None  # fixed ray heading while driving; None = the body's true yaw


def _stop_poses(route: Route, scenes: dict[str, JunctionScene], settings: SimulateConfig,
                seed: int) -> tuple[list[tuple[float, float]], np.ndarray]:
    """Where each stop really is (offset from the node centre, m, world axes) and the body's
    heading error there (deg), shape (visits,)."""
    errors = settings.errors
    rng = _rng(seed, STREAM_POSE)
    heading_errors = errors.arrival_heading_deg * rng.standard_normal(len(route.steps))
    offsets = []
    for step in route.steps:
        # The optical centre, ahead of the turning axis, must stay inside the junction.
        room = _core_radius(scenes[step.node]) - settings.capture.axis_offset_m - INSIDE_MARGIN_M
        radius = max(min(errors.off_centre_m, room), 0.0) * math.sqrt(float(rng.random()))
        angle = 2.0 * math.pi * float(rng.random())
        offsets.append((radius * math.cos(angle), radius * math.sin(angle)))
    return offsets, heading_errors


def _burst_faults(index: int, images: int, settings: SimulateConfig,
                  seed: int) -> tuple[int | None, int | None]:
    """Which image visit ``index`` drops and at which image its servo stalls (None = no fault)."""
    errors = settings.errors
    rng = _rng(seed, STREAM_BURST_FAULT, index)
    drop = stall = None
    if errors.drop_frame_every and (index + 1) % errors.drop_frame_every == 0:
        drop = int(rng.integers(1, images))
    if errors.repeat_frame_every and (index + 1) % errors.repeat_frame_every == 0:
        stall = int(rng.integers(1, images))
    return drop, stall


@dataclass(frozen=True)
class _Timeline:
    """The robot's true motion: visits, heading and path-length key points, sensor phases."""

    visits: tuple[SimVisit, ...]
    yaw_keys: tuple[tuple[float, float], ...]  # (s, deg unwrapped, world frame)
    distance_keys: tuple[tuple[float, float], ...]  # (s, m cumulative)
    phases: tuple[_Phase, ...]
    end_t: float


def _timeline(layout: Layout, route: Route, scenes: dict[str, JunctionScene], settings: SimulateConfig,
              offsets: list[tuple[float, float]], heading_errors: np.ndarray,
              pan_rng: np.random.Generator, seed: int = 0) -> _Timeline:
    """Drive the route: stop, settle, take the burst, turn in place, drive the next pipe."""
    errors = settings.errors
    steps = route.steps
    count = len(steps)
    images = settings.capture.images
    step_deg = settings.capture.yaw_step_deg
    yaw_keys: list[tuple[float, float]] = []
    distance_keys: list[tuple[float, float]] = [(0.0, 0.0)]
    phases: list[_Phase] = []
    visits: list[SimVisit] = []
    width = max(4, len(str(count - 1)))
    t = 0.0
    yaw = route.start_heading_deg + float(heading_errors[0])
    travelled = 0.0
    driven = 0.0
    for k, step in enumerate(steps):
        node = layout.node(step.node)
        if k == 0:
            body = yaw
            yaw_keys.append((0.0, body))
            arrive_t = 0.0
        else:
            # Drive ended aligned with the pipe; the stop adds the arrival heading error.
            arrive_t = t
            body = yaw + float(heading_errors[k])
            yaw_keys.append((t + 0.5 * settings.capture.settle_time_s, body))
        capture_start = arrive_t + settings.capture.settle_time_s
        frame_times = tuple(capture_start + i * settings.capture.image_time_s for i in range(images))
        steps_true = step_deg + errors.pan_step_deg * pan_rng.standard_normal(images - 1)
        drop, stall = _burst_faults(k, images, settings, seed)
        if stall is not None:
            steps_true[stall - 1] = 0.0  # the view before is taken again; the rest a step short
        pans = np.concatenate([[0.0], np.cumsum(steps_true)])
        logged = None
        if settings.capture.log_pan:
            logged = tuple(float(p) for p in pans + errors.pan_log_deg * pan_rng.standard_normal(images))
        if drop is not None:
            # The frame is not written; the others keep their times and pans.
            frame_times = frame_times[:drop] + frame_times[drop + 1:]
            pans = np.delete(pans, drop)
            logged = None if logged is None else logged[:drop] + logged[drop + 1:]
        done = capture_start + images * settings.capture.image_time_s
        yaw_keys.append((done, body))
        visits.append(SimVisit(
            name=f"{k:0{width}d}", index=k, node=node.id, arrive_via=step.arrive_via,
            leave_via=step.leave_via,
            frame_times_s=frame_times, pans_deg=tuple(float(p) for p in pans), pans_logged_deg=logged,
            body_heading_deg=body, offset_m=offsets[k], distance_m=driven, scene=scenes[node.id],
        ))
        t = done
        if step.leave_via is None:
            phases.append(_Phase(arrive_t, t, node.id, offsets[k], offsets[k], None))
            break
        pipe = layout.pipe(step.leave_via)
        leave_heading = pipe.heading_at(node.id)
        turn = _signed_deg(leave_heading - body)
        turn_end = t + abs(turn) / settings.motion.turn_rate_deg_s
        yaw_keys.append((turn_end, body + turn))
        phases.append(_Phase(arrive_t, turn_end, node.id, offsets[k], offsets[k], None))
        target = pipe.other_end(node.id)
        arrive_heading = pipe.heading_at(target)
        u_a = (math.cos(math.radians(leave_heading)), math.sin(math.radians(leave_heading)))
        u_b = (math.cos(math.radians(arrive_heading)), math.sin(math.radians(arrive_heading)))
        off_a, off_b = offsets[k], offsets[k + 1]
        along_a = off_a[0] * u_a[0] + off_a[1] * u_a[1]
        along_b = off_b[0] * u_b[0] + off_b[1] * u_b[1]
        driven = max(pipe.length_m - along_a - along_b, 1e-3)
        drive_end = turn_end + driven / settings.motion.drive_speed_m_s
        yaw = body + turn + _signed_deg(arrive_heading + 180.0 - leave_heading)
        yaw_keys.append((drive_end, yaw))
        distance_keys.extend([(turn_end, travelled), (drive_end, travelled + driven)])
        travelled += driven
        middle = 0.5 * (turn_end + drive_end)
        half = 0.5 * driven
        # First half seen in the departure junction's frame, second half in the arrival's.
        phases.append(_Phase(turn_end, middle, node.id, off_a,
                             (off_a[0] + half * u_a[0], off_a[1] + half * u_a[1]), leave_heading))
        phases.append(_Phase(middle, drive_end, target,
                             (off_b[0] + half * u_b[0], off_b[1] + half * u_b[1]), off_b,
                             wrap_deg(arrive_heading + 180.0)))
        t = drive_end
    end_t = t
    distance_keys.append((end_t, travelled))
    return _Timeline(tuple(visits), tuple(yaw_keys), tuple(distance_keys), tuple(phases), end_t)


def simulate(layout: Layout, config: Config, seed: int = 0, renderer: Renderer | None = None,
             start: str | None = None) -> SimulatedMission:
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
        If a simulator or render setting is out of range, or render.wall_photos names no
        readable photos.
    """
    settings = config.simulate
    check_settings(settings)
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
    route = plan_route(layout, settings.route.rule, _rng(seed, STREAM_ROUTE), settings.route.unexplored_bias,
                       start)
    camera = Camera.from_hfov(settings.camera.width, settings.camera.height, settings.camera.hfov_deg,
                              tuple(settings.camera.distortion), settings.camera.occluded_bottom)
    capture = CaptureSettings(settings.capture.yaw_step_deg, settings.capture.axis_offset_m)
    offsets, heading_errors = _stop_poses(route, scenes, settings, seed)
    timeline = _timeline(layout, route, scenes, settings, offsets, heading_errors, _rng(seed, STREAM_PAN),
                         seed)
    errors, end_t, visits = settings.errors, timeline.end_t, timeline.visits

    # The logs, each from the true motion with its own errors.
    key_t = np.array([k[0] for k in timeline.yaw_keys])
    key_yaw = np.array([k[1] for k in timeline.yaw_keys])
    imu_t = sensors.sample_times(end_t, settings.logs.imu_rate_hz)
    yaw_logged = sensors.imu_heading(imu_t, key_t, key_yaw, errors, _rng(seed, STREAM_IMU))
    imu_columns = sensors.imu_columns(imu_t, yaw_logged, settings.logs.imu)
    odometry_t = sensors.sample_times(end_t, settings.logs.odometry_rate_hz)
    distance_t = np.array([k[0] for k in timeline.distance_keys])
    distance_m = np.array([k[1] for k in timeline.distance_keys])
    odometry_m = sensors.odometry_distance(odometry_t, distance_t, distance_m, errors,
                                           _rng(seed, STREAM_ODOMETRY))
    range_t, ranges = _ranges(timeline.phases, _footprints(layout, scenes), key_t, key_yaw, end_t, settings,
                              _rng(seed, STREAM_RANGE))

    entry = layout.node(route.steps[0].node)
    return SimulatedMission(
        name=f"sim-{layout.name}-s{seed}", robot=settings.robot, seed=int(seed), layout=layout, route=route,
        camera=camera, capture=capture, visits=tuple(visits), looks=looks,
        mission_heading_deg=float(visits[0].body_heading_deg), origin_m=(entry.x, entry.y),
        imu=tuple(imu_columns.items()), odometry_t_s=odometry_t, odometry_m=odometry_m,
        range_t_s=range_t, range_m=ranges, settings=settings, render_settings=config.render,
        renderer=renderer,
    )


def _ranges(phases: Sequence[_Phase], footprints: dict[str, sensors.Footprint], key_t: np.ndarray,
            key_yaw: np.ndarray, end_t: float, settings: SimulateConfig,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """range.csv: front, left and right rays from the true pose at every sample time."""
    t = sensors.sample_times(end_t, settings.logs.range_rate_hz)
    starts = np.array([p.t0 for p in phases])
    which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(phases) - 1)
    # ``which`` is sorted: each phase's samples are one slice.
    first = np.searchsorted(which, np.arange(len(phases)), side="left")
    last = np.searchsorted(which, np.arange(len(phases)), side="right")
    origin = np.empty((t.size, 2))
    heading = np.interp(t, key_t, key_yaw)
    node_names = list(footprints)
    code = {name: i for i, name in enumerate(node_names)}
    node_of = np.empty(t.size, dtype=np.int64)
    for index, phase in enumerate(phases):
        rows = slice(int(first[index]), int(last[index]))
        if rows.start == rows.stop:
            continue
        span = max(phase.t1 - phase.t0, 1e-9)
        fraction = np.clip((t[rows] - phase.t0) / span, 0.0, 1.0)[:, None]
        origin[rows] = np.array(phase.start_xy) * (1.0 - fraction) + np.array(phase.end_xy) * fraction
        if phase.heading_deg is not None:
            heading[rows] = phase.heading_deg
        node_of[rows] = code[phase.node]
    true = np.empty((t.size, 3))
    order = np.argsort(node_of, kind="stable")
    groups = np.split(order, np.flatnonzero(np.diff(node_of[order])) + 1)
    turns = np.array([0.0, 90.0, -90.0])
    for rows in groups:
        if rows.size == 0:
            continue
        footprint = footprints[node_names[int(node_of[rows[0]])]]
        # Front, left and right rays of every sample in one call.
        origins = np.repeat(origin[rows], 3, axis=0)
        directions = (heading[rows][:, None] + turns[None, :]).reshape(-1)
        true[rows] = sensors.cast_rays(footprint, origins, directions).reshape(-1, 3)
    return t, sensors.add_range_noise(true, settings.errors, settings.logs.range_max_m, rng)
