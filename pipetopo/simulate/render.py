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

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from pipetopo.config import RenderConfig
from pipetopo.mission.model import Camera
from pipetopo.simulate import photos, textures
from pipetopo.simulate.textures import Tile

CHAMBERS = ("fitting", "manhole")
# Height of a manhole chamber's open top above the pipe axes (m); above it the shaft is unlit.
CHAMBER_HEIGHT_M = 2.5
# The union of cylinders takes any number of pipes; eight bounds the per-ray work and covers
# real manholes (EPANET's Anytown has 7-way nodes).
MAX_PIPES = 8
# Depth of a manhole's floor below the widest pipe's invert (m): a small step at the pipe mouth,
# so the floor and that pipe's invert are never the same surface.
FLOOR_STEP_M = 0.01
# Texels per pipe diameter: about 0.8 mm in a 200 mm pipe, finer than a pixel's footprint on
# the near wall at 320 x 240 and a 90 degree field of view.
TEXELS_PER_DIAMETER = 256
# Texture period along a pipe, in diameters (a repeat lies in the dark far field).
TILE_LENGTH_DIAMETERS = 5
# Slack when deciding that two intervals along a ray touch (m).
_TOUCH_M = 1e-4


@dataclass(frozen=True)
class PipeEnd:
    """One pipe meeting the junction.

    Attributes
    ----------
    heading_deg
        Direction the pipe leaves the junction centre (degrees, world frame, counter-clockwise).
    diameter_m
        Inner diameter (m).
    length_m
        How far the pipe runs from the junction centre (m); beyond, the ray sees an open,
        unlit far end.
    """

    heading_deg: float
    diameter_m: float
    length_m: float


@dataclass(frozen=True)
class JunctionScene:
    """Everything about a junction's look and shape.

    Attributes
    ----------
    pipes
        The pipes meeting there, 1 (a dead end) to ``MAX_PIPES`` (8).
    chamber
        ``"fitting"`` (pipes meet directly) or ``"manhole"`` (a vertical cylindrical chamber).
    chamber_radius_m
        Manhole chamber radius (m); ignored for a fitting.
    material
        Wall material: ``"concrete"``, ``"clay"`` or ``"brick"``.
    texture_seed
        Seed of every texture of the junction; look-alike junctions differ only in this.
    sediment
        Depth of deposits at the invert, as a fraction of the pipe diameter (0 = clean).
    joint_spacing_m
        Pipe joints every so many metres along each pipe (0 = none).
    """

    pipes: tuple[PipeEnd, ...]
    chamber: str
    chamber_radius_m: float
    material: str
    texture_seed: int
    sediment: float
    joint_spacing_m: float


def validate_scene(scene: JunctionScene) -> None:
    """Reject a scene that cannot be rendered, naming the offending field.

    Raises
    ------
    ValueError
        On no pipes or more than ``MAX_PIPES``, a non-positive or non-finite diameter or length, an
        unknown chamber or material, a non-positive chamber radius for a manhole, or a sediment
        depth or joint spacing out of range.
    """
    if not 1 <= len(scene.pipes) <= MAX_PIPES:
        raise ValueError(f"scene.pipes must hold 1 to {MAX_PIPES} pipes, got {len(scene.pipes)}")
    for index, pipe in enumerate(scene.pipes):
        if not math.isfinite(pipe.heading_deg):
            raise ValueError(f"scene.pipes[{index}].heading_deg must be finite, got {pipe.heading_deg}")
        if not (math.isfinite(pipe.diameter_m) and pipe.diameter_m > 0):
            raise ValueError(f"scene.pipes[{index}].diameter_m must be positive, got {pipe.diameter_m}")
        if not (math.isfinite(pipe.length_m) and pipe.length_m > 0):
            raise ValueError(f"scene.pipes[{index}].length_m must be positive, got {pipe.length_m}")
    if scene.chamber not in CHAMBERS:
        raise ValueError(f"scene.chamber must be one of {', '.join(CHAMBERS)}, got {scene.chamber!r}")
    if scene.chamber == "manhole":
        if not (math.isfinite(scene.chamber_radius_m) and scene.chamber_radius_m > 0):
            raise ValueError(f"scene.chamber_radius_m must be positive, got {scene.chamber_radius_m}")
        widest = max(p.diameter_m for p in scene.pipes)
        if scene.chamber_radius_m < 0.5 * widest:
            raise ValueError(
                f"scene.chamber_radius_m ({scene.chamber_radius_m}) must be at least the widest pipe's "
                f"radius ({0.5 * widest})"
            )
    if scene.material not in textures.MATERIALS:
        raise ValueError(
            f"scene.material must be one of {', '.join(textures.MATERIALS)}, got {scene.material!r}"
        )
    if not 0.0 <= scene.sediment < 0.5:
        raise ValueError(f"scene.sediment must be in [0, 0.5), got {scene.sediment}")
    if not (math.isfinite(scene.joint_spacing_m) and scene.joint_spacing_m >= 0):
        raise ValueError(f"scene.joint_spacing_m must be >= 0, got {scene.joint_spacing_m}")


