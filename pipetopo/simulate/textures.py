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

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
import scipy.fft

MATERIALS = ("concrete", "clay", "brick")

# Number of mip levels below the full-resolution tile (each halves the resolution).
MIP_LEVELS = 4
# Tiles store albedo 0..1 as uint16 times this.
ALBEDO_SCALE = 65535.0
# Tile sizes are multiples of this many texels, so every mip level halves exactly.
_TILE_MULTIPLE = 2**MIP_LEVELS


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
        0.4, 0.30, 1.8, 0.12, 0.002, 9000.0, 0.002, 0.6, 0.3, 0.05, lumps_per_m2=60.0, lump_size_m=0.006,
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


def _tile_size(period_m: float, texel_m: float) -> tuple[int, float]:
    """Number of texels (a multiple of the mip factor) covering one period, and the exact texel."""
    count = max(_TILE_MULTIPLE, _TILE_MULTIPLE * round(period_m / texel_m / _TILE_MULTIPLE))
    return count, period_m / count


@functools.lru_cache(maxsize=4)
def _frequency_squared(shape: tuple[int, int], texel_v_m: float, texel_u_m: float) -> np.ndarray:
    """Squared spatial frequency, (cycles/m)^2, of a tile's real-FFT half-spectrum (n_v, n_u//2+1)."""
    n_v, n_u = shape
    f_v = np.fft.fftfreq(n_v, d=texel_v_m).astype(np.float32)[:, None]
    f_u = np.fft.rfftfreq(n_u, d=texel_u_m).astype(np.float32)[None, :]
    squared = f_v * f_v + f_u * f_u
    squared.setflags(write=False)
    return squared


@functools.lru_cache(maxsize=8)
def _power_law_filter(
    shape: tuple[int, int], texel_v_m: float, texel_u_m: float, slope: float, coarse_m: float, fine_m: float
) -> np.ndarray:
    """Amplitude ~ f^(-slope/2) above 1/coarse, flat below, Gaussian roll-off past 1/fine; no DC."""
    squared = np.maximum(_frequency_squared(shape, texel_v_m, texel_u_m), np.float32(coarse_m**-2))
    amplitude = squared ** np.float32(-slope / 4.0) * np.exp(-squared * np.float32(fine_m**2))
    amplitude[0, 0] = 0.0
    amplitude.setflags(write=False)
    return amplitude


@functools.lru_cache(maxsize=4)
def _gaussian_filter(
    shape: tuple[int, int], texel_v_m: float, texel_u_m: float, sigma_m: float
) -> np.ndarray:
    """Transfer function of a Gaussian blur of standard deviation sigma_m (half-spectrum)."""
    squared = _frequency_squared(shape, texel_v_m, texel_u_m)
    kernel = np.exp(squared * np.float32(-2.0 * math.pi**2 * sigma_m**2))
    kernel.setflags(write=False)
    return kernel


