"""The panorama PNG codec: lossless, grey + alpha, readable by OpenCV and Pillow alike."""

from __future__ import annotations

import io
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from PIL import Image

from pipetopo.pipeline.records import encode_png, panorama_png, quantise, read_panorama_png


def _panorama(shape: tuple[int, int], seed: int) -> SimpleNamespace:
    rng = np.random.default_rng(seed)
    image = quantise(rng.random(shape).astype(np.float32))
    image[:, : shape[1] // 3] = 1.0  # a run of 255 above 0: the Up filter's differences wrap
    return SimpleNamespace(image=image, valid=rng.random(shape) > 0.3)


@pytest.mark.parametrize(("shape", "seed"), [((1, 1), 0), ((3, 7), 1), ((48, 361), 2)])
def test_the_png_holds_the_pixels_and_mask_exactly(shape: tuple[int, int], seed: int) -> None:
    panorama = _panorama(shape, seed)
    data = encode_png(panorama)

    image, valid = read_panorama_png(data)
    assert np.array_equal(image, panorama.image)
    assert np.array_equal(valid, panorama.valid)
    # OpenCV reads it as the BGRA image the codec describes (grey three times, then alpha).
    decoded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(decoded, panorama_png(panorama))
    # An independent decoder (it checks every chunk's CRC) sees grey + alpha.
    with Image.open(io.BytesIO(data)) as other:
        other.load()
        assert other.mode == "LA" and other.size == (shape[1], shape[0])
        pixels = np.asarray(other)
    assert np.array_equal(pixels[:, :, 0], np.rint(panorama.image * 255).astype(np.uint8))
    assert np.array_equal(pixels[:, :, 1] == 255, panorama.valid)


def test_the_same_panorama_gives_the_same_bytes() -> None:
    assert encode_png(_panorama((20, 50), 3)) == encode_png(_panorama((20, 50), 3))
    assert encode_png(_panorama((20, 50), 3)) != encode_png(_panorama((20, 50), 4))
