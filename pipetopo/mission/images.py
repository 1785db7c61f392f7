"""Decoding junction images safely.

The size is read from the header with Pillow (which reads no pixels) and checked before
OpenCV decodes, so an image of the wrong size, or a decompression bomb, is refused unread.
Truncated files are refused too: libjpeg would otherwise return a silently grey-filled image.
"""

from __future__ import annotations

import io
import warnings

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from pipetopo.errors import MissionError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_END = b"IEND\xaeB`\x82"
JPEG_START = b"\xff\xd8"
JPEG_END = b"\xff\xd9"

# Pillow's own bomb check would fire before ours with a less useful message.
Image.MAX_IMAGE_PIXELS = None


def image_size(data: bytes, name: str) -> tuple[int, int]:
    """Width and height of an encoded image, from its header alone.

    Parameters
    ----------
    data
        The encoded PNG or JPEG.
    name
        What to call the image in messages (its path).

    Returns
    -------
    (width, height)
        In pixels.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(io.BytesIO(data)) as header:
                if header.format not in ("PNG", "JPEG", "MPO"):
                    raise MissionError(f"not a PNG or JPEG image ({header.format})", name)
                return int(header.size[0]), int(header.size[1])
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as err:
        raise MissionError(f"corrupt image: {err}", name) from err


def _check_complete(data: bytes, name: str) -> None:
    if data.startswith(PNG_SIGNATURE):
        if PNG_END not in data[-64:]:
            raise MissionError("truncated PNG image (no IEND chunk at the end)", name)
    elif data.startswith(JPEG_START) and not data.rstrip(b"\x00").endswith(JPEG_END):
        raise MissionError("truncated JPEG image (no end-of-image marker)", name)


def decode_grey(
    source: object,
    mode: str = "float32",
    expected_size: tuple[int, int] | None = None,
    max_pixels: int = 25_000_000,
) -> np.ndarray:
    """Decode an image source as greyscale.

    Parameters
    ----------
    source
        An :class:`~pipetopo.mission.model.ImageSource`.
    mode
        ``"uint8"`` (0..255) or ``"float32"`` (0..1).
    expected_size
        ``(width, height)`` the image must have, checked from the header before decoding.
    max_pixels
        Largest width x height ever decoded.

    Returns
    -------
    ndarray, shape (height, width)
        The greyscale image, uint8 or float32.
    """
    if mode not in ("uint8", "float32"):
        raise ValueError(f"mode must be 'uint8' or 'float32', got {mode!r}")
    name = source.name  # type: ignore[attr-defined]
    try:
        data = source.read_bytes()  # type: ignore[attr-defined]
    except OSError as err:
        raise MissionError(f"cannot read image: {err.strerror or err}", name) from err
    width, height = image_size(data, name)
    if expected_size is not None and (width, height) != tuple(expected_size):
        raise MissionError(
            f"image is {width}x{height}, the mission's camera is "
            f"{expected_size[0]}x{expected_size[1]}",
            name,
        )
    if width * height > max_pixels:
        raise MissionError(f"image of {width}x{height} pixels exceeds the limit of {max_pixels}", name)
    _check_complete(data, name)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise MissionError("corrupt image: it could not be decoded", name)
    if mode == "float32":
        return image.astype(np.float32) * np.float32(1.0 / 255.0)
    return image
