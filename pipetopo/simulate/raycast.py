"""Rays through the junction: each pixel's ray and where it leaves the union of solids.

The junction is a union of solids (:func:`scene_solids`): each pipe a finite cylinder from the
junction centre, then the manhole's chamber or the fitting's spherical core. Every ray's entry
and exit distances in each solid form an interval; the interval containing the camera is
grown through every interval that overlaps it, and the ray leaves the union at its end
(:func:`exit_union`). Camera frame x right, y down, z along the optical axis; world frame of
the junction (z up).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipetopo.mission.model import Camera
from pipetopo.simulate.junction import CHAMBER_HEIGHT_M, FLOOR_STEP_M, JunctionScene

# Slack when deciding that two intervals along a ray touch (m).
_TOUCH_M = 1e-4


@dataclass(frozen=True)
class Rays:
    """Per-camera constants: unit ray directions in the camera frame and their angle off axis."""

    directions: np.ndarray  # (H*W, 3) float32, camera frame (x right, y down, z forward)
    cos_axis: np.ndarray  # (H*W,) float32, cosine of the angle between ray and optical axis


def validate_camera(camera: Camera) -> None:
    if camera.width <= 0 or camera.height <= 0:
        size = f"{camera.width}x{camera.height}"
        raise ValueError(f"camera.width and camera.height must be positive, got {size}")
    if not (camera.fx > 0 and camera.fy > 0):
        raise ValueError(f"camera.fx and camera.fy must be positive, got {camera.fx}, {camera.fy}")
    if not 0.0 <= camera.occluded_bottom < 1.0:
        raise ValueError(f"camera.occluded_bottom must be in [0, 1), got {camera.occluded_bottom}")


@functools.lru_cache(maxsize=16)
def camera_rays(camera: Camera) -> Rays:
    """Unit ray of every pixel (row-major), undistorted through the OpenCV model when needed."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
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
    return Rays(directions, cos_axis)


# Kinds of surface where a ray leaves a cylinder.
WALL, LOW_CAP, HIGH_CAP = 0, 1, 2


@dataclass(frozen=True)
class Cylinder:
    """A finite cylinder: axis through the origin along ``axis``, cross-section basis e1, e2."""

    axis: tuple[float, float, float]
    e1: tuple[float, float, float]
    e2: tuple[float, float, float]
    radius: float
    low: float  # axial range along ``axis`` (m)
    high: float


@dataclass(frozen=True)
class Sphere:
    """The core of a fitting: a sphere about the junction centre, as wide as the widest pipe."""

    radius: float


Shape = Cylinder | Sphere


def scene_solids(scene: JunctionScene) -> list[Shape]:
    """The scene as solids: the pipes, then the chamber (manhole) or the spherical core (fitting).

    Pipes start at the junction centre. In a fitting the core closes the junction smoothly: a
    dead end is a pipe ending in a hemisphere, a bend has a rounded outer corner, and a tee
    seen from its branch shows the run pipe's curved wall.
    """
    shapes: list[Shape] = []
    for pipe in scene.pipes:
        heading = math.radians(pipe.heading_deg)
        c, s = math.cos(heading), math.sin(heading)
        radius = 0.5 * pipe.diameter_m
        shapes.append(Cylinder((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0), radius, 0.0, pipe.length_m))
    widest = 0.5 * max(p.diameter_m for p in scene.pipes)
    if scene.chamber == "manhole":
        shapes.append(
            Cylinder(
                (0.0, 0.0, 1.0),
                (1.0, 0.0, 0.0),
                (0.0, 1.0, 0.0),
                scene.chamber_radius_m,
                -widest - FLOOR_STEP_M,
                CHAMBER_HEIGHT_M,
            )
        )
    else:
        shapes.append(Sphere(widest))
    return shapes


def contains(shape: Shape, point: np.ndarray) -> bool:
    if isinstance(shape, Sphere):
        return float(np.dot(point, point)) < shape.radius**2
    along = float(np.dot(point, shape.axis))
    lateral = float(np.dot(point, shape.e1)) ** 2 + float(np.dot(point, shape.e2)) ** 2
    return lateral < shape.radius**2 and shape.low < along < shape.high


def _sphere_interval(
    shape: Sphere, origin: np.ndarray, directions: np.ndarray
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
    shape: Cylinder, origin: np.ndarray, directions: np.ndarray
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
        ``WALL``, ``LOW_CAP`` or ``HIGH_CAP``: the surface at ``t_out``.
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
    kind = np.where(tube_out <= slab_out, WALL, np.where(da > 0, HIGH_CAP, LOW_CAP)).astype(np.int8)
    return t_in.astype(np.float32), t_out.astype(np.float32), kind


def exit_union(
    shapes: Sequence[Shape], origin: np.ndarray, directions: np.ndarray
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
        _sphere_interval(shape, origin, directions)
        if isinstance(shape, Sphere)
        else _interval(shape, origin, directions)
        for shape in shapes
    ]
    t_in = np.stack([i[0] for i in intervals])
    t_out = np.stack([i[1] for i in intervals])
    kinds = np.stack([i[2] for i in intervals])
    inside = np.array([contains(shape, origin) for shape in shapes])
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
