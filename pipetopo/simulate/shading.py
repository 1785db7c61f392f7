"""The walls' look in a rendered junction: a scene's textures, and the albedo and lamp cosine
where rays hit a pipe wall, a chamber wall or a fitting's core.

Textures (:mod:`pipetopo.simulate.textures`) are laid in each surface's own coordinates (axial
distance and arc length for a pipe), so they stay on the wall when the camera turns or moves.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipetopo.config import RenderConfig
from pipetopo.simulate import photos, textures
from pipetopo.simulate.junction import JunctionScene, PipeEnd
from pipetopo.simulate.raycast import Cylinder, Sphere
from pipetopo.simulate.textures import Tile

# Texels per pipe diameter: about 0.8 mm in a 200 mm pipe, finer than a pixel's footprint on
# the near wall at 320 x 240 and a 90 degree field of view.
TEXELS_PER_DIAMETER = 256
# Texture period along a pipe, in diameters (a repeat lies in the dark far field).
TILE_LENGTH_DIAMETERS = 5


@dataclass(frozen=True)
class SceneLook:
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
def scene_look(scene: JunctionScene, scale: float, contrast: float, wall_photos: str | None) -> SceneLook:
    details = photos.wall_details(wall_photos) if wall_photos else ()

    def wall(
        material: str,
        seed: int,
        period_u_m: float,
        period_v_m: float,
        texel_m: float,
        round_along_u: bool = False,
    ) -> Tile:
        # A wall of the scene's material, or one cut from a photo of a real pipe wall (laid with
        # the photo's round-the-pipe direction round this wall: along v in a pipe, u in a chamber).
        if details:
            detail = details[seed % len(details)]
            albedo = textures.LOOKS[material].albedo
            return textures.photo_tile(
                detail, seed, period_u_m, period_v_m, texel_m, albedo, contrast, round_along_u
            )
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
    return SceneLook(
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


@dataclass(frozen=True)
class Hits:
    """Where some rays leave the junction: hit points, ray directions, pixel footprints."""

    points: np.ndarray  # (n, 3) float32, world frame (m)
    directions: np.ndarray  # (n, 3) float32, unit rays, world frame
    pixel_m: np.ndarray  # (n,) float32, distance / focal length: footprint at normal incidence (m)


def _wall_frame(
    shape: Cylinder, hits: Hits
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


def shade_pipe_wall(
    shape: Cylinder, index: int, hits: Hits, look: SceneLook, scene: JunctionScene, settings: RenderConfig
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
        along,
        scene.joint_spacing_m,
        look.joint_offsets_m[source],
        settings.joint_width_m,
        settings.joint_depth,
        footprint,
        face_width,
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
            value,
            p2 + np.float32(shape.radius),
            along,
            arc,
            footprint,
            scene.sediment * 2.0 * shape.radius,
            look.pipe_sediment[source],
            settings.sediment_albedo,
        )
    return value, cosine


def shade_chamber_wall(shape: Cylinder, hits: Hits, look: SceneLook) -> tuple[np.ndarray, np.ndarray]:
    """Albedo and lamp cosine, shape (n,), on a manhole chamber's wall."""
    p1, p2, height, cosine, footprint = _wall_frame(shape, hits)
    arc = np.arctan2(p2, p1) * np.float32(shape.radius)
    return textures.sample(look.chamber_wall, arc, height, footprint), cosine


def shade_core(
    shape: Sphere, hits: Hits, look: SceneLook, widest: int, scene: JunctionScene, settings: RenderConfig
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
            value,
            points[:, 2] + radius,
            latitude,
            longitude,
            footprint,
            scene.sediment * 2.0 * shape.radius,
            look.pipe_sediment[widest],
            settings.sediment_albedo,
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