def validate_settings(settings: RenderConfig) -> None:
    """Reject render settings out of range, naming the key (``render.<key>``).

    Raises
    ------
    ValueError
        On a non-positive lamp reference, gamma or texture scale, a negative power, noise,
        blur, fall-off or contrast, a vignetting strength outside [0, 1] or a JPEG quality
        outside 0..100.
    """
    positive = ("lamp_reference_m", "gamma", "texture_scale", "joint_width_m", "auto_exposure_max_gain")
    non_negative = (
        "lamp_power", "falloff_exponent", "lamp_beam_exponent", "ambient", "exposure",
        "exposure_jitter_visit", "exposure_jitter_image", "blur_sigma_px", "noise_read",
        "noise_shot", "texture_contrast", "sediment_albedo", "body_level", "flare", "flare_radius",
        "auto_exposure_level",
    )
    for key in positive:
        value = getattr(settings, key)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"render.{key} must be positive, got {value}")
    for key in non_negative:
        value = getattr(settings, key)
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"render.{key} must be >= 0, got {value}")
    for key in ("vignetting", "joint_depth"):
        value = getattr(settings, key)
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"render.{key} must be in [0, 1], got {value}")
    if not 0.0 <= settings.auto_exposure_percentile <= 100.0:
        value = settings.auto_exposure_percentile
        raise ValueError(f"render.auto_exposure_percentile must be in [0, 100], got {value}")
    if not 0 <= settings.jpeg_quality <= 100:
        raise ValueError(f"render.jpeg_quality must be in 0..100, got {settings.jpeg_quality}")


# ---------------------------------------------------------------------------------------------
# Camera rays
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Rays:
    """Per-camera constants: unit ray directions in the camera frame and their angle off axis."""

    directions: np.ndarray  # (H*W, 3) float32, camera frame (x right, y down, z forward)
    cos_axis: np.ndarray  # (H*W,) float32, cosine of the angle between ray and optical axis


def _validate_camera(camera: Camera) -> None:
    if camera.width <= 0 or camera.height <= 0:
        size = f"{camera.width}x{camera.height}"
        raise ValueError(f"camera.width and camera.height must be positive, got {size}")
    if not (camera.fx > 0 and camera.fy > 0):
        raise ValueError(f"camera.fx and camera.fy must be positive, got {camera.fx}, {camera.fy}")
    if not 0.0 <= camera.occluded_bottom < 1.0:
        raise ValueError(f"camera.occluded_bottom must be in [0, 1), got {camera.occluded_bottom}")


@functools.lru_cache(maxsize=16)
def _camera_rays(camera: Camera) -> _Rays:
    """Unit ray of every pixel (row-major), undistorted through the OpenCV model when needed."""
    u, v = np.meshgrid(
        np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64)
    )
    if camera.has_distortion:
        points = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        normal = cv2.undistortPoints(
            points, camera.matrix, np.asarray(camera.distortion, dtype=np.float64)
        ).reshape(-1, 2)
        x, y = normal[:, 0], normal[:, 1]
    else:
        x = ((u - camera.cx) / camera.fx).ravel()
        y = ((v - camera.cy) / camera.fy).ravel()
    directions = np.stack([x, y, np.ones_like(x)], axis=1)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    directions = directions.astype(np.float32)
    directions.setflags(write=False)
    cos_axis = np.ascontiguousarray(directions[:, 2])
    return _Rays(directions, cos_axis)