def _spectral_noise(
    rng: np.random.Generator,
    shape: tuple[int, int],
    texel_v_m: float,
    texel_u_m: float,
    slope: float,
    coarse_m: float,
    fine_m: float,
) -> np.ndarray:
    """Periodic multi-octave noise with a power-law spectrum, unit standard deviation.

    White noise's spectrum is complex Gaussian, so it is drawn directly in the Fourier domain
    and shaped there: one inverse FFT per field.

    Returns
    -------
    ndarray, shape ``shape`` (n_v, n_u), float32
    """
    # Real and imaginary parts side by side, viewed as complex64: (n_v, n_u // 2 + 1).
    pairs = rng.standard_normal((shape[0], 2 * (shape[1] // 2 + 1)), dtype=np.float32)
    spectrum = pairs.view(np.complex64)
    spectrum *= _power_law_filter(shape, texel_v_m, texel_u_m, slope, coarse_m, fine_m)
    noise = scipy.fft.irfft2(spectrum, s=shape, workers=1)
    std = float(noise.std())
    return (noise / np.float32(std) if std > 0 else noise).astype(np.float32)


def _speckle(
    rng: np.random.Generator,
    shape: tuple[int, int],
    texel_v_m: float,
    texel_u_m: float,
    per_m2: float,
    size_m: float,
) -> np.ndarray:
    """Periodic aggregate speckle: signed impulses blurred to grains, peak magnitude about 1.

    Returns
    -------
    ndarray, shape ``shape`` (n_v, n_u), float32
    """
    n_v, n_u = shape
    area = n_v * texel_v_m * n_u * texel_u_m
    count = int(rng.poisson(per_m2 * area))
    if count == 0:
        return np.zeros(shape, dtype=np.float32)
    where = rng.integers(0, n_v * n_u, count)
    values = rng.choice(np.array([-1.0, 1.0]), count) * rng.uniform(0.4, 1.0, count)
    impulses = np.bincount(where, weights=values, minlength=n_v * n_u).astype(np.float32).reshape(shape)
    sigma_u, sigma_v = size_m / texel_u_m, size_m / texel_v_m
    grains = _blur_periodic(impulses, sigma_u, sigma_v)
    # A lone impulse blurred by a Gaussian of sigma s texels peaks at 1 / (2 pi s_u s_v).
    peak = 2.0 * math.pi * sigma_u * sigma_v
    return np.clip(grains * np.float32(max(peak, 1.0)), -1.5, 1.5)


def _blur_periodic(image: np.ndarray, sigma_u: float, sigma_v: float) -> np.ndarray:
    """Gaussian blur of a periodic tile (sigmas in texels along columns u and rows v)."""
    pad_u = min(int(math.ceil(4.0 * sigma_u)) + 1, image.shape[1])
    pad_v = min(int(math.ceil(4.0 * sigma_v)) + 1, image.shape[0])
    wrapped = np.pad(image, ((pad_v, pad_v), (pad_u, pad_u)), mode="wrap")
    blurred = cv2.GaussianBlur(wrapped, (0, 0), sigmaX=sigma_u, sigmaY=sigma_v)
    return blurred[pad_v : pad_v + image.shape[0], pad_u : pad_u + image.shape[1]]


def _upsample_periodic(image: np.ndarray, factor: int) -> np.ndarray:
    """Bilinear upsampling of a periodic tile by an integer factor, keeping it periodic."""
    n_v, n_u = image.shape
    wrapped = np.pad(image, 1, mode="wrap")
    size = ((n_u + 2) * factor, (n_v + 2) * factor)
    large = cv2.resize(wrapped, size, interpolation=cv2.INTER_LINEAR)
    return large[factor : factor + n_v * factor, factor : factor + n_u * factor]


def _stains(
    rng: np.random.Generator, shape: tuple[int, int], texel_v_m: float, texel_u_m: float, size_m: float
) -> np.ndarray:
    """Periodic stains: patches with sharp, ragged edges, -1 (dark, wet) .. +1 (light, dry).

    Returns
    -------
    ndarray, shape ``shape`` (n_v, n_u), float32
    """
    # The field is smooth (nothing finer than 4 mm), so it is made at a quarter of the
    # resolution and upsampled; the thresholds below then give sharp edges at full resolution.
    factor = 4
    coarse = (shape[0] // factor, shape[1] // factor)
    small = _spectral_noise(rng, coarse, texel_v_m * factor, texel_u_m * factor, 2.0, size_m, 0.004)
    field = _upsample_periodic(small, factor)
    # Patches cover the tails of the field, with soft but distinct edges.
    dark = np.clip((field - 1.0) * 2.5, 0.0, 1.0)
    light = np.clip((-field - 1.3) * 2.5, 0.0, 1.0)
    return (light - dark).astype(np.float32)


def _with_lumps(
    rng: np.random.Generator, albedo: np.ndarray, texel_v_m: float, texel_u_m: float, look: MaterialLook,
    scale: float,
) -> np.ndarray:
    """Bright debris lumps with sharp edges laid over an albedo tile (periodic)."""
    n_v, n_u = albedo.shape
    count = int(rng.poisson(look.lumps_per_m2 / scale**2 * n_v * texel_v_m * n_u * texel_u_m))
    if count == 0:
        return albedo
    where = rng.integers(0, n_v * n_u, count)
    sizes = rng.uniform(0.5, 1.5, count)
    impulses = np.bincount(where, weights=sizes, minlength=n_v * n_u).astype(np.float32).reshape(albedo.shape)
    sigma_u, sigma_v = look.lump_size_m * scale / texel_u_m, look.lump_size_m * scale / texel_v_m
    field = _blur_periodic(impulses, sigma_u, sigma_v) * np.float32(2.0 * math.pi * sigma_u * sigma_v)
    # A lump covers where its blurred impulse is above a third of a nominal peak: a disc with
    # a soft edge a texel or two wide.
    cover = np.clip((field - 0.35) * 6.0, 0.0, 1.0)
    return albedo * (1.0 - cover) + np.float32(look.lump_albedo) * cover


def _bricks(
    rng: np.random.Generator,
    shape: tuple[int, int],
    period_v_m: float,
    period_u_m: float,
    scale: float,
) -> np.ndarray:
    """Relative albedo of brick courses (along u) and mortar joints, periodic; mean about 1.

    Returns
    -------
    ndarray, shape ``shape`` (n_v, n_u), float32
    """
    n_v, n_u = shape
    courses = max(2, round(period_v_m / (BRICK_COURSE_M * scale)))
    per_course = max(1, round(period_u_m / (BRICK_LENGTH_M * scale)))
    course_m = period_v_m / courses
    brick_m = period_u_m / per_course
    v = (np.arange(n_v, dtype=np.float32) + 0.5) * np.float32(period_v_m / n_v)
    u = (np.arange(n_u, dtype=np.float32) + 0.5) * np.float32(period_u_m / n_u)
    course = np.floor(v / np.float32(course_m)).astype(np.intp) % courses
    parity = course % 2
    # Along a course everything depends only on u and whether the course is staggered.
    along = u[None, :] / np.float32(brick_m) + np.array([[0.0], [0.5]], dtype=np.float32)
    index = np.floor(along).astype(np.intp) % per_course
    lengthwise = np.abs(along - np.round(along)) * np.float32(brick_m)
    brick_values = rng.normal(1.0, 0.12, (courses, per_course)).astype(np.float32)
    albedo = brick_values[course[:, None], index[parity]]
    # Distance (m) to the nearest mortar line, across and along the course, softened over ~1 mm.
    across = np.abs(v / np.float32(course_m) - np.round(v / np.float32(course_m))) * np.float32(course_m)
    gap = np.minimum(across[:, None], lengthwise[parity])
    half = 0.5 * MORTAR_WIDTH_M * scale
    mortar = np.clip((np.float32(half + 0.001) - gap) * np.float32(500.0), 0.0, 1.0)
    return albedo * (1.0 - mortar) + np.float32(MORTAR_ALBEDO) * mortar


def _pyramid(base: np.ndarray) -> tuple[np.ndarray, ...]:
    """Box-filtered mip levels of a periodic albedo tile (exact halving; sizes are multiples of
    2^L), stored as uint16 albedo * ``ALBEDO_SCALE``."""
    levels = [np.asarray(base, dtype=np.float32)]
    for _ in range(MIP_LEVELS):
        top = levels[-1]
        n_v, n_u = top.shape
        levels.append(top.reshape(n_v // 2, 2, n_u // 2, 2).mean(axis=(1, 3), dtype=np.float32))
    return tuple(np.round(level * ALBEDO_SCALE).astype(np.uint16) for level in levels)


@functools.lru_cache(maxsize=4)
def wall_tile(
    material: str,
    seed: int,
    period_u_m: float,
    period_v_m: float,
    texel_m: float,
    scale: float = 1.0,
    contrast: float = 1.0,
) -> Tile:
    """A periodic albedo tile of a wall material.

    Parameters
    ----------
    material
        ``"concrete"``, ``"clay"``, ``"brick"`` or ``"sediment"``.
    seed
        Texture seed; tiles of different seeds are independent.
    period_u_m, period_v_m
        Tile period along u (brick courses run along u) and v, metres. Round a pipe, v is the
        arc length and its period the circumference.
    texel_m
        Wanted texel size at level 0 (m); adjusted slightly so each period is whole texels.
    scale
        Multiplies every feature size.
    contrast
        Multiplies the material's contrasts.

    Returns
    -------
    Tile
        Albedo tile with its mip pyramid (cached: the same arguments return the same object).
    """
    if material not in LOOKS:
        raise ValueError(f"material must be one of {', '.join(MATERIALS)}, got {material!r}")
    if period_u_m <= 0 or period_v_m <= 0 or texel_m <= 0 or scale <= 0:
        raise ValueError("wall_tile periods, texel_m and scale must be positive")
    look = LOOKS[material]
    n_u, texel_u = _tile_size(period_u_m, texel_m)
    n_v, texel_v = _tile_size(period_v_m, texel_m)
    shape = (n_v, n_u)
    rng = np.random.default_rng([seed & 0xFFFFFFFF, list(LOOKS).index(material)])
    mottling = _spectral_noise(
        rng, shape, texel_v, texel_u, look.spectrum_slope, look.coarse_m * scale, look.fine_m * scale
    )
    grains = _speckle(
        rng, shape, texel_v, texel_u, look.speckle_per_m2 / scale**2, look.speckle_size_m * scale
    )
    relative = 1.0 + contrast * (look.contrast * mottling + look.speckle_contrast * grains)
    if look.stain_contrast > 0:
        relative = relative * (1.0 + contrast * look.stain_contrast * _stains(rng, shape, texel_v, texel_u,
                                                                              look.stain_size_m * scale))
    if look.brick:
        relative = relative * _bricks(rng, shape, period_v_m, period_u_m, scale)
    albedo = np.float32(look.albedo) * relative
    if look.lumps_per_m2 > 0:
        albedo = _with_lumps(rng, albedo, texel_v, texel_u, look, scale)
    albedo = np.clip(albedo, 0.02, 1.0).astype(np.float32)
    return Tile(_pyramid(albedo), texel_u, texel_v, period_u_m, period_v_m)


# Size on the wall of one pixel of a photo's unwrapped near-wall band (m): a CCTV frame of a
# 300 mm pipe shows its near wall's circumference over about 1,000 pixels.
PHOTO_TEXEL_M = 0.001
# The near-wall band of a forward-looking pipe photo, as fractions of the radius from the far
# field (the dark centre) to the nearest frame edge: inside it, the far field; outside, corners.
_PHOTO_BAND = (0.45, 0.95)


def photo_detail(photo: np.ndarray) -> np.ndarray:
    """The wall texture of a forward-looking pipe photo (a CCTV frame) as log-albedo detail.

    The near wall is unwrapped round the far field (the frame's darkest blurred point) into a
    band of angle x distance from it; the lamp's fall-off and the frame's shading are removed by
    subtracting a wide blur of the log image, leaving stains, joints, cracks, deposits and grain.

    Parameters
    ----------
    photo
        (H, W) greyscale frame, uint8 or float in 0..1.

    Returns
    -------
    ndarray, shape (1024, R), float32
        Log albedo relative to the local mean; rows run round the pipe (periodic), columns away
        from the far field.

    Raises
    ------
    ValueError
        If the photo is not a 2-D image of at least 64 x 64 pixels.
    """
    if photo.ndim != 2 or min(photo.shape) < 64:
        raise ValueError(f"a wall photo must be a 2-D greyscale image of at least 64 x 64 pixels, "
                         f"got shape {photo.shape}")
    image = photo.astype(np.float32)
    if photo.dtype == np.uint8:
        image /= 255.0
    height, width = image.shape
    blurred = cv2.GaussianBlur(image, (0, 0), min(height, width) / 20.0)
    row, col = np.unravel_index(int(np.argmin(blurred)), blurred.shape)
    if min(col, row, width - 1 - col, height - 1 - row) < 0.3 * min(height, width):
        # The far field lies near an edge (a bend, a tilted camera): unwrap round the centre.
        row, col = (height - 1) // 2, (width - 1) // 2
    # The unwrapped circle stays inside the frame: no sample falls outside it.
    radius = min(col, row, width - 1 - col, height - 1 - row)
    radial = 256
    polar = cv2.warpPolar(image, (radial, 1024), (float(col), float(row)), float(radius),
                          cv2.WARP_POLAR_LINEAR | cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS)
    band = polar[:, int(_PHOTO_BAND[0] * radial):int(_PHOTO_BAND[1] * radial)]
    log = np.log(band + np.float32(0.02))
    # The band is periodic round the pipe: blur it wrapped that way (3 sigma of rows each side).
    pad = 36
    wrapped = np.concatenate([log[-pad:], log, log[:pad]], axis=0)
    local_mean = cv2.GaussianBlur(wrapped, (0, 0), 12.0, borderType=cv2.BORDER_REFLECT)[pad:-pad]
    return (log - local_mean).astype(np.float32)


def photo_tile(detail: np.ndarray, seed: int, period_u_m: float, period_v_m: float, texel_m: float,
               albedo: float, contrast: float = 1.0, round_along_u: bool = False) -> Tile:
    """A periodic albedo tile cut from a photo's wall texture (:func:`photo_detail`).

    The detail band, mirrored along its length so it repeats seamlessly, is laid at about
    ``PHOTO_TEXEL_M`` per photo pixel, a whole number of times per period, turned round the pipe
    by a seeded amount. Round a pipe the photo's round-the-pipe direction runs along v (its joint
    rings stay rings); on a chamber wall (``round_along_u``) it runs along u, round the chamber,
    and the photo's along-the-pipe direction runs up the wall, so its joints become ledges
    rather than full-height stripes.

    Parameters
    ----------
    detail
        (N, R) log-albedo detail, rows periodic (along v, round the pipe).
    seed
        Picks the turn; tiles of different seeds differ.
    period_u_m, period_v_m, texel_m
        As :func:`wall_tile`.
    albedo
        Mean albedo (0..1).
    contrast
        Multiplies the photo's log-albedo detail.
    round_along_u
        Lay the photo's round-the-pipe direction along u instead of v.

    Returns
    -------
    Tile
        Albedo tile with its mip pyramid.
    """
    if period_u_m <= 0 or period_v_m <= 0 or texel_m <= 0:
        raise ValueError("photo_tile periods and texel_m must be positive")
    n_u, texel_u = _tile_size(period_u_m, texel_m)
    n_v, texel_v = _tile_size(period_v_m, texel_m)
    rng = np.random.default_rng([seed & 0xFFFFFFFF, 77])
    band = np.roll(detail, int(rng.integers(detail.shape[0])), axis=0)
    band = np.concatenate([band, band[:, ::-1]], axis=1)
    if round_along_u:
        band = band.T
    repeat_v = max(1, round(period_v_m / (band.shape[0] * PHOTO_TEXEL_M)))
    repeat_u = max(1, round(period_u_m / (band.shape[1] * PHOTO_TEXEL_M)))
    laid = np.tile(band, (repeat_v, repeat_u))
    shrinking = n_v < laid.shape[0] or n_u < laid.shape[1]
    laid = cv2.resize(laid, (n_u, n_v), interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)
    values = np.clip(np.float32(albedo) * np.exp(np.float32(contrast) * laid), 0.02, 1.0)
    return Tile(_pyramid(values.astype(np.float32)), texel_u, texel_v, period_u_m, period_v_m)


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
            tile.levels[index], x0 * scale + offset, y0 * scale + offset, cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_WRAP,
        )
        out += weight * values.reshape(-1)[:n]
    return out * np.float32(1.0 / ALBEDO_SCALE)


def joint_rings(
    axial_m: np.ndarray, spacing_m: float, offset_m: float, width_m: float, depth: float,
    footprint_m: np.ndarray, face_width_m: np.ndarray | None = None,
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
