"""Greyscale wall textures for the simulator's renderer: procedural, or cut from pipe photos.

A texture is a periodic tile of albedo values laid on a surface in its own coordinates
(metres along the two surface directions: for a pipe, axial distance and arc length round the
circumference), so it is fixed to the wall: the renderer looks it up at the surface point each
camera ray hits, and a camera that turns or moves sees it move as the wall does.

Tiles are periodic in both directions. Round a pipe the period is exactly the circumference,
so there is no seam; along a pipe it is several diameters, far enough that a repeat falls in the
dark far field. The tile is a sum of noise octaves synthesised in the Fourier domain (which is
what makes it periodic for any size): a power-law spectrum between a coarse and a fine cut-off
(mottling, stains, grain), plus aggregate speckle (sparse blurred impulses) and, for brick,
courses of bricks with mortar joints. Each tile carries a box-filtered mip pyramid so distant,
foreshortened wall is averaged rather than aliased.

Everything is deterministic for a seed, and pure (no I/O).
"""

from pipetopo.simulate.texture_photos import PHOTO_TEXEL_M, photo_detail, photo_tile
from pipetopo.simulate.tiles import (
    ALBEDO_SCALE,
    BRICK_COURSE_M,
    BRICK_LENGTH_M,
    LOOKS,
    MATERIALS,
    MIP_LEVELS,
    MORTAR_ALBEDO,
    MORTAR_WIDTH_M,
    MaterialLook,
    Tile,
    joint_rings,
    sample,
)
from pipetopo.simulate.wall_synthesis import wall_tile

__all__ = [
    "ALBEDO_SCALE",
    "BRICK_COURSE_M",
    "BRICK_LENGTH_M",
    "LOOKS",
    "MATERIALS",
    "MIP_LEVELS",
    "MORTAR_ALBEDO",
    "MORTAR_WIDTH_M",
    "PHOTO_TEXEL_M",
    "MaterialLook",
    "Tile",
    "joint_rings",
    "photo_detail",
    "photo_tile",
    "sample",
    "wall_tile",
]
