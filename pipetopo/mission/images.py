"""Decoding junction images safely.

The size is read from the header with Pillow (which reads no pixels) and checked before
OpenCV decodes, so an image of the wrong size, or a decompression bomb, is refused unread.
Truncated files are refused too (libjpeg would otherwise return a silently grey-filled image):
the end-of-image marker must stand in the file's last kilobyte.
"""

from __future__ import annotations

import io
import os
import struct
import sys
import tempfile
import threading
import warnings
from typing import BinaryIO, Literal, Protocol

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from pipetopo.errors import MissionError

ImageMode = Literal["uint8", "float32"]
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_END = b"IEND\xaeB`\x82"
PNG_HEADER_BYTES = 24  # signature (8), IHDR length and type (8), width and height (8)
JPEG_START = b"\xff\xd8"
JPEG_END = b"\xff\xd9"
# Cameras and tools append trailers after the end marker (padding, CR LF, vendor data); the
# marker must stand within this many bytes of the end.
TAIL_BYTES = 1024
DEFAULT_MAX_PIXELS = 25_000_000

# Pillow's own bomb check would fire before ours with a less useful message.
Image.MAX_IMAGE_PIXELS = None


class ImageSource(Protocol):
    """Where one image's encoded bytes come from (a file, or a message in a log)."""

    @property
    def name(self) -> str:
        """A name for messages: the file path, or the log and message."""
        ...

    def read_bytes(self) -> bytes:
        """The whole encoded image (PNG or JPEG)."""
        ...

    def open_stream(self) -> BinaryIO:
        """A readable, seekable binary stream of the encoded image."""
        ...

    def read_ends(self, head: int, tail: int) -> tuple[bytes, bytes]:
        """The first ``head`` and the last ``tail`` bytes (fewer where the image is shorter)."""
        ...


def _header(stream: BinaryIO, name: str) -> tuple[int, int, str]:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(stream) as header:
                if header.format not in ("PNG", "JPEG", "MPO"):
                    raise MissionError(f"not a PNG or JPEG image ({header.format})", name)
                return int(header.size[0]), int(header.size[1]), str(header.format)
    except UnidentifiedImageError as err:  # its message names Pillow's stream object, not the file
        raise MissionError(
            "corrupt image: no image format recognises its first bytes (not a PNG or JPEG)", name
        ) from err
    except (OSError, SyntaxError, ValueError) as err:
        raise MissionError(f"corrupt image: {err}", name) from err


def _check_complete(tail: bytes, image_format: str, name: str) -> None:
    if image_format == "PNG" and PNG_END not in tail:
        raise MissionError("truncated PNG image (no IEND chunk at the end)", name)
    if image_format in ("JPEG", "MPO") and JPEG_END not in tail:
        raise MissionError("truncated JPEG image (no end-of-image marker)", name)


def probe_image(source: ImageSource) -> tuple[int, int]:
    """Size and completeness of an image, reading only its header and its last kilobyte.

    Parameters
    ----------
    source
        The image.

    Returns
    -------
    (width, height)
        In pixels.

    Raises
    ------
    MissionError
        If the image cannot be read, is not a PNG or JPEG, or is truncated.
    """
    name = source.name
    try:
        start, tail = source.read_ends(PNG_HEADER_BYTES, TAIL_BYTES)
        if start.startswith(PNG_SIGNATURE) and start[12:16] == b"IHDR":
            # A PNG's size stands at a fixed place; reading it directly is ten times quicker
            # than Pillow's parser, which matters at 100,000 images.
            width, height = struct.unpack(">II", start[16:24])
            image_format = "PNG"
        else:
            with source.open_stream() as stream:
                width, height, image_format = _header(stream, name)
    except OSError as err:
        raise MissionError(f"cannot read image: {err.strerror or err}", name) from err
    _check_complete(tail, image_format, name)
    return width, height


_LISTEN_LOCK = threading.Lock()
# (pid, file) of this process's capture of fd 2: opened once, emptied after each decoder that
# printed (a file per image cost an open and an unlink each: 396 to 1,140 a run).
_CAPTURE: tuple[int, BinaryIO] | None = None