# ---------------------------------------------------------------------------------------------
# Geometry: cylinders, ray intervals, the union
# ---------------------------------------------------------------------------------------------

# Kinds of surface where a ray leaves a cylinder.
_WALL, _LOW_CAP, _HIGH_CAP = 0, 1, 2


@dataclass(frozen=True)
class _Cylinder:
    """A finite cylinder: axis through the origin along ``axis``, cross-section basis e1, e2."""

    axis: tuple[float, float, float]
    e1: tuple[float, float, float]
    e2: tuple[float, float, float]
    radius: float
    low: float  # axial range along ``axis`` (m)
    high: float


@dataclass(frozen=True)
class _Sphere:
    """The core of a fitting: a sphere about the junction centre, as wide as the widest pipe."""

    radius: float


_Shape = _Cylinder | _Sphere


def _shapes(scene: JunctionScene) -> list[_Shape]:
    """The scene as solids: the pipes, then the chamber (manhole) or the spherical core (fitting).

    Pipes start at the junction centre. In a fitting the core closes the junction smoothly: a
    dead end is a pipe ending in a hemisphere, a bend has a rounded outer corner, and a tee
    seen from its branch shows the run pipe's curved wall.
    """
    shapes: list[_Shape] = []
    for pipe in scene.pipes:
        heading = math.radians(pipe.heading_deg)
        c, s = math.cos(heading), math.sin(heading)
        radius = 0.5 * pipe.diameter_m
        shapes.append(_Cylinder((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0), radius, 0.0, pipe.length_m))
    widest = 0.5 * max(p.diameter_m for p in scene.pipes)
    if scene.chamber == "manhole":
        shapes.append(
            _Cylinder((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), scene.chamber_radius_m,
                      -widest - FLOOR_STEP_M, CHAMBER_HEIGHT_M)
        )
    else:
        shapes.append(_Sphere(widest))
    return shapes


def _contains(shape: _Shape, point: np.ndarray) -> bool:
    if isinstance(shape, _Sphere):
        return float(np.dot(point, point)) < shape.radius**2
    along = float(np.dot(point, shape.axis))
    lateral = float(np.dot(point, shape.e1)) ** 2 + float(np.dot(point, shape.e2)) ** 2
    return lateral < shape.radius**2 and shape.low < along < shape.high


