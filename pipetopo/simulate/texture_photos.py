"""Wall tiles cut from photos of real pipe walls (forward-looking CCTV frames).

:func:`photo_detail` unwraps a photo's near-wall band into log-albedo detail;
:func:`photo_tile` lays it as a periodic tile on a pipe or chamber wall. Pure (no I/O: the
photos are read by :mod:`pipetopo.simulate.photos`).
"""

from __future__ import annotations

import cv2
import numpy as np

from pipetopo.simulate.tiles import Tile, pyramid, tile_size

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
        raise ValueError(
            f"a wall photo must be a 2-D greyscale image of at least 64 x 64 pixels, got shape {photo.shape}"
        )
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
    polar = cv2.warpPolar(
        image,
        (radial, 1024),
        (float(col), float(row)),
        float(radius),
        cv2.WARP_POLAR_LINEAR | cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS,
    )
    band = polar[:, int(_PHOTO_BAND[0] * radial) : int(_PHOTO_BAND[1] * radial)]
    log = np.log(band + np.float32(0.02))
    # The band is periodic round the pipe: blur it wrapped that way (3 sigma of rows each side).
    pad = 36
    wrapped = np.concatenate([log[-pad:], log, log[:pad]], axis=0)
    local_mean = cv2.GaussianBlur(wrapped, (0, 0), 12.0, borderType=cv2.BORDER_REFLECT)[pad:-pad]
    return (log - local_mean).astype(np.float32)


def photo_tile(
    detail: np.ndarray,
    seed: int,
    period_u_m: float,
    period_v_m: float,
    texel_m: float,
    albedo: float,
    contrast: float = 1.0,
    round_along_u: bool = False,
) -> Tile:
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
    n_u, texel_u = tile_size(period_u_m, texel_m)
    n_v, texel_v = tile_size(period_v_m, texel_m)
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
    return Tile(pyramid(values.astype(np.float32)), texel_u, texel_v, period_u_m, period_v_m)