def _capture() -> BinaryIO:
    """This process's capture file (a forked child opens its own: the offset is shared)."""
    global _CAPTURE
    if _CAPTURE is None or _CAPTURE[0] != os.getpid():
        _CAPTURE = (os.getpid(), tempfile.TemporaryFile())  # noqa: SIM115 - open for the process's life
    return _CAPTURE[1]


def _take(capture: int) -> str:
    """What the capture file (descriptor ``capture``) holds, stripped; the file left empty."""
    if not os.fstat(capture).st_size:
        return ""
    printed = os.pread(capture, 4096, 0).decode("utf-8", "replace").strip()
    os.ftruncate(capture, 0)
    os.lseek(capture, 0, os.SEEK_SET)
    return printed


def _decode_listening(data: bytes, flags: int) -> tuple[np.ndarray | None, str]:
    """``cv2.imdecode`` with what libjpeg and libpng print on file descriptor 2 caught.

    Their warnings ("Corrupt JPEG data: premature end of data segment", "libpng error: Not
    enough image data") go to stderr, not to the caller; the decoder returns pixels anyway.
    Measured on cut files (a JPEG cut in half with its end marker put back, a PNG with a short
    IDAT): every one printed such a line, no intact file did. Returns (image, first line).
    """
    with _LISTEN_LOCK:
        capture = _capture().fileno()
        _take(capture)  # what a call interrupted before its own read left: not this image's
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            os.dup2(capture, 2)
            image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            # Emptied even when the decoder raised after printing: the next image is not blamed.
            printed = _take(capture)
    lines = [line for line in printed.splitlines() if line.strip()]
    return image, (lines[0] if lines else "")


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
    width, height, _ = _header(io.BytesIO(data), name)
    return width, height


def decode_grey(
    source: ImageSource,
    mode: ImageMode = "float32",
    expected_size: tuple[int, int] | None = None,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    data: bytes | None = None,
) -> np.ndarray:
    """Decode an image source as greyscale.

    Parameters
    ----------
    source
        The image.
    mode
        ``"uint8"`` (0..255) or ``"float32"`` (0..1).
    expected_size
        ``(width, height)`` the image must have, checked from the header before decoding.
        The mission's camera size, itself bounded by ``mission.max_image_pixels``.
    max_pixels
        Largest width x height decoded when no ``expected_size`` is given.
    data
        The source's bytes when the caller has read them already (build-map hashes them for
        its records), so they are not read twice.

    Returns
    -------
    ndarray, shape (height, width)
        The greyscale image, uint8 or float32. EXIF orientation is ignored: the pixels are
        taken as the sensor laid them out, which is what the camera intrinsics describe.

    Raises
    ------
    MissionError
        If the image is missing, corrupt, truncated or of the wrong size.
    """
    if mode not in ("uint8", "float32"):
        raise ValueError(f"mode must be 'uint8' or 'float32', got {mode!r}")
    own = getattr(source, "decode_grey", None)
    if own is not None:  # pixels that are no encoded image (a raw ROS Image message): its own checks
        return own(mode, expected_size, max_pixels)
    name = source.name
    try:
        if data is None:
            data = source.read_bytes()
    except OSError as err:
        raise MissionError(f"cannot read image: {err.strerror or err}", name) from err
    width, height, image_format = _header(io.BytesIO(data), name)
    if expected_size is not None:
        if (width, height) != tuple(expected_size):
            raise MissionError(
                f"image is {width}x{height}, the mission's camera is {expected_size[0]}x{expected_size[1]}",
                name,
            )
    elif width * height > max_pixels:
        raise MissionError(f"image of {width}x{height} pixels exceeds the limit of {max_pixels}", name)
    _check_complete(data[-TAIL_BYTES:], image_format, name)
    flags = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION
    image, complaint = _decode_listening(data, flags)
    if complaint:
        # libjpeg and libpng warn and still return pixels (grey-filled past a cut): refused.
        raise MissionError(f"corrupt image: {complaint}", name)
    if image is None:
        raise MissionError("corrupt image: it could not be decoded", name)
    if image.shape != (height, width):
        raise MissionError(
            f"decoded to {image.shape[1]}x{image.shape[0]}, its header says {width}x{height}", name
        )
    if mode == "float32":
        return image.astype(np.float32) * np.float32(1.0 / 255.0)
    return image