def _sphere_interval(
    shape: _Sphere, origin: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entry and exit distances of unit rays in a sphere about the origin (see :func:`_interval`)."""
    b = directions @ origin.astype(np.float32)
    c = np.float32(np.dot(origin, origin) - shape.radius**2)
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    t_in = np.where(disc >= 0, -b - root, np.float32(np.inf))
    t_out = np.where(disc >= 0, -b + root, np.float32(-np.inf))
    return t_in.astype(np.float32), t_out.astype(np.float32), np.zeros(b.shape, dtype=np.int8)


def _interval(
    shape: _Cylinder, origin: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entry and exit distance of every ray in one cylinder, and how it leaves.

    Parameters
    ----------
    shape
        The cylinder.
    origin
        Ray origin, world frame (m), shape (3,).
    directions
        Unit ray directions, world frame, shape (n, 3) float32.

    Returns
    -------
    t_in, t_out : ndarray, shape (n,), float32
        Distances (m) along each ray; ``t_in > t_out`` where the ray misses.
    kind : ndarray, shape (n,), int8
        ``_WALL``, ``_LOW_CAP`` or ``_HIGH_CAP``: the surface at ``t_out``.
    """
    o1 = np.float32(np.dot(origin, shape.e1))
    o2 = np.float32(np.dot(origin, shape.e2))
    oa = np.float32(np.dot(origin, shape.axis))
    d1 = directions @ np.asarray(shape.e1, dtype=np.float32)
    d2 = directions @ np.asarray(shape.e2, dtype=np.float32)
    da = directions @ np.asarray(shape.axis, dtype=np.float32)
    # |o_perp + t d_perp|^2 = r^2  ->  a t^2 + 2 b t + c = 0
    a = d1 * d1 + d2 * d2
    b = o1 * d1 + o2 * d2
    c = np.float32(o1 * o1 + o2 * o2 - shape.radius**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - a * c
        root = np.sqrt(np.maximum(disc, 0.0))
        safe_a = np.where(a > 1e-12, a, np.float32(1.0))
        tube_in = np.where(a > 1e-12, (-b - root) / safe_a, np.float32(-np.inf))
        tube_out = np.where(a > 1e-12, (-b + root) / safe_a, np.float32(np.inf))
        miss = (disc < 0) | ((a <= 1e-12) & (c >= 0))
        tube_in = np.where(miss, np.float32(np.inf), tube_in)
        tube_out = np.where(miss, np.float32(-np.inf), tube_out)
        safe_da = np.where(da == 0, np.float32(1e-30), da)
        s_low = (np.float32(shape.low) - oa) / safe_da
        s_high = (np.float32(shape.high) - oa) / safe_da
    slab_in = np.minimum(s_low, s_high)
    slab_out = np.maximum(s_low, s_high)
    t_in = np.maximum(tube_in, slab_in)
    t_out = np.minimum(tube_out, slab_out)
    kind = np.where(tube_out <= slab_out, _WALL, np.where(da > 0, _HIGH_CAP, _LOW_CAP)).astype(np.int8)
    return t_in.astype(np.float32), t_out.astype(np.float32), kind


def _exit_union(
    shapes: Sequence[_Shape], origin: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each ray leaves the union of the cylinders' interiors.

    Returns
    -------
    t : ndarray, shape (n,), float32
        Exit distance (m).
    which : ndarray, shape (n,), int64
        Index of the cylinder left.
    kind : ndarray, shape (n,), int8
        Surface kind of that cylinder at the exit.
    """
    intervals = [
        _sphere_interval(shape, origin, directions) if isinstance(shape, _Sphere)
        else _interval(shape, origin, directions)
        for shape in shapes
    ]
    t_in = np.stack([i[0] for i in intervals])
    t_out = np.stack([i[1] for i in intervals])
    kinds = np.stack([i[2] for i in intervals])
    inside = np.array([_contains(shape, origin) for shape in shapes])
    # The interval containing t = 0: the exits of the cylinders the camera is inside.
    current = np.where(inside[:, None], t_out, np.float32(0.0)).max(axis=0)
    for _ in range(len(shapes)):
        reach = np.where((t_in <= current + _TOUCH_M) & (t_out > current), t_out, current)
        grown = reach.max(axis=0)
        if np.array_equal(grown, current):
            break
        current = grown
    candidate = (t_in <= current + _TOUCH_M) & (np.abs(t_out - current) <= _TOUCH_M)
    which = np.argmax(candidate, axis=0)
    columns = np.arange(directions.shape[0])
    return current, which, kinds[which, columns]


# ---------------------------------------------------------------------------------------------
# Textures of a scene
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _SceneLook:
    pipe_walls: tuple[Tile, ...]
    pipe_sediment: tuple[Tile, ...]
    joint_offsets_m: tuple[float, ...]
    # Per pipe: (index into pipe_walls / pipe_sediment / joint_offsets_m, coordinate sign).
    sources: tuple[tuple[int, float], ...]
    chamber_wall: Tile | None
    chamber_floor: Tile | None


def _seed(scene_seed: int, *parts: int) -> int:
    """A texture seed derived from the scene's seed and a part number (stable across runs)."""
    sequence = np.random.SeedSequence([scene_seed & 0xFFFFFFFF, *parts])
    return int(sequence.generate_state(1)[0])


# A scene's tiles take ~5 MB each (uint16 with mips, 200 mm pipe); a visit renders one scene.
@functools.lru_cache(maxsize=6)
def _scene_look(scene: JunctionScene, scale: float, contrast: float, wall_photos: str | None) -> _SceneLook:
    details = photos.wall_details(wall_photos) if wall_photos else ()

    def wall(material: str, seed: int, period_u_m: float, period_v_m: float, texel_m: float,
             round_along_u: bool = False) -> Tile:
        # A wall of the scene's material, or one cut from a photo of a real pipe wall (laid with
        # the photo's round-the-pipe direction round this wall: along v in a pipe, u in a chamber).
        if details:
            detail = details[seed % len(details)]
            albedo = textures.LOOKS[material].albedo
            return textures.photo_tile(detail, seed, period_u_m, period_v_m, texel_m, albedo, contrast,
                                       round_along_u)
        return textures.wall_tile(material, seed, period_u_m, period_v_m, texel_m, scale, contrast)

    walls, sediments, offsets, sources = [], [], [], []
    for index, pipe in enumerate(scene.pipes):
        partner = _straight_partner(scene.pipes, index)
        if partner is not None:
            # The far half of a straight run: the same pipe wall, in mirrored coordinates.
            sources.append((sources[partner][0], -sources[partner][1]))
            continue
        sources.append((len(walls), 1.0))
        circumference = math.pi * pipe.diameter_m
        texel = pipe.diameter_m / TEXELS_PER_DIAMETER
        length = TILE_LENGTH_DIAMETERS * pipe.diameter_m
        seed = _seed(scene.texture_seed, index)
        walls.append(wall(scene.material, seed, length, circumference, texel))
        if scene.sediment > 0:
            # Deposits only ever cover the lower part of the pipe, away from the tile's seam at
            # the crown, so a tile of half the circumference (and half the length) serves.
            sediments.append(
                textures.wall_tile(
                    "sediment", seed + 1, length / 2, circumference / 2, texel, scale, contrast
                )
            )
        rng = np.random.default_rng(seed)
        offsets.append(float(rng.uniform(0.0, max(scene.joint_spacing_m, 1e-9))))
    chamber_wall = chamber_floor = None
    if scene.chamber == "manhole":
        radius = scene.chamber_radius_m
        circumference = 2.0 * math.pi * radius
        # 2048 texels round the chamber: 1.8 mm at a 0.6 m radius, finer than a pixel's
        # footprint on a wall half a metre or more away.
        texel = circumference / 2048
        seed = _seed(scene.texture_seed, 100)
        # Vertically the tile repeats every chamber diameter: higher up the lamp barely reaches.
        chamber_wall = wall(scene.material, seed, circumference, 2.0 * radius, texel, round_along_u=True)
        chamber_floor = textures.wall_tile(
            "concrete", seed + 1, 2.0 * radius, 2.0 * radius, texel, scale, contrast
        )
    return _SceneLook(
        tuple(walls), tuple(sediments), tuple(offsets), tuple(sources), chamber_wall, chamber_floor
    )


def _straight_partner(pipes: Sequence[PipeEnd], index: int) -> int | None:
    """An earlier pipe that continues this one straight through the junction (same diameter)."""
    pipe = pipes[index]
    for other in range(index):
        turn = (pipes[other].heading_deg - pipe.heading_deg) % 360.0
        if abs(turn - 180.0) < 0.5 and pipes[other].diameter_m == pipe.diameter_m:
            return other
    return None


# ---------------------------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------------------------


def _world_directions(rays: _Rays, heading_deg: float, count: int) -> np.ndarray:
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
    _validate_camera(camera)
    origin = np.asarray(position_m, dtype=np.float64)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise ValueError(f"position_m must be three finite numbers, got {position_m!r}")
    shapes = _shapes(scene)
    if not any(_contains(shape, origin) for shape in shapes):
        raise ValueError(f"position_m {tuple(position_m)} is outside the junction's pipes")
    rays = _camera_rays(camera)
    look = _scene_look(scene, settings.texture_scale, settings.texture_contrast, settings.wall_photos)
    # Only the rows above the robot body are cast (rays are row-major).
    body_top = _body_top_row(camera)
    seen = body_top * camera.width
    directions = _world_directions(rays, camera_heading_deg, seen)
    t, which, kind = _exit_union(shapes, origin, directions)
    points = origin.astype(np.float32)[None, :] + t[:, None] * directions

    n_pipes = len(scene.pipes)
    albedo = np.zeros(t.shape, dtype=np.float32)
    cosine = np.zeros(t.shape, dtype=np.float32)
    focal = 0.5 * (camera.fx + camera.fy)
    widest = look.sources[int(np.argmax([p.diameter_m for p in scene.pipes]))][0]
    # A pipe's start cap lies inside the core or chamber, so a ray can only leave through it at
    # the rim, where the two touch: shade it as the core (fitting) or the floor (manhole).
    start_cap = (which < n_pipes) & (kind == _LOW_CAP)
    which = np.where(start_cap, len(shapes) - 1, which)
    kind = np.where(start_cap & (scene.chamber == "manhole"), _LOW_CAP, np.where(start_cap, _WALL, kind))
    pixel_m = t / np.float32(focal)  # footprint of a pixel at normal incidence (m)
    for index, shape in enumerate(shapes):
        mine = which == index
        if isinstance(shape, _Sphere):
            core = np.flatnonzero(mine)
            if core.size:
                hits = _Hits(points[core], directions[core], pixel_m[core])
                albedo[core], cosine[core] = _shade_core(shape, hits, look, widest, scene, settings)
            continue
        wall = np.flatnonzero(mine & (kind == _WALL))
        if wall.size:
            hits = _Hits(points[wall], directions[wall], pixel_m[wall])
            if index < n_pipes:
                albedo[wall], cosine[wall] = _shade_pipe_wall(shape, index, hits, look, scene, settings)
            else:
                albedo[wall], cosine[wall] = _shade_chamber_wall(shape, hits, look)
        floor = np.flatnonzero(mine & (kind == _LOW_CAP))
        if floor.size:
            # Only the chamber's floor is a closed cap (pipes start inside the core or chamber).
            cosine[floor] = np.abs(directions[floor, 2])
            footprint = pixel_m[floor] / np.maximum(cosine[floor], 0.05)
            albedo[floor] = 0.7 * textures.sample(
                look.chamber_floor, points[floor, 0], points[floor, 1], footprint
            )
        # _HIGH_CAP: an open far end of a pipe or the chamber's open shaft: no surface, no light.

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


@dataclass(frozen=True)
class _Hits:
    """Where some rays leave the junction: hit points, ray directions, pixel footprints."""

    points: np.ndarray  # (n, 3) float32, world frame (m)
    directions: np.ndarray  # (n, 3) float32, unit rays, world frame
    pixel_m: np.ndarray  # (n,) float32, distance / focal length: footprint at normal incidence (m)


def _wall_frame(
    shape: _Cylinder, hits: _Hits
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cross-section coordinates (p1, p2), axial coordinate, lamp cosine and footprint on a wall."""
    points, directions = hits.points, hits.directions
    e1 = np.asarray(shape.e1, dtype=np.float32)
    e2 = np.asarray(shape.e2, dtype=np.float32)
    p1, p2 = points @ e1, points @ e2
    axial = points @ np.asarray(shape.axis, dtype=np.float32)
    # Inward normal -(p1, p2) / r; the lamp at the camera lies towards -d.
    cosine = np.clip((p1 * (directions @ e1) + p2 * (directions @ e2)) / np.float32(shape.radius), 0.0, 1.0)
    return p1, p2, axial, cosine, hits.pixel_m / np.maximum(cosine, 0.05)


def _shade_pipe_wall(
    shape: _Cylinder, index: int, hits: _Hits, look: _SceneLook, scene: JunctionScene, settings: RenderConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Albedo and lamp cosine, shape (n,), on pipe ``index``'s wall: texture, joints, deposits."""
    p1, p2, axial, cosine, footprint = _wall_frame(shape, hits)
    directions = hits.directions
    source, sign = look.sources[index]
    # Texture coordinates: axial distance and arc length from the invert (mirrored for the far
    # half of a straight run, so the run is one continuous wall).
    along = np.float32(sign) * axial
    arc = np.float32(sign * shape.radius) * np.arctan2(p1, -p2)
    value = textures.sample(look.pipe_walls[source], along, arc, footprint)
    # A socket's end face looks back along the pipe, towards the junction: lit head-on from
    # there, so joints down a pipe read as bright rings, seen from the side as dark ones. A face
    # as high as the gap is wide covers this much of the wall as the camera sees it:
    facing = np.clip(directions @ np.asarray(shape.axis, dtype=np.float32), 0.0, 1.0)
    face_width = np.float32(settings.joint_width_m) * facing / np.maximum(cosine, np.float32(0.05))
    darkening, face = textures.joint_rings(
        along, scene.joint_spacing_m, look.joint_offsets_m[source], settings.joint_width_m,
        settings.joint_depth, footprint, face_width,
    )
    if scene.chamber == "fitting" and scene.joint_spacing_m > 0:
        # The fitting's socket, where the pipe leaves the core (it also hides the texture seam).
        core_radius = 0.5 * max(p.diameter_m for p in scene.pipes)
        socket = math.sqrt(max(core_radius**2 - shape.radius**2, 0.0))
        socket_darkening, socket_face = textures.joint_rings(
            axial, 1e6, socket, settings.joint_width_m, settings.joint_depth, footprint, face_width
        )
        darkening *= socket_darkening
        face = np.maximum(face, socket_face)
    value *= darkening
    cosine = cosine * (1.0 - face) + facing * face
    if scene.sediment > 0:
        value = _with_sediment(
            value, p2 + np.float32(shape.radius), along, arc, footprint,
            scene.sediment * 2.0 * shape.radius, look.pipe_sediment[source], settings.sediment_albedo,
        )
    return value, cosine


def _shade_chamber_wall(shape: _Cylinder, hits: _Hits, look: _SceneLook) -> tuple[np.ndarray, np.ndarray]:
    """Albedo and lamp cosine, shape (n,), on a manhole chamber's wall."""
    p1, p2, height, cosine, footprint = _wall_frame(shape, hits)
    arc = np.arctan2(p2, p1) * np.float32(shape.radius)
    return textures.sample(look.chamber_wall, arc, height, footprint), cosine


def _shade_core(
    shape: _Sphere, hits: _Hits, look: _SceneLook, widest: int, scene: JunctionScene, settings: RenderConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Albedo and lamp cosine, shape (n,), on a fitting's spherical core, textured like the widest pipe."""
    points, directions, pixel_m = hits.points, hits.directions, hits.pixel_m
    radius = np.float32(shape.radius)
    # Inward normal -p / r; the lamp at the camera lies towards -d.
    cosine = np.clip(np.einsum("ij,ij->i", points, directions) / radius, 0.0, 1.0)
    footprint = pixel_m / np.maximum(cosine, 0.05)
    # Latitude runs like the pipe's axial coordinate, longitude like its arc (same period 2 pi r).
    latitude = np.arcsin(np.clip(points[:, 2] / radius, -1.0, 1.0)) * radius
    longitude = np.arctan2(points[:, 1], points[:, 0]) * radius
    value = textures.sample(look.pipe_walls[widest], latitude, longitude, footprint)
    if scene.sediment > 0:
        value = _with_sediment(
            value, points[:, 2] + radius, latitude, longitude, footprint,
            scene.sediment * 2.0 * shape.radius, look.pipe_sediment[widest], settings.sediment_albedo,
        )
    return value, cosine


def _with_sediment(
    wall: np.ndarray,
    height_m: np.ndarray,
    along_m: np.ndarray,
    arc_m: np.ndarray,
    footprint_m: np.ndarray,
    depth_m: float,
    tile: Tile,
    level: float,
) -> np.ndarray:
    """Blend deposits over the wall below an irregular line at ``depth_m`` above the invert."""
    low = np.flatnonzero(height_m < 1.6 * depth_m)
    if low.size == 0:
        return wall
    # The deposit tile holds albedo about a mean of LOOKS["sediment"].albedo; relative to it:
    deposit = textures.sample(tile, along_m[low], arc_m[low], footprint_m[low])
    deposit *= np.float32(1.0 / textures.LOOKS["sediment"].albedo)
    # The deposit's edge wanders with its own texture (rougher deposits reach higher).
    edge = depth_m * (1.0 + 0.6 * (deposit - 1.0))
    cover = np.clip((edge - height_m[low]) / (0.15 * depth_m + 1e-4), 0.0, 1.0)
    out = wall.copy()
    out[low] = wall[low] * (1.0 - cover) + np.float32(level) * deposit * cover
    return out


def _body_top_row(camera: Camera) -> int:
    """First image row hidden by the robot body."""
    return camera.height - round(camera.occluded_bottom * camera.height)


def _vignette(camera: Camera, strength: float) -> np.ndarray:
    """Vignetting factor per pixel, shape (H, W): 1 - s + s cos^4(angle off axis)."""
    cos_axis = _camera_rays(camera).cos_axis.reshape(camera.height, camera.width)
    return np.float32(1.0 - strength) + np.float32(strength) * cos_axis**4


def _optics(radiance: np.ndarray, camera: Camera, settings: RenderConfig) -> np.ndarray:
    """What reaches the sensor: vignetting, veiling glare and optical blur.

    Parameters
    ----------
    radiance
        Linear radiance, shape (H, W), float32.

    Returns
    -------
    ndarray, shape (H, W), float32
        Linear irradiance on the sensor (same units).
    """
    signal = radiance * _vignette(camera, settings.vignetting)
    if settings.flare > 0:
        # A wide blur computed at 1/8 resolution: glare carries no detail.
        small = cv2.resize(signal, (max(1, camera.width // 8), max(1, camera.height // 8)),
                           interpolation=cv2.INTER_AREA)
        sigma = max(settings.flare_radius * camera.width / 8.0, 0.5)
        small = cv2.GaussianBlur(small, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        glare = cv2.resize(small, (camera.width, camera.height), interpolation=cv2.INTER_LINEAR)
        signal = signal + np.float32(settings.flare) * glare
    if settings.blur_sigma_px > 0:
        signal = cv2.GaussianBlur(signal, (0, 0), settings.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    return signal


def _auto_gain(signals: Sequence[np.ndarray], camera: Camera, settings: RenderConfig) -> float:
    """Auto-exposure gain of a visit: its bright percentile (body rows excluded) to the set level."""
    if settings.auto_exposure_percentile <= 0:
        return 1.0
    top = _body_top_row(camera)
    seen = np.concatenate([s[:top].ravel() for s in signals])
    bright = float(np.percentile(seen, settings.auto_exposure_percentile)) if seen.size else 0.0
    return settings.auto_exposure_level / max(bright, 1e-6)


def _sensor(signal: np.ndarray, settings: RenderConfig, gain: float, rng: np.random.Generator) -> np.ndarray:
    """The sensor and encoder: exposure, shot and read noise, analog gain, gamma, 8 bits, JPEG.

    The camera first lengthens its exposure (noise-free) up to ``auto_exposure_max_gain``;
    what gain is still wanted beyond that is analog and amplifies the noise too, so a weak
    lamp or a wide, dark chamber gives noisier images.

    Parameters
    ----------
    signal
        Linear irradiance, shape (H, W), float32.
    gain
        This image's gain on top of ``settings.exposure`` (auto-exposure and its jitter).

    Returns
    -------
    ndarray, shape (H, W), uint8
    """
    exposure = min(gain, settings.auto_exposure_max_gain)
    analog = gain / exposure
    signal = signal * np.float32(settings.exposure * exposure)
    if settings.noise_read > 0 or settings.noise_shot > 0:
        shot = np.float32(settings.noise_shot) * np.maximum(signal, 0)
        sigma = np.sqrt(np.float32(settings.noise_read**2) + shot)
        signal = signal + sigma * rng.standard_normal(signal.shape, dtype=np.float32)
    if analog != 1.0:
        signal = signal * np.float32(analog)
    signal = np.clip(signal, 0.0, 1.0) ** np.float32(1.0 / settings.gamma)
    image = np.round(signal * 255.0).astype(np.uint8)
    if settings.jpeg_quality > 0:
        ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, settings.jpeg_quality])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        image = cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE)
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
    signal = _optics(_radiance(scene, camera, position_m, camera_heading_deg, settings), camera, settings)
    return _sensor(signal, settings, exposure * _auto_gain([signal], camera, settings), rng)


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
        _optics(_radiance(scene, camera, position, heading, settings), camera, settings)
        for position, heading in poses
    ]
    visit_gain = _auto_gain(signals, camera, settings)
    visit_gain *= math.exp(settings.exposure_jitter_visit * float(rng.standard_normal()))
    images = []
    for signal in signals:
        gain = visit_gain * math.exp(settings.exposure_jitter_image * float(rng.standard_normal()))
        images.append(_sensor(signal, settings, gain, rng))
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


def without_noise(settings: RenderConfig) -> RenderConfig:
    """The same settings with every random and lossy step off (noise, jitter, JPEG)."""
    return replace(
        settings, noise_read=0.0, noise_shot=0.0, exposure_jitter_visit=0.0, exposure_jitter_image=0.0,
        jpeg_quality=0,
    )
