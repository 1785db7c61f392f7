"""Procedural wall tiles: noise octaves synthesised in the Fourier domain, aggregate speckle,
stains, lumps and, for brick, courses with mortar joints (see :mod:`pipetopo.simulate.textures`).

Deterministic for a seed, and pure (no I/O).
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
import scipy.fft

from pipetopo.simulate.tiles import (
    BRICK_COURSE_M,
    BRICK_LENGTH_M,
    LOOKS,
    MATERIALS,
    MORTAR_ALBEDO,
    MORTAR_WIDTH_M,
    MaterialLook,
    Tile,
    pyramid,
    tile_size,
)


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
    rng: np.random.Generator,
    albedo: np.ndarray,
    texel_v_m: float,
    texel_u_m: float,
    look: MaterialLook,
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
    n_u, texel_u = tile_size(period_u_m, texel_m)
    n_v, texel_v = tile_size(period_v_m, texel_m)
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
        relative = relative * (
            1.0
            + contrast
            * look.stain_contrast
            * _stains(rng, shape, texel_v, texel_u, look.stain_size_m * scale)
        )
    if look.brick:
        relative = relative * _bricks(rng, shape, period_v_m, period_u_m, scale)
    albedo = np.float32(look.albedo) * relative
    if look.lumps_per_m2 > 0:
        albedo = _with_lumps(rng, albedo, texel_v, texel_u, look, scale)
    albedo = np.clip(albedo, 0.02, 1.0).astype(np.float32)
    return Tile(pyramid(albedo), texel_u, texel_v, period_u_m, period_v_m)
