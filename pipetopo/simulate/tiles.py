"""Wall texture tiles: the materials' looks, the periodic tile with its mip pyramid, and
looking a tile up at surface points (filtered to each sample's footprint), pipe joints.

The tiles themselves are made by :mod:`pipetopo.simulate.wall_synthesis` (procedural) and
:mod:`pipetopo.simulate.texture_photos` (cut from pipe photos); :mod:`pipetopo.simulate.textures`
offers all of it in one place. Pure (no I/O).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MATERIALS = ("concrete", "clay", "brick")

# Number of mip levels below the full-resolution tile (each halves the resolution).
MIP_LEVELS = 4
# Tiles store albedo 0..1 as uint16 times this.
ALBEDO_SCALE = 65535.0
# Tile sizes are multiples of this many texels, so every mip level halves exactly.
TILE_MULTIPLE = 2**MIP_LEVELS


@dataclass(frozen=True)
class MaterialLook:
    """Statistical look of one wall material (greyscale).

    Attributes
    ----------
    albedo
        Mean albedo (0..1).
    contrast
        Standard deviation of the mottling relative to the mean albedo.
    spectrum_slope
        Exponent beta of the mottling's power spectrum, P(f) ~ f ** -beta.
    coarse_m, fine_m
        Feature sizes (m) where the power law starts and ends (spectral cut-offs 1/size).
    speckle_per_m2
        Aggregate grains per square metre of wall.
    speckle_size_m
        Grain radius (Gaussian standard deviation, m).
    speckle_contrast
        Grain albedo change relative to the mean (signed grains, both lighter and darker).
    stain_contrast
        Albedo change of stains and wet patches relative to the mean (signed: patches are
        lighter or darker), whose sharp edges give real walls their heavy-tailed gradients.
    stain_size_m
        Typical stain size (m).
    brick
        Whether the wall is laid in brick courses with mortar joints.
    lumps_per_m2, lump_size_m, lump_albedo
        Debris: bright lumps (stones, rags) per square metre, their radius (m) and albedo.
    """

    albedo: float
    contrast: float
    spectrum_slope: float
    coarse_m: float
    fine_m: float
    speckle_per_m2: float
    speckle_size_m: float
    speckle_contrast: float
    stain_contrast: float
    stain_size_m: float
    brick: bool = False
    lumps_per_m2: float = 0.0
    lump_size_m: float = 0.0
    lump_albedo: float = 0.0


LOOKS: dict[str, MaterialLook] = {
    # Spun concrete: grey, mottled, dense aggregate speckle, stains.
    "concrete": MaterialLook(0.55, 0.22, 2.2, 0.6, 0.0015, 4000.0, 0.002, 0.7, 0.25, 0.15),
    # Vitrified clay: glazed and smooth, low-contrast mottling, few grains, wet patches.
    "clay": MaterialLook(0.45, 0.18, 2.4, 0.6, 0.002, 2000.0, 0.0015, 0.4, 0.1, 0.25),
    # Brick: per-brick albedo, mortar joints, rough surface, stains.
    "brick": MaterialLook(0.42, 0.15, 2.2, 0.5, 0.0015, 3000.0, 0.0012, 0.45, 0.25, 0.15, brick=True),
    # Deposits at the invert and on chamber floors: dark, rough, lumpy.
    "sediment": MaterialLook(
        0.4,
        0.30,
        1.8,
        0.12,
        0.002,
        9000.0,
        0.002,
        0.6,
        0.3,
        0.05,
        lumps_per_m2=60.0,
        lump_size_m=0.006,
        lump_albedo=0.9,
    ),
}

# Brick dimensions (m): length along the course, height of a course, mortar joint width.
BRICK_LENGTH_M = 0.225
BRICK_COURSE_M = 0.075
MORTAR_WIDTH_M = 0.010
MORTAR_ALBEDO = 0.75  # relative to the bricks' mean


@dataclass(frozen=True)
class Tile:
    """A periodic texture tile with its mip pyramid.

    Attributes
    ----------
    levels
        Mip levels, level 0 full resolution; each a uint16 array of shape (n_v, n_u) >> level
        holding albedo (0..1) times ``ALBEDO_SCALE`` (half the memory of float32, and precise
        to 1.5e-5).
    texel_u_m, texel_v_m
        Texel size at level 0 along u (array columns) and v (rows), metres.
    period_u_m, period_v_m
        Tile period along u and v, metres.
    """

    levels: tuple[np.ndarray, ...]
    texel_u_m: float
    texel_v_m: float
    period_u_m: float
    period_v_m: float


def tile_size(period_m: float, texel_m: float) -> tuple[int, float]:
    """Number of texels (a multiple of the mip factor) covering one period, and the exact texel."""
    count = max(TILE_MULTIPLE, TILE_MULTIPLE * round(period_m / texel_m / TILE_MULTIPLE))
    return count, period_m / count


def pyramid(base: np.ndarray) -> tuple[np.ndarray, ...]:
    """Box-filtered mip levels of a periodic albedo tile (exact halving; sizes are multiples of
    2^L), stored as uint16 albedo * ``ALBEDO_SCALE``."""
    levels = [np.asarray(base, dtype=np.float32)]
    for _ in range(MIP_LEVELS):
        top = levels[-1]
        n_v, n_u = top.shape
        levels.append(top.reshape(n_v // 2, 2, n_u // 2, 2).mean(axis=(1, 3), dtype=np.float32))
    return tuple(np.round(level * ALBEDO_SCALE).astype(np.uint16) for level in levels)


def sample(tile: Tile, u_m: np.ndarray, v_m: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
    """Look a tile up at surface coordinates, filtered to each sample's footprint.

    Parameters
    ----------
    tile
        The texture.
    u_m, v_m
        Surface coordinates (m), shape (n,); any value (the tile wraps).
    footprint_m
        Size of the wall patch each sample stands for (m), shape (n,): picks the mip level
        (trilinear between the two nearest levels) so distant wall is averaged, not aliased.

    Returns
    -------
    ndarray, shape (n,), float32
        Albedo at each point.
    """
    n = u_m.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.float32)
    # cv2.remap maps must stay below 32767 on each side: lay the samples out in rows of 1024.
    width = 1024
    rows = -(-n // width)
    base_v, base_u = tile.levels[0].shape
    x0 = np.zeros(rows * width, dtype=np.float32)
    y0 = np.zeros(rows * width, dtype=np.float32)
    np.multiply(u_m, np.float32(1.0 / tile.texel_u_m), out=x0[:n], casting="unsafe")
    np.multiply(v_m, np.float32(1.0 / tile.texel_v_m), out=y0[:n], casting="unsafe")
    # Wrap once at level 0 (a whole number of texels of every level), keeping float32 precise.
    np.mod(x0, np.float32(base_u), out=x0)
    np.mod(y0, np.float32(base_v), out=y0)
    x0 = x0.reshape(rows, width)
    y0 = y0.reshape(rows, width)
    texel = min(tile.texel_u_m, tile.texel_v_m)
    level = np.log2(np.maximum(footprint_m * np.float32(1.0 / texel), np.float32(1.0)), dtype=np.float32)
    np.minimum(level, np.float32(len(tile.levels) - 1), out=level)
    out = np.zeros(n, dtype=np.float32)
    for index in range(int(level.min()), int(np.ceil(level.max())) + 1):
        weight = np.float32(1.0) - np.abs(level - np.float32(index))
        np.maximum(weight, np.float32(0.0), out=weight)
        # Texel centres of level k sit at (i + 0.5) * 2^k - 0.5 in level-0 texels.
        scale = np.float32(0.5**index)
        offset = np.float32(0.5 * 0.5**index - 0.5)
        values = cv2.remap(
            tile.levels[index],
            x0 * scale + offset,
            y0 * scale + offset,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_WRAP,
        )
        out += weight * values.reshape(-1)[:n]
    return out * np.float32(1.0 / ALBEDO_SCALE)


def joint_rings(
    axial_m: np.ndarray,
    spacing_m: float,
    offset_m: float,
    width_m: float,
    depth: float,
    footprint_m: np.ndarray,
    face_width_m: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Pipe joints every ``spacing_m``: a dark gap, and beside it the socket's lit end face.

    Parameters
    ----------
    axial_m
        Axial coordinate of each surface point (m), shape (n,).
    spacing_m
        Joint spacing (m); 0 means no joints.
    offset_m
        Axial position of one joint (m).
    width_m, depth
        Ring width (the Gaussian standard deviation is half of it, m) and the darkening at the
        gap's centre; the face, one width further along, has the same strength.
    footprint_m
        Sample footprints (m), shape (n,): a ring narrower than a pixel is spread over it with
        the same total effect, so far joints fade instead of flickering.
    face_width_m
        Axial extent (m) on the wall that the socket face covers as seen from the camera,
        shape (n,): a radial step looked at head-on covers much more than its height would on
        a grazing wall. Defaults to ``width_m``.

    Returns
    -------
    darkening : ndarray, shape (n,), float32
        Albedo factor in (1 - depth, 1].
    face : ndarray, shape (n,), float32
        Weight in [0, depth] of the socket's end face (a surface facing along the pipe axis,
        which the renderer lights as such: bright when looking down the pipe).
    """
    if spacing_m <= 0 or depth <= 0:
        return np.ones_like(axial_m, dtype=np.float32), np.zeros_like(axial_m, dtype=np.float32)
    phase = (axial_m - offset_m) / spacing_m
    signed = (phase - np.round(phase)) * spacing_m
    sigma = 0.5 * width_m
    spread = np.sqrt(sigma * sigma + 0.25 * footprint_m * footprint_m)
    strength = depth * sigma / spread
    darkening = 1.0 - strength * np.exp(-0.5 * (signed / spread) ** 2)
    face_sigma = 0.5 * (width_m if face_width_m is None else face_width_m)
    face_spread = np.sqrt(face_sigma * face_sigma + 0.25 * footprint_m * footprint_m)
    centre = width_m + face_sigma
    face = depth * (face_sigma / face_spread) * np.exp(-0.5 * ((signed - centre) / face_spread) ** 2)
    return darkening.astype(np.float32), face.astype(np.float32)
