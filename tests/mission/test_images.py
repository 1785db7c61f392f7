"""Decoding images: corrupt ones refused with the decoder's own first line, stderr left alone."""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipetopo.errors import MissionError
from pipetopo.mission import images


class File:
    """An image source reading a file (what the folder reader's frames are)."""

    def __init__(self, path: Path):
        self.path = path

    @property
    def name(self) -> str:
        return str(self.path)

    def read_bytes(self) -> bytes:
        return self.path.read_bytes()


def _png(path: Path, seed: int) -> np.ndarray:
    pixels = np.random.default_rng(seed).integers(0, 256, (48, 64), dtype=np.uint8)
    assert cv2.imwrite(str(path), pixels)
    return pixels


def _short_png(path: Path, width: int = 64, height: int = 48) -> None:
    """A grey PNG whose compressed rows stop halfway (CRCs right, IEND present)."""

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    rows = b"".join(b"\x00" + bytes([y % 256]) * width for y in range(height // 2))
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(
        images.PNG_SIGNATURE
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(rows))
        + chunk(b"IEND", b"")
    )


def _cut_jpeg(path: Path, pixels: np.ndarray) -> None:
    """A JPEG cut in half with its end-of-image marker put back."""
    ok, encoded = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    data = encoded.tobytes()
    path.write_bytes(data[: len(data) // 2] + b"\xff\xd9")


def test_intact_images_decode_to_their_pixels(tmp_path: Path) -> None:
    for seed in range(3):
        pixels = _png(tmp_path / f"{seed}.png", seed)
        got = images.decode_grey(File(tmp_path / f"{seed}.png"), "uint8", (64, 48))
        assert np.array_equal(got, pixels)


@pytest.mark.parametrize("damage", ["png", "jpeg"])
def test_a_corrupt_image_is_refused_with_the_decoders_first_line_and_the_next_decodes(
    tmp_path: Path, damage: str, capfd: pytest.CaptureFixture[str]
) -> None:
    pixels = _png(tmp_path / "good.png", 1)
    if damage == "png":
        broken, said = tmp_path / "bad.png", "Not enough image data"
        _short_png(broken)
    else:
        broken, said = tmp_path / "bad.jpg", "Corrupt JPEG data"
        _cut_jpeg(broken, pixels)
    for _ in range(2):  # the capture is emptied: the same complaint again, not a stale one
        with pytest.raises(MissionError) as raised:
            images.decode_grey(File(broken), "uint8", (64, 48))
        message = str(raised.value)
        assert str(broken) in message and "corrupt image: " in message and said in message
        assert message.count(said) == 1
        # An intact image after a corrupt one: nothing left over from the complaint.
        assert np.array_equal(images.decode_grey(File(tmp_path / "good.png"), "uint8", (64, 48)), pixels)
    # Nothing the decoder printed reached stderr, and stderr works as before afterwards.
    os.write(2, b"still stderr\n")
    err = capfd.readouterr().err
    assert said not in err and "still stderr" in err


def test_decoding_opens_no_file_per_image(tmp_path: Path) -> None:
    _png(tmp_path / "a.png", 3)
    source = File(tmp_path / "a.png")
    images.decode_grey(source, "uint8")
    before = len(os.listdir("/proc/self/fd")) if Path("/proc/self/fd").is_dir() else None
    if before is None:
        pytest.skip("no /proc/self/fd here")
    seen = set()
    for _ in range(20):
        images.decode_grey(source, "uint8")
        seen.add(images._capture().fileno())
    assert len(os.listdir("/proc/self/fd")) == before and len(seen) == 1


def _prints_then_raises(buffer: np.ndarray, flags: int) -> None:
    """A decoder that prints its complaint on descriptor 2, then raises."""
    os.write(2, b"libpng error: IDAT: CRC error\n")
    raise cv2.error("decoder failed")


def test_a_decoder_that_prints_then_raises_leaves_nothing_for_the_next_image(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pixels = _png(tmp_path / "good.png", 2)
    with monkeypatch.context() as patched:
        patched.setattr(images.cv2, "imdecode", _prints_then_raises)
        with pytest.raises(cv2.error):
            images.decode_grey(File(tmp_path / "good.png"), "uint8", (64, 48))
    assert np.array_equal(images.decode_grey(File(tmp_path / "good.png"), "uint8", (64, 48)), pixels)


def test_what_an_interrupted_decode_left_in_the_capture_is_not_the_next_images(tmp_path: Path) -> None:
    # A KeyboardInterrupt between a decode and its read leaves the text in the file.
    pixels = _png(tmp_path / "good.png", 4)
    images.decode_grey(File(tmp_path / "good.png"), "uint8", (64, 48))  # the capture opened
    os.write(images._capture().fileno(), b"Corrupt JPEG data: premature end of data segment\n")
    assert np.array_equal(images.decode_grey(File(tmp_path / "good.png"), "uint8", (64, 48)), pixels)
